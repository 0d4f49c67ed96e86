"""γ*_LTI: the best LTI controller at the worst frozen period, the reference a design's γ is judged by.

Frozen at a period h, the LPV controller is one LTI controller for the exact ZOH plant sampled at h
(the same augmented plant, weights and all), so its loop there has an H∞ norm of at least the LTI
optimum γ*(h), and no controller of any kind, LPV or LTI, can be certified below ``max_h γ*(h)``.
:func:`lti_optimum` brackets that maximum over :data:`LTI_OPTIMUM_PERIODS` periods of
[h_min, h_max] with the machinery of :mod:`lpvgen.certificate.lti_bound`:

* ``upper``: at each period an **achieved** γ, the smaller of sb10dd's bisection (a closed loop
  checked by ab13dd, in balanced coordinates, to :data:`SCREEN_TOLERANCE`) and, at the periods that
  decide the maximum, the synthesis LMIs with the exact plant at that one period as the only vertex
  (:func:`lpvgen.synthesis.lmi.synthesise`, the design's solver and bound ρ, its pair checked by
  eigenvalues; a bound can only raise the γ an LMI proves achievable). sb10dd is not accurate on
  singular or badly scaled plants: on the pendulum at 1 ms it achieves 1.095 where the LMI verifies
  1.05236. The largest over the grid is ``upper``: ``max_grid γ*(h) <= upper``. The LMI is solved
  first at the largest value, then at the next largest while that is more than the screen's tolerance
  above the refined one, so ``upper`` is within that tolerance of what refining every period would
  give; a time cap that ends this early leaves a larger, still achieved, value.
* ``lower``: the frequency-wise Parrott bound at the worst period (**proved**, ``γ*(h) >= lower``,
  usually loose: 0.505 against 1.06 on the pendulum, 0.09999 against 0.10712 on flex02).

So ``lower <= max_grid γ*(h) <= upper`` and, for every design, ``γ_certified >= lower``. The grid is
not the continuum: ``upper`` bounds the largest optimum at the grid periods only. ``γ_certified /
upper`` is what one common Lyapunov function and the Taylor polytope cost, understated by the LTI
machinery's inaccuracy (an achieved γ is at least the optimum).
"""

import logging
import time
from dataclasses import dataclass, replace

import numpy as np

from lpvgen.certificate.lti_bound import frequency_lower_bound, lti_anchor
from lpvgen.runtime.deadline import Deadline
from lpvgen.runtime.errors import InfeasibleError
from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.exact_grid import GRID_PERIODS, WARN_RATIO
from lpvgen.synthesis.lmi import LmiOptions, synthesise

log = logging.getLogger(__name__)

#: Periods of the grid, uniform in [h_min, h_max] (both ends): every other period of the exact grid's
#: 9 (lpvgen.synthesis.exact_grid.GRID_PERIODS), so that at each of them the one-period LMI is a
#: relaxation of the exact grid's. The maximum is at an end of the range on the pendulum, flex00 and
#: flex02 of benchmarks/plants/library.py; over 5 and over 9 periods it agrees to 2e-4 there, and 9 cost
#: about twice the sb10dd calls.
LTI_OPTIMUM_PERIODS = 5
#: Relative width of each sb10dd bisection (the LMI refines the periods that decide the maximum).
SCREEN_TOLERANCE = 1e-3
#: Log-spaced frequencies of the Parrott bound's grid (lpvgen.certificate.lti_bound.GRID_POINTS: 2000).
PARROTT_POINTS = 500


