"""Static anti-windup for the scheduled controller: the gain E designed by an LMI, with a region it proves.

The implemented controller (K followed by the input filter, ``u = C x`` with one C at every vertex,
D = 0) gets one extra term in its state update::

    x⁺ = A(h) x + B(h) y + E (sat(u) − u),        u = C x.

The loop analysed is the physical plant, sampled exactly (ZOH) at the period h, in feedback with that
controller at h, for the regulation problem (references 0). Its state is ξ = (x_plant, x_controller)
and with the deadzone ψ = u − sat(u)::

    ξ⁺ = A_cl(h) ξ + B_ψ(h) ψ,   A_cl = [[A_p, B_p C], [B_y C_p, A + B_y D_p C]],
                                  B_ψ = [[−B_p], [−B_y D_p − E]],   u = K_u ξ, K_u = [0, C].

The deadzone satisfies the generalised local sector condition (Gomes da Silva & Tarbouriech 2005;
Tarbouriech, Garcia, Gomes da Silva & Queinnec 2011, Lemma 1.6): ψᵀT(ψ − Gξ) ≤ 0 for T diagonal
positive whenever ``|(K_u − G)_j ξ| ≤ u_j``. With V = ξᵀPξ, the S-procedure gives the decrease
``V(ξ⁺) < V(ξ)`` for every ξ ≠ 0 in the polyhedron if

    [[A_clᵀPA_cl − P, A_clᵀPB_ψ + GᵀT], [·, B_ψᵀPB_ψ − 2T]] ≺ 0                         (D)

at the period of the step, and ℰ(P) = {ξᵀPξ ≤ 1} lies in the polyhedron if
``(K_u − G)_j P⁻¹ (K_u − G)_jᵀ ≤ u_j²``. One P, G and T for every period make ℰ invariant and
attractive under any switching of h. With W = P⁻¹, Y = GW, S = T⁻¹ and X = ES (the change of
variables of Gomes da Silva & Tarbouriech 2005, linear because S is diagonal and common to every
period) both conditions are LMIs, written here divided by h (the δ form, whose entries do not vanish
as h → 0; ``A_cl = I + hÂ``)::

    [[ÂW + WÂᵀ, B_ψS + Yᵀ, √h WÂᵀ], [·, −2hS, √h SB_ψᵀ], [·, ·, −W]] ≺ 0,
    [[W, WK_uᵀ − Yᵀ], [·, u_j²]] ⪰ 0 (row j).

The region is maximised along a direction ξ₀ (for tracking: the plant state that puts each tracked
signal at 1, controller at rest): by homogeneity ``ξ₀ ∈ ℰ`` is imposed and the squared limit
``μ u_j²`` minimised, so that the region for the real limits contains ``ξ₀/√μ``. The LMIs hold on a
grid of periods; :func:`decrease_margins` evaluates (D) in numpy at any period, and periods where it
fails are added to the grid (at most :data:`CUTTING_ROUNDS` times).
"""

import warnings
from dataclasses import dataclass

import numpy as np

from lpvgen.runtime.errors import InfeasibleError, SpecError
from lpvgen.synthesis.antiwindup_contraction import contraction_constraints
from lpvgen.synthesis.controller import LPVController
from lpvgen.synthesis.sampling import zoh_periods

#: Periods of the first synthesis grid (uniform in [h_min, h_max]).
SYNTHESIS_GRID = 9
#: Periods of the dense numpy check of (D) after each solve.
CHECK_GRID = 201
#: Rounds of adding the failing periods of the dense check to the synthesis grid.
CUTTING_ROUNDS = 3
#: Strict margin of the δ-form decrease LMI in the coordinates of each solve: the first solve, then
#: the solves in the coordinates of the region just found (see :func:`solve_region`), where ℰ is about a
#: unit ball and a margin of 1e-5 absorbs the solver's inaccuracy.
LMI_MARGINS = (1e-7, 1e-6, 1e-5)
#: W ⪯ this·|z₀|² I in the coordinates of the solve (see :func:`solve_region`).
SHAPE_BOUND = 1e3
#: ℰ is shrunk until ``1 − (K_u − G)P⁻¹(K_u − G)ᵀ/u²`` is at least this (rounding room).
REGION_SLACK = 1e-9
#: A Jacobi-scaled decrease matrix with largest eigenvalue above −this does not count as negative.
CHECK_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class Contraction:
    """What the E of a solve must also satisfy: (C) of :mod:`lpvgen.synthesis.antiwindup_contraction`.

    ``metric`` is the fixed P of (C) and ``decay`` its τ; ``multipliers`` the fixed diagonal S = T⁻¹ of
    the sector condition (raw solver scale, see :func:`_raw_multipliers`), which makes X = ES linear in E.
    """

    metric: np.ndarray
    decay: float
    multipliers: np.ndarray
    margin: float


