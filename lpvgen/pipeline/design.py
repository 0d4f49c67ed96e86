"""The design pipeline and its artifact ``design.json``.

spec → augmented plant → LMIs (γ_opt, back-off) → vertex controllers → certificate → :class:`Design`.
A design that fails its certificate is never returned: :class:`NotCertifiedError` is raised instead.
"""

import functools
import logging
import time
from dataclasses import replace
from pathlib import Path

from lpvgen.artifact.design_record import FORMAT_VERSION, MAX_DESIGN_BYTES, Design, integrity_hash  # noqa: F401 (re-exported)
from lpvgen.certificate.brl import CongruentBrl
from lpvgen.certificate.lti_bound import gamma_bracket
from lpvgen.certificate.lti_optimum import gap_warning, lti_optimum
from lpvgen.certificate.results import GammaResult, SolverRecord
from lpvgen.certificate.saturation_certificate import check_saturation
from lpvgen.certificate.verify import EXACT_TOLERANCE, Certificate, LyapunovData, certify
from lpvgen.pipeline.failure import lmi_infeasibility, synthesis_failure
from lpvgen.pipeline.parameter_dependent import improve
from lpvgen.runtime import progress
from lpvgen.runtime.deadline import Deadline
from lpvgen.runtime.errors import InfeasibleError, LmiFailedError, NotCertifiedError
from lpvgen.solvers import sdp_size
from lpvgen.spec.document import RETRY_BACKOFF, Spec, load_spec
from lpvgen.synthesis.antiwindup import (
    design_antiwindup,
    reference_direction,
    saturated_plant,
    symmetric_limits,
)
from lpvgen.synthesis.antiwindup_joint import design_contractive
from lpvgen.synthesis.augment import AugmentedPlant, build_augmented_plant
from lpvgen.synthesis.conditioning import data_conditioning
from lpvgen.synthesis.controller import LPVController
from lpvgen.synthesis.exact_grid import GRID_PERIODS, exact_grid_gamma
from lpvgen.synthesis.gamma_bisection import bisect_after_failure
from lpvgen.synthesis.lmi import STRUCTURED_SOLVER, LmiOptions, sdp_solver_for, synthesise
from lpvgen.synthesis.realisation import balanced_realisation, implemented_controller
from lpvgen.synthesis.solver_chain import INTERIOR_POINT, reconstruct_with_fallbacks, solver_order

log = logging.getLogger(__name__)

#: ``taylor_order = "auto"`` stops at the first N whose exact-plant γ is within this fraction of the
#: Taylor-vertex γ (at AUTO_MAX_ORDER the ordinary EXACT_TOLERANCE applies).
AUTO_TOLERANCE = 0.01
#: Largest N that ``taylor_order = "auto"`` tries.
AUTO_MAX_ORDER = 5
#: ``polytope = "grid"`` doubles its intervals (5 → 9 → 17 → 33 periods) up to this many periods.
MAX_REFINED_GRID_PERIODS = 33
#: The best LTI controller at the worst period may take this many seconds plus half the design's own
#: time (the pendulum's takes 0.08 s of its 0.87 s), as the exact-plant grid.
LTI_OPTIMUM_SECONDS = 1.0

