"""A primal-dual interior-point method for small dense SDPs, on their normal equations.

It solves a :class:`~lpvgen.solvers.conic.ConicProblem` without zero cones: ``min qᵀx`` subject to
``A x + s = b``, ``s`` in a product of nonnegative and PSD-triangle cones. With ``F_ju = smat`` of
the rows of cone j in column u of A and ``B_j = smat`` of its rows of b, the PSD part reads
``S_j = B_j − Σ_u x_u F_ju ⪰ 0``.

Why it exists: lpvgen's per-vertex reconstruction SDPs and the certificate's fresh-Lyapunov SDP
have a few dozen to a few hundred unknowns and cones of order 10-50, and every cone depends on
every unknown. Clarabel's KKT system holds the Nesterov-Todd scaling of each PSD cone as a dense
block of d(d+1)/2 rows, factored by a sparse LDLᵀ: 6-11 ms an iteration on the pendulum's SDPs.
The normal equations of the same Newton step are one dense n×n matrix,
``H_uv = Σ_j ⟨F_ju, V_j F_jv V_j⟩`` with ``V_j = (R_j R_jᵀ)⁻¹``, formed by batched matrix
products (docs/benchmarks.md).

The method is the infeasible-start path-following method of CVXOPT's ``coneqp`` (L. Vandenberghe,
"The CVXOPT linear and quadratic cone program solvers", 2010) without a quadratic term or equality
constraints: Nesterov-Todd scaling, kept in factored form (``R_j`` with ``R_j⁻¹S_jR_j⁻ᵀ = R_jᵀZ_jR_j
= Λ_j`` diagonal) and updated from the scaled iterates; Mehrotra's predictor-corrector with
``σ = (1 − α + α²⟨Δs, Δz⟩/gap)³``; steps of 0.99 of the way to the boundary.

It detects no infeasibility. A problem it does not solve to the tolerances within
:data:`MAX_ITERATIONS` comes back with a status other than ``"optimal"`` and the caller solves it
with Clarabel instead (:func:`lpvgen.solvers.conic.solve_small`). Nothing it returns is trusted downstream
either: the reconstruction's controllers and the certificate's Lyapunov matrix are checked by
eigenvalues and proved as before.
"""

import logging
import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve, solve_triangular

from lpvgen.solvers.conic import ConicProblem, ConicResult, smat, svec

log = logging.getLogger(__name__)

#: The solver's name in solver reports and design.json.
NAME = "DENSE-IPM"
MAX_ITERATIONS = 100
#: Fraction of the step to the boundary of the cone.
STEP = 0.99
#: The tolerances of an ``"optimal"`` result: primal and dual residuals relative to
#: ``max(1, ‖b‖)`` and ``max(1, ‖q‖)``, and the duality gap, absolute or relative.
FEASIBILITY = 1e-9
GAP_ABSOLUTE = 1e-9
GAP_RELATIVE = 1e-9
#: When the method stalls (a step below :data:`SMALLEST_STEP`, a failed factorisation, the
#: iteration limit), a point within these is returned as ``"optimal_inaccurate"`` (Clarabel's
#: reduced tolerances).
REDUCED_FEASIBILITY = 1e-4
REDUCED_GAP = 5e-5
SMALLEST_STEP = 1e-8
#: The largest problems it takes: unknowns, and entries of the dense coefficient matrices F.
MAX_UNKNOWNS = 600
MAX_COEFFICIENTS = 4_000_000


def suitable(problem: ConicProblem) -> bool:
    """True when ``problem`` has no zero cone and its dense data is small enough for this method."""
    if any(kind == "zero" for kind, _ in problem.cones) or len(problem.q) > MAX_UNKNOWNS:
        return False
    entries = sum(dim * dim for kind, dim in problem.cones if kind == "psd")
    return len(problem.q) * entries <= MAX_COEFFICIENTS


