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

**What kind of number each anchor is** (per frozen period h; γ*(h) the LTI optimum there):

* sb10dd (:func:`gamma_bracket`, :class:`LtiAnchor`): **achieved**, ``γ*(h) <= gamma``; tight only where
  sb10dd is accurate (flex09 at h_min: 0.496 where the LPV loop frozen there has norm 0.177).
* the one-period synthesis LMIs (:func:`lmi_anchors`, :class:`LmiAnchor` ``upper``): **achieved**,
  ``γ*(h) <= upper``: a pair checked by eigenvalues (flex09 at h_min: 0.155624).
* their Lagrange dual (``dual``, :func:`dual_estimate`): an **estimate from below, not proved** (a
  rounded zero eigenvalue along an unbounded Lyapunov direction; measured up to 1.1e-6 above an
  achieved value).
* the frequency-wise Parrott bound (``lower``, :func:`frequency_lower_bound`): a **lower bound**,
  ``γ*(h) >= lower``, exact in exact arithmetic and evaluated only where a rounding estimate is below
  1e-6 of the value; loose (0.1 on flex09).

So "γ_certified below the anchor" is only a contradiction against ``lower`` (and, to its accuracy,
``dual``); the achieved anchors measure the gap. :attr:`GammaBracket.lower` is, despite its name, the
largest *achieved* sb10dd γ.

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

from lpvgen.certificate.verify import closed_loop
from lpvgen.linear.balancing import diagonally_balanced
from lpvgen.linear.norms import linf_norm_discrete
from lpvgen.synthesis.augment import AugmentedPlant, GeneralizedPlant
from lpvgen.synthesis.controller import VertexMatrices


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
        """The largest finite anchor: an achieved γ, an upper estimate of ``max_h γ*(h)``."""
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


def lti_anchor(P: GeneralizedPlant, h: float, model: str, relative_tolerance: float = 1e-6,
               given_coordinates: bool = True, gamma_start: float = 1.0) -> LtiAnchor:
    """The LTI optimum of P at h, regularising a singular problem (see the module docstring).

    ``given_coordinates=False`` bisects in balanced coordinates only (half the sb10dd calls);
    ``gamma_start`` is the first γ tried (raised ×4 until achieved).
    """
    singular = is_singular(P)
    if singular:
        scale = max(np.linalg.norm(np.hstack([P.Cz, P.Dzu])), np.linalg.norm(np.vstack([P.Bw, P.Dyw])),
                    1e-300)
        P = regularised(P, REGULARISATION * scale)
    # sb10dd is sensitive to the state scaling: bisect in the given and in balanced coordinates (a
    # similarity leaves γ* unchanged), independently (sb10dd can fail at large γ and pass at small ones),
    # and keep the smaller achieved γ (both are checked closed loops).
    gamma, evaluations = (lti_optimal_gamma(P, h, gamma_start, relative_tolerance) if given_coordinates
                          else (float("inf"), 0))
    gamma_balanced, more = lti_optimal_gamma(balanced(P), h, gamma_start, relative_tolerance)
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