def design(spec: "Spec | str | Path", augmented: AugmentedPlant | None = None) -> Design:
    """Run the whole pipeline on a spec and return the certified design.

    Each solver (``synthesis.solver``, then ``synthesis.fallback_solvers``) is tried in turn; the
    first whose controller passes the certificate is used (a fallback is logged), unless its γ
    minimisation ended with a status other than ``optimal``: then the next interior-point solver of
    the chain solves the same problem too, and the lower certified γ is kept. With
    ``taylor_order = "auto"`` the pipeline runs for N = 1, 2, ... until the exact-plant γ is within
    ``AUTO_TOLERANCE`` of the Taylor-vertex γ (``EXACT_TOLERANCE`` at ``AUTO_MAX_ORDER``).

    Parameters
    ----------
    spec : Spec, str or Path
        A validated specification, or the path of a TOML spec (read by
        :func:`~lpvgen.spec.document.load_spec`).
    augmented : AugmentedPlant, optional
        A prebuilt augmented plant of this spec.

    Raises
    ------
    InfeasibleError
        No solver found a solution.
    NotCertifiedError
        Controllers were found but none passed the certificate.
    """
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    kind = spec.sampling.polytope
    if kind == "grid":
        result = _with_gaps(_design_on_grid(spec, augmented))
        if spec.synthesis.lyapunov == "parameter_dependent":
            return _with_parameter_dependent(result)
        return result
    if kind == "auto":
        return _with_gaps(_design_auto(spec))
    if not spec.sampling.auto_order:
        return _design_at_order(spec, augmented, EXACT_TOLERANCE)
    last = AUTO_MAX_ORDER if spec.sampling.polytope == "reduced" else min(AUTO_MAX_ORDER, 4)
    for order in range(spec.sampling.taylor_order, last + 1):
        fixed = replace(spec, sampling=replace(spec.sampling, taylor_order=order))
        try:
            result = _design_at_order(fixed, None, AUTO_TOLERANCE if order < last else EXACT_TOLERANCE)
        except NotCertifiedError as error:
            if order == last or not getattr(error, "exact_plant", False):
                raise
            log.info("taylor_order = auto: N = %d not enough (%s)", order, error)
            continue
        log.info("taylor_order = auto: N = %d", order)
        return result
    raise AssertionError("unreachable")  # pragma: no cover


def _with_parameter_dependent(result: Design) -> Design:
    """The grid design's controllers also proved with P(h), one matrix per grid period (docs/lyapunov.md).

    The controllers, the emitted C and ``gamma.certified`` (the common matrix's) are unchanged; the
    proved γ and its matrices are recorded when they are below ``gamma.certified``.
    """
    start = time.perf_counter()
    spec = result.spec
    periods = result.polytope.num_vertices
    augmented = build_augmented_plant(replace(spec, sampling=replace(spec.sampling, grid_periods=periods)))
    raw = result.synthesis_controller.vertices
    brl = CongruentBrl.from_lyapunov(result.lyapunov, raw[0].A.shape[0])
    if result.lyapunov.exact is not None:
        brl = brl.with_lyapunov(result.lyapunov.exact)
    pd = improve(augmented, raw, brl, result.gamma.certified, sdp_solver_for(result.solver.name),
                 iterations=0, max_rate=spec.sampling.max_rate)
    seconds = time.perf_counter() - start
    timings = {**result.timings, "parameter_dependent": seconds,
               "total": result.timings.get("total", 0.0) + seconds}
    if not pd.gamma < result.gamma.certified:
        log.info("parameter-dependent Lyapunov matrices: nothing proved below γ = %.6g",
                 result.gamma.certified)
        return replace(result, timings=timings)
    log.info("parameter-dependent Lyapunov matrices: γ = %.6g proved (common %.6g), %.2f s", pd.gamma,
             result.gamma.certified, seconds)
    return replace(result, gamma=replace(result.gamma, parameter_dependent=pd.gamma),
                   lyapunov=replace(result.lyapunov, parameter_dependent=pd.matrices), timings=timings)


def _with_gaps(result: "tuple[Design, AugmentedPlant, Deadline]") -> Design:
    """The design with ``gamma.exact_grid``, ``gamma.lti_optimum`` (and the gap warning) and anti-windup.

    The anti-windup gain only if the spec asks for one.
    """
    best, augmented, deadline = result
    gaps = _with_lti_optimum(_with_exact_grid(best, augmented, deadline), augmented, deadline)
    return _with_anti_windup(gaps)