@dataclass(frozen=True, eq=False)
class _Order:
    """The PSD cones of one order d: their rows of A and b as stacks of symmetric matrices."""

    rows: np.ndarray  # (k, d(d+1)/2): the rows of each cone in A and b
    F: np.ndarray  # (n, k, d, d): F[u, j] = smat(A[rows[j], u])
    B: np.ndarray  # (k, d, d)

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``Σ_u x_u F_ju`` for every cone j, shape (k, d, d)."""
        return np.tensordot(x, self.F, axes=1)

    def adjoint(self, Z: np.ndarray) -> np.ndarray:
        """``[Σ_j ⟨F_ju, Z_j⟩]_u``, shape (n,)."""
        return self.F.reshape(self.F.shape[0], -1) @ Z.ravel()

    def normal(self, V: np.ndarray) -> np.ndarray:
        """``H_uv = Σ_j ⟨F_ju, V_j F_jv V_j⟩``, shape (n, n)."""
        flat = self.F.reshape(self.F.shape[0], -1)
        return flat @ (V @ self.F @ V).reshape(flat.shape).T


class _Data:
    """The problem split by cone: PSD cones grouped by order, nonnegative rows together."""

    def __init__(self, problem: ConicProblem):
        A = problem.A.toarray()
        b = np.asarray(problem.b, dtype=float)
        by_order: dict[int, list[np.ndarray]] = {}
        linear: list[np.ndarray] = []
        start = 0
        for (kind, dim), count in zip(problem.cones, problem.cone_rows, strict=True):
            rows = np.arange(start, start + count)
            if kind == "psd":
                by_order.setdefault(dim, []).append(rows)
            else:
                linear.append(rows)
            start += count
        self.orders = []
        for _, blocks in sorted(by_order.items()):
            rows = np.array(blocks)
            self.orders.append(_Order(rows, smat(np.moveaxis(A[rows], -1, 0)), smat(b[rows])))
        self.linear_rows = np.concatenate(linear) if linear else np.zeros(0, int)
        self.a = A[self.linear_rows]
        self.b_linear = b[self.linear_rows]
        self.q = np.asarray(problem.q, dtype=float)
        self.rows_total = len(b)
        #: the degree of the cone (the number of eigenvalues): μ = gap / degree
        self.degree = sum(o.B.shape[0] * o.B.shape[1] for o in self.orders) + len(self.linear_rows)
        self.norm_b = max(1.0, float(np.linalg.norm(b)))
        self.norm_q = max(1.0, float(np.linalg.norm(self.q)))

    def apply(self, x):
        return [o.apply(x) for o in self.orders], self.a @ x

    def adjoint(self, Z, z):
        return sum((o.adjoint(Zj) for o, Zj in zip(self.orders, Z, strict=True)), self.a.T @ z)

    def normal(self, V, d):
        return sum((o.normal(Vj) for o, Vj in zip(self.orders, V, strict=True)),
                   (self.a.T / d**2) @ self.a)

    def stacked(self, S, s) -> np.ndarray:
        """The svec vector of all cones, in the problem's row order."""
        out = np.zeros(self.rows_total)
        for o, Sj in zip(self.orders, S, strict=True):
            out[o.rows] = svec(Sj)
        out[self.linear_rows] = s
        return out


class _Iterate:
    """x, and per cone its scaling R (``R⁻¹SR⁻ᵀ = RᵀZR = Λ``) with R⁻¹ and λ; for the LP rows s, z."""

    def __init__(self, x, R, R_inv, lam, s, z):
        self.x, self.R, self.R_inv, self.lam, self.s, self.z = x, R, R_inv, lam, s, z

    @classmethod
    def from_slacks(cls, x, S, Z, s, z) -> "_Iterate":
        R, R_inv, lam = [], [], []
        for Sj, Zj in zip(S, Z, strict=True):
            eye = np.eye(Sj.shape[-1])[None].repeat(len(Sj), 0)
            found = _scaling(eye, eye, np.ones(Sj.shape[:2]), Sj, Zj)
            R.append(found[0])
            R_inv.append(found[1])
            lam.append(found[2])
        return cls(x, R, R_inv, lam, s, z)

    def S(self):
        return [(R * lam[:, None, :]) @ np.swapaxes(R, 1, 2) for R, lam in zip(self.R, self.lam, strict=True)]

    def Z(self):
        return [np.swapaxes(Ri, 1, 2) @ (lam[:, :, None] * Ri) for Ri, lam in zip(self.R_inv, self.lam,
                                                                                   strict=True)]

    def gap(self) -> float:
        return float(sum(np.sum(lam**2) for lam in self.lam) + self.s @ self.z)


