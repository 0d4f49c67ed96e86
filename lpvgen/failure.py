"""Why a synthesis failed, said honestly: a numerical failure is never called "infeasible".

Every plant that passes A3 (stabilisable and detectable at each vertex, checked before the LMIs) has
a finite discrete LTI H∞ optimum at each frozen period, so "relax the weights" is wrong advice when
the LMIs fail on it, and an infinite LTI bound cannot occur. What can make the LPV problem
infeasible is the common Lyapunov function over the period range; proving that needs a checked
infeasibility certificate of the solver, which lpvgen does not check yet. So after every attempt
failed lpvgen raises

* :class:`NumericalFailureError` when the solvers ran and failed: it names the LTI lower bound (or
  the periods where sb10dd found no controller), the conditioning of the LMI data, the solvers,
  bounds and scalings tried, and the statuses. A solver's own "infeasible" status is reported as
  what it said, not as a proof;
* a plain :class:`InfeasibleError` when no solver ran (not installed, out of time).
"""

import re

from .conditioning import DataConditioning
from .errors import InfeasibleError, NumericalFailureError
from .lti_bound import GammaBracket

#: The advice lpvgen.lmi appends to its failures; dropped here, it assumes weights that may not exist.
_LMI_ADVICE = re.compile(r";\s*relax the weights or the period range, or try another synthesis\.solver")
#: Words of a status that mean the solver ran and failed (rather than was missing or out of time).
_NUMERICAL = ("numerical failure", "inaccurate", "eigenvalue check", "solver_error", "crashed",
              "reconstruction", "bisection", "infeasible", "unbounded", "certif")


def _statuses(problems: list[str]) -> str:
    cleaned = [_LMI_ADVICE.sub("", p).strip() for p in problems]
    return " | ".join(dict.fromkeys(cleaned))


def _lower_bound(bracket: GammaBracket | None) -> str:
    if bracket is None:
        return "the LTI bound was not computed"
    failed = "".join(f"; sb10dd found no LTI controller at h = {a.h:.6g} s ({a.model})"
                     for a in bracket.failed)
    if bracket.lower == bracket.lower:  # finite
        regularised = ", regularised singular problem" if bracket.regularised else ""
        return (f"the LTI optimum at the frozen periods is finite (γ* >= {bracket.lower:.6g} by "
                f"sb10dd{regularised}){failed}")
    return f"the plant passes A3, so its LTI optimum is finite{failed}"


def synthesis_failure(problems: list[str], bracket: GammaBracket | None,
                      conditioning: DataConditioning | None, solvers: tuple[str, ...],
                      bounds: tuple[float, ...]) -> InfeasibleError:
    """The error to raise when no attempt gave a controller (see the module docstring).

    Parameters
    ----------
    problems : list of str
        One message per failed attempt (solver statuses, reconstruction failures).
    bracket : GammaBracket, optional
        The LTI anchors (None if they were not computed).
    conditioning : DataConditioning, optional
        Spread and condition numbers of the LMI data.
    solvers, bounds : tuple
        The solvers and Lyapunov bounds ρ tried.
    """
    statuses = _statuses(problems)
    if not any(word in statuses for word in _NUMERICAL):  # solvers missing or out of time
        return InfeasibleError(f"{statuses}; install another synthesis.solver or raise synthesis.time_limit")
    tried = (f"tried {', '.join(solvers)} with ρ = {', '.join(f'{b:.3g}' for b in bounds)}, the diagonal "
             "and Lyapunov-balancing state scalings and a fixed-γ bisection from the LTI bound")
    seen = conditioning.describe() if conditioning is not None else "conditioning not measured"
    return NumericalFailureError(
        f"synthesis: numerical failure, not a proof of infeasibility: {_lower_bound(bracket)}, but no solver "
        f"returned a checked solution ({statuses}); {tried}; {seen}; try another synthesis.solver or "
        "synthesis.lyapunov_bound, narrow the period range, or rescale the plant states to comparable units")