def _design_on_grid(spec: Spec, augmented: AugmentedPlant | None = None
                    ) -> "tuple[Design, AugmentedPlant, Deadline]":
    """``polytope = "grid"``: the design on ``grid_periods`` exact plants, the intervals doubled as needed.

    A grid whose design is not certified on the continuum (the cause ``grid_too_coarse``), or whose
    exact-plant γ is more than ``AUTO_TOLERANCE`` above its grid-vertex γ (a thin margin between the
    grid periods), is designed again with twice the intervals (still uniform; logged), up to
    :data:`MAX_REFINED_GRID_PERIODS` periods; the lowest certified γ is kept.
    """
    periods = spec.sampling.grid_periods
    best = None
    start, tried = time.perf_counter(), 0

    def kept(result):  # every grid tried counts in the design's time
        design_, plant, deadline = result
        timings = {**design_.timings, "total": time.perf_counter() - start, "grids_tried": tried}
        return replace(design_, timings=timings), plant, deadline

    while True:
        tried += 1
        fixed = replace(spec, sampling=replace(spec.sampling, polytope="grid", grid_periods=periods))
        try:
            result = _design_at_order(fixed, augmented, EXACT_TOLERANCE, with_gaps=False)
        except NotCertifiedError as error:
            if best is not None:
                log.info("polytope = grid: %d periods not certified (%s); keeping %d", periods, error,
                         best[0].polytope.num_vertices)
                return kept(best)
            if periods >= MAX_REFINED_GRID_PERIODS or not getattr(error, "exact_plant", False):
                raise
            result = None
            log.info("polytope = grid: %d periods are too coarse (%s)", periods, error)
        if result is not None:
            if best is None or result[0].gamma.certified < best[0].gamma.certified:
                best = result
            design_ = result[0]
            thin = design_.gamma.certified > (1 + AUTO_TOLERANCE) * design_.gamma.taylor_vertices
            if not thin or periods >= MAX_REFINED_GRID_PERIODS:
                return kept(best)
            log.info("polytope = grid: %d periods certify γ = %.6g against %.6g at the grid periods",
                     periods, design_.gamma.certified, design_.gamma.taylor_vertices)
        finer = min(2 * periods - 1, MAX_REFINED_GRID_PERIODS)
        log.info("polytope = grid: refined to %d periods", finer)
        periods, augmented = finer, None


def _design_auto(spec: Spec) -> "tuple[Design, AugmentedPlant, Deadline]":
    """``polytope = "auto"``: the reduced simplex and the grid both designed, the lower certified γ kept."""
    results, errors, seconds = [], [], {}
    for kind in ("reduced", "grid"):
        fixed = replace(spec, sampling=replace(spec.sampling, polytope=kind))
        start = time.perf_counter()
        try:
            if kind == "grid":
                results.append(_design_on_grid(fixed))
            else:
                results.append(_design_at_order(fixed, None, EXACT_TOLERANCE, with_gaps=False))
        except (InfeasibleError, NotCertifiedError) as error:
            log.info("polytope = auto: the %s design failed (%s)", kind, error)
            errors.append(error)
        seconds[kind] = time.perf_counter() - start
    if not results:
        raise errors[-1]
    certified = {r[0].polytope.kind: r[0].gamma.certified for r in results}
    best, augmented, deadline = min(results, key=lambda r: r[0].gamma.certified)
    log.info("polytope = auto: %s (certified γ: %s)", best.polytope.kind,
             ", ".join(f"{kind} {gamma:.6g}" for kind, gamma in certified.items()))
    gamma = replace(best.gamma, certified_reduced=certified.get("reduced"),
                    certified_grid=certified.get("grid"))
    timings = {**best.timings, "design_reduced": seconds["reduced"], "design_grid": seconds["grid"],
               "total": seconds["reduced"] + seconds["grid"]}
    return replace(best, gamma=gamma, timings=timings), augmented, deadline


