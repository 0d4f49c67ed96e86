"""An independent exact-grid γ: the common-Lyapunov H∞ LMIs on the exact ZOH plant at a grid of periods.

Written for the benchmark from the textbook statement, not from lpvgen's synthesis code (it reads only
the augmented plant's matrices, :meth:`lpvgen.synthesis.augment.AugmentedPlant.exact_at_period`, and
balances them with its own code). With the discrete augmented plant
``(A, B_w, B_u, C_z, D_zw, D_zu, C_y, D_yw)`` at each period h_k, one pair ``(R, S)`` for all periods
(Gahinet and Apkarian 1994, discrete-time projection lemma):

    W_Rᵀ [[A R Aᵀ − R, A R C_zᵀ, B_w], [C_z R Aᵀ, C_z R C_zᵀ − γI, D_zw], [B_wᵀ, D_zwᵀ, −γI]] W_R ≺ 0,
    W_Sᵀ [[Aᵀ S A − S, Aᵀ S B_w, C_zᵀ], [B_wᵀ S A, B_wᵀ S B_w − γI, D_zwᵀ], [C_z, D_zw, −γI]] W_S ≺ 0,
    [[R, I], [I, S]] ⪰ 0,

``W_R = diag(N_R, I)``, ``N_R`` a basis of the kernel of ``[B_uᵀ D_zuᵀ]``, ``W_S = diag(N_S, I)``, ``N_S`` of
``[C_y D_yw]`` (both constant in h: assumption A2). ``A R Aᵀ − R`` is written ``E R + R Eᵀ + E R Eᵀ`` with
``E = A − I`` (the δ form: no cancellation of two O(‖R‖) terms when h is small).

Conditioning, all of it the benchmark's own:

* the states are balanced by a diagonal similarity of powers of 2 (the γ is invariant): Osborne's
  iteration on the δ-model's system matrix ``[[(A − I)/h, [B_w B_u]/h], [[C_z; C_y], 0]]`` at the middle
  period, which equalises each state's row and column 2-norms (:func:`_system_balance`);
* the variables are ``R = τR̃`` and ``S = S̃/τ`` (τ = h_min: at fast sampling R is O(τγ), S O(γ/τ)), and
  ``R̃, S̃ ⪯ bound·I`` keeps the problem bounded;
* each LMI is equilibrated by a fixed diagonal congruence (Ruiz's, powers of 2; it keeps the sign), so
  that rows of size τ² and of size 1 reach the solver alike (:func:`_equilibration`);
* the interior-point solvers stop at a relative gap of :data:`RELATIVE_GAP` (CVXOPT's default 10⁻⁶
  ends in a singular KKT matrix on plants with modes 10⁴ apart, and then cvxpy returns nothing).

The γ returned is verified: a pair (R, S) is re-checked by eigenvalues in double precision and γ raised
(by bisection) until every LMI holds with margin. The minimisation's pair is on the boundary, so pairs of
widest margin at :data:`BACKOFFS` times the minimal γ are solved too, until one verifies within that
factor, and then γ is bisected between the minimisation's (over its stopping gap) and the verified one
with margin problems (:data:`REFINE_STEPS`). Each solver of :data:`SOLVERS` is tried and the lowest
verified γ kept; if none verifies, a bisection on γ with margin problems from scratch (:func:`_bisect`).
"""

import cvxpy as cp
import numpy as np
from scipy.linalg import eigvalsh, null_space

#: Periods of the grid (uniform in [h_min, h_max]).
PERIODS = 9
#: ``R̃, S̃ ⪯ BOUND·I`` in the balanced coordinates.
BOUND = 1e8
#: The back-offs: pairs of widest margin at (1 + b) times the minimal γ, tried until one verifies within.
BACKOFFS = (1e-3, 1e-2, 5e-2)
#: The verified LMIs hold with this margin on their largest eigenvalue (relative to γ).
MARGIN = 1e-9
#: Relative duality gaps at which the solvers stop (the γ is re-verified anyway), tried in turn while the
#: γ minimisation fails (near the optimum of a badly conditioned grid the KKT system becomes singular).
RELATIVE_GAPS = (1e-3, 1e-2, 5e-2)
#: Solvers tried; the lowest verified γ counts.
SOLVERS = ("CVXOPT", "CLARABEL")
#: :func:`_solve` bisects between the minimisation's γ and the verified one until they are this close...
REFINE_TOLERANCE = 2e-3
#: ... or after this many margin solves.
REFINE_STEPS = 6
#: Relative width at which :func:`_bisect` stops.
BISECTION_TOLERANCE = 1e-3


