"""A common invariant ellipsoid of a polytopic system driven by inputs in a box (the peak bound).

For ``x⁺ = A(α) x + B(α) v`` with ``|v_j| <= 1`` (inputs already normalised by their ranges) and
``α`` anywhere in the simplex at every step, write ``F = A − I`` (exact in floating point). A
matrix ``Q ≻ 0``, a slack ``τ ∈ (0, 1)`` and per-channel multipliers ``μ_j >= 0`` with
``Σ_j μ_j <= τ`` and, at every vertex ``i``,

``L_i = [[F_iQ + QF_iᵀ + τQ, B_i, QF_iᵀ], [B_iᵀ, −diag(μ), B_iᵀ], [F_iQ, B_i, −Q]] ⪯ 0``

make ``ℰ = {x : xᵀQ⁻¹x <= 1}`` invariant. With ``x = Qz`` and a Schur complement on the last
block, ``L_i ⪯ 0`` says ``x⁺ᵀQ⁻¹x⁺ <= (1 − τ)xᵀQ⁻¹x + vᵀdiag(μ)v`` for every ``x, v`` (expand
``x⁺ = x + Fx + Bv``), so ``x ∈ ℰ`` and ``|v_j| <= 1`` give ``x⁺ᵀQ⁻¹x⁺ <= 1 − τ + Σμ <= 1``: the
S-procedure with one multiplier per input channel. ``L`` is affine in ``(F, B)`` for fixed
``(Q, μ, τ)``, so the vertex LMIs give it on the whole hull, hence under arbitrary switching of α;
``x(0) = 0 ∈ ℰ``. Then ``|x_j| <= √Q_jj`` and, for any row ``c``, ``|c x| <= √(cQcᵀ)``.

This "δ form" (in ``F = A − I``, not ``A``) matters: the controllers have poles within 1e-5 of 1,
and ``λQ − AQAᵀ`` would lose those five digits to cancellation. For fixed τ it is an LMI in
``(Q, μ)``; τ by a scan and a golden-section search on ``log τ``. The SDP is solved with cvxpy +
Clarabel in one function, :func:`_solve_fixed_slack`, on states scaled by exact powers of two,
then solved again with each vertex LMI Jacobi-scaled at the first solution (the LMI mixes time
scales 1e-5 to 1: without it the solver's residual is larger than the slack of the slow modes).
Nothing the solver returns is trusted: :func:`check_ellipsoid` recomputes every ``−L_i``,
Jacobi-scales it and requires its smallest eigenvalue to exceed :data:`CHECK_MARGIN`, and
``Σμ <= τ(1 − 1e-12)``.
"""

import logging
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

log = logging.getLogger(__name__)

#: Smallest eigenvalue of each Jacobi-scaled vertex LMI ``−L_i`` (diagonal 1) the check accepts: covers
#: the rounding of the products and of the eigenvalue solver (~1e-14) with a wide margin.
CHECK_MARGIN = 1e-10
#: Margin asked of the solver on the Jacobi-scaled LMIs of the second solve.
SOLVE_MARGIN = 1e-7
#: The solver's budget is ``Σμ <= τ(1 − SOLVE_BUDGET)``; the check requires ``Σμ <= τ(1 − BUDGET_SLACK)``.
SOLVE_BUDGET = 1e-6
BUDGET_SLACK = 1e-12
#: Relative outward rounding of every reported bound (sqrt and products are rounded to nearest).
OUTWARD = 1e-9