def _design_at_order(spec: Spec, augmented: AugmentedPlant | None, exact_tolerance: float,
                     with_gaps: bool = True):
    """:func:`design` at the spec's Taylor order.

    Without ``with_gaps``: ``(design, augmented plant, deadline)``, with neither γ*_LTI nor the exact grid.
    """
    timings: dict[str, float] = {}
    deadline = Deadline.after(spec.synthesis.time_limit)  # one budget for every solve of the design
    start = time.perf_counter()
    augmented = augmented or build_augmented_plant(spec)
    timings["augment"] = time.perf_counter() - start
    progress.stage_done("augmented plant", timings["augment"])
    sdp_size.check(sdp_size.estimate_for(augmented), spec.synthesis.max_memory)
    bracket = functools.cache(lambda: gamma_bracket(augmented))  # LTI anchors, computed only if needed
    problems = []
    not_certified = None
    exact_failure = None  # the last exact-plant failure (lpvgen.certificate.exact_failure) and its bounds ρ
    exact_bounds: tuple[float, ...] = ()
    bound = spec.synthesis.lyapunov_bound
    # Each solver, at the spec's bound ρ, then 10ρ and ρ/10 if the reconstruction or the certificate
    # fails (a bound can be too tight for the reconstruction or too loose for the solver). Such a failure
    # at a back-off β below RETRY_BACKOFF first retries the same solver and bound at RETRY_BACKOFF.
    chain = solver_order(spec.synthesis, augmented.order)
    attempts = [(solver, factor, spec.synthesis.backoff) for solver in chain for factor in (1.0, 10.0, 0.1)]
    failed_bounds: tuple[tuple[str, float], ...] = ()  # γ minimisations that failed: not solved again
    best: Design | None = None  # the lowest γ_certified so far, once a second solver is consulted
    looked_again = False
    # The γ stage also runs in exactly balanced coordinates; once a controller from them fails the
    # certificate, this design goes on in LAPACK's alone (the same attempt first)
    exact_balancing = True
    attempt = -1
    while attempt + 1 < len(attempts):
        attempt += 1
        solver, factor, backoff = attempts[attempt]
        retry_backoff = (solver, factor, RETRY_BACKOFF) if backoff < RETRY_BACKOFF else None
        if deadline.expired():
            problems.append(f"time limit reached before the {solver} attempt (synthesis.time_limit = "
                            f"{deadline.limit:g} s covers the whole design); raise synthesis.time_limit")
            break
        options = LmiOptions(bound=bound * factor, backoff=backoff, failed_bounds=failed_bounds,
                             exact_balancing=exact_balancing, consult=_consulted(solver, chain))
        synthesised = False
        try:
            t0 = time.perf_counter()
            with progress.heartbeat(f"synthesis ({solver})"):
                try:
                    solution = synthesise(augmented, (solver,), options, deadline)
                except LmiFailedError as failure:  # no γ-minimisation result verified at this bound
                    failed_bounds += failure.failed_bounds
                    later = any(a[0] == solver for a in attempts[attempt + 1:])
                    if solver == STRUCTURED_SOLVER or (solver in INTERIOR_POINT and later):
                        raise  # the other bounds first (flex02 verifies at ρ/10), the bisection after them
                    solution = bisect_after_failure(failure, augmented, (solver,),
                                                    replace(options, bound=bound), deadline,
                                                    lambda: bracket().lower)
            t1 = time.perf_counter()
            progress.stage_done(f"synthesis ({solver})", t1 - t0)
            synthesised = True
            with progress.heartbeat("reconstruction"):
                recon = reconstruct_with_fallbacks(solution, chain, deadline)
            t2 = time.perf_counter()
            progress.stage_done("reconstruction", t2 - t1)
        except InfeasibleError as error:
            problems.append(str(error))
            log.info("%s (bound ×%g): %s", solver, factor, error)
            if isinstance(error, LmiFailedError) and solver not in INTERIOR_POINT:
                # a first-order solver's inaccuracy does not depend on ρ (and each of its solves is slow)
                attempts[attempt + 1:] = [a for a in attempts[attempt + 1:] if a[0] != solver]
            if synthesised and solution.balancing == "exact":  # the same attempt in LAPACK's coordinates
                log.info("reconstruction of the exactly balanced solution failed: solved again in LAPACK's")
                exact_balancing = False
                attempts.insert(attempt + 1, (solver, factor, backoff))
            elif synthesised and retry_backoff is not None:
                log.info("reconstruction failed at back-off %g: retried at %g", backoff, RETRY_BACKOFF)
                attempts.insert(attempt + 1, retry_backoff)
            continue
        implemented, _ = balanced_realisation(implemented_controller(recon.vertex_controllers, augmented))
        lyapunov = LyapunovData(solution.delta_plant.h_scale, solution.delta_plant.transform,
                                solution.R_hat, solution.S_hat)
        with progress.heartbeat("certificate"):
            cert: Certificate = certify(augmented, recon.vertex_controllers, implemented, lyapunov,
                                        max(recon.vertex_gammas), spec.synthesis.certificate_periods,
                                        solver=sdp_solver_for(solver), exact_tolerance=exact_tolerance)
        t3 = time.perf_counter()
        progress.stage_done("certificate", t3 - t2)
        if (cert.exact_failure is not None or not cert.passed) and solution.balancing == "exact":
            log.info("%s: the controller of the exactly balanced coordinates is not certified (%s); "
                     "solved again in LAPACK's", solver, cert.failures[0])
            exact_balancing = False
            attempts.insert(attempt + 1, (solver, factor, backoff))
            continue
        if cert.exact_failure is not None:
            if best is not None:  # the second look at an inexact optimum found nothing better
                log.info("%s: %s; keeping %s's design", solver, cert.exact_failure.message, best.solver.name)
                break
            exact_failure = cert.exact_failure
            exact_bounds += (options.bound,)
            log.info("%s (bound ×%g): %s", solver, factor, exact_failure.message)
            if exact_failure.order_too_low:
                # the measured Taylor remainder: another solver will not change the model, another
                # Lyapunov bound of this one may absorb it
                attempts[attempt + 1:] = [a for a in attempts[attempt + 1:] if a[0] == solver]
            coarse = exact_failure.cause == "grid_too_coarse"
            refinable = spec.sampling.auto_order or (
                coarse and spec.sampling.grid_periods < MAX_REFINED_GRID_PERIODS)
            if refinable or not attempts[attempt + 1:]:  # "auto": the next N first; a grid: more periods
                raise _exact_error(exact_failure, exact_bounds)
            continue  # the Lyapunov matrix's margin or the proof's conditioning: another bound or solver
        if not cert.passed:
            not_certified = f"{solver}: {cert.failures[0]}"
            problems.append(not_certified)
            log.info("design with %s not certified: %s", solver, "; ".join(cert.failures))
            if retry_backoff is not None:
                log.info("not certified at back-off %g: retried at %g", backoff, RETRY_BACKOFF)
                attempts.insert(attempt + 1, retry_backoff)
            continue
        if best is not None:
            log.info("%s certified γ = %.6g (%s: %.6g)", solver, cert.gamma_certified, best.solver.name,
                     best.gamma.certified)
        elif solver != chain[0]:
            log.warning("primary solver %s failed; fallback %s certified", chain[0], solver)
        elif factor != 1.0:
            log.warning("certified with the Lyapunov bound %.3g instead of %.3g", options.bound, bound)
        stage_time = {r.stage: r.wall_time for r in solution.reports}
        lmi_time = sum(r.wall_time for r in solution.reports
                       if r.stage.split(" ")[0] in ("presolve", "gamma"))
        timings.update({"lmi": lmi_time,
                        "backoff": stage_time.get("backoff", 0.0),
                        "synthesis_total": t1 - t0, "reconstruct": t2 - t1, "certificate": t3 - t2,
                        "exact_certificate": cert.exact.get("seconds", 0.0),
                        "solver": sum(r.solve_time or 0.0 for r in solution.reports + recon.reports)
                        + cert.exact.get("solver_time", 0.0),
                        "total": time.perf_counter() - start})
        lyapunov = replace(lyapunov, exact=cert.exact_lyapunov)
        gamma_certified, summary = cert.gamma_certified, cert.summary()
        candidate = Design(
            spec=spec,
            controller=LPVController(augmented.polytope, implemented, augmented.y_names, augmented.u_names,
                                     spec.signals.input_limits),
            synthesis_controller=LPVController(
                augmented.polytope, recon.vertex_controllers, augmented.y_names,
                tuple(f"{u}_cmd" for u in augmented.u_names)),
            gamma=GammaResult(optimal=solution.gamma_opt, optimal_verified=solution.gamma_opt_verified,
                              backoff=solution.gamma_backoff, taylor_vertices=cert.gamma_taylor_vertices,
                              certified=gamma_certified, frozen_loop_norm=cert.frozen_loop_norm,
                              frozen_loop_gap=cert.frozen_loop_gap),
            lyapunov=lyapunov,
            solver=SolverRecord(
                name=solution.solver, fallback_used=solver != chain[0],
                options={"lyapunov_bound": options.bound, "lyapunov_bound_used": solution.bound,
                         "presolve_bound": options.presolve_bound,
                         "backoff": options.backoff, "margin": options.margin},
                coupling_margin=solution.coupling_margin, vertex_gammas=tuple(recon.vertex_gammas),
                reconstruction=tuple(recon.methods),
                reports=tuple(r.as_dict() for r in solution.reports + recon.reports)),
            certificate=summary, timings=timings,
        )
        if best is None or candidate.gamma.certified < best.gamma.certified:
            best = candidate
        second = None if looked_again or options.consult else _second_opinion(solution, chain, solver)
        if second is None:
            return _with_gaps((best, augmented, deadline)) if with_gaps else (best, augmented, deadline)
        # an inexact γ minimisation is not taken for the optimum: the next interior-point solver of the
        # chain solves the same problem, and the lower certified γ of the two is kept
        log.info("%s's γ minimisation ended %s: trying %s as well", solver, solution.gamma_status, second)
        attempts[attempt + 1:] = [(second, 1.0, spec.synthesis.backoff)]
        looked_again = True
    if best is not None:
        return _with_gaps((best, augmented, deadline)) if with_gaps else (best, augmented, deadline)
    if exact_failure is not None:
        raise _exact_error(exact_failure, exact_bounds, deadline.limit if deadline.expired() else None)
    if not_certified is not None:
        finer = "sampling.grid_periods" if spec.sampling.polytope == "grid" else "sampling.taylor_order"
        raise NotCertifiedError(f"no certified controller ({not_certified}); raise {finer} "
                                "or narrow the period range")
    raise synthesis_failure(problems, bracket(), data_conditioning(augmented), chain,
                            tuple(bound * f for f in (10.0, 1.0, 0.1, 0.01, 0.001)),
                            lmi_infeasibility(augmented, deadline))


