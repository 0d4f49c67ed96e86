"""Bisection on feasibility at fixed γ, from the LTI bracket, when the γ minimisation is inaccurate.

On badly scaled problems the interior-point solvers return γ-minimisation results that fail the
eigenvalue check (``optimal_inaccurate``, ``solver_error``): the optimum sits on the boundary of the
cone, where the coupling ``[[R̂, I], [I, Ŝ]] ⪰ 0`` is singular. At a fixed γ above the optimum the
same LMIs have an interior, and the back-off problem (maximise t in ``[[R̂, tI], [tI, Ŝ]] ⪰ 0``,
t >= 1) returns a pair well inside it, which the eigenvalue check accepts. So:

1. coordinates: the similarity that balances the γ-minimising pair of vertex 0 alone, accurate or
   not (the fixed-γ problems failed in the diagonally scaled coordinates on the property-test plant;
   in these they pass, measured in docs/synthesis.md);
2. an upper end: the fixed-γ problem over every vertex at ``γ_lo·1.02``, raised ×4 until a pair
   verifies (``γ_lo`` = the largest LTI anchor, a lower bound of any LPV γ);
3. bisection between the last failure and the first success to a relative width
   :data:`BISECTION_TOLERANCE`; every success is a verified pair, a failure is only "not found".

γ_opt of the result is the smallest γ verified, so it is an achieved γ (not a solver's claim).
"""

import logging
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from lpvgen.runtime.errors import InfeasibleError, LmiFailedError
from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.lmi import (
    LmiOptions,
    LmiSolution,
    SolverReport,
    backoff_solve,
    balancing_transform,
    delta_form,
    minimise_gamma,
    verified_gamma,
)
from lpvgen.synthesis.lyapunov import balancing_similarity

log = logging.getLogger(__name__)

#: Relative width at which the bisection stops (γ_opt is at most this far above the achievable γ found).
BISECTION_TOLERANCE = 2e-3
#: Factor of each step of the search for a feasible γ above the lower bound.
RAISE_FACTOR = 4.0
#: Steps before that search gives up (1.02·4^7 ≈ 1.7e4 times the lower bound; as many solves as the
#: former doublings, 2^7 = 128): the library plant flex02 (ζ = 1e-3) has γ* = 0.107 and its LMIs
#: verify only from about γ = 350 (3300 γ*).
MAX_RAISES = 8
#: Solvers the bisection uses: interior-point ones. SCS (first order) needs 1e5 iterations per failed
#: solve; with it the pendulum over [0.5, 1] s spent 13 min in the bisection before failing.
BISECTION_SOLVERS = ("CLARABEL", "CVXOPT", "SDPA", "MOSEK")


def _feasible_pair(dp, gamma: float, options: LmiOptions, solver: str, time_limit: float | None,
                   reports: list[SolverReport]):
    R, S, t, report = backoff_solve(dp, gamma, options.bound, options.margin, solver, time_limit)
    reports.append(replace(report, stage=f"bisection γ={gamma:.6g}"))
    if R is None:
        log.info("bisection with %s at γ = %.6g: no pair (%s)", solver, gamma, report.status)
        return None
    checked = verified_gamma(dp, R, S, gamma)
    ok = np.isfinite(checked) and checked <= gamma * (1 + 1e-6)
    log.info("bisection with %s at γ = %.6g: %s (%s, verified %.6g)", solver, gamma,
             "feasible" if ok else "not verified", report.status, checked)
    return (R, S, t, checked) if ok else None


def _vertex0_coordinates(dp, options: LmiOptions, solver: str, time_limit: float | None,
                         reports: list[SolverReport]) -> np.ndarray | None:
    """The similarity balancing a γ-minimising pair of vertex 0, whatever its accuracy.

    Only its coordinates are used; ρ = presolve bound ×1, ×100, ×1e4 until the pair is positive definite.
    """
    vertex0 = dp.vertex_subset([0])
    for factor in (1.0, 1e2, 1e4):
        _, R0, S0, report = minimise_gamma(vertex0, options.presolve_bound * factor, options.margin, solver,
                                            "bisection coordinates", time_limit)
        reports.append(report)
        if R0 is not None and min(np.linalg.eigvalsh(R0)[0], np.linalg.eigvalsh(S0)[0]) > 0:
            return balancing_similarity(R0, S0)[0]
    return None