def _solver_options(solver: str, gap: float = RELATIVE_GAPS[0]) -> dict:
    if solver == "CVXOPT":
        return {"reltol": gap}
    if solver == "CLARABEL":
        return {"tol_gap_rel": gap}
    return {}


def _system_balance(plant, h: float, sweeps: int = 200) -> np.ndarray:
    """Osborne's balancing of the δ-model's system matrix: d with ``x = diag(d) x̃``, powers of 2.

    The matrix ``[[(A − I)/h, [B_w B_u]/h], [[C_z; C_y], 0]]`` without its diagonal; the inputs' and
    outputs' scaling stays 1. Each sweep multiplies every state's d_i by ``√(r_i/c_i)`` (its current row
    and column 2-norms), which makes them equal; a state with an empty row or column keeps d_i.
    """
    n = plant.A.shape[0]
    B = np.hstack([plant.Bw, plant.Bu]) / h
    C = np.vstack([plant.Cz, plant.Cy])
    m, p = B.shape[1], C.shape[0]
    M = np.zeros((n + m + p,) * 2)  # states, then inputs (columns only), then outputs (rows only)
    M[:n, :n] = np.abs(plant.A - np.eye(n)) / h
    M[:n, n:n + m] = np.abs(B)
    M[n + m:, :n] = np.abs(C)
    np.fill_diagonal(M, 0.0)
    size = M.shape[0]
    log_d = np.zeros(size)
    for _ in range(sweeps):
        worst = 0.0
        for i in range(n):
            scaled_row = M[i] * np.exp(log_d - log_d[i])  # entries of D⁻¹ M D in row i
            scaled_col = M[:, i] * np.exp(log_d[i] - log_d)
            r, c = np.linalg.norm(scaled_row), np.linalg.norm(scaled_col)
            if r == 0.0 or c == 0.0:
                continue
            step = 0.5 * np.log(r / c)
            log_d[i] += step
            worst = max(worst, abs(step))
        if worst < 1e-3:
            break
    return 2.0 ** np.round(log_d[:n] / np.log(2.0))


def _equilibration(M: np.ndarray, sweeps: int = 30) -> np.ndarray:
    """Ruiz's symmetric equilibration: d with every row of |diag(d) M diag(d)| of largest entry ≈ 1.

    Unlike the inverse square roots of the diagonal, it needs no diagonal entry away from 0: a state
    row whose diagonal is O(τ²·λh) (a marginal mode) and whose coupling to the output rows is O(τ) gets
    1/τ, as the Schur complement's size asks, not 1/√(τ²·λh).
    """
    magnitude = np.abs((M + M.T) / 2)
    d = np.ones(M.shape[0])
    for _ in range(sweeps):
        rows = np.max(magnitude * d[:, None] * d[None, :], axis=1)
        d = d / np.sqrt(np.maximum(rows, 1e-300))
    return 2.0 ** np.round(np.log2(d))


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


