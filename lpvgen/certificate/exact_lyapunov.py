"""A fresh common Lyapunov matrix for the exact sampled loop: a small SDP on a grid of periods.

The synthesis's P̂ is optimal for the Taylor polytope, and its bounded-real LMI is nearly singular
(the tracking problem is singular, docs/numerics.md §4): on the exact plant it can need a much larger γ, or
none. With the controller fixed, the closed-loop BRL is an LMI in ``(X, γ)``; in the congruent
coordinates ``ξ = Π₁⁻¹x`` of :class:`~lpvgen.certificate.brl.CongruentBrl` (where the synthesis's matrix is
the
well-conditioned 𝒫) it reads, at each grid period,
``[[ÃᵀX + XÃ + hÃᵀXÃ, (I + hÃ)ᵀXB̃, C̃ᵀ], [·, hB̃ᵀXB̃ − γI, Dᵀ], [C̃, D, −γI]] ≺ 0``
with ``Ã = Π₁⁻¹ÂΠ₁``, ``B̃ = Π₁⁻¹B̂``, ``C̃ = CΠ₁`` (the Schur-free δ form, smaller: the interior-point
cost grows with the cone size). Maximising the margin at a target γ gives an X whose LMI has room
between the grid points.
Nothing the solver returns is trusted: :func:`~lpvgen.certificate.exact_certificate.prove_exact` proves X on
the continuum in numpy.
"""

import logging
import warnings
from dataclasses import dataclass

import numpy as np

from lpvgen.certificate.brl import CongruentBrl, closed_loop
from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.controller import VertexMatrices

log = logging.getLogger(__name__)

#: When the target γ leaves no margin: the margin solve is at (1 + b)·γ_min, b the first of these
#: that leaves a margin.
BACKOFFS = (1e-3, 1e-2, 3e-2)
#: A margin (on the Jacobi-scaled LMI) below this counts as none.
MIN_MARGIN = 1e-7
#: Bounds ``1e-6 I ⪯ X ⪯ BOUND·I`` (𝒫 of the synthesis has eigenvalues in (0, 2)).
BOUND = 1e4
#: The tighter upper bound of a second try, times the synthesis's largest eigenvalue of 𝒫: an X
#: with eigenvalues to 1e3 can hold on the SDP's grid with a margin the proof's own scaling and
#: rounding allowance do not see (mimo06 of the plant library: X up to 1800, proved nothing;
#: with X ⪯ 10 I it proves γ 1.3354 against the synthesis P̂'s 1.4140).
RETRY_BOUND = 5.0


@dataclass(frozen=True)
class FreshLyapunov:
    """What the fresh-Lyapunov SDP found.

    Attributes
    ----------
    coordinates : CongruentBrl or None
        The coordinates with ``𝒫 = X`` (None: the solver failed).
    gamma : float
        The γ of the last margin solve (a hint; it is proved elsewhere); ``nan`` when none.
    method : str
        ``"congruence"`` (CVXOPT with the structured normal equations, :mod:`lpvgen.solvers.congruence_sdp`),
        ``"clarabel"`` (lpvgen's conic data, :mod:`lpvgen.solvers.conic`: solved by
        :mod:`lpvgen.solvers.dense_sdp`,
        by Clarabel where that finds no solution; ``solvers`` says which) or ``"cvxpy"``.
    solver_seconds : float
        The sum of the solve times of all its solves (s), as each solver reports them (CVXOPT
        reports none: the wall time of its solve).
    iterations : tuple of int
        Interior-point iterations of each solve.
    solvers : tuple of str
        The solver of each solve on the ``"clarabel"`` path (``"DENSE-IPM"`` or ``"CLARABEL"``);
        empty on the others.
    """

    coordinates: CongruentBrl | None
    gamma: float
    method: str
    solver_seconds: float
    iterations: tuple[int, ...]
    solvers: tuple[str, ...] = ()


#: Above this many unknowns of X the fresh SDP is solved by CVXOPT on the structured normal
#: equations, below by Clarabel (docs/benchmarks.md). Random n = 8 (210 unknowns): 0.47 s of
#: CPU against 3.4 s; the pendulum (78) keeps Clarabel, whose X gives the README's γ_certified (the
#: two cost the same there within noise). No measured configuration lies between 78 and 210.
CONGRUENCE_ABOVE = 100