@dataclass(frozen=True)
class Ellipsoid:
    """A checked invariant ellipsoid ``{x : xᵀQ⁻¹x <= 1}`` of a polytopic system with boxed inputs.

    Attributes
    ----------
    shape : ndarray
        ``Q`` (n × n, in the system's own coordinates).
    slack : float
        τ of the S-procedure (``x⁺ᵀQ⁻¹x⁺ <= (1 − τ)xᵀQ⁻¹x + vᵀdiag(μ)v``).
    multipliers : ndarray
        μ, one per (normalised) input channel, ``Σμ <= τ``.
    margin : float
        Smallest eigenvalue of the Jacobi-scaled ``−L_i`` at the returned ``Q`` (>= CHECK_MARGIN).
    """

    shape: np.ndarray
    slack: float
    multipliers: np.ndarray
    margin: float

    def support(self, rows: np.ndarray) -> np.ndarray:
        """``max_{x ∈ ℰ} |r x| = √(rQrᵀ)`` for each row r of ``rows``, rounded outwards.

        ``rQrᵀ`` may cancel: the rounding of the sum, at most ``n·eps·|r||Q||r|ᵀ``, is added (4×).
        """
        rows = np.atleast_2d(rows)
        if rows.shape[1] == 0:
            return np.zeros(rows.shape[0])
        quad = np.einsum("ij,jk,ik->i", rows, self.shape, rows)
        size = np.einsum("ij,jk,ik->i", np.abs(rows), np.abs(self.shape), np.abs(rows))
        quad = np.maximum(quad, 0.0) + 4.0 * rows.shape[1] * np.finfo(float).eps * size
        return np.sqrt(quad) * (1.0 + OUTWARD)

    def scaled(self, scale: np.ndarray) -> "Ellipsoid":
        """The same ellipsoid for ``x = diag(scale)·x̂`` (``Q = SQ̂S``)."""
        return Ellipsoid(self.shape * scale[:, None] * scale[None, :], self.slack, self.multipliers,
                         self.margin)


def spectral_radius(A: np.ndarray) -> float:
    """Largest modulus of the eigenvalues of ``A`` (0 for an empty matrix)."""
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def power_of_two_scale(magnitudes: np.ndarray) -> np.ndarray:
    """Exact powers of two near ``magnitudes`` (a zero or tiny entry gets the largest's scale / 1e12)."""
    magnitudes = np.asarray(magnitudes, dtype=float)
    top = float(np.max(magnitudes)) if magnitudes.size else 1.0
    floor = top * 1e-12 if top > 0 else 1.0
    return np.exp2(np.round(np.log2(np.maximum(magnitudes, floor))))


def vertex_lmi(Q: np.ndarray, slack: float, multipliers: np.ndarray, F: np.ndarray,
               B: np.ndarray) -> np.ndarray:
    """``−L = −[[FQ + QFᵀ + τQ, B, QFᵀ], [Bᵀ, −diag(μ), Bᵀ], [FQ, B, −Q]]`` at one vertex (symmetric)."""
    FQ = F @ Q
    L = np.block([[FQ + FQ.T + slack * Q, B, FQ.T],
                  [B.T, -np.diag(multipliers), B.T],
                  [FQ, B, -Q]])
    return -(L + L.T) / 2


def jacobi_min_eigenvalue(M: np.ndarray) -> float:
    """Smallest eigenvalue of ``DMD``, ``D = diag(M)^{-1/2}`` (−inf if a diagonal entry is < 0).

    A zero diagonal entry of a PSD matrix forces its row to zero: that is checked, then the row
    dropped.
    """
    d = np.diag(M).copy()
    keep = d != 0.0
    if np.any(~keep) and np.any(M[~keep] != 0.0):
        return -math.inf
    M = M[np.ix_(keep, keep)]
    d = d[keep]
    if np.any(d < 0):
        return -math.inf
    if not d.size:
        return math.inf
    s = 1.0 / np.sqrt(d)
    return float(np.linalg.eigvalsh(M * s[:, None] * s[None, :])[0])


def check_ellipsoid(Q: np.ndarray, slack: float, multipliers: np.ndarray,
                    F_list: Sequence[np.ndarray], B_list: Sequence[np.ndarray]) -> float:
    """The margin of the invariance proof, or −inf if it does not hold.

    Returns the smallest Jacobi-scaled eigenvalue of the ``−L_i`` if every one exceeds
    :data:`CHECK_MARGIN`, ``Q ≻ 0``, ``μ >= 0``, ``0 < τ < 1`` and ``Σμ <= τ(1 − BUDGET_SLACK)``.
    """
    if not (0.0 < slack < 1.0) or np.any(multipliers < 0):
        return -math.inf
    if float(np.sum(multipliers)) > slack * (1.0 - BUDGET_SLACK):
        return -math.inf
    if jacobi_min_eigenvalue(Q) <= CHECK_MARGIN:
        return -math.inf
    margin = min(jacobi_min_eigenvalue(vertex_lmi(Q, slack, multipliers, F, B))
                 for F, B in zip(F_list, B_list, strict=True))
    return margin if margin > CHECK_MARGIN else -math.inf