def _exact_error(failure, bounds: tuple[float, ...], time_limit: float | None = None) -> NotCertifiedError:
    """The error of an exact-plant failure (its measured cause) after the Lyapunov bounds ρ ``bounds``.

    ``time_limit`` is ``synthesis.time_limit`` when it ran out before the other attempts did.
    """
    tried = ", ".join(f"{b:.3g}" for b in dict.fromkeys(bounds))
    cause, _, fix = failure.message.rpartition("; ")
    if time_limit is not None:
        fix += (f", or raise synthesis.time_limit (its {time_limit:g} s ran out before the other Lyapunov "
                "bounds and solvers were tried)")
    error = NotCertifiedError(f"{cause} (synthesis.lyapunov_bound tried: {tried}); {fix}")
    error.exact_plant = True  # taylor_order = "auto" tries the next N
    return error


def _with_exact_grid(result: Design, augmented: AugmentedPlant, deadline: Deadline) -> Design:
    """``result`` with ``gamma.exact_grid``."""
    start = time.perf_counter()
    # at most about half the design's own time again (the grid has GRID_PERIODS vertices, the reduced
    # simplex N + 1): a grid that would take longer is skipped, and the design says nothing of it
    budget = min(deadline.remaining(), 1.0 + 0.5 * result.timings.get("total", 0.0))
    if result.polytope.kind == "grid" and result.polytope.num_vertices == GRID_PERIODS:
        grid = result.gamma.optimal_verified  # the design's own γ minimisation is these LMIs
    else:
        grid = exact_grid_gamma(augmented, result.solver.name, result.solver.options["lyapunov_bound_used"],
                                time_limit=budget)
    seconds = time.perf_counter() - start
    progress.stage_done("exact-plant grid", seconds)
    timings = {**result.timings, "exact_grid": seconds,
               "total": result.timings.get("total", 0.0) + seconds}  # the whole design(), the grid included
    return replace(result, gamma=replace(result.gamma, exact_grid=grid), timings=timings)


