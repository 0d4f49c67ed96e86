"""What is certified under actuator saturation: the region ℰ of the anti-windup loop, re-checked in numpy.

:mod:`lpvgen.synthesis.antiwindup` finds E, P, G, T with an SDP on a grid of periods. Nothing the
solver returns is trusted: :func:`check_saturation` evaluates, without a solver,

* the Lyapunov decrease (D) of the saturated loop at :data:`CHECK_PERIODS` uniformly spaced periods
  of [h_min, h_max] (ends included), with the exact ZOH plant at each;
* that ℰ lies in the polyhedron where the sector condition holds;
* with a contraction metric (a contractive design, :mod:`lpvgen.synthesis.antiwindup_joint`): that the
  controller alone contracts it, (C) of :mod:`lpvgen.synthesis.antiwindup_contraction`, at every vertex
  and clamp corner (a vertex check is a proof here: (C) is affine in the vertex matrices).

This is a **grid check**: between the checked periods the decrease is not proved (no remainder bound
on the period derivative of (D) is taken; the smallest margin found is reported). From a state in
ℰ, with references at 0, the loop converges to 0 for every sequence of periods at which (D) holds.

It also gives the largest reference step the region certifies at a constant period: after a step r
from rest the error to the new equilibrium is −ξ_eq(r, h), the deadzone about u_eq is in the sector
of the limits ``u_j − |u_eq,j|``, and by homogeneity of (D) in (P, T) the region for those limits is
``ℰ·(u_j − |u_eq,j|)/u_j``. The equilibrium moves with h, so this is a frozen-period claim.
"""

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from lpvgen.runtime.errors import InfeasibleError, NotCertifiedError
from lpvgen.synthesis.antiwindup import (
    CHECK_TOLERANCE,
    LMI_MARGINS,
    AntiWindup,
    SaturatedPlant,
    closed_loops,
    decrease_margins,
    design_antiwindup,
    region_margins,
)
from lpvgen.synthesis.antiwindup_contraction import CONTRACTION_TOLERANCE, contraction_margins
from lpvgen.synthesis.controller import LPVController, VertexMatrices

#: Periods of the numpy re-check of the decrease condition.
CHECK_PERIODS = 1001


@dataclass(frozen=True)
class SaturationCheck:
    """The numpy re-check of the anti-windup region.

    Attributes
    ----------
    holds : bool
        (D) negative definite at every checked period and ℰ inside the polyhedron.
    decrease_margin : float
        The largest (least negative) Jacobi-scaled eigenvalue of (D)/h over the checked periods.
    region_margin : float
        The smallest ``1 − (K_u − G)_j P⁻¹ (K_u − G)_jᵀ / u_j²`` over the outputs.
    periods : int
        How many periods were checked.
    radius : float
        ℰ's extent along its design direction (for tracking: the tracked signal, rad for the pendulum).
    reference_step : float
        The largest reference step certified at each checked period held constant (see module doc).
    contraction_margin : float or None
        With a contraction metric: the largest Jacobi-scaled eigenvalue of (C)
        (:func:`lpvgen.synthesis.antiwindup_contraction.contraction_margins`) over the vertices and the
        clamp corners, negative where it holds (part of ``holds``); None without one.
    """

    holds: bool
    decrease_margin: float
    region_margin: float
    periods: int
    radius: float
    reference_step: float
    contraction_margin: float | None = None

    def summary(self) -> str:
        """One line for ``lpvgen design``/``verify``."""
        verdict = "holds" if self.holds else "FAILS"
        contraction = ("" if self.contraction_margin is None else
                       f"; the anti-windup controller contracts (margin {self.contraction_margin:.2e})")
        return (f"saturation: region {verdict} on a {self.periods}-period grid (margin "
                f"{self.decrease_margin:.2e}); initial tracked-signal offset ≤ {self.radius:.4g}, reference "
                f"step ≤ {self.reference_step:.4g} (frozen period) recover under the actuator limits"
                f"{contraction}")

    def margins(self) -> str:
        """The margins a failed check names: decrease, region, and contraction when there is one."""
        contraction = ("" if self.contraction_margin is None else
                       f", contraction margin {self.contraction_margin:.3g}")
        return (f"decrease margin {self.decrease_margin:.3g}, region margin {self.region_margin:.3g}"
                f"{contraction}")

    def to_dict(self) -> dict:
        """JSON-ready (``design.json``'s ``anti_windup.check``)."""
        data = {"holds": self.holds, "decrease_margin": self.decrease_margin,
                "region_margin": self.region_margin, "periods": self.periods, "radius": self.radius,
                "reference_step": self.reference_step}
        if self.contraction_margin is not None:
            data["contraction_margin"] = self.contraction_margin
        return data


