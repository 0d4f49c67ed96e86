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
#: The back-off: the pair is re-solved for the widest margin at (1 + BACKOFF) times the minimal γ.
BACKOFF = 1e-3
#: The verified LMIs hold with this margin on their largest eigenvalue (relative to γ).
MARGIN = 1e-9


def _balance(plants):
    """A diagonal similarity (powers of 2) balancing the mean state matrix of the grid."""
    mean = np.mean([p.A for p in plants], axis=0) - np.eye(plants[0].A.shape[0])
    scale = matrix_balance(mean, permute=False, separate=True)[1][0]
    return scale


def _lmis(plant, R, S, gamma, N_R, N_S, scale, tau=None):
    """The two projected matrices at one period, for numpy or cvxpy R, S, γ (balanced by ``scale``).

    With ``tau``, each is Jacobi-scaled by a fixed diagonal congruence (which keeps its sign): the
    inverse square roots of its diagonal at R = τI, S = I/τ, γ = 1, so that rows of size τ² and of size 1
    reach the solver alike.
    """
    if tau is not None:
        n = plant.A.shape[0]
        references = _lmis(plant, tau * np.eye(n), np.eye(n) / tau, 1.0, N_R, N_S, scale)
        scaled = []
        for M, M_ref in zip(_lmis(plant, R, S, gamma, N_R, N_S, scale), references, strict=True):
            diagonal = np.abs(np.diag(M_ref))
            d = 1.0 / np.sqrt(np.maximum(diagonal, 1e-12 * diagonal.max()))
            scaled.append(np.diag(d) @ M @ np.diag(d))
        return scaled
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


def _largest(plants, R, S, gamma, N_R, N_S, scale, tau=None) -> float:
    """The largest eigenvalue of the projected LMIs at γ over the grid."""
    top = -np.inf
    for plant in plants:
        for M in _lmis(plant, R, S, gamma, N_R, N_S, scale, tau):
            top = max(top, float(eigvalsh((M + M.T) / 2)[-1]))
    return top


#: Solvers tried; the lowest verified γ counts (CVXOPT solves the flex plants where Clarabel stops).
SOLVERS = ("CVXOPT", "CLARABEL")


def independent_exact_grid_gamma(augmented, num_periods: int = PERIODS, bound: float = BOUND,
                                 solvers: tuple[str, ...] = SOLVERS) -> float | None:
    """The lowest verified γ of the LMIs of the module docstring over ``solvers`` (None: no usable pair)."""
    found = [g for g in (_solve(augmented, num_periods, bound, s) for s in solvers) if g is not None]
    if not found:  # no solver's minimisation gave a pair that verifies: bisect on γ with margin solves
        found = [g for g in (_bisect(augmented, num_periods, bound, s) for s in solvers) if g is not None]
    return min(found) if found else None


#: Relative width at which :func:`_bisect` stops.
BISECTION_TOLERANCE = 1e-3


def _bisect(augmented, num_periods: int, bound: float, solver: str) -> float | None:
    """The verified γ by bisection: at each γ the widest-margin pair, kept if it verifies."""
    setup = _setup(augmented, num_periods, bound)

    def proves(gamma: float) -> float | None:
        margin = cp.Variable()
        try:
            cp.Problem(cp.Maximize(margin), setup.constraints(gamma, margin) + [margin <= gamma]).solve(
                solver=solver)
        except (cp.error.SolverError, ArithmeticError, ValueError):
            return None
        if setup.R.value is None or margin.value is None or margin.value <= 0:
            return None
        return setup.verify(setup.R.value, setup.S.value, gamma)

    high = 1e-3
    while proves(high) is None:
        high *= 4.0
        if high > 1e6:
            return None
    low = high / 4.0
    while high - low > BISECTION_TOLERANCE * high:
        mid = 0.5 * (low + high)
        proved = proves(mid)
        if proved is None:
            low = mid
        else:
            high = min(mid, proved) if proved <= mid * (1 + BISECTION_TOLERANCE) else mid
    return high


