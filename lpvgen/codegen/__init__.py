"""Code generators: one module per target language (only C99 so far)."""

from lpvgen.codegen.c import emit_c

__all__ = ["emit_c"]
