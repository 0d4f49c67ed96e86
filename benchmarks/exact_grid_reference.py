"""An independent exact-grid γ: the common-Lyapunov H∞ LMIs on the exact ZOH plant at a grid of periods.

Written for the benchmark from the textbook statement, not from lpvgen's synthesis code (it reads only
the augmented plant's matrices, :meth:`lpvgen.synthesis.augment.AugmentedPlant.exact_at_period`). With
the discrete augmented plant ``(A, B_w, B_u, C_z, D_zw, D_zu, C_y, D_yw)`` at each period h_k, one pair
``(R, S)`` for all periods (Gahinet and Apkarian 1994, discrete-time projection lemma):

    W_Rᵀ [[A R Aᵀ − R, A R C_zᵀ, B_w], [C_z R Aᵀ, C_z R C_zᵀ − γI, D_zw], [B_wᵀ, D_zwᵀ, −γI]] W_R ≺ 0,
    W_Sᵀ [[Aᵀ S A − S, Aᵀ S B_w, C_zᵀ], [B_wᵀ S A, B_wᵀ S B_w − γI, D_zwᵀ], [C_z, D_zw, −γI]] W_S ≺ 0,
    [[R, I], [I, S]] ⪰ 0,

``W_R = diag(N_R, I)``, ``N_R`` a basis of the kernel of ``[B_uᵀ D_zuᵀ]``, ``W_S = diag(N_S, I)``, ``N_S`` of
``[C_y D_yw]`` (both constant in h: assumption A2). ``A R Aᵀ − R`` is written ``E R + R Eᵀ + E R Eᵀ`` with
``E = A − I`` (the δ form: no cancellation of two O(‖R‖) terms when h is small). The states are
balanced by a diagonal similarity of powers of 2 (the γ is invariant), the variables are ``R = τR̃`` and
``S = S̃/τ`` (τ = h_min: at fast sampling R is O(τγ), S O(γ/τ)), and ``R̃, S̃ ⪯ bound·I`` keeps the problem
bounded. The γ returned is verified: the solver's (R, S) is re-checked by eigenvalues and γ
raised by bisection until every LMI holds with margin. Each solver of :data:`SOLVERS` is tried and the
lowest verified γ kept.
"""

import cvxpy as cp
import numpy as np
from scipy.linalg import eigvalsh, matrix_balance, null_space

#: Periods of the grid (uniform in [h_min, h_max]).
PERIODS = 9
#: ``R, S ⪯ BOUND·I`` in the balanced coordinates.
BOUND = 1e6
#: The verified LMIs hold with this margin on their largest eigenvalue (relative to γ).
MARGIN = 1e-9


def _balance(plants):
    """A diagonal similarity (powers of 2) balancing the mean state matrix of the grid."""
    mean = np.mean([p.A for p in plants], axis=0) - np.eye(plants[0].A.shape[0])
    scale = matrix_balance(mean, permute=False, separate=True)[1][0]
    return scale


def _lmis(plant, R, S, gamma, N_R, N_S, scale):
    """The two projected matrices at one period, for numpy or cvxpy R, S, γ (balanced by ``scale``)."""
    n = plant.A.shape[0]
    A = plant.A / scale[:, None] * scale[None, :]
    Bw = plant.Bw / scale[:, None]
    Cz = plant.Cz * scale[None, :]
    Dzw = plant.Dzw
    E = A - np.eye(n)
    mw, pz = Bw.shape[1], Cz.shape[0]
    eye_w, eye_z = np.eye(mw), np.eye(pz)
    ARA = E @ R + R @ E.T + E @ R @ E.T
    ARC = R @ Cz.T + E @ R @ Cz.T
    blocks = [[ARA, ARC, Bw], [ARC.T, Cz @ R @ Cz.T - gamma * eye_z, Dzw], [Bw.T, Dzw.T, -gamma * eye_w]]
    M_R = cp.bmat(blocks) if isinstance(R, cp.Expression) else np.block(blocks)
    ASA = E.T @ S + S @ E + E.T @ S @ E
    ASB = S @ Bw + E.T @ S @ Bw
    blocks = [[ASA, ASB, Cz.T], [ASB.T, Bw.T @ S @ Bw - gamma * eye_w, Dzw.T], [Cz, Dzw, -gamma * eye_z]]
    M_S = cp.bmat(blocks) if isinstance(S, cp.Expression) else np.block(blocks)
    W_R = np.block([[N_R, np.zeros((N_R.shape[0], mw))], [np.zeros((mw, N_R.shape[1])), eye_w]])
    W_S = np.block([[N_S, np.zeros((N_S.shape[0], pz))], [np.zeros((pz, N_S.shape[1])), eye_z]])
    return W_R.T @ M_R @ W_R, W_S.T @ M_S @ W_S