class _Setup:
    """The grid's plants, kernels and balancing, the scaled variables and their constraints."""

    def __init__(self, augmented, num_periods: int, bound: float) -> None:
        poly = augmented.polytope
        self.plants = [augmented.exact_at_period(float(h))
                       for h in np.linspace(poly.h_min, poly.h_max, num_periods)]
        self.scale = _balance(self.plants)
        self.N_R, self.N_S = _kernels(self.plants[0], self.scale)
        self.n = n = self.plants[0].A.shape[0]
        # R = τR̃, S = S̃/τ (τ = h_min): at a fast sampling rate R is O(τγ) and S O(γ/τ); R̃, S̃ are O(γ)
        self.tau = poly.h_min
        self.R, self.S = cp.Variable((n, n), symmetric=True), cp.Variable((n, n), symmetric=True)
        self.bound = bound

    def constraints(self, gamma, slack) -> list:
        n, R, S = self.n, self.tau * self.R, self.S / self.tau
        found = [cp.bmat([[self.R, np.eye(n)], [np.eye(n), self.S]]) >> 0,
                 self.R << self.bound * np.eye(n), self.S << self.bound * np.eye(n)]
        for plant in self.plants:
            for M in _lmis(plant, R, S, gamma, self.N_R, self.N_S, self.scale, self.tau):
                found.append((M + M.T) / 2 << -slack * np.eye(M.shape[0]))
        return found

    def verify(self, R_scaled, S_scaled, low: float) -> float | None:
        return _verified(self.plants, R_scaled, S_scaled, low, self.tau, self.N_R, self.N_S, self.scale)


def _setup(augmented, num_periods: int, bound: float) -> _Setup:
    return _Setup(augmented, num_periods, bound)


def _solve(augmented, num_periods: int, bound: float, solver: str) -> float | None:
    """The verified γ with one solver, or None: the γ minimisation, then a back-off solve for margin."""
    poly = augmented.polytope
    plants = [augmented.exact_at_period(float(h)) for h in np.linspace(poly.h_min, poly.h_max, num_periods)]
    scale = _balance(plants)
    N_R, N_S = _kernels(plants[0], scale)
    n = plants[0].A.shape[0]
    # R = τR̃ and S = S̃/τ (τ = h_min): at a fast sampling rate R is O(τγ) and S O(γ/τ); R̃ and S̃ are O(γ)
    tau = poly.h_min
    R_scaled, S_scaled = cp.Variable((n, n), symmetric=True), cp.Variable((n, n), symmetric=True)
    R, S = tau * R_scaled, S_scaled / tau

    def constraints(gamma, slack):
        found = [cp.bmat([[R_scaled, np.eye(n)], [np.eye(n), S_scaled]]) >> 0,
                 R_scaled << bound * np.eye(n), S_scaled << bound * np.eye(n)]
        for plant in plants:
            for M in _lmis(plant, R, S, gamma, N_R, N_S, scale, tau):
                found.append((M + M.T) / 2 << -slack * np.eye(M.shape[0]))
        return found

    gamma = cp.Variable()
    pairs = []
    try:
        cp.Problem(cp.Minimize(gamma), constraints(gamma, 1e-9)).solve(solver=solver)
        if gamma.value is None or R_scaled.value is None:
            return None
        low = max(float(gamma.value), 1e-12)
        pairs.append((R_scaled.value.copy(), S_scaled.value.copy()))
        # back-off: at (1 + BACKOFF)γ the widest margin (an optimum is on the boundary, where the solver's
        # rounding can leave an LMI a little indefinite); both pairs are verified, the lower γ kept
        margin = cp.Variable()
        backed = (1.0 + BACKOFF) * low
        cp.Problem(cp.Maximize(margin), constraints(backed, margin) + [margin <= backed]).solve(solver=solver)
        if R_scaled.value is not None:
            pairs.append((R_scaled.value.copy(), S_scaled.value.copy()))
    except (cp.error.SolverError, ArithmeticError, ValueError):
        if not pairs:
            return None
    proved = [_verified(plants, R_pair, S_pair, low, tau, N_R, N_S, scale) for R_pair, S_pair in pairs]
    proved = [g for g in proved if g is not None]
    return min(proved) if proved else None


def _verified(plants, R_scaled, S_scaled, low, tau, N_R, N_S, scale) -> float | None:
    """The smallest γ ≥ ``low`` (to bisection resolution) the scaled pair proves, or None."""
    n = R_scaled.shape[0]
    R_tilde, S_tilde = (R_scaled + R_scaled.T) / 2, (S_scaled + S_scaled.T) / 2
    R_val, S_val = tau * R_tilde, S_tilde / tau
    coupling = np.block([[R_tilde, np.eye(n)], [np.eye(n), S_tilde]])
    if np.min(eigvalsh(coupling)) < -1e-8 * max(1.0, np.max(np.abs(coupling))):
        return None  # the pair is not a coupled (R, S): no controller of this order
    high = low
    for _ in range(60):  # the smallest γ above the solver's that the pair proves
        if _largest(plants, R_val, S_val, high, N_R, N_S, scale, tau) <= -MARGIN * high:
            break
        high *= 1.01
    else:
        return None
    if high == low:
        return low
    for _ in range(40):
        mid = 0.5 * (low + high)
        if _largest(plants, R_val, S_val, mid, N_R, N_S, scale, tau) <= -MARGIN * mid:
            high = mid
        else:
            low = mid
    return high
