"""A γ bracket from Riccati: the discrete LTI H∞ optimum at frozen periods (slycot ``sb10dd``).

Why it bounds the LPV γ from below: the LPV controller frozen at a period h is an LTI controller for
the plant sampled at h, and the synthesis LMI holds at every point of the polytope, so its closed
loop at h has an H∞ norm <= γ. No LTI controller does better than the LTI optimum γ*(h), hence
``γ_LPV >= max_h γ*(h)``. The anchors are taken at

* h_min on the exact ZOH plant: vertex 0 of both polytopes is h0 = h_min, where the Taylor model is
  exact, so this anchor bounds the Taylor-vertex γ and any exact-plant γ alike;
* h_max on the exact ZOH plant and on the Taylor model (the certificate proves the Taylor model,
  whose point at h_max lies in the polytope).

``sb10dd`` is bisected on γ, in the plant's coordinates and in balanced ones (sb10dd fails below
the optimum on badly scaled data: on a flexible plant of the benchmark library it achieved nothing
below 1.0 as given and 0.799 balanced); a γ counts as achieved only if sb10dd returns a controller
whose closed loop is stable with H∞ norm (``ab13dd``) <= γ (sb10dd returns destabilising controllers
without an error). So each anchor is an *achieved* γ: an upper estimate of γ*(h), tight when sb10dd
is accurate down to the optimum (the benchmark checks it against lpvgen's own frozen controllers).

:func:`lpv_infimum_estimate` gives the other end of the issue-18 gap split: the same synthesis LMIs
with no bound ρ on R̂, Ŝ, minimised by a second solver (CVXOPT), an estimate of the infimum of the
common-Lyapunov-function LPV γ. ``anchor → estimate`` is the price of one Lyapunov function over the
period range, ``estimate → γ_certified`` what lpvgen's numerics (ρ, back-off, reconstruction) add.

Singular problems (``D_zu`` without full column rank or ``D_yw`` without full row rank) are outside
sb10dd's assumptions. They are regularised by an extra output ε·u and an extra input ε·v on y
(ε relative to the plant data). Both can only raise the achievable γ, so the regularised anchor is
an upper estimate of γ*(h) that tends to it as ε → 0; it is flagged ``regularised``.
"""

import logging
from dataclasses import dataclass

import numpy as np

from .augment import AugmentedPlant, GeneralizedPlant, diagonally_balanced
from .controller import VertexMatrices
from .norms import linf_norm_discrete
from .verify import closed_loop


@dataclass(frozen=True)
class LtiAnchor:
    """The LTI H∞ optimum of one frozen discrete plant.

    Attributes
    ----------
    h : float
        The period (s).
    model : str
        ``"exact"`` (ZOH) or ``"taylor"``.
    gamma : float
        The smallest γ achieved by sb10dd (checked closed loop), ``inf`` if none up to
        :data:`GAMMA_CEILING`.
    regularised : bool
        True if the problem was singular and regularised (an upper estimate, see the module docstring).
    evaluations : int
        sb10dd calls of the bisection.
    """

    h: float
    model: str
    gamma: float
    regularised: bool
    evaluations: int

    def as_dict(self) -> dict:
        """A JSON-ready dict."""
        return {"h": self.h, "model": self.model, "gamma": self.gamma, "regularised": self.regularised,
                "evaluations": self.evaluations}


@dataclass(frozen=True)
class GammaBracket:
    """Lower anchors of the LPV γ: ``lower = max`` of the finite anchors (``nan`` if none is finite).

    An infinite anchor means that sb10dd found no controller, not that none exists: a plant that
    passes A3 (stabilisable and detectable at h_min) always has a finite LTI optimum.
    """

    anchors: tuple[LtiAnchor, ...]

    @property
    def lower(self) -> float:
        """The largest finite anchor: no LPV controller certifies a smaller γ."""
        finite = [a.gamma for a in self.anchors if np.isfinite(a.gamma)]
        return max(finite) if finite else float("nan")

    @property
    def failed(self) -> tuple["LtiAnchor", ...]:
        """The anchors where sb10dd found no controller."""
        return tuple(a for a in self.anchors if not np.isfinite(a.gamma))

    @property
    def regularised(self) -> bool:
        """True if any anchor comes from a regularised singular problem."""
        return any(a.regularised for a in self.anchors)

    def as_dict(self) -> dict:
        """A JSON-ready dict."""
        return {"lower": self.lower, "regularised": self.regularised, "failed": len(self.failed),
                "anchors": [a.as_dict() for a in self.anchors]}


log = logging.getLogger(__name__)

#: Relative size of the regularisation of singular problems (times the norm of the plant data).
REGULARISATION = 1e-6
#: The largest γ tried before the LTI problem is declared without a solution.
GAMMA_CEILING = 1e12


