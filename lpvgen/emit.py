"""``lpvgen.emit``: turn a design into sources for a target (only C99 so far)."""

from pathlib import Path
from typing import Literal

from .callable_module import make_callable
from .design import Design
from .errors import SpecError


def emit(design: Design, outdir: str | Path, target: Literal["c"] = "c",
         precision: Literal["double", "single"] = "double", prefix: str | None = None) -> Path:
    """Emit the implemented controller of ``design`` into ``outdir`` (written atomically).

    Parameters
    ----------
    design : Design
        A certified design.
    outdir : str or Path
        Output folder; replaced as a whole if it holds a previous emit.
    target : {"c"}
        Output language.
    precision : {"double", "single"}
        C floating-point type.
    prefix : str, optional
        C identifier prefix, default the design name.
    """
    if target != "c":
        raise SpecError(f"--target {target!r}: only 'c' is supported")
    from .codegen import emit_c

    provenance = {
        "lpvgen_version": design.lpvgen_version,
        "design": design.name,
        "spec_sha256": design.spec.sha256,
        "polytope": design.polytope.kind,
        "taylor_order": design.polytope.order,
        "gamma_certified": design.gamma["certified"],
        "solver": design.solver["name"],
    }
    return emit_c(design.controller, outdir, prefix=prefix or design.name, precision=precision,
                  provenance=provenance, signals=design.spec.signals)


make_callable(__name__, emit)  # ``lpvgen.emit(design, outdir)`` although lpvgen.emit is this module
