"""Why a synthesis failed, said honestly: a numerical failure is never called "infeasible".

Every plant that passes A3 (stabilisable and detectable at each vertex, checked before the LMIs) has
a finite discrete LTI H∞ optimum at each frozen period, so "relax the weights" is wrong advice when
the LMIs fail on it, and an infinite LTI bound cannot occur. What can make the LPV problem
infeasible is the common Lyapunov function over the period range. So after every attempt failed,
lpvgen asks Clarabel for an infeasibility certificate of the synthesis LMIs with γ free and no bound
on R̂, Ŝ (:func:`lmi_infeasibility`, checked by lpvgen.synthesis.infeasibility) and raises

* a plain :class:`InfeasibleError` saying "infeasible" when that certificate checks out: no common
  Lyapunov pair exists at any γ over the period range;
* :class:`NumericalFailureError` otherwise, when the solvers ran and failed: it names the LTI lower
  bound (or the periods where sb10dd found no controller), the conditioning of the LMI data, the
  solvers, bounds and scalings tried, the statuses, and what the certificate check found. A solver's
  own "infeasible" status is reported as what it said, not as a proof;
* a plain :class:`InfeasibleError` when no solver ran (not installed, out of time).
"""

import re

from lpvgen.certificate.lti_bound import GammaBracket
from lpvgen.runtime.deadline import seconds_left
from lpvgen.runtime.errors import InfeasibleError, NumericalFailureError
from lpvgen.synthesis.conditioning import DataConditioning
from lpvgen.synthesis.infeasibility import FarkasCheck, prove_lmis_infeasible

#: The advice lpvgen.synthesis.lmi appends to its failures; dropped here, it assumes weights that may not
# exist.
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
        # an achieved γ: γ* <= it (the anchor of lpvgen.certificate.lti_bound is no lower bound)
        return (f"the LTI optimum at the frozen periods is finite (sb10dd achieves γ = {bracket.lower:.6g}"
                f"{regularised}){failed}")
    return f"the plant passes A3, so its LTI optimum is finite{failed}"


def lmi_infeasibility(augmented, time_limit=None) -> tuple[str, FarkasCheck | None] | None:
    """Clarabel's status and checked certificate for "the synthesis LMIs hold at no γ" (None if out of time).

    The LMIs are those of lpvgen.synthesis.lmi in the δ-form and diagonal scaling the synthesis uses, with γ a
    variable and no bound on R̂, Ŝ (lpvgen.synthesis.infeasibility.prove_lmis_infeasible).
    """
    from lpvgen.synthesis.lmi import balancing_transform, delta_form

    left = seconds_left(time_limit)
    if left is not None and left <= 0.0:
        return None
    dp = delta_form(augmented)
    try:
        return prove_lmis_infeasible(dp.transformed(balancing_transform(dp)), None, time_limit=left)
    except Exception as error:  # noqa: BLE001 - a crash while seeking a proof is reported, not raised
        return f"solver_crash: {type(error).__name__}: {error}", None


def _proof_phrase(proof: tuple[str, FarkasCheck | None] | None) -> str:
    if proof is None:
        return "no infeasibility certificate was sought (time limit)"
    status, check = proof
    if check is None:
        return f"Clarabel returned no infeasibility certificate ({status})"
    return f"Clarabel's infeasibility certificate did not check out ({check.describe()})"


def synthesis_failure(problems: list[str], bracket: GammaBracket | None,
                      conditioning: DataConditioning | None, solvers: tuple[str, ...],
                      bounds: tuple[float, ...],
                      proof: tuple[str, FarkasCheck | None] | None = None) -> InfeasibleError:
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
    proof : tuple, optional
        :func:`lmi_infeasibility`'s result: a checked certificate makes the error "infeasible".
    """
    statuses = _statuses(problems)
    if not any(word in statuses for word in _NUMERICAL):  # solvers missing or out of time
        return InfeasibleError(f"{statuses}; install another synthesis.solver or raise synthesis.time_limit")
    if proof is not None and proof[1] is not None and proof[1].valid:
        return InfeasibleError(
            f"synthesis: infeasible: no common Lyapunov pair satisfies the synthesis LMIs at any γ over the "
            f"period range ({proof[1].describe()}), although {_lower_bound(bracket)}; narrow the period "
            "range (one quadratic Lyapunov function must hold for every period in it)")
    tried = (f"tried {', '.join(solvers)} with ρ = {', '.join(f'{b:.3g}' for b in bounds)}, the diagonal "
             "and Lyapunov-balancing state scalings and a fixed-γ bisection from the LTI bound")
    seen = conditioning.describe() if conditioning is not None else "conditioning not measured"
    return NumericalFailureError(
        f"synthesis: numerical failure, not a proof of infeasibility: {_lower_bound(bracket)}, but no solver "
        f"returned a checked solution ({statuses}); {tried}; {_proof_phrase(proof)}; {seen}; "
        f"try another synthesis.solver or "
        "synthesis.lyapunov_bound, or narrow the period range (the plant's state units change nothing: its "
        "states are balanced exactly before the synthesis)")