def _solve_and_verify(dp, problem: tuple, solver: str, stage: str, time_limit: float | None) -> tuple:
    """Solve a γ minimisation ``(problem, R̂, Ŝ, γ)`` of dp's LMIs: ``(report, γ, verified γ)``.

    The verified γ is the smallest γ the returned pair satisfies by eigenvalues
    (:func:`lpvgen.synthesis.lmi.verified_gamma`), ``inf`` if there is no pair or it fails.
    """
    from lpvgen.synthesis.lmi import run_solver, verified_gamma

    cvx_problem, R, S, gamma = problem
    report = run_solver(cvx_problem, solver, stage, time_limit)
    value = float(gamma.value) if gamma.value is not None else float("nan")
    checked = verified_gamma(dp, R.value, S.value, value) \
        if R.value is not None and S.value is not None and np.isfinite(value) else float("inf")
    return report, value, float(checked)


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
    """The synthesis LMIs (δ-form, gebal coordinates) minimised over γ with no bound on R̂, Ŝ.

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
        Strictness margin of the LMIs (lpvgen.synthesis.lmi's default).
    time_limit : float, optional
        Time limit of each solve (s).
    """
    import time

    from lpvgen.synthesis.infeasibility import synthesis_lmi_problem
    from lpvgen.synthesis.lmi import balancing_transform, delta_form, gamma_problem

    start = time.perf_counter()
    dp = delta_form(augmented)
    dp = dp.transformed(balancing_transform(dp))
    estimate = None
    for bound in (None, ESTIMATE_BOUND):
        for solver in solvers:
            problem = (synthesis_lmi_problem(dp, None, margin) if bound is None
                       else gamma_problem(dp, bound, margin))
            report, value, checked = _solve_and_verify(dp, problem, solver, "infimum estimate", time_limit)
            estimate = InfimumEstimate(solver, report.status, value, float(checked), bound,
                                       time.perf_counter() - start)
            log.info("LPV infimum estimate with %s (bound %s): γ = %.6g (%s, verified %.6g)", solver, bound,
                     value, report.status, checked)
            if np.isfinite(value):
                return estimate
    return estimate


@dataclass(frozen=True)
class LmiAnchor:
    """Three numbers about the LTI optimum γ*(h) of one frozen plant, each of a stated kind.

    Attributes
    ----------
    h, model : float, str
        The period (s) and the plant sampled there, as in :class:`LtiAnchor`.
    upper : float
        **Achieved (upper bound of γ*(h))**: the smallest γ the solver's pair ``(R̂, Ŝ)`` of the
        one-period synthesis LMIs satisfies, checked by eigenvalues
        (:func:`lpvgen.synthesis.lmi.verified_gamma`),
        so some LTI controller achieves every γ above it. ``inf`` if no solver's pair checks out.
    upper_solver : str
        The solver that gave ``upper`` (or the statuses of those that failed).
    dual : float
        **Estimate from below** (:func:`dual_estimate`): the dual objective at a checked point, a
        lower bound up to ``dual_deficit·(‖R̂‖ + ‖Ŝ‖)`` (not proved). ``nan`` if none.
    dual_deficit : float
        The rounded-away negative eigenvalue of the dual's W.
    dual_solver : str
        The solver of ``dual``.
    lower : float
        **Proved lower bound of γ*(h)** (:func:`frequency_lower_bound`): at each frequency of a grid,
        the smallest gain any controller can give (Parrott). Exact up to the rounding of the
        frequency responses; usually below γ*(h), since a causal controller cannot reach it at
        every frequency at once.
    seconds : float
        Wall time of all of it.
    """

    h: float
    model: str
    upper: float
    upper_solver: str
    dual: float
    dual_deficit: float
    dual_solver: str
    lower: float
    seconds: float

    def as_dict(self) -> dict:
        """A JSON-ready dict."""
        return {key: (float(value) if isinstance(value, float | np.floating) else value)
                for key, value in self.__dict__.items()}


#: Frequencies of the log-spaced part of the grids of :func:`frequency_grid` (θ = ωh in (0, π]).
GRID_POINTS = 2000


def frequency_grid(A: np.ndarray, points: int = GRID_POINTS) -> np.ndarray:
    """θ ∈ (0, π]: log-spaced from 1e-7π, plus the pole angles of A and points 1, 3, 10 half-widths away.

    A lightly damped pole ``z = ρe^{iφ}`` peaks within ``|θ − φ| ~ 1 − ρ``; the grid lands on it.
    """
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0)
    angles = np.abs(np.angle(poles))
    widths = np.maximum(np.abs(1.0 - np.abs(poles)), 1e-12)
    near = [angles + k * widths for k in (-10, -3, -1, 0, 1, 3, 10)]
    grid = np.concatenate([np.pi * np.logspace(-7, 0, points), *near])
    return np.unique(grid[(grid > 0) & (grid <= np.pi)])