def is_singular(P: GeneralizedPlant) -> bool:
    """True if ``D_zu`` lacks full column rank or ``D_yw`` full row rank (outside sb10dd's assumptions)."""
    def rank(M: np.ndarray) -> int:
        if M.size == 0:
            return 0
        s = np.linalg.svd(M, compute_uv=False)
        return int(np.sum(s > 1e-12 * max(s[0], 1e-300)))
    return rank(P.Dzu) < P.Dzu.shape[1] or rank(P.Dyw) < P.Dyw.shape[0]


def regularised(P: GeneralizedPlant, epsilon: float) -> GeneralizedPlant:
    """P with the extra output ε·u and the extra input ε·v on y (can only raise the optimal γ)."""
    n, mw, mu, pz, py = P.sizes
    Z = np.zeros
    return GeneralizedPlant(
        A=P.A, Bw=np.hstack([P.Bw, Z((n, py))]), Bu=P.Bu,
        Cz=np.vstack([P.Cz, Z((mu, n))]), Dzw=np.block([[P.Dzw, Z((pz, py))], [Z((mu, mw)), Z((mu, py))]]),
        Dzu=np.vstack([P.Dzu, epsilon * np.eye(mu)]), Cy=P.Cy,
        Dyw=np.hstack([P.Dyw, epsilon * np.eye(py)]), Dyu=P.Dyu)


def _achieves(P: GeneralizedPlant, h: float, gamma: float) -> bool:
    import slycot

    n, mw, mu, pz, py = P.sizes
    B = np.hstack([P.Bw, P.Bu])
    C = np.vstack([P.Cz, P.Cy])
    D = np.block([[P.Dzw, P.Dzu], [P.Dyw, P.Dyu]])
    try:
        Ak, Bk, Ck, Dk = slycot.sb10dd(n, mw + mu, pz + py, mu, py, gamma, A=P.A, B=B, C=C, D=D)[1:5]
    except Exception:  # noqa: BLE001 - slycot signals "γ too small" (and its own failures) by raising
        return False
    loop = closed_loop(P, VertexMatrices(Ak, Bk, Ck, Dk))
    if not all(np.all(np.isfinite(m)) for m in loop):
        return False
    if np.max(np.abs(np.linalg.eigvals(loop[0]))) >= 1.0:
        return False
    return linf_norm_discrete(*loop, h) <= gamma * (1 + 1e-9)


def lti_optimal_gamma(P: GeneralizedPlant, h: float, gamma_start: float = 1.0,
                      relative_tolerance: float = 1e-6) -> tuple[float, int]:
    """Bisect sb10dd for the optimal discrete H∞ γ of the (regular) generalised plant P.

    Returns ``(γ, evaluations)``: γ is the smallest achieved γ found (a checked closed loop), ``inf``
    if sb10dd achieves none up to :data:`GAMMA_CEILING`.
    """
    evaluations = 0
    high = max(gamma_start, 1e-6)
    while True:
        evaluations += 1
        if _achieves(P, h, high):
            break
        if high > GAMMA_CEILING:
            return float("inf"), evaluations
        high *= 4.0
    low = 0.0
    while high - low > relative_tolerance * high:
        mid = 0.5 * (low + high)
        evaluations += 1
        if _achieves(P, h, mid):
            high = mid
        else:
            low = mid
    return high, evaluations


def lti_anchor(P: GeneralizedPlant, h: float, model: str, relative_tolerance: float = 1e-6) -> LtiAnchor:
    """The LTI optimum of P at h, regularising a singular problem (see the module docstring)."""
    singular = is_singular(P)
    if singular:
        scale = max(np.linalg.norm(np.hstack([P.Cz, P.Dzu])), np.linalg.norm(np.vstack([P.Bw, P.Dyw])),
                    1e-300)
        P = regularised(P, REGULARISATION * scale)
    # sb10dd is sensitive to the state scaling: bisect in the given and in balanced coordinates (a
    # similarity leaves γ* unchanged), independently (sb10dd can fail at large γ and pass at small ones),
    # and keep the smaller achieved γ (both are checked closed loops).
    gamma, evaluations = lti_optimal_gamma(P, h, relative_tolerance=relative_tolerance)
    gamma_balanced, more = lti_optimal_gamma(balanced(P), h, relative_tolerance=relative_tolerance)
    return LtiAnchor(float(h), model, float(min(gamma, gamma_balanced)), singular, evaluations + more)


def balanced(P: GeneralizedPlant) -> GeneralizedPlant:
    """P in the coordinates of a diagonal balancing of ``[[A, B], [C, 0]]`` (gebal, powers of 2: exact)."""
    mw, pz = P.Bw.shape[1], P.Cz.shape[0]
    A, B, C = diagonally_balanced(P.A, np.hstack([P.Bw, P.Bu]), np.vstack([P.Cz, P.Cy]))
    return GeneralizedPlant(A, B[:, :mw], B[:, mw:], C[:pz], P.Dzw, P.Dzu, C[pz:], P.Dyw, P.Dyu)