def _with_lti_optimum(result: Design, augmented: AugmentedPlant, deadline: Deadline) -> Design:
    """``result`` with ``gamma.lti_optimum``, its lower bound and period (γ*_LTI).

    With the one-line warning when γ_certified is more than 1.25× it or the exact-grid γ
    (:func:`gap_warning`).
    """
    start = time.perf_counter()
    budget = min(deadline.remaining(), LTI_OPTIMUM_SECONDS + 0.5 * result.timings.get("total", 0.0))
    optimum = lti_optimum(augmented, result.solver.name, result.solver.options["lyapunov_bound_used"],
                          time_limit=budget)
    seconds = time.perf_counter() - start
    progress.stage_done("best LTI controller", seconds)
    if optimum.failure:
        log.warning("%s: the best LTI controller at the worst period is not known: %s", result.name,
                    optimum.failure)
    warning = gap_warning(result.name, result.gamma.certified, result.gamma.exact_grid, optimum.upper,
                          optimum.period, result.polytope.kind)
    if warning:
        log.warning("%s", warning)
    gamma = replace(result.gamma, lti_optimum=optimum.upper, lti_optimum_lower=optimum.lower,
                    lti_optimum_period=optimum.period)
    timings = {**result.timings, "lti_optimum": seconds, "total": result.timings.get("total", 0.0) + seconds}
    return replace(result, gamma=gamma, timings=timings)