Solution = tuple[float, np.ndarray | None, np.ndarray | None]


def _solve_fixed_slack(F_list: Sequence[np.ndarray], B_list: Sequence[np.ndarray],
                       solver: str = "CLARABEL") -> Callable[..., Solution]:
    """The SDP at fixed τ: ``min Σ_j w_j Q_jj``, ``D_i(−L_i)D_i ⪰ margin·I``, ``Σμ <= τ(1 − SOLVE_BUDGET)``.

    Returns ``solve(τ, w, precondition=None)`` giving ``(objective, Q, μ)`` (``(inf, None, None)``
    when the solver fails). Without ``precondition`` (the search) the problem is compiled once
    with τ and w as cvxpy parameters and ``margin = 0``; with one diagonal ``D_i`` per vertex it
    is built for that call, with ``margin = SOLVE_MARGIN``. This is the only SDP of the package:
    a direct Clarabel path can replace this function alone.
    """
    import cvxpy as cp

    n, m = B_list[0].shape
    options = {"max_threads": 1} if solver == "CLARABEL" else {}

    def build(tau, w, precondition):
        # μ = τν: the budget Σν <= 1 is well scaled (Σμ <= τ with τ ~ 1e-6 is below the solver's tolerance)
        Q = cp.Variable((n, n), symmetric=True)
        nu = cp.Variable(m, nonneg=True)
        constraints = [cp.sum(nu) <= 1.0 - SOLVE_BUDGET]
        for i, (F, B) in enumerate(zip(F_list, B_list, strict=True)):
            L = cp.bmat([[F @ Q + Q @ F.T + tau * Q, B, Q @ F.T],
                         [B.T, -cp.diag(tau * nu), B.T],
                         [F @ Q, B, -Q]])
            L = -(L + L.T) / 2
            if precondition is None:
                constraints.append(L >> 0)
            else:
                d = precondition[i]
                constraints.append(cp.multiply(np.outer(d, d), L) >> SOLVE_MARGIN * np.eye(2 * n + m))
        return cp.Problem(cp.Minimize(w @ cp.diag(Q)), constraints), Q, nu, tau

    tau_parameter = cp.Parameter(nonneg=True)
    w_parameter = cp.Parameter(n, nonneg=True)
    search = build(tau_parameter, w_parameter, None)

    def run(problem, Q, nu, tau) -> Solution:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                problem.solve(solver=solver, **options)
        except cp.SolverError as error:
            log.debug("invariant ellipsoid SDP: %s", error)
            return math.inf, None, None
        if problem.status not in ("optimal", "optimal_inaccurate") or Q.value is None:
            return math.inf, None, None
        tau_value = float(tau.value if isinstance(tau, cp.Parameter) else tau)
        return float(problem.value), np.array(Q.value), tau_value * np.maximum(np.array(nu.value), 0.0)

    def solve(tau: float, weights: np.ndarray, precondition: Sequence[np.ndarray] | None = None) -> Solution:
        if precondition is None:
            tau_parameter.value, w_parameter.value = tau, weights
            return run(*search)
        return run(*build(tau, weights, precondition))

    return solve


def _jacobi_diagonals(Q: np.ndarray, slack: float, multipliers: np.ndarray, F_list: Sequence[np.ndarray],
                      B_list: Sequence[np.ndarray]) -> list[np.ndarray]:
    """``diag(−L_i)^{-1/2}`` at a first solution: the preconditioner of the second solve."""
    result = []
    for F, B in zip(F_list, B_list, strict=True):
        d = np.abs(np.diag(vertex_lmi(Q, slack, multipliers, F, B)))
        result.append(1.0 / np.sqrt(np.maximum(d, 1e-300 + 1e-12 * d.max())))
    return result


def _checked(solve: Callable[..., Solution], slack: float, weights: np.ndarray, first: Solution,
             F_list: Sequence[np.ndarray], B_list: Sequence[np.ndarray]) -> "Ellipsoid | None":
    """The second, preconditioned solve from ``first``, checked (None if it fails or does not check)."""
    _, Q0, mu0 = first
    if Q0 is None:
        return None
    _, Q, mu = solve(slack, weights, _jacobi_diagonals(Q0, slack, mu0, F_list, B_list))
    if Q is None:
        return None
    margin = check_ellipsoid(Q, slack, mu, F_list, B_list)
    return Ellipsoid(Q, slack, mu, margin) if math.isfinite(margin) else None