def frequency_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                       thetas: np.ndarray) -> np.ndarray:
    """``C(e^{iθ}I − A)⁻¹B + D`` for each θ (shape (k, p, m)), in gebal-balanced coordinates."""
    if A.shape[0] == 0:
        return np.broadcast_to(D.astype(complex), (len(thetas), *D.shape)).copy()
    A, B, C = diagonally_balanced(A, B, C)
    z = np.exp(1j * thetas)
    resolvent = z[:, None, None] * np.eye(A.shape[0])[None] - A[None]
    return C[None] @ np.linalg.solve(resolvent, np.broadcast_to(B, (len(thetas), *B.shape))) + D[None]


def _refined_peak(gains_at, thetas: np.ndarray, refinements: int = 4) -> tuple[float, float]:
    """``(max gain, θ)`` of ``gains_at(θs)`` on a grid refined around its peaks.

    ``refinements`` rounds of a 41-point grid between the neighbours of the 8 largest values. Every
    value is one evaluation (no interpolation), so the result is a value the function takes.
    """
    gains = gains_at(thetas)
    for _ in range(refinements):
        order = np.argsort(gains)[-8:]
        extra = np.concatenate([np.linspace(thetas[max(i - 1, 0)], thetas[min(i + 1, len(thetas) - 1)], 41)
                                for i in order])
        thetas, gains = np.concatenate([thetas, extra]), np.concatenate([gains, gains_at(extra)])
        thetas, keep = np.unique(thetas, return_index=True)   # sorted, no repeats (a repeat has no width)
        gains = gains[keep]
    best = int(np.argmax(gains))
    return float(gains[best]), float(thetas[best])


def swept_hinf_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> tuple[float, float]:
    """The largest gain of a stable discrete system on a dense frequency grid: ``(gain, θ)``.

    Independent of lpvgen.linear.norms (no ab13dd): :func:`frequency_grid`, refined around the peaks. Every
    value is a gain the system attains, so it is a lower bound of the H∞ norm (``inf`` if A has an
    eigenvalue on or outside the unit circle).
    """
    if A.size and np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        return float("inf"), float("nan")
    return _refined_peak(lambda t: np.linalg.norm(frequency_response(A, B, C, D, t), 2, axis=(1, 2)),
                         frequency_grid(A))


#: A frequency or a side of the Parrott bound counts only if its estimated rounding error is below
#: this fraction of its value (skipping a frequency can only lower the bound).
PARROTT_ACCURACY = 1e-6


def frequency_lower_bound(P: GeneralizedPlant, points: int = GRID_POINTS) -> float:
    """A lower bound of γ* of the discrete LTI plant P: the frequency-wise Parrott bound.

    For any controller, ``T_zw = P11 + P12·Q·P21`` at each frequency (Q the controller's response
    through the loop), so ``σ̄(T_zw) >= max(σ̄(Π₁₂⊥P11), σ̄(P11Π₂₁⊥))``, Π₁₂⊥ the projection onto the
    complement of range P12 and Π₂₁⊥ onto ker P21; the largest value on :func:`frequency_grid`
    (refined around its peaks) bounds γ* from below, for controllers of any order, with no solver.

    Proved in exact arithmetic; in floating point only where the evaluation is accurate. Near a pole
    on the unit circle (an integrator: flex09 at θ = 1e-12, ‖P12‖ = 3.2e15 against σ_min 0.22) the
    projection's rounding error, ``ε‖P11‖‖P12‖/σ_min(P12)``, is larger than the value itself, and the
    computed "bound" was 1.26 where a frozen loop has norm 0.177. So a side counts only if that
    estimate, plus the resolvent's ``ε·cond(e^{iθ}I − A)·‖P11‖``, is below
    :data:`PARROTT_ACCURACY` of its value. ``points``: the log-spaced part of the grid (fewer points
    can only lower the bound; 500 and 2000 agree to 1e-15 on the pendulum, flex00 and flex02).
    """
    mw, pz = P.Bw.shape[1], P.Cz.shape[0]
    B, C = np.hstack([P.Bw, P.Bu]), np.vstack([P.Cz, P.Cy])
    D = np.block([[P.Dzw, P.Dzu], [P.Dyw, P.Dyu]])

    A_bal = diagonally_balanced(P.A, B, C)[0] if P.A.size else P.A

    def parrott(thetas: np.ndarray) -> np.ndarray:
        G = frequency_response(P.A, B, C, D, thetas)
        if P.A.size:
            eye = np.eye(P.A.shape[0])
            conditions = np.linalg.cond(np.exp(1j * thetas)[:, None, None] * eye[None] - A_bal[None])
        else:
            conditions = np.ones(len(thetas))
        return parrott_values(G[:, :pz, :mw], G[:, :pz, mw:], G[:, pz:, :mw], conditions)
    return _refined_peak(parrott, frequency_grid(P.A, points))[0]