def equilibrium_per_reference(plant: SaturatedPlant, controller: LPVController, h: float,
                              Ah: np.ndarray | None = None) -> np.ndarray:
    """ξ_eq(r, h) of the unsaturated loop for r = 1 (every reference at 1).

    ``Ah``: the loop's ``Â`` at h (:func:`lpvgen.synthesis.antiwindup.closed_loops`), if already computed.
    """
    if Ah is None:
        (Ah, _), = closed_loops(plant, controller, np.array([h]), np.zeros((controller.nx, controller.nu)))
    m = controller.matrices_at(h)
    k = plant.num_references
    drive = np.concatenate([np.zeros(plant.order), m.B[:, :k] @ np.ones(k)])
    return np.linalg.solve(-h * Ah, drive)


def certified_reference_step(plant: SaturatedPlant, controller: LPVController, aw: AntiWindup,
                             periods: np.ndarray, loops: list[tuple[np.ndarray, np.ndarray]] | None = None
                             ) -> float:
    """The smallest over ``periods`` of ``1/(√(ξ_eqᵀPξ_eq) + max_j |u_eq,j|/u_j)`` (per unit r).

    ``loops``: :func:`lpvgen.synthesis.antiwindup.closed_loops` of ``periods``, if already computed.
    """
    Ku = np.hstack([np.zeros((controller.nu, plant.order)), controller.vertices[0].C])
    steps = []
    for k, h in enumerate(periods):
        xi = equilibrium_per_reference(plant, controller, float(h), None if loops is None else loops[k][0])
        u_eq = Ku @ xi
        steps.append(1.0 / (np.sqrt(xi @ aw.P @ xi) + np.max(np.abs(u_eq) / aw.limits)))
    return float(min(steps))


def check_saturation(plant: SaturatedPlant, controller: LPVController, aw: AntiWindup,
                     periods: int = CHECK_PERIODS) -> SaturationCheck:
    """Re-check the anti-windup region in numpy (see the module doc)."""
    h_min, h_max = controller.polytope.h_min, controller.polytope.h_max
    grid = np.linspace(h_min, h_max, periods)
    loops = closed_loops(plant, controller, grid, aw.E)  # Â does not depend on E: one set for both uses
    margins = decrease_margins(plant, controller, aw, grid, loops)
    region = region_margins(controller, aw, plant.order)
    holds = bool(np.all(margins < -CHECK_TOLERANCE) and np.all(region >= 0.0))
    reference = certified_reference_step(plant, controller, aw, grid, loops)
    contraction = None
    if aw.metric is not None:
        contraction = float(np.max(contraction_margins([v.A for v in controller.vertices],
                                                       controller.vertices[0].C, aw.E, aw.metric, aw.decay)))
        holds = holds and contraction < -CONTRACTION_TOLERANCE
    return SaturationCheck(holds, float(margins.max()), float(region.min()), periods, aw.radius, reference,
                           contraction)