@dataclass(frozen=True, eq=False)
class SaturatedPlant:
    """The physical plant as the saturated loop sees it: ``ẋ = Ax + B sat(u)``, ``y = C_y x + D_y sat(u)``.

    ``C_y`` and ``D_y`` have one zero row per reference first (regulation: r = 0), then the measurements.
    """

    A: np.ndarray
    B: np.ndarray
    Cy: np.ndarray
    Dy: np.ndarray
    num_references: int

    @property
    def order(self) -> int:
        """Number of plant states."""
        return self.A.shape[0]


@dataclass(frozen=True, eq=False)
class AntiWindup:
    """The static anti-windup gain and the region of attraction it is proved with.

    Attributes
    ----------
    E : ndarray, shape (n_K, n_u)
        The gain of ``E (sat(u) − u)`` in the controller's state update (implemented coordinates).
    P : ndarray, shape (n + n_K, n + n_K)
        ℰ = {ξ : ξᵀPξ ≤ 1}, ξ = (plant state, controller state).
    G : ndarray, shape (n_u, n + n_K)
        The sector matrix of the generalised sector condition.
    T : ndarray, shape (n_u,)
        The diagonal of the sector multiplier (discrete form of (D)).
    limits : ndarray, shape (n_u,)
        The symmetric actuator limits u_j the region is proved for (the smaller of |min| and max).
    direction : ndarray, shape (n + n_K,)
        The direction ξ₀ the region was maximised along.
    periods : ndarray
        The synthesis grid of periods (s), the cutting-plane periods included.
    metric : ndarray, shape (n_K, n_K), or None
        P_c of the contraction (C) of the controller alone (:mod:`lpvgen.synthesis.antiwindup_contraction`):
        ``‖(A(α) − EC)x‖²_P ≤ (1 − decay)‖x‖²_P`` and ``A(α) − EΛC`` non-expanding for the other
        corners Λ; None for a gain designed for the region alone.
    decay : float
        τ of (C).
    """

    E: np.ndarray
    P: np.ndarray
    G: np.ndarray
    T: np.ndarray
    limits: np.ndarray
    direction: np.ndarray
    periods: np.ndarray
    metric: np.ndarray | None = None
    decay: float = 0.0

    @property
    def radius(self) -> float:
        """The largest β with β·ξ₀ in ℰ: ``1/√(ξ₀ᵀPξ₀)``."""
        return float(1.0 / np.sqrt(self.direction @ self.P @ self.direction))

    def to_dict(self) -> dict:
        """JSON-ready content (``design.json``'s ``anti_windup``)."""
        data = {"kind": "static", "E": self.E.tolist(), "P": self.P.tolist(), "G": self.G.tolist(),
                "T": self.T.tolist(), "limits": self.limits.tolist(), "direction": self.direction.tolist(),
                "periods": self.periods.tolist()}
        if self.metric is not None:
            data["contraction"] = {"metric": self.metric.tolist(), "decay": self.decay}
        return data


def saturated_plant(spec) -> SaturatedPlant:
    """The plant of a tracking spec as :class:`SaturatedPlant` (references first, as the controller's)."""
    if spec.kind != "tracking":
        raise SpecError("problem.anti_windup = \"static\": implemented for kind = \"tracking\" only (the "
                        "region is maximised along the reference step); use anti_windup = \"none\"")
    plant, problem = spec.plant, spec.problem
    k = problem.tracked.shape[0]
    Cy = np.vstack([np.zeros((k, plant.A.shape[0])), plant.C])
    Dy = np.vstack([np.zeros((k, plant.B.shape[1])), plant.D])
    return SaturatedPlant(plant.A, plant.B, Cy, Dy, k)


def reference_direction(spec, controller_order: int) -> np.ndarray:
    """ξ₀ for tracking: the least-norm plant state with every tracked signal M x at 1, controller at rest."""
    M = spec.problem.tracked
    x = np.linalg.lstsq(M, np.ones(M.shape[0]), rcond=None)[0]
    return np.concatenate([x, np.zeros(controller_order)])