def parrott_values(P11: np.ndarray, P12: np.ndarray, P21: np.ndarray, conditions: np.ndarray) -> np.ndarray:
    """:func:`_parrott_at` at every frequency of the stacks ``(k, ·, ·)``, in batched numpy calls.

    The same SVDs, projections and accuracy test as the one-frequency function (frequencies are grouped
    by the rank of P12 and of P21), ~5× faster on the pendulum.
    """
    eps = np.finfo(float).eps
    count, rows = P11.shape[0], P11.shape[1]
    norm11 = np.linalg.norm(P11, 2, axis=(1, 2)) if P11.size else np.zeros(count)
    best = np.zeros(count)
    for side, M in (("left", P12), ("right", np.conj(np.swapaxes(P21, 1, 2)))):
        U, s, _ = np.linalg.svd(M)
        ranks = (np.where(s[:, 0] > 0, np.sum(s > 1e-12 * s[:, :1], axis=1), 0) if s.shape[1]
                 else np.zeros(count, dtype=int))
        for rank in np.unique(ranks):
            at = np.nonzero(ranks == rank)[0]
            basis = U[at][:, :, rank:]
            projected = np.conj(np.swapaxes(basis, 1, 2)) @ P11[at] if side == "left" else P11[at] @ basis
            if not projected[0].size:
                continue
            value = np.linalg.norm(projected, 2, axis=(1, 2))
            ratio = s[at, 0] / s[at, rank - 1] if rank else np.ones(len(at))
            error = eps * norm11[at] * (ratio * max(rows, 1) + conditions[at])
            best[at] = np.where(error <= PARROTT_ACCURACY * value, np.maximum(best[at], value), best[at])
    return best


def _parrott_at(P11: np.ndarray, P12: np.ndarray, P21: np.ndarray, resolvent_condition: float = 1.0) -> float:
    """``max(σ̄(Π₁₂⊥P11), σ̄(P11Π₂₁⊥))`` at one frequency, over the sides whose rounding is small.

    0 where both projections are empty or no side passes the accuracy test of
    :func:`frequency_lower_bound`. The reference of :func:`parrott_values`, which the bound uses.
    """
    eps = np.finfo(float).eps
    norm11 = float(np.linalg.norm(P11, 2)) if P11.size else 0.0

    def complement(M: np.ndarray) -> tuple[np.ndarray, float]:   # basis of (range M)⊥, ‖M‖/σ_rank
        U, s, _ = np.linalg.svd(M)
        rank = int(np.sum(s > 1e-12 * s[0])) if s.size and s[0] > 0 else 0
        return U[:, rank:], (s[0] / s[rank - 1] if rank else 1.0)
    values = []
    for basis, ratio, side in ((*complement(P12), "left"), (*complement(P21.conj().T), "right")):
        M = basis.conj().T @ P11 if side == "left" else P11 @ basis
        if not M.size:
            continue
        value = float(np.linalg.norm(M, 2))
        error = eps * norm11 * (ratio * max(len(P11), 1) + resolvent_condition)
        if error <= PARROTT_ACCURACY * value:
            values.append(value)
    return max(values or [0.0])