def fresh_method(order: int) -> str:
    """The solver path of the fresh SDP for a closed loop of this order (Clarabel's solver name given)."""
    return "congruence" if order * (order + 1) // 2 > CONGRUENCE_ABOVE else "clarabel"


def fresh_lyapunov(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
                   periods: np.ndarray, scale: np.ndarray, gamma_target: float,
                   solver: str = "CLARABEL", method: str | None = None,
                   bound: float = BOUND) -> FreshLyapunov:
    """The common X of the exact loop at ``periods`` (s).

    Parameters
    ----------
    augmented : AugmentedPlant
        The augmented plant (its continuous part gives the exact ZOH).
    raw : tuple of VertexMatrices
        The synthesis controllers, blended by α(h).
    brl : CongruentBrl
        The synthesis's coordinates (Π₁, the δ scale and the state similarity).
    periods : ndarray
        Grid of h for the LMIs.
    scale : ndarray
        The fixed diagonal scaling of the BRL matrix (Jacobi, from the exact-plant proof).
    gamma_target : float
        The γ to reach: the widest margin at it is sought first (one solve); only if it has none,
        the smallest γ, then the widest margin at ``(1 + b)`` times it for b in ``BACKOFFS``.
    solver : str
        The design's solver: for Clarabel the path is :func:`fresh_method`'s choice by size; any
        other solver is called through cvxpy.
    method : str, optional
        Force ``"congruence"``, ``"clarabel"`` or ``"cvxpy"`` (benchmarks and tests).
    bound : float
        The upper bound ``X ⪯ bound·I``.

    Returns
    -------
    FreshLyapunov
    """
    loops = []
    for period in periods:
        alpha = augmented.polytope.coordinates(float(period))
        K = VertexMatrices(*(sum(a * getattr(v, k) for a, v in zip(alpha, raw, strict=True)) for k in "ABCD"))
        loops.append(closed_loop(augmented.exact_at_period(float(period)), K))
    return fresh_lyapunov_of_loops(loops, brl, scale, gamma_target, solver, method, bound)


def fresh_lyapunov_of_loops(loops: list[tuple[np.ndarray, ...]], brl: CongruentBrl, scale: np.ndarray,
                            gamma_target: float, solver: str = "CLARABEL", method: str | None = None,
                            bound: float = BOUND) -> FreshLyapunov:
    """The common X of the given closed loops ``(A, B, C, D)`` (the SDP of :func:`fresh_lyapunov`).

    Parameters
    ----------
    loops : list of tuple of ndarray
        Closed loops in the coordinates of P' (:func:`lpvgen.certificate.brl.closed_loop`), one LMI each.
    brl, scale, gamma_target, solver, method, bound
        As for :func:`fresh_lyapunov`.

    Returns
    -------
    FreshLyapunov
    """
    Pi1 = brl.Pi1
    Pi1_inv = np.linalg.inv(Pi1)
    h = brl.h_scale
    data = []
    for A, B, C, D in loops:
        A_delta = (brl.S_in @ A @ brl.S_out - np.eye(brl.S_in.shape[0])) / h
        data.append((Pi1_inv @ A_delta @ Pi1, Pi1_inv @ brl.S_in @ B / h, C @ brl.S_out @ Pi1, D))
    n2, m, p = data[0][0].shape[0], data[0][1].shape[1], data[0][2].shape[0]
    scale = scale[:n2 + m + p]
    mask = np.diag(np.concatenate([np.zeros(n2), np.ones(m + p)]) * scale**2)
    if method is None:
        method = fresh_method(n2) if solver == "CLARABEL" else "cvxpy"
    times: list[float] = []
    iterations: list[int] = []
    solvers: list[str] = []
    if method == "congruence":
        solve = _congruence_solver(data, h, scale, mask, bound, times, iterations)
    else:
        lmis, basis = _stacked_lmis(data, h, scale)
        if method == "clarabel":
            solve = _conic_solver(lmis, basis, mask, bound, times, iterations, solvers)
        else:
            solve = _cvxpy_solver(lmis, basis, mask, bound, solver, times, iterations)

    def failed() -> FreshLyapunov:
        return FreshLyapunov(None, float("nan"), method, float(sum(times)), tuple(iterations),
                             tuple(solvers))

    # the widest margin at the target γ; if there is none, the smallest γ and then the margin
    found = solve("margin", gamma_target)
    if found is None or found[2] <= MIN_MARGIN:
        found = solve("gamma", None)
        if found is None:
            return failed()
        gamma_min = found[1]
        for backoff in BACKOFFS:
            found = solve("margin", (1 + backoff) * gamma_min)
            if found is None:
                return failed()
            if found[2] > MIN_MARGIN:
                break
    X_value, gamma_value, margin_value = found
    log.info("fresh Lyapunov SDP (%s%s): margin %.3g at γ = %.9g on %d loops, %.3f s", method,
             "" if not solvers else ", " + "/".join(solvers), margin_value, gamma_value, len(loops),
             sum(times))
    return FreshLyapunov(brl.with_lyapunov(X_value), gamma_value, method, float(sum(times)),
                         tuple(iterations), tuple(solvers))


