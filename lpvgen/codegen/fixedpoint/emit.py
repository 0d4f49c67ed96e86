"""``lpvgen emit --precision q31|q15``: plan, prove, re-certify, then write the fixed-point C.

Nothing is written unless every step passes: the plan (formats, tables, the proved overflow-freedom
and error bound) and the certificate of the quantised controller on the exact sampled plant. A
quantised controller that loses the certificate is refused with :class:`NotCertifiedError` (exit 3).
"""

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lpvgen.certificate.saturation_certificate import ImplementedRegion, implemented_region
from lpvgen.codegen.fixedpoint.c_source import emit_fixed_c
from lpvgen.codegen.fixedpoint.plan import FixedPointPlan, plan_fixed_point
from lpvgen.pipeline.design import Design
from lpvgen.runtime.errors import NotCertifiedError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FixedEmitResult:
    """What a fixed-point emit wrote and proved.

    The folder is written only once the quantised controller is certified, so a result always
    names a complete, certified folder.

    Attributes
    ----------
    path : Path
        The output folder.
    plan : FixedPointPlan
        Formats, tables and bounds.
    gamma_quantised : float
        The γ certified for the quantised controller on the exact sampled plant.
    certificate_method : str
        How it was certified.
    region : ImplementedRegion or None
        With anti-windup: the saturation region proved for the quantised tables and their E.
    """

    path: Path
    plan: FixedPointPlan
    gamma_quantised: float
    certificate_method: str
    region: ImplementedRegion | None = None

    def summary(self) -> list[str]:
        """Lines for the CLI: formats, error bound per output, the quantised γ."""
        plan = self.plan
        lines = [f"{plan.word.precision}: inputs {', '.join(f.describe() for f in plan.y_formats)}; states "
                 f"{', '.join(f.describe() for f in plan.x_formats)}; outputs "
                 f"{', '.join(f.describe() for f in plan.u_formats)}"]
        for fmt, error in zip(plan.u_formats, plan.error_output, strict=True):
            unit = f" {fmt.unit}" if fmt.unit else ""
            lines.append(f"{plan.word.precision}: proved |u_fixed - u_exact| <= {float(error):.6g}{unit} for "
                         f"{fmt.name} (inputs in range, any period sequence)")
        lines.append(f"{plan.word.precision}: quantised controller certified, γ = {self.gamma_quantised:.6g} "
                     f"on the exact sampled plant ({self.certificate_method})")
        if self.region is not None:
            lines.append(f"{plan.word.precision}: {self.region.summary(f'the {plan.word.precision} tables')}")
        return lines


def quantised_gamma(design: Design, plan: FixedPointPlan) -> tuple[float, str]:
    """The exact-plant certificate re-run on the quantised vertex matrices; NotCertifiedError if lost.

    :func:`lpvgen.certificate.quantised_certificate.quantised_certificate`: γ under arbitrary switching on
    the exact sampled plant, accepted within its tolerance of the design's γ_certified.
    """
    from lpvgen.certificate.quantised_certificate import quantised_certificate

    result = quantised_certificate(design, plan.quantised)
    if not result.passed:
        raise NotCertifiedError(str(result.failure))
    method = (f"exact-plant certificate re-run on the quantised vertices; design γ_certified "
              f"{result.design_gamma:.6g}")
    return float(result.gamma), method


def quantised_region(design: Design, plan: FixedPointPlan) -> ImplementedRegion | None:
    """The saturation region proved for the quantised tables and their Ẽ (None without anti-windup).

    :func:`lpvgen.certificate.saturation_certificate.implemented_region` with the plan's linear
    equivalent ``Ã_i + ẼC̃`` and Ẽ: the design's region is for its exact E, the C runs Ẽ.
    """
    if design.anti_windup is None:
        return None
    from lpvgen.synthesis.antiwindup import saturated_plant

    return implemented_region(saturated_plant(design.spec), design.controller, design.anti_windup,
                              plan.quantised, plan.anti_windup_gain)


def emit_fixed(design: Design, outdir: str | Path, precision: str, *, prefix: str,
               provenance: Mapping[str, Any] | None = None, force: bool = False) -> FixedEmitResult:
    """Plan, prove and re-certify the fixed-point controller of ``design``, then write it.

    Parameters
    ----------
    design : Design
        A certified design whose spec gives every output range and ``sampling.tick_hz``.
    outdir : str or Path
        Output folder (:func:`lpvgen.runtime.outputs.write_folder`).
    precision : {"q31", "q15"}
        The fixed-point format.
    prefix : str
        C prefix.
    provenance : mapping, optional
        Header comment lines; the error bound and the quantised γ are added.
    force : bool
        See :func:`lpvgen.codegen.emit_c`.

    Raises
    ------
    SpecError
        A range or tick_hz missing, a full-box polytope, a gain too large for the word.
    NotCertifiedError
        The quantised controller loses the certificate, or (anti-windup) no saturation region is
        proved for the quantised tables and their E.
    """
    plan = plan_fixed_point(design.controller, design.spec.signals, design.spec.sampling.tick_hz, precision)
    try:
        gamma, method = quantised_gamma(design, plan)
    except NotCertifiedError as error:
        raise NotCertifiedError(f"--precision {precision}: the quantised controller is not certified "
                                f"({error}); no C written; use --precision q31 or a floating-point "
                                "precision") from None
    try:
        region = quantised_region(design, plan)
    except NotCertifiedError as error:
        raise NotCertifiedError(f"--precision {precision}: {error}; no C written; use a floating-point "
                                "precision") from None
    lines = dict(provenance or {})
    lines["gamma_quantised"] = gamma
    if region is not None:
        lines["anti_windup_quantised"] = (
            f"region re-proved for the {precision} tables and their E (|E_q - E| = {region.gain_error:.2e}"
            f"{', solved again' if region.solved_again else ''}): initial tracked offset <= "
            f"{region.check.radius:.4g}, decrease margin {region.check.decrease_margin:.2e}")
    path = emit_fixed_c(plan, design.controller, outdir, prefix=prefix, provenance=lines, force=force,
                        signals=design.spec.signals, schedule=design.spec.sampling.schedule,
                        switching=design.spec.sampling.switching)
    log.info("emitted %s controller '%s' into %s", precision, prefix, path)
    return FixedEmitResult(path, plan, gamma, method, region)