def bisect_synthesis(augmented: AugmentedPlant, solver: str, options: LmiOptions, gamma_low: float,
                     time_limit: float | None = None) -> LmiSolution:
    """Synthesis by bisection on fixed-γ feasibility from the lower bound ``gamma_low``.

    Parameters
    ----------
    augmented : AugmentedPlant
        The polytopic augmented plant.
    solver : str
        The SDP solver.
    options : LmiOptions
        Bound ρ, margin, back-off β (used as in lpvgen.synthesis.lmi).
    gamma_low : float
        A lower bound of the LPV γ (the largest LTI anchor of lpvgen.certificate.lti_bound), finite and > 0.
    time_limit : float, optional
        Time limit of each solve (s).

    Raises
    ------
    InfeasibleError
        If no γ up to ``gamma_low·1.02·RAISE_FACTOR^(MAX_RAISES−1)`` gave a verified pair.
    """
    reports: list[SolverReport] = []
    dp = delta_form(augmented, options.h_scale)
    dp = dp.transformed(balancing_transform(dp))
    T = _vertex0_coordinates(dp, options, solver, time_limit, reports)
    if T is not None:
        dp = dp.transformed(T)
    low, gamma = gamma_low, gamma_low * 1.02
    best = None
    for _ in range(MAX_RAISES):
        best = _feasible_pair(dp, gamma, options, solver, time_limit, reports)
        if best is not None:
            break
        low, gamma = gamma, gamma * RAISE_FACTOR
    if best is None:
        raise InfeasibleError(f"bisection with {solver}: no verified pair up to γ = {low:.3g} "
                              f"(lower bound {gamma_low:.6g})")
    high = gamma
    while high - low > BISECTION_TOLERANCE * high:
        mid = 0.5 * (low + high)
        found = _feasible_pair(dp, mid, options, solver, time_limit, reports)
        if found is None:
            low = mid
        else:
            high, best = mid, found
    R, S, t, checked = best
    gamma_b = checked
    if options.backoff > 0.0:
        backed = _feasible_pair(dp, high * (1.0 + options.backoff), options, solver, time_limit, reports)
        if backed is not None:
            R, S, t, gamma_b = backed
    log.info("γ by bisection with %s: %.6g (lower bound %.6g), back-off %.6g", solver, high, gamma_low,
             gamma_b)
    T3, sigma = balancing_similarity(R, S)
    return LmiSolution(high, checked, gamma_b, t, np.diag(sigma), np.diag(sigma), dp.transformed(T3),
                       tuple(reports), solver, options.bound)


def bisect_after_failure(first: LmiFailedError, augmented: AugmentedPlant, solvers: tuple[str, ...],
                         options: LmiOptions, time_limit, gamma_low: Callable[[], float]) -> LmiSolution:
    """After :func:`lpvgen.synthesis.lmi.synthesise` raised ``first``, bisect on fixed-γ feasibility instead.

    ``gamma_low`` returns the lower bound (the LTI anchor; called only when needed). The bisection
    runs only with a finite positive bound, and not after a solver was missing or out of time
    (``first`` is then raised again). If it fails too, the :class:`LmiFailedError` names both failures.
    """
    message = str(first)
    if "not installed" in message or "time limit" in message:
        raise first
    low = gamma_low()
    if not (np.isfinite(low) and low > 0):
        raise first
    log.info("γ minimisation not verified (%s); bisecting on fixed-γ feasibility from γ* = %.6g",
             first, low)
    failures = []
    for solver in solvers:
        if solver not in BISECTION_SOLVERS:
            log.info("no bisection with %s (first-order solver, too slow per solve)", solver)
            continue
        try:
            return bisect_synthesis(augmented, solver, options, low, time_limit)
        except InfeasibleError as error:
            failures.append(str(error))
    # the LMIs failed with this solver even by bisection: another Lyapunov bound will not help it
    raise LmiFailedError(" | ".join([message] + failures)) from None
