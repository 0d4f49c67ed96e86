"""The anti-windup controller on its own: a common quadratic Lyapunov function of ``x⁺ = (A(α) − EC)x``.

With the static anti-windup the controller's state update is

    x⁺ = A(α)x + B(α)y + E(sat(u) − u) = (A(α) − EC)x + B(α)y + E sat(u),     u = Cx,

a system driven by two bounded inputs (y in its range, sat(u) in the actuator limits). Its states stay
bounded, whatever the plant does, if ``A(α) − EC`` contracts a quadratic norm for every α of the
emitted polytope: with ``P ≻ 0`` and a decay ``τ ∈ (0, 1)``,

    (A_i − EC)ᵀ P (A_i − EC) ⪯ (1 − τ) P          at every vertex i,                          (C)

holds on the whole hull (the left side is matrix-convex in A, the condition affine in it for a fixed
P), so ``‖x⁺‖_P ≤ √(1 − τ)‖x‖_P + ‖B y + E sat(u)‖_P`` under arbitrary switching. That is what the
fixed-point words are sized by (docs/fixedpoint.md, "Anti-windup").

(C) is written in the δ form (``A_i − I`` is exact in floating point, ``A_i`` is within 1e-5 of I on
the pendulum), ``F_i = A_i − I − EC``, Schur complement:

    [[F_iᵀP + PF_i + τP, F_iᵀP], [PF_i, −P]] ⪯ 0.

For a fixed P it is an LMI in E (:func:`contraction_constraints`); with ``Z = PE`` it is an LMI in
``(P, Z)`` (:func:`contractive_metric`). :func:`contraction_margins` evaluates it in numpy.

The same P is also asked to be non-expanding, strictly, for the unclamped controller and every
partly clamped one: ``A_i − EΛC`` for the corners Λ ∈ {0, 1}^nu other than I (decay 0). The
fixed-point error of the anti-windup controller evolves through ``A_i − E(I − Θ)C`` with Θ, the
clamp's slope, anywhere in [0, 1] at every step (docs/fixedpoint.md, "Anti-windup"), and its bound
needs a common quadratic function of all of them; without this the error SDP found none (the
thermal example). The decay τ is asked of Λ = I only (the controller with its outputs clamped).
"""

import warnings

import numpy as np

#: A Jacobi-scaled (C) with largest eigenvalue above −this does not count as negative definite.
CONTRACTION_TOLERANCE = 1e-9
#: The metric is normalised ``I ⪯ P ⪯ this·I`` in the controller's (balanced) coordinates.
METRIC_BOUND = 1e6
#: Bisection steps of :func:`largest_decay` (on log τ, within a decade: a factor 10^(1/2^steps)).
BISECTION_STEPS = 5


def _coordinates(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """L and L⁻ᵀ with P = LLᵀ: in ζ = Lᵀx the metric P is the identity."""
    L = np.linalg.cholesky(0.5 * (P + P.T))
    return L, np.linalg.inv(L.T)


def corners(nu: int, decay: float) -> list[tuple[np.ndarray, float]]:
    """``(Λ, τ_Λ)`` for Λ ∈ {0, 1}^nu: the decay for Λ = I (all clamped), 0 for the others."""
    out = []
    for corner in range(1 << nu):
        lam = np.array([float(corner >> j & 1) for j in range(nu)])
        out.append((np.diag(lam), decay if corner == (1 << nu) - 1 else 0.0))
    return out


def contraction_margins(A_list, C: np.ndarray, E: np.ndarray, P: np.ndarray, decay: float,
                        scaled: bool = True) -> np.ndarray:
    """Largest Jacobi-scaled eigenvalue of (C) at each vertex and corner, in the coordinates where P = I.

    Negative everywhere: ``‖(A(α) − EC)x‖²_P ≤ (1 − decay)‖x‖²_P`` for every α of the hull, and
    ``‖(A(α) − EΛC)x‖_P < ‖x‖_P`` for the other corners Λ (hence for every Λ in [0, I]).
    """
    L, L_inv_T = _coordinates(P)
    out = []
    for A in A_list:
        for lam, tau in corners(C.shape[0], decay):
            n = A.shape[0]
            F = L.T @ (A - np.eye(n) - E @ lam @ C) @ L_inv_T
            M = np.block([[F.T + F + tau * np.eye(n), F.T], [F, -np.eye(n)]])
            M = 0.5 * (M + M.T)
            d = (1.0 / np.sqrt(np.maximum(np.abs(np.diag(M)), 1e-300)) if scaled
                 else np.ones(M.shape[0]))  # unscaled: the margin of contraction_constraints
            out.append(float(np.linalg.eigvalsh(d[:, None] * M * d[None, :])[-1]))
    return np.array(out)


def contraction_constraints(A_list, C: np.ndarray, E_var, P: np.ndarray, decay: float, margin: float) -> list:
    """(C) at every vertex for a fixed P, affine in the cvxpy variable ``E_var`` (coordinates P = I)."""
    import cvxpy as cp

    L, L_inv_T = _coordinates(P)
    constraints = []
    for A in A_list:
        for lam, tau in corners(C.shape[0], decay):
            n = A.shape[0]
            F = L.T @ (A - np.eye(n)) @ L_inv_T - L.T @ E_var @ (lam @ C) @ L_inv_T
            M = cp.bmat([[F.T + F + tau * np.eye(n), F.T], [F, -np.eye(n)]])
            constraints.append(0.5 * (M + M.T) << -margin * np.eye(2 * n))
    return constraints


def contractive_metric(A_list, C: np.ndarray, E_near: np.ndarray, decay: float, solver: str = "CLARABEL",
                       margin: float = 1e-9) -> tuple[np.ndarray, np.ndarray] | None:
    """A metric P and a gain E satisfying (C), E as near ``E_near`` as the metric allows.

    With ``Z = PE`` (C) is linear in ``(P, Z)``; ``P ⪰ I`` normalises the metric and the objective is
    the P-weighted distance ``t ≥ ‖(E − E_near)v‖²_P`` over unit v (``(Z − PE_near)ᵀP⁻¹(Z − PE_near) ⪯ tI``).
    Returns ``(P, E)`` or None if the solver finds none.
    """
    import cvxpy as cp

    n, nu = E_near.shape
    P = cp.Variable((n, n), symmetric=True)
    Z = cp.Variable((n, nu))
    t = cp.Variable()
    constraints = [P >> np.eye(n)]
    for A in A_list:
        for lam, tau in corners(C.shape[0], decay):
            PF = P @ (A - np.eye(n)) - Z @ (lam @ C)
            M = cp.bmat([[PF.T + PF + tau * P, PF.T], [PF, -P]])
            constraints.append(0.5 * (M + M.T) << -margin * np.eye(2 * n))
    D = Z - P @ E_near
    constraints.append(cp.bmat([[t * np.eye(nu), D.T], [D, P]]) >> 0)
    P_value = _solved_metric(cp.Problem(cp.Minimize(t), constraints), P, solver)
    return None if P_value is None else (P_value, np.linalg.solve(P_value, Z.value))


def _solved_metric(problem, P, solver: str, margin=None) -> np.ndarray | None:
    """Solve ``problem``; its symmetrised P, or None (no solve, or ``margin``'s value not positive)."""
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=solver)
    except cp.error.SolverError:
        return None
    if problem.status not in ("optimal", "optimal_inaccurate") or P.value is None:
        return None
    if margin is not None and not margin.value > 0:
        return None
    return 0.5 * (P.value + P.value.T)