def _scaling(R, R_inv, lam, S_relative, Z_relative):
    """The NT scaling after a step, from the scaled slacks ``Λ^{1/2} P Λ^{1/2}`` (P = S_relative, Z_relative).

    In the coordinates of the current scaling (R, λ) the new slacks are ``S̃ = Λ^{1/2}P_sΛ^{1/2}`` and
    ``Z̃ = Λ^{1/2}P_zΛ^{1/2}``, with ``P = I + αΛ^{-1/2}ΔΛ^{-1/2}`` well conditioned even when λ spans
    decades (so their Cholesky factors are taken, not those of S̃ and Z̃). With ``S̃ = L₁L₁ᵀ``,
    ``Z̃ = L₂L₂ᵀ`` and ``L₂ᵀL₁ = UΛ'Vᵀ``, the new ``R' = R L₁ V Λ'^{-1/2}``. Raises LinAlgError when a
    slack is not positive definite.
    """
    root = np.sqrt(lam)
    Ls = np.linalg.cholesky(S_relative)
    Lz = np.linalg.cholesky(Z_relative)
    L1 = root[:, :, None] * Ls
    L2 = root[:, :, None] * Lz
    _, lam_new, Vt = np.linalg.svd(np.swapaxes(L2, 1, 2) @ L1)
    if not np.all(lam_new > 0):
        raise LinAlgError("a slack on the boundary")
    inverse_root = 1.0 / np.sqrt(lam_new)
    R_new = R @ L1 @ np.swapaxes(Vt, 1, 2) * inverse_root[:, None, :]
    eye = np.eye(Ls.shape[-1])
    Ls_inv = np.stack([solve_triangular(L, eye, lower=True) for L in Ls])
    # L₁⁻¹ = L_s⁻¹ Λ^{-1/2}
    R_inv_new = np.sqrt(lam_new)[:, :, None] * (Vt @ (Ls_inv / root[:, None, :]) @ R_inv)
    if not (np.all(np.isfinite(R_new)) and np.all(np.isfinite(R_inv_new))):
        raise LinAlgError("scaling not finite")
    return R_new, R_inv_new, lam_new


def _max_step(lam_list, dS, lam_lin, ds) -> float:
    """The largest α with ``Λ + αΔ ⪰ 0`` in every cone (Δ in scaled coordinates); inf if unbounded."""
    worst = 0.0
    for lam, D in zip(lam_list, dS, strict=True):
        root = 1.0 / np.sqrt(lam)
        worst = max(worst, float(-np.linalg.eigvalsh(root[:, :, None] * D * root[:, None, :])[:, 0].min()))
    if len(lam_lin):
        worst = max(worst, float(np.max(-ds / lam_lin)))
    return np.inf if worst <= 0.0 else 1.0 / worst


def _start(data: _Data, H0) -> _Iterate:
    """CVXOPT's starting point: least squares x and least-norm z, shifted into the cones."""
    Bs = [o.B for o in data.orders]
    x = cho_solve(H0, data.adjoint(Bs, data.b_linear))
    applied, applied_lin = data.apply(x)
    S = [B - G for B, G in zip(Bs, applied, strict=True)]
    s = data.b_linear - applied_lin
    w = cho_solve(H0, data.q)
    applied, applied_lin = data.apply(w)
    Z = [-G for G in applied]
    z = -applied_lin

    def shifted(M, v):
        eigen = [np.linalg.eigvalsh(Mj)[:, 0].min() for Mj in M] + ([v.min()] if len(v) else [])
        worst = -min(eigen)
        size = np.sqrt(sum(np.sum(Mj**2) for Mj in M) + v @ v)
        if worst >= -1e-8 * max(size, 1.0):
            M = [Mj + (1.0 + worst) * np.eye(Mj.shape[-1]) for Mj in M]
            v = v + (1.0 + worst)
        return M, v

    S, s = shifted(S, s)
    Z, z = shifted(Z, z)
    return _Iterate.from_slacks(x, S, Z, s, z)