def _consulted(solver: str, chain: tuple[str, ...]) -> tuple[str, ...]:
    """The solvers whose γ minimisation competes with ``solver``'s, in the unit-free coordinates.

    CVXOPT-NE beside Clarabel (when CVXOPT is in the chain and CVXOPT-NE is not already):
    Clarabel's "optimal" γ of a singular, badly conditioned problem can be far above the optimum (a
    magnetic-levitation plant: 0.926 against CVXOPT-NE's 0.722 on the same LMIs at the same ρ), and
    which of its answers is near the optimum changes with the user's state units. Costs one more γ
    minimisation (0.3 s on the pendulum, docs/benchmarks.md).
    """
    if solver != "CLARABEL" or STRUCTURED_SOLVER in chain or "CVXOPT" not in chain:
        return ()
    return (STRUCTURED_SOLVER,)


def _with_anti_windup(result: Design) -> Design:
    """With ``problem.anti_windup = "static"``: ``result`` with the gain E, its region and the region's check.

    The linear design is unchanged (E acts only while u saturates). Raises :class:`InfeasibleError`
    if the anti-windup LMI has no solution and :class:`NotCertifiedError` if its numpy re-check fails.
    """
    if result.spec.problem.anti_windup != "static":
        return result
    start = time.perf_counter()
    plant = saturated_plant(result.spec)
    controller = result.controller
    direction, limits = reference_direction(result.spec, controller.nx), symmetric_limits(controller)
    decay = result.spec.problem.anti_windup_decay
    aw = (design_antiwindup(plant, controller, direction, limits) if decay is None
          else design_contractive(plant, controller, direction, limits, decay))
    controller = controller.with_anti_windup(aw.E)
    check = check_saturation(plant, controller, aw)
    if not check.holds:
        raise NotCertifiedError(f"problem.anti_windup: the region of the anti-windup loop fails its numpy "
                                f"check ({check.margins()}); use anti_windup = \"none\"")
    seconds = time.perf_counter() - start
    progress.stage_done("anti-windup", seconds)
    timings = {**result.timings, "anti_windup": seconds, "total": result.timings.get("total", 0.0) + seconds}
    return replace(result, controller=controller, anti_windup=aw, saturation=check, timings=timings)


def _second_opinion(solution, chain: tuple[str, ...], solver: str) -> str | None:
    """The interior-point solver after ``solver`` in the chain, if the γ minimisation was inexact.

    A status other than ``optimal`` (``optimal_inaccurate``) is a verified γ, but not necessarily
    near the optimum: on a magnetic-levitation plant Clarabel's inaccurate optimum was 4.75 where
    CVXOPT's optimal one was 2.08 (γ_certified 4.69 against 2.07).
    """
    if solution.gamma_status == "optimal":
        return None
    later = chain[chain.index(solver) + 1:]
    return next((name for name in later if name in INTERIOR_POINT), None)