@dataclass(frozen=True)
class ImplementedRegion:
    """The region proved for the controller a C implements (its rounded tables and its rounded E).

    Attributes
    ----------
    anti_windup : AntiWindup
        E the implemented gain; P, G, T the design's if they hold for it, else solved again for it.
    check : SaturationCheck
        :func:`check_saturation` of the implemented controller with ``anti_windup`` (it holds).
    design_check : SaturationCheck
        The same check with the design's P, G, T: whether the design's region survives the rounding.
    gain_error : float
        ``‖E_implemented − E‖₂``.
    """

    anti_windup: AntiWindup
    check: SaturationCheck
    design_check: SaturationCheck
    gain_error: float

    @property
    def solved_again(self) -> bool:
        """Whether the design's P, G, T fail for the implemented controller (the region was solved again)."""
        return not self.design_check.holds

    def summary(self, implementation: str) -> str:
        """One line for ``lpvgen emit``: the region proved for ``implementation`` (e.g. "the q31 tables")."""
        how = ("the design's region fails for them (" + self.design_check.margins() + "): solved again with "
               "their E fixed" if self.solved_again else "the design's region holds for them")
        return (f"saturation region re-proved for {implementation} and their E (|E_q - E| = "
                f"{self.gain_error:.2e}; {how}): initial tracked-signal offset ≤ {self.check.radius:.4g} "
                f"(design {self.design_check.radius:.4g}), decrease margin {self.check.decrease_margin:.2e}"
                + ("" if self.check.contraction_margin is None else
                   f", contraction margin {self.check.contraction_margin:.2e}"))


def implemented_region(plant: SaturatedPlant, controller: LPVController, aw: AntiWindup,
                       vertices: Sequence[VertexMatrices], E: np.ndarray,
                       solver: str = "CLARABEL") -> ImplementedRegion:
    """The region of the saturated loop for the controller with ``vertices`` and gain ``E`` (the C's).

    The design's region is proved for its exact E and vertices; a C runs rounded ones. This checks the
    design's P, G, T (and contraction metric) for the rounded controller with :func:`check_saturation`;
    where that fails (the optimal ℰ is thin: on the pendulum the q31 E, 2e-5 off relative, already
    breaks its decrease), the region LMI is solved again with E fixed to the rounded one
    (:func:`lpvgen.synthesis.antiwindup.design_antiwindup`, started from the design's P) and checked.

    Raises
    ------
    NotCertifiedError
        No region is proved for the rounded controller.
    """
    E = np.asarray(E, dtype=float)
    implemented = LPVController(controller.polytope, tuple(vertices), controller.input_names,
                                controller.output_names, controller.output_limits, controller.precision, E)
    stored = replace(aw, E=E)
    design_check = check_saturation(plant, implemented, stored)
    gain_error = float(np.linalg.norm(E - aw.E, 2))
    if design_check.holds:
        return ImplementedRegion(stored, design_check, design_check, gain_error)
    contraction = design_check.contraction_margin
    if contraction is not None and contraction >= -CONTRACTION_TOLERANCE:  # no region solve restores (C)
        raise NotCertifiedError(f"the rounded anti-windup controller does not contract in the design's "
                                f"metric ({design_check.margins()})")
    try:
        solved = design_antiwindup(plant, implemented, aw.direction, aw.limits, E_fixed=E, solver=solver,
                                   start=aw.P, margins=LMI_MARGINS[-1:])  # in the design's ℰ: one solve
    except InfeasibleError as error:
        raise NotCertifiedError(f"the saturation region fails for the rounded anti-windup controller "
                                f"({design_check.margins()}) and cannot be proved again ({error})") from None
    solved = replace(solved, metric=aw.metric, decay=aw.decay)
    check = check_saturation(plant, implemented, solved)
    if not check.holds:
        raise NotCertifiedError(f"the saturation region fails for the rounded anti-windup controller "
                                f"({design_check.margins()}; solved again: {check.margins()})")
    return ImplementedRegion(solved, check, design_check, gain_error)