def _kernels(plant, scale):
    Bu, Dzu = plant.Bu / scale[:, None], plant.Dzu
    Cy, Dyw = plant.Cy * scale[None, :], plant.Dyw
    return null_space(np.hstack([Bu.T, Dzu.T])), null_space(np.hstack([Cy, Dyw]))


def _largest(plants, R, S, gamma, N_R, N_S, scale) -> float:
    """The largest eigenvalue of the projected LMIs at γ over the grid."""
    top = -np.inf
    for plant in plants:
        for M in _lmis(plant, R, S, gamma, N_R, N_S, scale):
            top = max(top, float(eigvalsh((M + M.T) / 2)[-1]))
    return top


#: Solvers tried; the lowest verified γ counts (CVXOPT solves the flex plants where Clarabel stops).
SOLVERS = ("CVXOPT", "CLARABEL")


def independent_exact_grid_gamma(augmented, num_periods: int = PERIODS, bound: float = BOUND,
                                 solvers: tuple[str, ...] = SOLVERS) -> float | None:
    """The lowest verified γ of the LMIs of the module docstring over ``solvers`` (None: no usable pair)."""
    found = [g for g in (_solve(augmented, num_periods, bound, s) for s in solvers) if g is not None]
    return min(found) if found else None


def _solve(augmented, num_periods: int, bound: float, solver: str) -> float | None:
    """The verified γ with one solver, or None."""
    poly = augmented.polytope
    plants = [augmented.exact_at_period(float(h)) for h in np.linspace(poly.h_min, poly.h_max, num_periods)]
    scale = _balance(plants)
    N_R, N_S = _kernels(plants[0], scale)
    n = plants[0].A.shape[0]
    # R = τR̃ and S = S̃/τ (τ = h_min): at a fast sampling rate R is O(τγ) and S O(γ/τ); R̃ and S̃ are O(γ)
    tau = poly.h_min
    R_scaled, S_scaled = cp.Variable((n, n), symmetric=True), cp.Variable((n, n), symmetric=True)
    R, S = tau * R_scaled, S_scaled / tau
    gamma = cp.Variable()
    constraints = [cp.bmat([[R_scaled, np.eye(n)], [np.eye(n), S_scaled]]) >> 0,
                   R_scaled << bound * np.eye(n), S_scaled << bound * np.eye(n)]
    for plant in plants:
        for M in _lmis(plant, R, S, gamma, N_R, N_S, scale):
            constraints.append((M + M.T) / 2 << -1e-9 * np.eye(M.shape[0]))
    problem = cp.Problem(cp.Minimize(gamma), constraints)
    try:
        problem.solve(solver=solver)
    except (cp.error.SolverError, ArithmeticError, ValueError):
        return None
    if R_scaled.value is None or gamma.value is None:
        return None
    R_tilde = (R_scaled.value + R_scaled.value.T) / 2
    S_tilde = (S_scaled.value + S_scaled.value.T) / 2
    R_val, S_val = tau * R_tilde, S_tilde / tau
    coupling = np.block([[R_tilde, np.eye(n)], [np.eye(n), S_tilde]])
    if np.min(eigvalsh(coupling)) < -1e-8 * max(1.0, np.max(np.abs(coupling))):
        return None  # the pair is not a coupled (R, S): no controller of this order
    low = max(float(gamma.value), 1e-12)
    if _largest(plants, R_val, S_val, low, N_R, N_S, scale) <= -MARGIN * low:
        return low
    high = low
    for _ in range(60):  # the solver's γ does not verify: raise it until the pair proves one
        high *= 1.01
        if _largest(plants, R_val, S_val, high, N_R, N_S, scale) <= -MARGIN * high:
            break
    else:
        return None
    for _ in range(40):
        mid = 0.5 * (low + high)
        if _largest(plants, R_val, S_val, mid, N_R, N_S, scale) <= -MARGIN * mid:
            high = mid
        else:
            low = mid
    return high