class _Problem:
    """The grid's plants, kernels, balancing and equilibration, the scaled variables and the checks."""

    def __init__(self, augmented, num_periods: int, bound: float) -> None:
        poly = augmented.polytope
        self.plants = [augmented.exact_at_period(float(h))
                       for h in np.linspace(poly.h_min, poly.h_max, num_periods)]
        self.scale = _system_balance(self.plants[num_periods // 2], 0.5 * (poly.h_min + poly.h_max))
        self.N_R, self.N_S = _kernels(self.plants[0], self.scale)
        self.n = n = self.plants[0].A.shape[0]
        self.tau = poly.h_min
        self.R, self.S = cp.Variable((n, n), symmetric=True), cp.Variable((n, n), symmetric=True)
        self.bound = bound
        reference = [_lmis(p, self.tau * np.eye(n), np.eye(n) / self.tau, 1.0, self.N_R, self.N_S, self.scale)
                     for p in self.plants]
        self.congruences = [tuple(_equilibration(M) for M in pair) for pair in reference]

    def matrices(self, R, S, gamma):
        """The equilibrated projected LMIs at every period (R, S the unscaled variables)."""
        for plant, pair in zip(self.plants, self.congruences, strict=True):
            for M, d in zip(_lmis(plant, R, S, gamma, self.N_R, self.N_S, self.scale), pair, strict=True):
                yield np.diag(d) @ M @ np.diag(d)

    def constraints(self, gamma, slack) -> list:
        n = self.n
        found = [cp.bmat([[self.R, np.eye(n)], [np.eye(n), self.S]]) >> 0,
                 self.R << self.bound * np.eye(n), self.S << self.bound * np.eye(n)]
        for M in self.matrices(self.tau * self.R, self.S / self.tau, gamma):
            found.append((M + M.T) / 2 << -slack * np.eye(M.shape[0]))
        return found

    def largest(self, R, S, gamma: float) -> float:
        """The largest eigenvalue of the equilibrated LMIs at γ over the grid."""
        return max(float(eigvalsh((M + M.T) / 2)[-1]) for M in self.matrices(R, S, gamma))

    def verify(self, R_scaled, S_scaled, low: float) -> float | None:
        """The smallest γ ≥ ``low`` (to bisection resolution) the scaled pair proves, or None."""
        n = self.n
        R_tilde, S_tilde = (R_scaled + R_scaled.T) / 2, (S_scaled + S_scaled.T) / 2
        R_val, S_val = self.tau * R_tilde, S_tilde / self.tau
        coupling = np.block([[R_tilde, np.eye(n)], [np.eye(n), S_tilde]])
        if np.min(eigvalsh(coupling)) < -1e-8 * max(1.0, np.max(np.abs(coupling))):
            return None  # the pair is not a coupled (R, S): no controller of this order
        high = low
        for _ in range(60):  # the smallest γ above the solver's that the pair proves
            if self.largest(R_val, S_val, high) <= -MARGIN * high:
                break
            high *= 1.01
        else:
            return None
        if high == low:
            return low
        for _ in range(40):
            mid = 0.5 * (low + high)
            if self.largest(R_val, S_val, mid) <= -MARGIN * mid:
                high = mid
            else:
                low = mid
        return high

    def widest_margin(self, gamma: float, solver: str) -> tuple | None:
        """The pair of widest LMI margin at γ (capped at 1 % of γ), or None if the solver gives none."""
        margin = cp.Variable()
        search = cp.Problem(cp.Maximize(margin), self.constraints(gamma, margin) + [margin <= 1e-2 * gamma])
        for gap in RELATIVE_GAPS:
            try:
                search.solve(solver=solver, **_solver_options(solver, gap))
            except (cp.error.SolverError, ArithmeticError, ValueError):
                continue
            if self.R.value is not None and margin.value is not None:
                break
        else:
            return None
        if margin.value <= 0:
            return None
        return self.R.value.copy(), self.S.value.copy()


def independent_exact_grid_gamma(augmented, num_periods: int = PERIODS, bound: float = BOUND,
                                 solvers: tuple[str, ...] = SOLVERS) -> float | None:
    """The lowest verified γ of the LMIs of the module docstring over ``solvers`` (None: no usable pair)."""
    problem = _Problem(augmented, num_periods, bound)
    found = [g for g in (_solve(problem, s) for s in solvers) if g is not None]
    if not found:  # no solver's minimisation gave a pair that verifies: bisect on γ with margin solves
        found = [g for g in (_bisect(problem, s) for s in solvers) if g is not None]
    return min(found) if found else None


def _solve(problem: _Problem, solver: str) -> float | None:
    """The verified γ with one solver, or None: the γ minimisation, then back-off solves for margin."""
    gamma = cp.Variable()
    minimisation = cp.Problem(cp.Minimize(gamma), problem.constraints(gamma, 1e-9))
    for gap in RELATIVE_GAPS:
        try:
            minimisation.solve(solver=solver, **_solver_options(solver, gap))
        except (cp.error.SolverError, ArithmeticError, ValueError):
            continue
        if gamma.value is not None and problem.R.value is not None:
            used = gap
            break
    else:
        return None
    low = max(float(gamma.value), 1e-12)
    best = problem.verify(problem.R.value.copy(), problem.S.value.copy(), low)
    for backoff in BACKOFFS:
        backed = (1.0 + backoff) * low
        if best is not None and best <= backed:
            break
        pair = problem.widest_margin(backed, solver)
        proved = None if pair is None else problem.verify(*pair, low)
        if proved is not None and (best is None or proved < best):
            best = proved
    if best is None:
        return None
    # a loose stop (gap g) or a pair far from the optimum: bisect between the minimisation's γ/(1 + g),
    # below the optimum, and the verified γ, with margin solves
    lower = low / (1.0 + used)
    for _ in range(REFINE_STEPS):
        if best - lower <= REFINE_TOLERANCE * best:
            break
        mid = 0.5 * (lower + best)
        pair = problem.widest_margin(mid, solver)
        proved = None if pair is None else problem.verify(*pair, lower)
        if proved is not None and proved <= mid * (1.0 + REFINE_TOLERANCE):
            best = min(best, proved)
        else:
            lower = mid
    return best


def _bisect(problem: _Problem, solver: str) -> float | None:
    """The verified γ by bisection: at each γ the widest-margin pair, kept if it verifies."""

    def proves(gamma: float) -> float | None:
        pair = problem.widest_margin(gamma, solver)
        return None if pair is None else problem.verify(*pair, gamma)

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
