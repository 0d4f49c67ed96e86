"""``lpvgen.emit``: turn a design into sources for a target (only C99 so far).

Before anything is written the controller that will be rendered is proved
(:func:`lpvgen.certificate.emitted_proof.prove_emitted`: the exact-plant certificate run on the emitted vertex
matrices themselves, under arbitrary switching of h), the design file's γ_certified must agree with
that proof, and the implemented loop must be stable on the certificate's period grid
(:func:`lpvgen.certificate.verify.grid_spectral_radii`). The header's ``gamma_certified`` is the proof's γ,
so no
design file, even one edited with its hash recomputed, yields C that the header misdescribes.
"""

from pathlib import Path
from typing import Literal

from lpvgen.artifact.design_record import Design
from lpvgen.certificate.emitted_proof import EmittedProof, prove_emitted
from lpvgen.runtime.errors import NotCertifiedError, SpecError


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
    from lpvgen.certificate.verify import grid_spectral_radii
    from lpvgen.synthesis.augment import build_augmented_plant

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


#: ``--precision`` choices: the floating-point types, and the fixed-point formats (docs/fixedpoint.md).
PRECISIONS: tuple[str, ...] = ("double", "single", "q31", "q15")


def emit(design: Design, outdir: str | Path, target: Literal["c"] = "c",
         precision: Literal["double", "single", "q31", "q15"] = "double", prefix: str | None = None,
         force: bool = False) -> Path:
    """Emit the implemented controller of ``design`` into ``outdir``.

    Parameters
    ----------
    design : Design
        A certified design; its stability on the exact plant is checked again first.
    outdir : str or Path
        Output folder. lpvgen replaces only the files it wrote there (listed in the folder's
        ``lpvgen-manifest.json``) and leaves every other file alone
        (:func:`lpvgen.runtime.outputs.write_folder`).
    target : {"c"}
        Output language.
    precision : {"double", "single", "q31", "q15"}
        C floating-point type, or fixed point: ``"q31"`` (int32 words, int64 accumulators) or
        ``"q15"`` (int16, int32). Fixed point needs the range of every measured output and
        ``sampling.tick_hz`` in the spec, and proves its bounds before writing
        (:func:`lpvgen.codegen.fixedpoint.plan.plan_fixed_point`).
    prefix : str, optional
        C identifier prefix, default the design name.
    force : bool, default False
        Write into a folder that holds other files and no manifest (they are left alone).

    Raises
    ------
    SpecError
        Bad target, prefix, precision or output folder.
    NotCertifiedError
        The emitted vertex matrices are not proved on the exact sampled plant, the design file's
        γ_certified or synthesis controllers disagree with them, the implemented loop is unstable
        somewhere on the period grid, or (in fixed point) the quantised controller loses the
        certificate. Nothing is written.
    """
    if precision in ("q31", "q15"):
        return emit_fixed_point(design, outdir, target, precision, prefix, force).path
    return emit_floating_point(design, outdir, target, precision, prefix, force)[0]


def emit_floating_point(design: Design, outdir: str | Path, target: Literal["c"] = "c",
                        precision: Literal["double", "single"] = "double", prefix: str | None = None,
                        force: bool = False) -> "tuple[Path, EmittedProof]":
    """:func:`emit` in floating point, returning the folder and the proof of the emitted controller.

    Parameters and errors as :func:`emit`.
    """
    from lpvgen.codegen import emit_c

    provenance, proof = _checked_provenance(design, target, prefix)
    if precision == "single" and design.anti_windup is not None:
        try:
            region = float32_region(design)
        except NotCertifiedError as error:
            raise NotCertifiedError(f"--precision single: {error}; no C written; use --precision "
                                    "double") from None
        provenance["anti_windup_float32"] = (
            f"region re-proved for the float32 tables and their E (|E_32 - E| = {region.gain_error:.2e}"
            f"{', solved again' if region.solved_again else ''}): initial tracked offset <= "
            f"{region.check.radius:.4g}, decrease margin {region.check.decrease_margin:.2e}")
    path = emit_c(design.controller, outdir, prefix=prefix or design.name, precision=precision,
                  provenance=provenance, force=force, signals=design.spec.signals,
                  schedule=design.spec.sampling.schedule, switching=design.spec.sampling.switching)
    return path, proof


def float32_realisation(vertices):
    """The vertex matrices a single-precision C holds: ``I + fl32(A − I)``, ``fl32(B)``, ``fl32(C)``, ...

    The C's tables are the increment form ``[[A − I, B], [C, D]]`` rounded to float32 (its literals).
    """
    import numpy as np

    from lpvgen.synthesis.controller import VertexMatrices

    def f32(a):
        return np.asarray(a, dtype=np.float32).astype(float)

    return tuple(VertexMatrices(np.eye(v.A.shape[0]) + f32(v.A - np.eye(v.A.shape[0])), f32(v.B), f32(v.C),
                                f32(v.D)) for v in vertices)


def float32_region(design: Design):
    """The saturation region proved for the float32 tables and float32 E of a single-precision C.

    :func:`lpvgen.certificate.saturation_certificate.implemented_region`; NotCertifiedError if none
    is proved.
    """
    import numpy as np

    from lpvgen.certificate.saturation_certificate import implemented_region
    from lpvgen.synthesis.antiwindup import saturated_plant

    E = np.asarray(design.anti_windup.E, dtype=np.float32).astype(float)
    return implemented_region(saturated_plant(design.spec), design.controller, design.anti_windup,
                              float32_realisation(design.controller.vertices), E)


def emit_fixed_point(design: Design, outdir: str | Path, target: Literal["c"] = "c",
                     precision: Literal["q31", "q15"] = "q31", prefix: str | None = None,
                     force: bool = False):
    """:func:`emit` in fixed point, returning what was proved (a ``FixedEmitResult``).

    Parameters and errors as :func:`emit`.
    """
    from lpvgen.codegen.fixedpoint.emit import emit_fixed

    provenance, _ = _checked_provenance(design, target, prefix)
    return emit_fixed(design, outdir, precision, prefix=prefix or design.name, provenance=provenance,
                      force=force)


def _checked_provenance(design: Design, target: str, prefix: str | None) -> "tuple[dict, EmittedProof]":
    """Check the target and the prefix, prove the emitted controller; the header's provenance lines."""
    if target != "c":
        raise SpecError(f"--target {target!r}: only 'c' is supported")
    from lpvgen.codegen.c import check_prefix

    check_prefix(prefix or design.name)
    try:
        proof = prove_emitted(design)
    except NotCertifiedError as error:
        raise NotCertifiedError(f"{error}; no C written") from None
    check_stability(design)
    structure = ({"grid_periods": design.polytope.num_vertices} if design.polytope.kind == "grid"
                 else {"taylor_order": design.polytope.order})
    provenance = {
        "lpvgen_version": design.lpvgen_version,
        "design": design.name,
        "spec_sha256": design.spec.sha256,
        "polytope": design.polytope.kind,
        **structure,
        "gamma_certified": proof.gamma,
        "solver": design.solver.name,
    }
    if design.saturation is not None:  # only with anti-windup: other designs' C is unchanged
        check = design.saturation
        provenance["anti_windup"] = (
            f"static; region x'Px <= 1 in (plant, controller) states (design.json anti_windup.P), "
            f"{check.periods}-period grid check; initial tracked offset <= {check.radius:.4g}, reference "
            f"step <= {check.reference_step:.4g} (constant period) recover under the limits")
    return provenance, proof

