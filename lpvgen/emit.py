"""``lpvgen.emit``: turn a design into sources for a target (only C99 so far).

Before anything is written the design is checked again, cheaply: its closed loop with the exact
ZOH plant must be stable on the certificate's period grid (:func:`lpvgen.verify.grid_spectral_radii`),
so that no design file, even one written by hand with a correct hash, yields C for an unstable loop.
"""

from pathlib import Path
from typing import Literal

from .callable_module import make_callable
from .design import Design
from .errors import NotCertifiedError, SpecError


def check_stability(design: Design) -> float:
    """Re-check that the design's loops are stable with the exact plant on the period grid.

    Parameters
    ----------
    design : Design
        The design to check.

    Returns
    -------
    float
        The largest closed-loop spectral radius found (weighted and implemented loops).

    Raises
    ------
    NotCertifiedError
        If a spectral radius is >= 1.
    """
    from .augment import build_augmented_plant
    from .verify import grid_spectral_radii

    augmented = build_augmented_plant(design.spec)
    periods = design.spec.synthesis.certificate_periods
    weighted, implemented = grid_spectral_radii(augmented, design.synthesis_controller.vertices,
                                                design.controller.vertices, periods)
    radius = max(weighted, implemented)
    if not radius < 1.0:
        loop = "implemented loop (plant + controller + filter)" if implemented >= weighted else "closed loop"
        raise NotCertifiedError(
            f"{design.name}: {loop} with the exact ZOH plant is unstable on the {periods}-period grid "
            f"of [{augmented.polytope.h_min!r}, {augmented.polytope.h_max!r}] s (spectral radius "
            f"{radius:.9g}); no C written; re-run `lpvgen design` and `lpvgen verify`")
    return radius


def emit(design: Design, outdir: str | Path, target: Literal["c"] = "c",
         precision: Literal["double", "single"] = "double", prefix: str | None = None,
         force: bool = False) -> Path:
    """Emit the implemented controller of ``design`` into ``outdir``.

    Parameters
    ----------
    design : Design
        A certified design; its stability on the exact plant is checked again first.
    outdir : str or Path
        Output folder. lpvgen replaces only the files it wrote there (listed in the folder's
        ``lpvgen-manifest.json``) and leaves every other file alone (:func:`lpvgen.outputs.write_folder`).
    target : {"c"}
        Output language.
    precision : {"double", "single"}
        C floating-point type.
    prefix : str, optional
        C identifier prefix, default the design name.
    force : bool, default False
        Write into a folder that holds other files and no manifest (they are left alone).

    Raises
    ------
    SpecError
        Bad target, prefix, precision or output folder.
    NotCertifiedError
        The closed loop is unstable with the exact plant somewhere on the period grid.
    """
    if target != "c":
        raise SpecError(f"--target {target!r}: only 'c' is supported")
    from .codegen import emit_c
    from .codegen.c import check_prefix

    check_prefix(prefix or design.name)
    check_stability(design)
    provenance = {
        "lpvgen_version": design.lpvgen_version,
        "design": design.name,
        "spec_sha256": design.spec.sha256,
        "polytope": design.polytope.kind,
        "taylor_order": design.polytope.order,
        "gamma_certified": design.gamma.certified,
        "solver": design.solver.name,
    }
    return emit_c(design.controller, outdir, prefix=prefix or design.name, precision=precision,
                  provenance=provenance, force=force, signals=design.spec.signals)


make_callable(__name__, emit)  # ``lpvgen.emit(design, outdir)`` although lpvgen.emit is this module
