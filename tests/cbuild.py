"""The test harness for generated C code: a thin wrapper over :mod:`lpvgen.codegen.build`.

Kept so that tests (and benchmarks that put tests/ on sys.path) keep their imports::

    from cbuild import build_c_controller

    emit_c(controller, outdir, prefix="t_pendulum")
    c_controller = build_c_controller(outdir, "t_pendulum")   # compiles once, imports
    u = c_controller.step(y, h)          # as LPVController.step: set_period(h), then output+update

The compile step, the cffi declarations (one place: :func:`lpvgen.codegen.build.cdef`) and
:class:`CController` live in the package.
"""

from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

from lpvgen.codegen.build import DEFAULT_COMPILE_ARGS, CController, build, build_controller

__all__ = ["DEFAULT_COMPILE_ARGS", "CController", "build_c_controller", "compile_c_module"]


def compile_c_module(emitted_dir: str | Path, prefix: str, *, build_dir: str | Path | None = None,
                     extra_compile_args: Sequence[str] = DEFAULT_COMPILE_ARGS) -> ModuleType:
    """Compile the emitted folder into a cffi module and import it (:func:`lpvgen.codegen.build.build`)."""
    return build(emitted_dir, prefix, build_dir=build_dir, extra_compile_args=extra_compile_args)


def build_c_controller(emitted_dir: str | Path, prefix: str, *, build_dir: str | Path | None = None,
                       extra_compile_args: Sequence[str] = DEFAULT_COMPILE_ARGS) -> CController:
    """A fresh :class:`CController` of an emitted folder (:func:`lpvgen.codegen.build.build_controller`)."""
    return build_controller(emitted_dir, prefix, build_dir=build_dir, extra_compile_args=extra_compile_args)