def gamma_bracket(augmented: AugmentedPlant, relative_tolerance: float = 1e-6) -> GammaBracket:
    """The LTI anchors at h_min (exact) and h_max (exact and Taylor) of the augmented plant.

    Parameters
    ----------
    augmented : AugmentedPlant
        The polytopic augmented plant.
    relative_tolerance : float
        Relative width of each bisection.

    Returns
    -------
    GammaBracket
    """
    polytope = augmented.polytope
    anchors = [lti_anchor(augmented.exact_at_period(polytope.h_min), polytope.h_min, "exact",
                          relative_tolerance)]
    if polytope.h_max > polytope.h_min:
        anchors.append(lti_anchor(augmented.exact_at_period(polytope.h_max), polytope.h_max, "exact",
                                  relative_tolerance))
        anchors.append(lti_anchor(augmented.taylor_at_period(polytope.h_max), polytope.h_max, "taylor",
                                  relative_tolerance))
    bracket = GammaBracket(tuple(anchors))
    log.info("LTI anchors (sb10dd): %s", ", ".join(
        f"{a.model} h = {a.h:.4g}: γ* = {a.gamma:.6g}{' (regularised)' if a.regularised else ''}"
        for a in anchors))
    return bracket


#: The bound ρ of the fallback estimate when no solver returns the bound-free one (gebal coordinates).
ESTIMATE_BOUND = 1e8


@dataclass(frozen=True)
class InfimumEstimate:
    """The γ minimisation of the synthesis LMIs with no bound ρ (or a very loose one) by one solver.

    Attributes
    ----------
    solver, status : str
        Solver and its status.
    gamma : float
        γ the solver returned (``nan`` if none): the estimate of the LPV infimum.
    gamma_verified : float
        The smallest γ its pair satisfies by eigenvalues (``inf`` if it fails the check).
    bound : float or None
        None for the bound-free problem, else the ρ of ``R̂, Ŝ ⪯ ρI`` (:data:`ESTIMATE_BOUND`).
    seconds : float
        Wall time of all the solves tried.
    """

    solver: str
    status: str
    gamma: float
    gamma_verified: float
    bound: float | None
    seconds: float

    def as_dict(self) -> dict:
        """A JSON-ready dict."""
        return {"solver": self.solver, "status": self.status, "gamma": self.gamma,
                "gamma_verified": self.gamma_verified, "bound": self.bound, "seconds": self.seconds}


def lpv_infimum_estimate(augmented: AugmentedPlant, solvers: tuple[str, ...] = ("CVXOPT", "CLARABEL"),
                         margin: float = 1e-8, time_limit: float | None = None) -> InfimumEstimate:
    """The synthesis LMIs (lpvgen.lmi, δ-form, gebal coordinates) minimised over γ with no bound on R̂, Ŝ.

    Without the bound the infimum is often not attained (singular problems need ``Ŝ → ∞``) and the
    solvers fail on it (on the library both did on flex03-flex06): then the same with the loose bound
    ``R̂, Ŝ ⪯ 1e8·I`` (:data:`ESTIMATE_BOUND`; lpvgen designs with 1e5 in better coordinates), whose
    minimum is an upper estimate of the infimum. Each solver is tried in turn, CVXOPT first (the second
    solver of the issue, independent of the synthesis's CLARABEL); the first γ returned is kept.

    Parameters
    ----------
    augmented : AugmentedPlant
        The polytopic augmented plant.
    solvers : tuple of str
        cvxpy solvers, in order.
    margin : float
        Strictness margin of the LMIs (lpvgen.lmi's default).
    time_limit : float, optional
        Time limit of each solve (s).
    """
    import time

    from .infeasibility import synthesis_lmi_problem
    from .lmi import balancing_transform, delta_form, gamma_problem, run_solver, verified_gamma

    start = time.perf_counter()
    dp = delta_form(augmented)
    dp = dp.transformed(balancing_transform(dp))
    estimate = None
    for bound in (None, ESTIMATE_BOUND):
        for solver in solvers:
            problem, R, S, gamma = (synthesis_lmi_problem(dp, None, margin) if bound is None
                                    else gamma_problem(dp, bound, margin))
            report = run_solver(problem, solver, "infimum estimate", time_limit)
            value = float(gamma.value) if gamma.value is not None else float("nan")
            checked = verified_gamma(dp, R.value, S.value, value) \
                if R.value is not None and np.isfinite(value) else float("inf")
            estimate = InfimumEstimate(solver, report.status, value, float(checked), bound,
                                       time.perf_counter() - start)
            log.info("LPV infimum estimate with %s (bound %s): γ = %.6g (%s, verified %.6g)", solver, bound,
                     value, report.status, checked)
            if np.isfinite(value):
                return estimate
    return estimate