#: Points of the first scan over log τ, and golden-section steps after it.
SCAN_POINTS = 6
GOLDEN_STEPS = 6
#: Smallest τ tried, relative to the largest one allowed by the spectral radii (1 − ρ²).
MIN_SLACK = 1e-6


def invariant_ellipsoid(A_list: Sequence[np.ndarray], B_list: Sequence[np.ndarray],
                        weights: np.ndarray | None = None, solver: str = "CLARABEL"
                        ) -> tuple["Ellipsoid | None", Callable[..., Solution] | None]:
    """The checked common invariant ellipsoid minimising ``Σ_j w_j Q_jj``.

    Parameters
    ----------
    A_list, B_list : sequence of ndarray
        Vertex matrices of ``x⁺ = A(α)x + B(α)v`` with the inputs normalised to ``|v_j| <= 1``
        (scale the states so that the bounds are of order one: the SDP is solved as given).
    weights : ndarray, optional
        Objective weights w (default ones).
    solver : str
        cvxpy solver.

    Returns
    -------
    ellipsoid : Ellipsoid or None
        The best checked ellipsoid over the τ search; None when a vertex is not strictly stable or
        no τ gives a checked solution.
    solve : callable or None
        The SDP (for :func:`refine_per_coordinate`).
    """
    n = A_list[0].shape[0]
    weights = np.ones(n) if weights is None else np.asarray(weights, dtype=float)
    rho = max(spectral_radius(A) for A in A_list)
    if rho >= 1.0:
        return None, None
    F_list = [A - np.eye(n) for A in A_list]
    gap = 1.0 - rho**2                         # 1 − τ > ρ² is necessary
    lo, hi = math.log(gap * MIN_SLACK), math.log(gap)
    solve = _solve_fixed_slack(F_list, B_list, solver)
    cache: dict[float, Solution] = {}

    def value(log_tau: float) -> float:
        if log_tau not in cache:
            cache[log_tau] = solve(math.exp(log_tau), weights)
        return cache[log_tau][0]

    # the scan stays strictly inside (lo, hi): τ = 1 − ρ² itself is never feasible
    grid = np.linspace(lo, hi, SCAN_POINTS + 1)[:-1] + (hi - lo) / (2 * SCAN_POINTS)
    values = [value(float(g)) for g in grid]
    best = int(np.argmin(values))
    if not math.isfinite(values[best]):
        return None, solve
    step = grid[1] - grid[0]
    a, b = grid[best] - step, min(grid[best] + step, hi)
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    for _ in range(GOLDEN_STEPS):
        if value(c) <= value(d):
            b, d = d, c
            c = b - ratio * (b - a)
        else:
            a, c = c, d
            d = a + ratio * (b - a)
    # the best search points, each solved again preconditioned and checked, until one checks
    for log_tau, first in sorted(cache.items(), key=lambda item: item[1][0]):
        if not math.isfinite(first[0]):
            break
        ellipsoid = _checked(solve, math.exp(log_tau), weights, first, F_list, B_list)
        if ellipsoid is not None:
            log.debug("invariant ellipsoid: τ = %.6g, margin %.3g (%d solves)", ellipsoid.slack,
                      ellipsoid.margin, len(cache))
            return ellipsoid, solve
    return None, solve


def refine_per_coordinate(ellipsoid: Ellipsoid, A_list: Sequence[np.ndarray], B_list: Sequence[np.ndarray],
                          solve: Callable[..., Solution]) -> np.ndarray:
    """Per coordinate j, the smallest checked ``√Q_jj`` at the ellipsoid's τ (two SDPs each).

    Each coordinate may use its own ellipsoid (every checked one is invariant); the bound of
    ``ellipsoid`` itself is kept where a refinement does not improve or does not check.
    """
    n = A_list[0].shape[0]
    F_list = [A - np.eye(n) for A in A_list]
    best = ellipsoid.support(np.eye(n))
    for j in range(n):
        weights = np.full(n, 1e-6)
        weights[j] = 1.0
        refined = _checked(solve, ellipsoid.slack, weights, solve(ellipsoid.slack, weights), F_list, B_list)
        if refined is not None:
            best[j] = min(best[j], float(refined.support(np.eye(n)[j])[0]))
    return best
