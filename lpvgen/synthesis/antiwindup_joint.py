"""E for both: the largest region of the saturated loop, and a contractive anti-windup controller.

The region LMI (:mod:`lpvgen.synthesis.antiwindup`) is linear in ``(W, Y, S, X = ES)``; the
contraction (C) of the controller alone (:mod:`lpvgen.synthesis.antiwindup_contraction`) is linear in
``(P, Z = PE)``. Together they are not convex in E. The design is sequential, each step an SDP:

1. the region with E free, ``E₀`` (its ℰ gives the coordinates of the later solves);
2. ``τ_max``, the largest decay (C) admits for some E (bisection), and ``τ = fraction·τ_max``;
3. the metric P of (C) at τ with the largest margin (E free): the metric E is then asked to contract,
   with half the margin of that central E (a gain at the edge of (C) loses it to the rounding of
   the fixed-point tables, and the fixed-point error bound with it);
4. the region of that E (E fixed), whose sector multipliers S₁ make it a feasible point of
5. the region again, with ``S = S₁`` and P fixed: both LMIs are then linear in E, and the region is
   maximised over ``(W, Y, E)`` (if this has no solution, the E of step 3 is kept);
6. the region of that E (E fixed, S free again), which is the certificate stored, and (C) checked
   in numpy for that E with P (if it fails, a fresh P for that E is solved for).

Whatever E comes out, the region check of :mod:`lpvgen.certificate.saturation_certificate` and the
contraction check (:func:`~lpvgen.synthesis.antiwindup_contraction.contraction_margins`) are both re-run
in numpy by ``lpvgen verify``.
"""

import logging

import numpy as np

from lpvgen.runtime.errors import InfeasibleError
from lpvgen.synthesis.antiwindup import (
    SYNTHESIS_GRID,
    AntiWindup,
    Contraction,
    SaturatedPlant,
    design_antiwindup,
    solve_region,
)
from lpvgen.synthesis.antiwindup_contraction import (
    CONTRACTION_TOLERANCE,
    central_metric,
    contraction_margins,
    largest_decay,
)
from lpvgen.synthesis.controller import LPVController

log = logging.getLogger(__name__)



def raw_multipliers(aw: AntiWindup) -> np.ndarray:
    """S = T⁻¹ at the scale of the solve that found ``aw`` (ξ₀ on the boundary: μ = 1/radius²)."""
    return 1.0 / (aw.radius ** 2 * aw.T)


def design_contractive(plant: SaturatedPlant, controller: LPVController, direction: np.ndarray,
                       limits: np.ndarray, fraction: float = 0.0,
                       solver: str = "CLARABEL") -> AntiWindup:
    """E, its region and its contraction metric (see the module doc); ``controller`` without E.

    Raises
    ------
    InfeasibleError
        No region, no contraction metric (not even for decay 0), or neither for the final E.
    """
    free = design_antiwindup(plant, controller, direction, limits, solver=solver)
    A_list = [v.A for v in controller.vertices]
    C = controller.vertices[0].C
    tau_max = largest_decay(A_list, C, solver=solver)
    decay = float(fraction) * tau_max
    found = central_metric(A_list, C, decay, solver=solver)
    if found is None:
        raise InfeasibleError("problem.anti_windup: no quadratic function that the anti-windup controller "
                              "contracts, clamped or not, was found; use anti_windup = \"none\"")
    metric, E_metric = found
    # the joint E keeps half the central E's margin: a gain at the edge of (C) loses the contraction to
    # the tables' rounding, and the fixed-point error bound with it (measured: thermal example)
    margin = 0.5 * float(-np.max(contraction_margins(A_list, C, E_metric, metric, decay, scaled=False)))
    h_min, h_max = controller.polytope.h_min, controller.polytope.h_max
    periods = np.linspace(h_min, h_max, SYNTHESIS_GRID)
    # the sector multipliers of E_metric's own region: E_metric is then a feasible point of the joint
    # LMI (with twice the margin asked), which improves its region (those of E₀ left it infeasible)
    try:
        seed = design_antiwindup(plant, controller, direction, limits, E_fixed=E_metric, solver=solver,
                                 start=free.P)
    except InfeasibleError:
        seed = free
    joint = solve_region(plant, controller, periods, limits, direction, None, solver, start=seed.P,
                   contraction=Contraction(metric, decay, raw_multipliers(seed), margin))
    candidates = ([joint.E] if joint is not None else []) + [E_metric]
    log.info("contractive anti-windup: τ_max %.4g, τ %.4g, joint solve %s", tau_max, decay,
             "found E" if joint is not None else "failed (the metric's E is used)")
    for E in candidates:
        margins = contraction_margins(A_list, C, E, metric, decay)
        P = metric
        if np.max(margins) >= -CONTRACTION_TOLERANCE:
            refound = central_metric(A_list, C, decay, E=E, solver=solver)
            if refound is None:
                continue
            P = refound[0]
        try:
            region = design_antiwindup(plant, controller, direction, limits, E_fixed=E, solver=solver,
                                       start=free.P)
        except InfeasibleError:
            continue
        return AntiWindup(region.E, region.P, region.G, region.T, region.limits, region.direction,
                          region.periods, metric=P, decay=decay)
    raise InfeasibleError("problem.anti_windup: no gain E both contracts the anti-windup controller and "
                          "has a region of the saturated loop; use anti_windup = \"none\"")
