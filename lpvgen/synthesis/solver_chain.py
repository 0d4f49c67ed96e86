"""The solver chain of the synthesis: which solvers run, in which order, and where a stage falls back.

* :func:`solver_order`: ``synthesis.solver``, then ``synthesis.fallback_solvers`` (default CVXOPT
  with its robust KKT solver, then SCS); a fallback that is not installed is skipped with a log line
  (the primary is always kept, so a missing primary solver is reported).
* :func:`reconstruct_with_fallbacks`: the controller reconstruction is one small SDP per vertex on
  the already-verified Lyapunov pair. When its solver fails on it (CLARABEL ``solver_error`` at
  vertex 1 of the flexible library plant flex01, whose LMIs had verified in 0.8 s), the other
  interior-point solvers of the chain solve the same SDPs, then the explicit central controllers
  (lpvgen.synthesis.explicit) are tried, instead of re-running the whole synthesis at other bounds and with
  SCS: on flex01 that took 68 s of SCS solves, none verified (docs/synthesis.md). Each attempt is
  logged (``-v``).
"""

import importlib.util
import logging

from lpvgen.runtime.errors import InfeasibleError
from lpvgen.spec.document import SynthesisSpec
from lpvgen.synthesis.lmi import STRUCTURED_ABOVE, STRUCTURED_SOLVER, LmiSolution, sdp_solver_for
from lpvgen.synthesis.reconstruct import Reconstruction, reconstruct

log = logging.getLogger(__name__)

#: The Python module that provides each solver to cvxpy (checked without importing cvxpy).
SOLVER_MODULES = {"CLARABEL": "clarabel", "SCS": "scs", "CVXOPT": "cvxopt", "SDPA": "sdpap", "MOSEK": "mosek"}
#: Interior-point solvers: accurate enough for the per-vertex reconstruction SDPs (SCS, first order,
#: took 17 s for the three SDPs of flex01 against 0.6 s for CVXOPT).
INTERIOR_POINT = ("CLARABEL", "CVXOPT", "SDPA", "MOSEK")


def installed(solver: str) -> bool:
    """True if the solver's Python package can be imported."""
    module = SOLVER_MODULES.get(solver)
    return module is not None and importlib.util.find_spec(module) is not None


def solver_order(synthesis: SynthesisSpec, augmented_order: int = 0) -> tuple[str, ...]:
    """The primary solver, then each installed fallback once, in the spec's order.

    With the default primary CLARABEL and more than :data:`lpvgen.synthesis.lmi.STRUCTURED_ABOVE` unknowns in
    R̂, Ŝ (``augmented_order·(augmented_order + 1)``), CVXOPT-NE (CVXOPT on the structured normal
    equations, lpvgen.solvers.structured_synthesis) comes first: faster, and the lower γ, from augmented
    order 14 on.
    """
    order = [synthesis.solver]
    if (synthesis.solver == "CLARABEL" and augmented_order * (augmented_order + 1) > STRUCTURED_ABOVE
            and installed("CVXOPT")):
        order.insert(0, STRUCTURED_SOLVER)
    for name in synthesis.fallback_solvers:
        if name in order:
            continue
        if not installed(name):
            log.info("fallback solver %s is not installed: skipped", name)
            continue
        order.append(name)
    return tuple(order)


def reconstruct_with_fallbacks(solution: LmiSolution, solvers: tuple[str, ...], time_limit) -> Reconstruction:
    """:func:`lpvgen.synthesis.reconstruct.reconstruct` with the solution's solver, then the fallbacks.

    Parameters
    ----------
    solution : LmiSolution
        The verified Lyapunov pair.
    solvers : tuple of str
        The design's solver chain; its other installed interior-point solvers are the SDP fallbacks.
    time_limit : float or Deadline, optional
        Passed to each reconstruction.

    Raises
    ------
    InfeasibleError
        The first failure, naming every fallback tried, if none gave controllers.
    """
    try:
        return reconstruct(solution, time_limit=time_limit)
    except InfeasibleError as error:
        first = error
    failures = [str(first)]
    for solver in solvers:
        if solver == sdp_solver_for(solution.solver) or solver not in INTERIOR_POINT or not installed(solver):
            continue
        log.info("reconstruction with %s failed (%s); trying %s", solution.solver, first, solver)
        try:
            return reconstruct(solution, solver=solver, time_limit=time_limit)
        except InfeasibleError as error:
            failures.append(str(error))
    log.info("reconstruction SDPs failed (%s); trying the explicit central controllers", " | ".join(failures))
    try:
        return reconstruct(solution, time_limit=time_limit, method="explicit")
    except InfeasibleError as error:
        failures.append(f"explicit: {error}")
    raise InfeasibleError(" | ".join(failures)) from None