def solve(problem: ConicProblem, time_limit: float | None = None,
          max_iterations: int = MAX_ITERATIONS) -> ConicResult:
    """Solve ``problem`` (see :func:`suitable`) by the dense normal-equations interior-point method.

    Parameters
    ----------
    problem : ConicProblem
        The data; it must be :func:`suitable`.
    time_limit : float, optional
        Wall-time limit (s); past it the status is ``"user_limit"``.
    max_iterations : int
        Iteration limit.

    Returns
    -------
    ConicResult
        ``status`` is ``"optimal"`` within the tolerances (:data:`FEASIBILITY`, :data:`GAP_ABSOLUTE`,
        :data:`GAP_RELATIVE`), ``"optimal_inaccurate"`` within the reduced ones when the method
        stalls, else ``"user_limit"`` or ``"solver_error: …"``. ``solve_time`` is the wall time of
        the solve; s and z are in the problem's row order. The result does not depend on the number
        of BLAS threads: the solve runs with one.
    """
    from threadpoolctl import threadpool_limits

    # One BLAS thread: the normal matrix is a product with a long inner dimension, and OpenBLAS's
    # threaded product rounds differently with the number of threads, which moved the pendulum's
    # γ_certified by 2e-6 between 1 and 2 threads. At these sizes one thread costs nothing.
    with threadpool_limits(limits=1, user_api="blas"):
        return _solve(problem, time_limit, max_iterations)


def _solve(problem: ConicProblem, time_limit: float | None, max_iterations: int) -> ConicResult:
    start = time.perf_counter()
    if not suitable(problem):
        raise ValueError("dense_sdp.solve: the problem has a zero cone or is too large (see suitable())")
    data = _Data(problem)

    def result(status, point, iterations, residuals):
        present = point is not None
        x = point.x if present else None
        seconds = time.perf_counter() - start
        return ConicResult(status=status, x=x,
                           s=data.stacked(point.S(), point.s) if present else None,
                           z=data.stacked(point.Z(), point.z) if present else None,
                           objective=float(data.q @ x) if present else None, iterations=iterations,
                           solve_time=seconds, wall_time=seconds, residuals=residuals)

    try:
        H0 = cho_factor(data.normal([np.eye(o.B.shape[-1])[None].repeat(len(o.B), 0) for o in data.orders],
                                    np.ones(len(data.linear_rows))))
        point = _start(data, H0)
    except LinAlgError as error:
        return result(f"solver_error: {NAME} start: {error}", None, 0, {})
    best = None
    status = "user_limit"
    for iteration in range(max_iterations + 1):
        S, Z = point.S(), point.Z()
        applied, applied_lin = data.apply(point.x)
        r_Z = [Sj + Gj - Bj for Sj, Gj, Bj in zip(S, applied, (o.B for o in data.orders), strict=True)]
        r_z = point.s + applied_lin - data.b_linear
        r_x = data.adjoint(Z, point.z) + data.q
        gap = point.gap()
        p_cost = float(data.q @ point.x)
        d_cost = -float(sum(np.sum(o.B * Zj) for o, Zj in zip(data.orders, Z, strict=True))
                        + data.b_linear @ point.z)
        p_res = np.sqrt(sum(np.sum(R**2) for R in r_Z) + r_z @ r_z) / data.norm_b
        d_res = float(np.linalg.norm(r_x)) / data.norm_q
        relative_gap = gap / max(abs(p_cost), abs(d_cost), 1e-300)
        residuals = {"r_prim": float(p_res), "r_dual": d_res, "gap": gap}
        if max(p_res, d_res) <= REDUCED_FEASIBILITY and min(gap, relative_gap) <= REDUCED_GAP:
            best = (point, iteration, residuals)
        if max(p_res, d_res) <= FEASIBILITY and (gap <= GAP_ABSOLUTE or relative_gap <= GAP_RELATIVE):
            return result("optimal", point, iteration, residuals)
        if iteration == max_iterations:
            break
        if time_limit is not None and time.perf_counter() - start > time_limit:
            break
        try:
            with np.errstate(all="ignore"):
                point = _step(data, point, r_Z, r_z, r_x, gap)
        except (LinAlgError, ValueError, _StalledError) as error:
            status = f"solver_error: {NAME}: {error}"
            break
    if best is not None:
        return result("optimal_inaccurate", *best)
    return result(status, None, iteration, residuals)