def single_period_delta(P: GeneralizedPlant, h: float):
    """The LTI plant P sampled at h as a balanced one-vertex DeltaPlant (δ-scale h).

    Its synthesis LMIs (lpvgen.synthesis.lmi, (33)-(35) at the one vertex, no bound ρ) are the projected
    discrete H∞ LMIs of P: strictly feasible at γ exactly when some LTI controller achieves a closed
    loop norm below γ, so their infimum is γ*(h). The gebal similarity leaves it unchanged.
    """
    from lpvgen.synthesis.lmi import DeltaPlant, balancing_transform

    n = P.A.shape[0]
    dp = DeltaPlant(h_scale=float(h), transform=np.eye(n), A=((P.A - np.eye(n)) / h)[None],
                    B1=(P.Bw / h)[None], C1=P.Cz[None], D11=P.Dzw[None], B2=P.Bu / h, C2=P.Cy,
                    D12=P.Dzu, D21=P.Dyw)
    return dp.transformed(balancing_transform(dp))


def _affine_parts(dp) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Per LMI block k of ``projected_lmis``: ``F_k(R̂, Ŝ, γ) = F0 + γFγ + 𝓡(R̂) + 𝓢(Ŝ)``.

    Returns ``(F0, Fγ, TR, TS)``; ``TR[k]`` maps ``vec Z`` (column-major) to ``vec 𝓡*(Z)``, the adjoint
    of 𝓡 at the dual matrix Z: ``𝓡*(Z)_ij = ⟨Z, 𝓡(U_ij)⟩`` with ``U_ij = (e_i e_jᵀ + e_j e_iᵀ)/2``. All
    of it from evaluations of the verification's own LMI matrices (no second formula of the LMIs).
    """
    from lpvgen.synthesis.lyapunov import projected_lmis

    n = dp.n
    zero = np.zeros((n, n))
    F0 = projected_lmis(dp, zero, zero, 0.0)
    Fg = [F1 - F for F1, F in zip(projected_lmis(dp, zero, zero, 1.0), F0, strict=True)]
    TR = [np.zeros((n * n, F.size)) for F in F0]
    TS = [np.zeros((n * n, F.size)) for F in F0]
    for i in range(n):
        for j in range(i, n):
            U = np.zeros((n, n))
            U[i, j] = U[j, i] = 1.0 if i == j else 0.5
            for T, blocks in ((TR, projected_lmis(dp, U, zero, 0.0)), (TS, projected_lmis(dp, zero, U, 0.0))):
                for k, block in enumerate(blocks):
                    row = (block - F0[k]).ravel(order="F")
                    T[k][i + n * j] = T[k][j + n * i] = row
    return F0, Fg, TR, TS


def _dual_value(parts, Z: list[np.ndarray]) -> tuple[float, float]:
    """The dual objective at the dual point built from Z: ``(g, deficit)``; ``g = nan`` if Z is unusable.

    Z is symmetrised and clipped to the PSD cone and scaled so that the γ-coefficient of the Lagrangian
    vanishes (``Σ⟨Z_k, −Fγ_k⟩ = 1``). ``W11 = Σ𝓡*(Z_k)`` and ``W22 = Σ𝓢*(Z_k)`` are then forced by the
    R̂, Ŝ coefficients; their negative eigenvalues (``deficit``, the largest magnitude, 0 if none) are
    clipped, and the best ``W12`` gives ``g = Σ⟨Z_k, F0_k⟩ + 2‖W11₊^{1/2} W22₊^{1/2}‖_*``. Every
    (R̂, Ŝ, γ) satisfying the LMIs (no margin) has ``γ >= g − deficit·(‖R̂‖₂ + ‖Ŝ‖₂)``.
    """
    F0, Fg, TR, TS = parts
    clipped = []
    for Zk in Z:
        w, V = np.linalg.eigh((Zk + Zk.T) / 2)
        clipped.append((V * np.maximum(w, 0.0)) @ V.T)
    scale = sum(float(np.sum(Zk * -G)) for Zk, G in zip(clipped, Fg, strict=True))
    if not scale > 0:
        return float("nan"), float("nan")
    clipped = [Zk / scale for Zk in clipped]
    n = int(round(np.sqrt(TR[0].shape[0])))
    roots, deficit = [], 0.0
    for maps in (TR, TS):
        W = sum(T @ Zk.ravel(order="F") for T, Zk in zip(maps, clipped, strict=True))
        W = W.reshape((n, n), order="F")
        w, V = np.linalg.eigh((W + W.T) / 2)
        deficit = max(deficit, -float(w[0]))
        roots.append((V * np.sqrt(np.maximum(w, 0.0))) @ V.T)
    nuclear = float(np.sum(np.linalg.svd(roots[0] @ roots[1], compute_uv=False)))
    return sum(float(np.sum(Zk * F)) for Zk, F in zip(clipped, F0, strict=True)) + 2.0 * nuclear, deficit


#: A dual point whose W deficit is below this is not improved on by the next solver.
DUAL_DEFICIT_ENOUGH = 1e-10


def dual_estimate(dp, solvers: tuple[str, ...] = ("CVXOPT", "CLARABEL"),
                  time_limit: float | None = None) -> tuple[float, float, str]:
    """The Lagrange dual of the synthesis LMIs of dp (no ρ bound, no margin), evaluated at a checked point.

    The dual of ``min γ s.t. F_k(R̂, Ŝ, γ) ⪯ 0, [[R̂, I], [I, Ŝ]] ⪰ 0`` is solved by each solver and its
    point evaluated in numpy (:func:`_dual_value`), until one has a deficit below
    :data:`DUAL_DEFICIT_ENOUGH`. Returns ``(g, deficit, solver)`` of the point with the smallest deficit
    (``nan`` if none). **Not a proved bound**: at the LTI optimum R̂ or Ŝ grows
    without bound along a direction where W is singular, and the rounding of that zero eigenvalue
    (``deficit``, ~1e-11) is multiplied by ‖Ŝ‖ (unst02: g lies 5e-7 relative *above* sb10dd's checked
    closed loop, with ‖Ŝ‖ = 1.4e4 at margin 1e-8). A margin ``W ⪰ μI`` makes the dual infeasible (the
    LMIs have a recession direction). So g is an estimate of γ*(h) from below, good to about
    deficit·‖Ŝ‖.
    """
    import cvxpy as cp

    from lpvgen.synthesis.lmi import run_solver

    parts = _affine_parts(dp)
    F0, Fg, TR, TS = parts
    n = dp.n
    best = (float("nan"), float("nan"), "")
    for solver in solvers:
        Z = [cp.Variable(F.shape, PSD=True) for F in F0]
        W11, W22 = (cp.reshape(sum(T @ cp.vec(Zk, order="F") for T, Zk in zip(maps, Z, strict=True)), (n, n),
                               order="F") for maps in (TR, TS))
        W12 = cp.Variable((n, n))
        W = cp.bmat([[W11, W12], [W12.T, W22]])
        constraints = [(W + W.T) / 2 >> 0,
                       sum(cp.sum(cp.multiply(Zk, -G)) for Zk, G in zip(Z, Fg, strict=True)) == 1]
        objective = cp.Maximize(sum(cp.sum(cp.multiply(Zk, F)) for Zk, F in zip(Z, F0, strict=True))
                                - 2 * cp.trace(W12))
        report = run_solver(cp.Problem(objective, constraints), solver, "LTI dual estimate", time_limit)
        if any(Zk.value is None for Zk in Z):
            log.info("LTI dual estimate with %s: %s, no point", solver, report.status)
            continue
        value, deficit = _dual_value(parts, [Zk.value for Zk in Z])
        log.info("LTI dual estimate with %s: %s, value %.9g, W deficit %.2g", solver, report.status, value,
                 deficit)
        if np.isfinite(value) and not deficit >= best[1]:
            best = (value, deficit, solver)
        if deficit < DUAL_DEFICIT_ENOUGH:
            break
    return best


#: CVXOPT also minimises the one-period LMIs up to this order (dp.n), and the smaller verified γ counts.
#: CVXOPT is the sharper (unst02: 2e-6 above sb10dd's optimum, CLARABEL 8e-5) but slow and failing on
#: large orders (flex09, n = 23: failed after 66 s per period; units07, n = 15: after 20 s), where
#: CLARABEL verifies in 3 s.
CVXOPT_MAX_ORDER = 12


def lmi_upper_bound(dp, margin: float = 1e-8, time_limit: float | None = None,
                    solvers: tuple[str, ...] = ("CLARABEL", "CVXOPT")) -> tuple[float, str]:
    """The smallest γ verified for the pair of the γ minimisation of dp's LMIs (no ρ bound).

    CLARABEL, and CVXOPT as well up to :data:`CVXOPT_MAX_ORDER` (or when CLARABEL's pair fails the
    eigenvalue check); the smaller verified γ counts. Returns ``(γ, solver)``; ``(inf, statuses)``
    if no pair checks out. ``solvers`` restricts the list (in that order).
    """
    from lpvgen.synthesis.infeasibility import synthesis_lmi_problem

    statuses, best = [], (float("inf"), "")
    for solver in solvers:
        if solver == "CVXOPT" and np.isfinite(best[0]) and dp.n > CVXOPT_MAX_ORDER:
            break
        report, value, checked = _solve_and_verify(dp, synthesis_lmi_problem(dp, None, margin), solver,
                                                   "LTI LMI anchor", time_limit)
        log.info("LTI LMI anchor with %s: γ = %.9g (%s), verified %.9g", solver, value, report.status,
                 checked)
        if checked < best[0]:
            best = (float(checked), solver)
        statuses.append(f"{solver}: {report.status}")
    return best if np.isfinite(best[0]) else (float("inf"), "; ".join(statuses))


def lmi_anchor(P: GeneralizedPlant, h: float, model: str, time_limit: float | None = None) -> LmiAnchor:
    """The three numbers of :class:`LmiAnchor` for P sampled at the one period h."""
    import time

    start = time.perf_counter()
    dp = single_period_delta(P, h)
    upper, upper_solver = lmi_upper_bound(dp, time_limit=time_limit)
    dual, deficit, dual_solver = dual_estimate(dp, time_limit=time_limit)
    lower = frequency_lower_bound(P)
    return LmiAnchor(float(h), model, upper, upper_solver, dual, deficit, dual_solver, lower,
                     time.perf_counter() - start)


def lmi_anchors(augmented: AugmentedPlant, time_limit: float | None = None) -> tuple[LmiAnchor, ...]:
    """:func:`lmi_anchor` at the periods of :func:`gamma_bracket` (h_min exact; h_max exact and Taylor)."""
    polytope = augmented.polytope
    h_min, h_max = polytope.h_min, polytope.h_max
    anchors = [lmi_anchor(augmented.exact_at_period(h_min), h_min, "exact", time_limit)]
    if h_max > h_min:
        anchors.append(lmi_anchor(augmented.exact_at_period(h_max), h_max, "exact", time_limit))
        anchors.append(lmi_anchor(augmented.taylor_at_period(h_max), h_max, "taylor", time_limit))
    return tuple(anchors)