@dataclass(frozen=True)
class LtiOptimum:
    """The bracket of ``max_h γ*(h)`` over a grid of periods (see the module docstring).

    Attributes
    ----------
    upper : float or None
        The largest achieved γ over the grid (None if some period has none, or the time ran out
        before every period had one).
    lower : float or None
        The Parrott bound at the worst period (None if not computed).
    period : float or None
        The period (s) of ``upper``.
    periods, achieved : tuple of float
        The grid and the achieved γ at each period (``inf`` where none).
    methods : tuple of str
        What gave each achieved γ: ``"sb10dd"`` or ``"LMI"`` (``""`` where none).
    seconds : float
        Wall time.
    failure : str or None
        Why ``upper`` is None, in words.
    """

    upper: float | None
    lower: float | None
    period: float | None
    periods: tuple[float, ...]
    achieved: tuple[float, ...]
    methods: tuple[str, ...]
    seconds: float
    failure: str | None = None


def lti_optimum(augmented: AugmentedPlant, solver: str, bound: float, num_periods: int = LTI_OPTIMUM_PERIODS,
                time_limit: float | None = None) -> LtiOptimum:
    """The best LTI controller at the worst period of ``num_periods``: ``lower <= max_grid γ*(h) <= upper``.

    Parameters
    ----------
    augmented : AugmentedPlant
        The design's augmented plant (its exact plant at each period is the LTI problem).
    solver, bound : str, float
        SDP solver and Lyapunov bound ρ of the one-period LMIs (the design's).
    num_periods : int
        Grid size (uniform in [h_min, h_max]; one period if h_min = h_max).
    time_limit : float, optional
        Seconds it may take (checked between steps, and the LMI solves' limit).

    Returns
    -------
    LtiOptimum
    """
    from threadpoolctl import threadpool_limits

    # one BLAS thread: hundreds of sb10dd and ab13dd calls on matrices of order ~10, where a second
    # thread only waits (on a busy machine 15 ms a call against 1 ms)
    with threadpool_limits(limits=1, user_api="blas"):
        return _lti_optimum(augmented, solver, bound, num_periods, time_limit)


def _lti_optimum(augmented: AugmentedPlant, solver: str, bound: float, num_periods: int,
                 time_limit: float | None) -> LtiOptimum:
    start = time.perf_counter()
    deadline = Deadline.after(np.inf if time_limit is None else time_limit)
    polytope = augmented.polytope
    periods = np.unique(np.linspace(polytope.h_min, polytope.h_max, max(num_periods, 1)))
    plants = [augmented.exact_at_period(float(h)) for h in periods]
    achieved = np.full(len(periods), np.inf)
    methods = [""] * len(periods)

    def result(failure: str | None, lower: float | None = None) -> LtiOptimum:
        worst = int(np.argmax(achieved))
        upper = None if failure else float(achieved[worst])
        record = LtiOptimum(upper, lower, None if failure else float(periods[worst]),
                            tuple(float(h) for h in periods), tuple(float(g) for g in achieved),
                            tuple(methods), time.perf_counter() - start, failure)
        log.info("best LTI controller at the worst period: %s (lower bound %s), %.2f s",
                 failure or f"{upper:.6g} at h = {record.period:.6g} s", lower, record.seconds)
        return record

    start_gamma = 1.0
    for k, (h, plant) in enumerate(zip(periods, plants, strict=True)):
        if deadline.expired():
            return result(f"the time cap ({deadline.limit:.2g} s) ran out after {k} of {len(periods)} "
                          "periods")
        # balanced coordinates only, from the neighbour's value (the LMI refines what decides the maximum)
        gamma = lti_anchor(plant, float(h), "exact", SCREEN_TOLERANCE, given_coordinates=False,
                           gamma_start=start_gamma).gamma
        if np.isfinite(gamma):
            achieved[k], methods[k], start_gamma = gamma, "sb10dd", 1.1 * gamma
    refined = np.zeros(len(periods), dtype=bool)
    while not deadline.expired():
        candidates = [k for k in np.argsort(-achieved) if not refined[k]]
        best = max((achieved[k] for k in range(len(periods)) if refined[k]), default=-np.inf)
        if not candidates or achieved[candidates[0]] <= best * (1 + SCREEN_TOLERANCE):
            break  # the periods not refined are within the screen's tolerance of a refined one
        k = candidates[0]
        refined[k] = True
        gamma = _one_period_lmi(augmented, plants[k], solver, bound, None if time_limit is None else deadline)
        if gamma < achieved[k]:
            achieved[k], methods[k] = gamma, "LMI"
    missing = [float(h) for h, g in zip(periods, achieved, strict=True) if not np.isfinite(g)]
    if missing:
        return result(f"no LTI controller was found at h = {1e3 * missing[0]:.6g} ms (sb10dd and the "
                      "one-period LMI)")
    worst = int(np.argmax(achieved))
    lower = None if deadline.expired() else frequency_lower_bound(plants[worst], PARROTT_POINTS)
    return result(None, None if lower is None or not lower > 0 else float(lower))