def symmetric_limits(controller: LPVController) -> np.ndarray:
    """Per output, the distance from 0 to the nearer actuator limit; SpecError if one has none."""
    limits = []
    for name, pair in zip(controller.output_names, controller.output_limits or (None,) * controller.nu,
                          strict=True):
        if pair is None or not pair[0] < 0.0 < pair[1]:
            raise SpecError(f"problem.anti_windup = \"static\": output {name} needs actuator limits with "
                            "min < 0 < max ([[plant.inputs]] min and max)")
        limits.append(min(-pair[0], pair[1]))
    return np.array(limits)


def observer_gain(controller: LPVController) -> np.ndarray:
    """The observer (Hanus-type) baseline ``E = A(h_mid) Cᵀ(CCᵀ)⁻¹``: the state forgets u and takes sat(u)."""
    h_mid = 0.5 * (controller.polytope.h_min + controller.polytope.h_max)
    m = controller.matrices_at(h_mid)
    return m.A @ m.C.T @ np.linalg.inv(m.C @ m.C.T)


def closed_loops(plant: SaturatedPlant, controller: LPVController, periods: np.ndarray, E: np.ndarray
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(Â, B_ψ)`` at each period: ``Â = (A_cl − I)/h`` and B_ψ of the module doc (with −E)."""
    A_p, B_p = zoh_periods(plant.A, plant.B, np.asarray(periods, dtype=float))
    n = plant.order
    loops = []
    for h, Ap, Bp in zip(periods, A_p, B_p, strict=True):
        m = controller.matrices_at(float(h))
        nc = m.A.shape[0]
        By = m.B
        top = np.hstack([(Ap - np.eye(n)) / h, Bp @ m.C / h])
        bottom = np.hstack([By @ plant.Cy / h, (m.A - np.eye(nc) + By @ plant.Dy @ m.C) / h])
        B_psi = np.vstack([-Bp, -By @ plant.Dy - E])
        loops.append((np.vstack([top, bottom]), B_psi))
    return loops


def decrease_margins(plant: SaturatedPlant, controller: LPVController, aw: AntiWindup,
                     periods: np.ndarray, loops: list[tuple[np.ndarray, np.ndarray]] | None = None
                     ) -> np.ndarray:
    """Largest eigenvalue of (D)/h, Jacobi-scaled, at each period: negative where V decreases.

    (D) is evaluated in the coordinates ζ = Lᵀξ, P = LLᵀ (there P = I: cond(P) reaches 1e10 on the
    pendulum, and in ξ its small margins drown in rounding), and ``(A_clᵀPA_cl − P)/h`` as
    ``ÂᵀP + PÂ + hÂᵀPÂ`` (no cancellation as h → 0). ``loops``: :func:`closed_loops` of ``periods``
    with ``aw.E``, if already computed (the plant's matrix exponentials are most of the cost).
    """
    L = np.linalg.cholesky(aw.P)
    L_inv_T = np.linalg.inv(L.T)
    G = aw.G @ L_inv_T
    T = np.diag(aw.T)
    out = []
    if loops is None:
        loops = closed_loops(plant, controller, periods, aw.E)
    for h, (Ah, Bpsi) in zip(periods, loops, strict=True):
        Az = L.T @ Ah @ L_inv_T
        Bz = L.T @ Bpsi
        A = np.eye(Az.shape[0]) + h * Az
        top_left = Az.T + Az + h * Az.T @ Az
        top_right = (A.T @ Bz + G.T @ T) / h
        bottom = (Bz.T @ Bz - 2.0 * T) / h
        M = np.block([[top_left, top_right], [top_right.T, bottom]])
        M = 0.5 * (M + M.T)
        d = 1.0 / np.sqrt(np.maximum(np.abs(np.diag(M)), 1e-300))
        out.append(float(np.linalg.eigvalsh(d[:, None] * M * d[None, :])[-1]))
    return np.array(out)


def region_margins(controller: LPVController, aw: AntiWindup, plant_order: int) -> np.ndarray:
    """Per output j, ``1 − (K_u − G)_j P⁻¹ (K_u − G)_jᵀ / u_j²``: ≥ 0 where ℰ is in the polyhedron."""
    Ku = np.hstack([np.zeros((controller.nu, plant_order)), controller.vertices[0].C])
    rows = Ku - aw.G
    L = np.linalg.cholesky(aw.P)
    v = np.linalg.solve(L, rows.T)
    return 1.0 - np.sum(v * v, axis=0) / aw.limits ** 2


def _scaling(loops: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """R with RᵀR ∝ Σ_h X_h, X_h the continuous Lyapunov solution of Â(h): the coordinates of the solve."""
    from scipy.linalg import solve_continuous_lyapunov

    N = loops[0][0].shape[0]
    X = np.zeros((N, N))
    for Ah, _ in loops:
        try:
            X += solve_continuous_lyapunov(Ah.T, -np.eye(N))
        except (np.linalg.LinAlgError, ValueError):
            return np.eye(N)
    X = 0.5 * (X + X.T)
    if not np.all(np.isfinite(X)) or np.linalg.eigvalsh(X)[0] <= 0.0:
        return np.eye(N)
    return np.linalg.cholesky(X / np.linalg.norm(X, 2)).T


def solve_region(plant: SaturatedPlant, controller: LPVController, periods: np.ndarray, limits: np.ndarray,
                 direction: np.ndarray, E_fixed: np.ndarray | None, solver: str,
                 start: np.ndarray | None = None,
                 contraction: "Contraction | None" = None,
                 margins: tuple[float, ...] = LMI_MARGINS) -> AntiWindup | None:
    """The LMIs on ``periods`` in the coordinates of :func:`_scaling`, then in those of the region found.

    ``E_fixed``: the region of that gain (None: E designed too); ``start``: a P whose coordinates the
    first solve uses; ``contraction``: E is also asked to satisfy (C) for a fixed metric, with fixed
    sector multipliers (:class:`Contraction`); ``margins``: the solves' margins (one solve each).
    Returns None if no solve succeeded.

    The second and third solves (:data:`LMI_MARGINS`) are in ζ = Rξ with RᵀR ∝ the P just found: the
    optimal ℰ is thin (cond(P) ~ 1e10 on the pendulum) and the solver's absolute accuracy is then
    comparable to its thin axes; in the coordinates of the last ℰ it is about a ball.
    """
    loops = closed_loops(plant, controller, periods, np.zeros((controller.nx, controller.nu))
                         if E_fixed is None else E_fixed)
    R = _scaling(loops) if start is None else np.linalg.cholesky(start).T
    best = None
    for margin in margins:
        found = _solve_in(plant, controller, periods, limits, direction, E_fixed, solver, loops, R, margin,
                          contraction)
        if found is None:  # the next margin from the same coordinates (the unit-free pendulum's first
            continue       # solve at 1e-7 fails, the one at 1e-6 gives the region)
        best = found
        try:
            R = np.linalg.cholesky(found.P).T * found.radius
        except np.linalg.LinAlgError:
            break
    return best


def _solve_in(plant: SaturatedPlant, controller: LPVController, periods: np.ndarray, limits: np.ndarray,
              direction: np.ndarray, E_fixed: np.ndarray | None, solver: str,
              loops: list[tuple[np.ndarray, np.ndarray]], R: np.ndarray, margin: float,
              contraction: "Contraction | None" = None) -> AntiWindup | None:
    import cvxpy as cp

    n, nc, nu = plant.order, controller.nx, controller.nu
    N = n + nc
    R_inv = np.linalg.inv(R)
    W = cp.Variable((N, N), symmetric=True)
    Y = cp.Variable((nu, N))
    mu = cp.Variable()
    constraints = []
    if contraction is None:
        s = cp.Variable(nu)
        S = cp.diag(s)
        X = cp.Variable((nc, nu)) if E_fixed is None else None
        constraints.append(s >= 1e-12)
    else:  # S fixed (the sector multipliers of a region found before): X = E S is linear in E
        s, S = contraction.multipliers, np.diag(contraction.multipliers)
        E_var = cp.Variable((nc, nu))
        X = E_var @ S
        constraints += contraction_constraints([v.A for v in controller.vertices], controller.vertices[0].C,
                                               E_var, contraction.metric, contraction.decay,
                                               contraction.margin)
    Ku = np.hstack([np.zeros((nu, n)), controller.vertices[0].C]) @ R_inv
    for h, (Ah, Bpsi) in zip(periods, loops, strict=True):
        Az = R @ Ah @ R_inv
        BS = R @ Bpsi @ S if X is None else R @ Bpsi @ S - R[:, n:] @ X
        rh = float(np.sqrt(h))
        M = cp.bmat([[Az @ W + W @ Az.T, BS + Y.T, rh * W @ Az.T],
                     [BS.T + Y, -2.0 * h * S, rh * BS.T],
                     [rh * Az @ W, rh * BS, -W]])
        constraints.append(0.5 * (M + M.T) << -margin * np.eye(2 * N + nu))
    for j in range(nu):
        row = Ku[j:j + 1] @ W - Y[j:j + 1]
        Rg = cp.bmat([[W, row.T], [row, cp.reshape(mu * limits[j] ** 2, (1, 1), order="C")]])
        constraints.append(0.5 * (Rg + Rg.T) >> 0)
    z0 = (R @ direction)[:, None]
    constraints.append(cp.bmat([[np.ones((1, 1)), z0.T], [z0, W]]) >> 0)
    # An upper bound on W keeps the optimum finite: without it ℰ may grow without limit in the
    # directions the limits do not see, and the interior-point method stalls (InsufficientProgress).
    constraints.append(W << SHAPE_BOUND * float(np.sum(z0 * z0)) * np.eye(N))
    problem = cp.Problem(cp.Minimize(mu), constraints)
    options = ({"max_iter": 400, "tol_gap_rel": 1e-6, "tol_feas": 1e-7, "tol_gap_abs": 1e-9,
                "tol_ktratio": 1e-5} if solver == "CLARABEL" else {})
    try:
        with warnings.catch_warnings():  # an inaccurate first solve is expected: the next is polished
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=solver, **options)
    except cp.error.SolverError:
        return None
    if problem.status not in ("optimal", "optimal_inaccurate") or mu.value is None or mu.value <= 0:
        return None
    scale = float(mu.value)
    W_xi = R_inv @ (W.value / scale) @ R_inv.T
    W_xi = 0.5 * (W_xi + W_xi.T)
    try:
        P = np.linalg.inv(W_xi)
    except np.linalg.LinAlgError:
        return None
    P = 0.5 * (P + P.T)
    G = (Y.value / scale) @ R_inv.T @ P
    s_value = np.asarray(s if contraction is not None else s.value, dtype=float)
    T = 1.0 / np.maximum(s_value / scale, 1e-300)
    E = (E_fixed if X is None else E_var.value if contraction is not None
         else X.value / (s_value[None, :]))
    return AntiWindup(np.array(E, dtype=float), P, G, T, limits, direction, np.asarray(periods, dtype=float))


def design_antiwindup(plant: SaturatedPlant, controller: LPVController, direction: np.ndarray,
                      limits: np.ndarray, E_fixed: np.ndarray | None = None,
                      solver: str = "CLARABEL", start: np.ndarray | None = None,
                      margins: tuple[float, ...] = LMI_MARGINS) -> AntiWindup:
    """E (or, with ``E_fixed``, only the region of that gain) maximising ℰ along ``direction``.

    The LMIs of the module doc on :data:`SYNTHESIS_GRID` periods; the periods of a
    :data:`CHECK_GRID`-point check where (D) fails are added and the LMIs solved again, at most
    :data:`CUTTING_ROUNDS` times. ``start`` (a P) gives the coordinates of the first solve (the region
    of another gain: the regions of fixed gains solve more reliably from there); ``margins`` those of
    :func:`solve_region` (from a nearby region's P one solve at the last margin suffices). The region is then
    shrunk, if need be, until ℰ lies in the polyhedron (:func:`region_margins` ≥ 0).

    Raises
    ------
    InfeasibleError
        The solver found no solution, or (D) still fails on the dense grid after the last round.
    """
    h_min, h_max = controller.polytope.h_min, controller.polytope.h_max
    periods = np.linspace(h_min, h_max, SYNTHESIS_GRID)
    check = np.linspace(h_min, h_max, CHECK_GRID)
    for _ in range(CUTTING_ROUNDS + 1):
        aw = solve_region(plant, controller, periods, limits, direction, E_fixed, solver, start,
                          margins=margins)
        if aw is None:
            raise InfeasibleError(f"problem.anti_windup: the anti-windup LMI ({solver}) found no solution on "
                                  f"{len(periods)} periods; use anti_windup = \"none\"")
        margins = decrease_margins(plant, controller, aw, check)
        failing = check[margins >= -CHECK_TOLERANCE]
        if failing.size == 0:
            region = region_margins(controller, aw, plant.order)
            if np.any(region < REGION_SLACK):  # solver tolerance: shrink ℰ into the polyhedron
                factor = float(1.0 - region.min() + REGION_SLACK)  # (D) is homogeneous in (P, T)
                aw = AntiWindup(aw.E, aw.P * factor, aw.G, aw.T * factor, aw.limits, aw.direction, aw.periods,
                                aw.metric, aw.decay)
            return aw
        worst = failing[np.argsort(margins[margins >= -CHECK_TOLERANCE])[-4:]]
        periods = np.unique(np.concatenate([periods, worst]))
    raise InfeasibleError("problem.anti_windup: the Lyapunov decrease of the anti-windup loop fails between "
                          f"the grid periods after {CUTTING_ROUNDS} added rounds; use anti_windup = \"none\"")