class _Normal:
    """The normal-equations matrix H, factored for solves: Cholesky after a Jacobi scaling.

    Near the optimum H's condition grows like 1/μ; the diagonal scaling takes the part of it that
    comes from unknowns of different sizes. If the Cholesky factorisation still fails, an
    eigen-decomposition with the eigenvalues below ``1e-14·λ_max`` dropped (the least-norm step).
    """

    def __init__(self, H: np.ndarray):
        H = (H + H.T) / 2
        diagonal = np.diag(H)
        if not np.all(diagonal > 0):
            raise LinAlgError("the normal matrix has a zero column")
        self.scale = 1.0 / np.sqrt(diagonal)
        scaled = self.scale[:, None] * H * self.scale[None, :]
        try:
            self.factor = cho_factor(scaled)
            self.eigen = None
        except LinAlgError:
            values, vectors = np.linalg.eigh(scaled)
            keep = values > 1e-14 * values[-1]
            self.factor = None
            self.eigen = (values[keep], vectors[:, keep])

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``H⁻¹ rhs`` (the least-norm solution in the scaled coordinates when H was singular)."""
        scaled = self.scale * rhs
        if self.factor is not None:
            return self.scale * cho_solve(self.factor, scaled)
        values, vectors = self.eigen
        return self.scale * (vectors @ ((vectors.T @ scaled) / values))


class _StalledError(Exception):
    """The step to the boundary is too short to make progress."""


def _step(data: _Data, point: _Iterate, r_Z, r_z, r_x, gap: float) -> _Iterate:
    """One predictor-corrector step from ``point`` with residuals ``r_Z`` (PSD), ``r_z`` (LP), ``r_x``."""
    V = [np.swapaxes(Ri, 1, 2) @ Ri for Ri in point.R_inv]
    lam_lin = np.sqrt(point.s * point.z)
    d = np.sqrt(point.s / point.z)
    H = _Normal(data.normal(V, d))
    R_T = [np.swapaxes(R, 1, 2) for R in point.R]
    # V r_Z V and the LP's r_z/d², the residual part of Δz, computed once
    VrV = [Vj @ rj @ Vj for Vj, rj in zip(V, r_Z, strict=True)]

    def direction(Q, q_lin):
        """Δx and the scaled Δs̃, Δz̃ with ``Δs̃ + Δz̃ = Q`` (Q the scaled complementarity target)."""
        T = [np.swapaxes(Ri, 1, 2) @ Qj @ Ri + W for Ri, Qj, W in zip(point.R_inv, Q, VrV, strict=True)]
        t = q_lin / d + r_z / d**2
        dx = H.solve(-r_x - data.adjoint(T, t))
        applied, applied_lin = data.apply(dx)
        dS = [-rj - Gj for rj, Gj in zip(r_Z, applied, strict=True)]
        dZ = [Tj + Vj @ Gj @ Vj for Tj, Vj, Gj in zip(T, V, applied, strict=True)]
        ds = -r_z - applied_lin
        dz = t + (data.a @ dx) / d**2
        dS_scaled = [Ri @ D @ np.swapaxes(Ri, 1, 2) for Ri, D in zip(point.R_inv, dS, strict=True)]
        dZ_scaled = [Rt @ D @ R for Rt, D, R in zip(R_T, dZ, point.R, strict=True)]
        return dx, dS_scaled, dZ_scaled, ds / d, dz * d

    # predictor: Δs̃ + Δz̃ = −Λ
    affine = direction([-_diag(lam) for lam in point.lam], -lam_lin)
    _, dSa, dZa, dsa, dza = affine
    alpha = min(1.0, _max_step(point.lam, dSa, lam_lin, dsa), _max_step(point.lam, dZa, lam_lin, dza))
    product = float(sum(np.sum(a * b) for a, b in zip(dSa, dZa, strict=True)) + dsa @ dza)
    sigma = min(1.0, max(0.0, 1.0 - alpha + product / gap * alpha**2)) ** 3
    mu = gap / data.degree
    # corrector: Λ∘(Δs̃ + Δz̃) = −Λ² + σμI − Δs̃ₐ∘Δz̃ₐ, solved entrywise: Q_ij = 2D_ij / (λ_i + λ_j)
    Q = []
    for lam, a, b in zip(point.lam, dSa, dZa, strict=True):
        D = -(a @ b + np.swapaxes(a @ b, 1, 2)) / 2 + _diag(sigma * mu - lam**2)
        Q.append(2.0 * D / (lam[:, :, None] + lam[:, None, :]))
    q_lin = (sigma * mu - lam_lin**2 - dsa * dza) / lam_lin if len(lam_lin) else lam_lin
    dx, dS, dZ, ds, dz = direction(Q, q_lin)
    alpha = min(1.0, STEP * min(_max_step(point.lam, dS, lam_lin, ds), _max_step(point.lam, dZ, lam_lin, dz)))
    if alpha < SMALLEST_STEP:
        raise _StalledError(f"step {alpha:.1e}")
    R, R_inv, lam = [], [], []
    for Rj, Rij, lj, Sj, Zj in zip(point.R, point.R_inv, point.lam, dS, dZ, strict=True):
        found = _scaling(Rj, Rij, lj, _relative(lj, Sj, alpha), _relative(lj, Zj, alpha))
        R.append(found[0])
        R_inv.append(found[1])
        lam.append(found[2])
    new = _Iterate(point.x + alpha * dx, R, R_inv, lam, point.s + alpha * ds * d, point.z + alpha * dz / d)
    if not (np.all(np.isfinite(new.x)) and np.all(new.s > 0) and np.all(new.z > 0)):
        raise _StalledError("the iterate left the cone")
    return new


def _relative(lam: np.ndarray, D: np.ndarray, alpha: float) -> np.ndarray:
    """``I + αΛ^{-1/2}ΔΛ^{-1/2}`` (symmetrised): the scaled slack after a step, relative to Λ."""
    root = 1.0 / np.sqrt(lam)
    scaled = root[:, :, None] * D * root[:, None, :]
    return np.eye(lam.shape[-1])[None] + alpha * (scaled + np.swapaxes(scaled, 1, 2)) / 2


def _diag(values: np.ndarray) -> np.ndarray:
    """Diagonal matrices (k, d, d) of the rows of ``values`` (k, d)."""
    return values[:, :, None] * np.eye(values.shape[-1])[None]


#: Statuses of a usable solution (a point the caller checks and proves itself).
SOLVED = ("optimal", "optimal_inaccurate")


def solve_or_clarabel(problem: ConicProblem, clarabel_settings: dict,
                      time_limit: float | None = None) -> tuple[ConicResult, str]:
    """Solve by this method where it is :func:`suitable` and reaches :data:`SOLVED`, else by Clarabel.

    Parameters
    ----------
    problem : ConicProblem
        The data.
    clarabel_settings : dict
        Clarabel's settings for this stage, used when Clarabel solves it.
    time_limit : float, optional
        Wall-time limit (s) of both attempts together.

    Returns
    -------
    result : ConicResult
        The solution. When Clarabel ran after a failed attempt here, its ``solve_time`` and
        ``wall_time`` include the attempt, so the design's solver time counts both.
    solver : str
        Whose point it is: :data:`NAME` or ``"CLARABEL"``.
    """
    from dataclasses import replace

    from lpvgen.solvers.conic import solve as clarabel_solve

    spent = 0.0
    if suitable(problem):
        result = solve(problem, time_limit)
        if result.status in SOLVED:
            return result, NAME
        log.info("%s: %s after %d iterations; solving with Clarabel", NAME, result.status, result.iterations)
        spent = result.wall_time
        if time_limit is not None:
            time_limit = max(time_limit - spent, 0.0)
    result = clarabel_solve(problem, clarabel_settings, time_limit)
    if spent:
        result = replace(result, solve_time=(result.solve_time or 0.0) + spent,
                         wall_time=result.wall_time + spent)
    return result, "CLARABEL"