def _one_period_lmi(augmented: AugmentedPlant, plant, solver: str, bound: float,
                    deadline: Deadline | None) -> float:
    """The verified γ of the synthesis LMIs with ``plant`` as the only vertex (``inf`` if none verified).

    In LAPACK's balancing only (the exact one as well doubles the cost and gave the same γ to 6 digits
    on the pendulum).
    """
    try:
        solution = synthesise(replace(augmented, vertices=(plant,)), (solver,),
                              LmiOptions(bound=bound, backoff=0.0, exact_balancing=False), deadline)
    except InfeasibleError as error:
        log.info("one-period LMI: no verified γ (%s)", error)
        return float("inf")
    return float(solution.gamma_opt_verified)


def gap_warning(name: str, gamma_certified: float, gamma_grid: float | None, gamma_lti: float | None,
                period: float | None = None, kind: str = "reduced") -> str | None:
    """The one-line warning when γ_certified is far above γ*_LTI (``gamma_lti``) or the exact-grid γ.

    Far above: more than :data:`~lpvgen.synthesis.exact_grid.WARN_RATIO` times. It splits
    ``γ_certified / γ*_LTI`` into what the Taylor polytope costs (``γ_certified / exact grid``) and what
    one Lyapunov function for every period costs (``exact grid / γ*_LTI``); both shrink with the period
    range, which is what it says to try. None when neither ratio exceeds WARN_RATIO. ``kind`` is the
    design's polytope kind: a grid design's first factor is its interpolation between the grid periods.
    """
    over_lti = gamma_lti is not None and gamma_certified > WARN_RATIO * gamma_lti
    over_grid = gamma_grid is not None and gamma_certified > WARN_RATIO * gamma_grid
    if not (over_lti or over_grid):
        return None
    parts = []
    if gamma_grid is not None and kind == "grid":
        parts.append(f"the grid design costs {gamma_certified / gamma_grid:.3g}× (against the "
                     f"{gamma_grid:.6g} that the same LMIs reach on the exact plant at {GRID_PERIODS} "
                     "periods)")
    elif gamma_grid is not None:
        parts.append(f"the Taylor polytope costs {gamma_certified / gamma_grid:.3g}× (against the "
                     f"{gamma_grid:.6g} that the same LMIs reach on the exact plant at {GRID_PERIODS} "
                     "periods; its first-order vertex is off the curve of e^(Ah), at every Taylor order; "
                     "try polytope = \"grid\")")
        if gamma_lti is not None:
            parts.append(f"one Lyapunov function for every period {gamma_grid / gamma_lti:.3g}×")
    where = f" at h = {1e3 * period:.6g} ms" if period is not None else ""
    head = (f"{name}: γ_certified = {gamma_certified:.6g} is {gamma_certified / gamma_lti:.3g}× the best LTI "
            f"controller at the worst period ({gamma_lti:.6g}{where})" if gamma_lti is not None
            else f"{name}: γ_certified = {gamma_certified:.6g}")
    cost = " and ".join(parts) or "one Lyapunov function for every period and the Taylor polytope cost this"
    return (f"{head}: {cost}; narrow "
            "[h_min, h_max], or split it into sub-ranges with a design each")