def _largest_margin_metric(constraints, P, s, solver: str) -> np.ndarray | None:
    """Maximise the margin ``s`` under ``constraints``; the symmetrised P, or None (no solve, no margin)."""
    import cvxpy as cp

    return _solved_metric(cp.Problem(cp.Maximize(s), constraints), P, solver, margin=s)


def central_metric(A_list, C: np.ndarray, decay: float, E: np.ndarray | None = None, solver: str = "CLARABEL"
                   ) -> tuple[np.ndarray, np.ndarray] | None:
    """P (and E, if not given) satisfying (C) with the largest margin, ``I ⪯ P ⪯ 1e6·I``; None if none.

    With E free the LMI is in ``(P, Z = PE)``. The result is accepted only if
    :func:`contraction_margins` confirms it in numpy.
    """
    import cvxpy as cp

    n, nu = A_list[0].shape[0], C.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    Z = cp.Variable((n, nu)) if E is None else None
    s = cp.Variable()
    constraints = [P >> np.eye(n), P << METRIC_BOUND * np.eye(n)]
    for A in A_list:
        for lam, tau in corners(nu, decay):
            PF = P @ (A - np.eye(n)) - (Z @ (lam @ C) if E is None else P @ E @ lam @ C)
            M = cp.bmat([[PF.T + PF + tau * P, PF.T], [PF, -P]])
            constraints.append(0.5 * (M + M.T) << -s * np.eye(2 * n))
    P_value = _largest_margin_metric(constraints, P, s, solver)
    if P_value is None:
        return None
    gain = np.linalg.solve(P_value, Z.value) if E is None else np.asarray(E, dtype=float)
    if np.max(contraction_margins(A_list, C, gain, P_value, decay)) >= -CONTRACTION_TOLERANCE:
        return None
    return P_value, gain


def largest_decay(A_list, C: np.ndarray, steps: int = BISECTION_STEPS, solver: str = "CLARABEL") -> float:
    """The largest τ (bisection on log τ, from below) for which some E and P satisfy (C); 0 if none."""
    if central_metric(A_list, C, 0.0, solver=solver) is None:
        return 0.0
    lo, hi = 0.0, 1.0
    probe = 1e-6
    while probe < 1.0 and central_metric(A_list, C, probe, solver=solver) is not None:
        lo, probe = probe, probe * 10.0
    hi = min(probe, 1.0)
    if lo == 0.0:
        return 0.0
    for _ in range(steps):
        mid = float(np.sqrt(lo * hi))
        lo, hi = (mid, hi) if central_metric(A_list, C, mid, solver=solver) is not None else (lo, mid)
    return lo


def common_metric(matrices, solver: str = "CLARABEL") -> np.ndarray | None:
    """A P with ``‖Mx‖_P < ‖x‖_P`` for every M of ``matrices`` (largest margin, ``I ⪯ P ⪯ 1e6·I``), or None.

    The δ form of :func:`central_metric` for given matrices (the fixed-point error system of the
    anti-windup controller); accepted only if the numpy check confirms it.
    """
    import cvxpy as cp

    n = matrices[0].shape[0]
    P = cp.Variable((n, n), symmetric=True)
    s = cp.Variable()
    constraints = [P >> np.eye(n), P << METRIC_BOUND * np.eye(n)]
    for M in matrices:
        PF = P @ (M - np.eye(n))
        block = cp.bmat([[PF.T + PF, PF.T], [PF, -P]])
        constraints.append(0.5 * (block + block.T) << -s * np.eye(2 * n))
    P_value = _largest_margin_metric(constraints, P, s, solver)
    if P_value is None:
        return None
    zero = np.zeros((n, 1))
    margins = contraction_margins(list(matrices), np.zeros((1, n)), zero, P_value, 0.0)
    return P_value if np.max(margins) < -CONTRACTION_TOLERANCE else None