def _stacked_lmis(data: list[tuple[np.ndarray, ...]], h: float, scale: np.ndarray
                  ) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """Per period ``(F_j0, F_jk − F_j0 stacked over k)``, and the basis of X (one matrix per entry)."""
    n2 = data[0][0].shape[0]
    rows, cols = np.triu_indices(n2)
    # F_j(X, γ) = F_j0 + Σ_k x_k F_jk − γE, with X = Σ_k x_k (e_a e_bᵀ + e_b e_aᵀ)/(1 + δ_ab)
    basis = np.zeros((len(rows), n2, n2))
    basis[np.arange(len(rows)), rows, cols] = 1.0
    basis[np.arange(len(rows)), cols, rows] = 1.0
    outer = scale[:, None] * scale[None, :]
    lmis = []
    for At, Bt, Ct, Dd in data:
        constant = delta_brl(np.zeros((n2, n2)), At, Bt, Ct, Dd, h) * outer
        linear = np.array([delta_brl(E, At, Bt, Ct, Dd, h) for E in basis]) * outer[None]
        lmis.append((constant, linear - constant[None]))
    return lmis, basis


def congruence_factors(At: np.ndarray, Bt: np.ndarray, size: int, h: float, scale: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The X part of the scaled δ-BRL as ``Σ_a w_a L_aᵀ X L_a`` (a :mod:`~lpvgen.solvers.congruence_sdp` LMI).

    With ``P = [I, 0, 0]`` and ``Q = [Ã, B̃, 0]`` (n × size), the X part is
    ``PᵀXQ + QᵀXP + hQᵀXQ = [P; Q]ᵀ (M ⊗ X) [P; Q]``, ``M = [[0, 1], [1, h]] = UΛUᵀ``: two terms
    ``L_a = (U_0a P + U_1a Q)·D``, ``w_a = Λ_a`` (D the diagonal scaling).
    """
    n2 = At.shape[0]
    P = np.zeros((n2, size))
    P[:, :n2] = np.eye(n2)
    Q = np.zeros((n2, size))
    Q[:, :n2], Q[:, n2:n2 + Bt.shape[1]] = At, Bt
    weights, U = np.linalg.eigh(np.array([[0.0, 1.0], [1.0, h]]))
    factors = np.array([(U[0, a] * P + U[1, a] * Q) * scale[None, :] for a in range(2)])
    return factors, weights


def _congruence_solver(data: list[tuple[np.ndarray, ...]], h: float, scale: np.ndarray, mask: np.ndarray,
                       bound: float, times: list[float], iterations: list[int]):
    """The SDP solved by CVXOPT on structured normal equations (:mod:`~lpvgen.solvers.congruence_sdp`)."""
    from lpvgen.solvers.congruence_sdp import CongruenceLmi, solve_congruence_sdp

    n2, size = data[0][0].shape[0], mask.shape[0]
    outer = scale[:, None] * scale[None, :]
    terms = []
    for At, Bt, Ct, Dd in data:
        constant = delta_brl(np.zeros((n2, n2)), At, Bt, Ct, Dd, h) * outer
        terms.append((constant, *congruence_factors(At, Bt, size, h, scale)))
    identity = np.eye(n2)[None]

    def run(kind: str, gamma_value: float | None):
        # scalar 0: the margin (kind "margin") or γ (kind "gamma")
        lmis = []
        for constant, factors, weights in terms:
            if kind == "margin":
                shifted, scalar = constant - gamma_value * mask, np.eye(size)[None]
            else:
                shifted, scalar = constant + 1e-9 * np.eye(size), -mask[None]
            lmis.append(CongruenceLmi(shifted, factors, weights, scalar))
        none = np.zeros((1, n2, n2))
        lmis.append(CongruenceLmi(1e-6 * np.eye(n2), identity, np.array([-1.0]), none))      # X ⪰ 1e-6 I
        lmis.append(CongruenceLmi(-bound * np.eye(n2), identity, np.array([1.0]), none))     # X ⪯ bound·I
        if kind == "margin":
            result = solve_congruence_sdp(lmis, n2, np.array([-1.0]), upper={0: 1.0})
        else:
            result = solve_congruence_sdp(lmis, n2, np.array([1.0]))
        times.append(result.solve_time)
        iterations.append(result.iterations or 0)
        log.debug("fresh Lyapunov SDP: %s in %s iterations", result.status, result.iterations)
        if result.X is None:
            log.info("fresh Lyapunov SDP: %s", result.status)
            return None
        value = float(result.scalars[0])
        return (result.X, gamma_value, value) if kind == "margin" else (result.X, value, 0.0)

    return run


#: One solve of the fresh-Lyapunov SDP: ``solve("margin", γ)`` maximises the margin at that γ,
#: ``solve("gamma", None)`` minimises γ (margin 1e-9); each returns ``(X, γ, margin)`` or None.
def _conic_solver(lmis: list[tuple[np.ndarray, np.ndarray]], basis: np.ndarray, mask: np.ndarray,
                  bound: float, times: list[float], iterations: list[int], solvers: list[str]):
    """The SDP solves on lpvgen's conic data (no cvxpy): :mod:`lpvgen.solvers.dense_sdp`, else Clarabel.

    ``solvers`` collects the name of the solver of each solve.
    """
    from lpvgen.solvers.conic import ConicBuilder, scalar_times, stacked_coefficients
    from lpvgen.solvers.dense_sdp import solve_or_clarabel

    n2, size = basis.shape[1], lmis[0][0].shape[0]

    def run(kind: str, gamma_value: float | None):
        builder = ConicBuilder()
        X = builder.symmetric(n2)
        gamma = builder.scalar() if gamma_value is None else None
        margin = builder.scalar() if kind == "margin" else None
        for constant, linear in lmis:
            terms = [stacked_coefficients(X, linear)]
            terms += [scalar_times(gamma, -mask)] if gamma is not None else []
            terms += [scalar_times(margin, np.eye(size))] if margin is not None else []
            shift = -gamma_value * mask if gamma is None else 0.0
            builder.lmi(constant + shift, terms, 0.0 if margin is not None else 1e-9)
        builder.lmi(1e-6 * np.eye(n2), [stacked_coefficients(X, -basis)])
        builder.lmi(-bound * np.eye(n2), [stacked_coefficients(X, basis)])
        if margin is not None:
            builder.at_most(margin, 1.0)
        problem = builder.problem([(margin, -1.0)] if margin is not None else [(gamma, 1.0)])
        result, name = solve_or_clarabel(problem, _options("CLARABEL"))
        solvers.append(name)
        times.append(result.solve_time or 0.0)
        iterations.append(result.iterations or 0)
        log.debug("fresh Lyapunov SDP: %s in %s iterations", result.status, result.iterations)
        if result.status not in ("optimal", "optimal_inaccurate") or result.x is None:
            log.info("fresh Lyapunov SDP: %s", result.status)
            return None
        return (X.value(result.x), float(gamma.value(result.x)[0, 0]) if gamma is not None else gamma_value,
                float(margin.value(result.x)[0, 0]) if margin is not None else 0.0)

    return run


def _cvxpy_solver(lmis: list[tuple[np.ndarray, np.ndarray]], basis: np.ndarray, mask: np.ndarray,
                  bound: float, solver: str, times: list[float], iterations: list[int]):
    """The same SDP solves through cvxpy (solvers other than Clarabel)."""
    import cvxpy as cp

    n2, size = basis.shape[1], lmis[0][0].shape[0]
    x = cp.Variable(basis.shape[0])
    gamma = cp.Variable()
    margin = cp.Variable()
    forms = [cp.reshape(linear.reshape(len(linear), -1).T @ x, (size, size), order="C") + constant
             - gamma * mask for constant, linear in lmis]
    X = cp.reshape(basis.reshape(len(basis), -1).T @ x, (n2, n2), order="C")
    bounds = [X >> 1e-6 * np.eye(n2), X << bound * np.eye(n2)]

    def run(kind: str, gamma_value: float | None):
        if kind == "margin":
            objective = cp.Maximize(margin)
            constraints = [F << -margin * np.eye(size) for F in forms] + bounds + [margin <= 1.0]
        else:
            objective = cp.Minimize(gamma)
            constraints = [F << -1e-9 * np.eye(size) for F in forms] + bounds
        if gamma_value is not None:
            constraints.append(gamma == gamma_value)
        problem = cp.Problem(objective, constraints)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                problem.solve(solver=solver, **_options(solver))
        except cp.SolverError as error:
            log.info("fresh Lyapunov SDP: %s", error)
            return None
        times.append(problem.solver_stats.solve_time or 0.0)
        iterations.append(problem.solver_stats.num_iters or 0)
        log.debug("fresh Lyapunov SDP: %s in %s iterations", problem.status, problem.solver_stats.num_iters)
        if problem.status not in ("optimal", "optimal_inaccurate") or x.value is None:
            return None
        return (np.tensordot(np.array(x.value), basis, axes=1), float(gamma.value),
                float(margin.value) if kind == "margin" else 0.0)

    return run


def delta_brl(X: np.ndarray, At: np.ndarray, Bt: np.ndarray, Ct: np.ndarray, Dd: np.ndarray,
               h: float) -> np.ndarray:
    """The γ-free δ-BRL ``[[ÃᵀX + XÃ + hÃᵀXÃ, (I + hÃ)ᵀXB̃, C̃ᵀ], [·, hB̃ᵀXB̃, Dᵀ], [C̃, D, 0]]``.

    It is the discrete BRL of ``(I + hÃ, hB̃, C̃, D)`` with ``P = X/h``, affine in X; smaller than the
    Schur form (n + m + p instead of 2n + m + p), which the interior-point cost grows with.
    """
    p = Ct.shape[0]
    XA, XB = X @ At, X @ Bt
    top = XA.T + XA + h * At.T @ XA
    cross = XB + h * At.T @ XB
    return np.block([
        [top, cross, Ct.T],
        [cross.T, h * Bt.T @ XB, Dd.T],
        [Ct, Dd, np.zeros((p, p))],
    ])


#: Clarabel's KKT factorisation for this SDP. Its A is dense (every entry of X appears in every LMI
#: entry) and each PSD cone puts a dense svec-sized block into the KKT matrix, so the factor is a
#: few large dense blocks: the supernodal "faer" factorises them with dense kernels, the default
#: "qdldl" one column at a time. Measured (docs/benchmarks.md): pendulum 0.37 s CPU
#: against 0.66 s, random n = 8 3.6 s against 9.1 s, the γ proved with either X the same within the
#: proof's resolution; at plant order 16 the full faer solve still takes 261 s of CPU.
KKT_METHOD = "faer"


def _options(solver: str) -> dict:
    """Solver settings (Clarabel: no chordal decomposition, one thread, the supernodal KKT factor)."""
    if solver != "CLARABEL":
        return {}
    return {"chordal_decomposition_enable": False, "max_threads": 1, "direct_solve_method": KKT_METHOD}
