"""Checked infeasibility (Farkas) certificates of conic problems in Clarabel's standard form.

Clarabel solves ``min cᵀx + ½xᵀPx  s.t.  Ax + s = b,  s ∈ K`` with K a product of the zero cone, the
non-negative orthant, second-order cones and PSD cones (upper triangle, column-wise, off-diagonal
entries scaled by √2: an isometry). A certificate of **primal infeasibility** is a z with

    Aᵀz = 0,    bᵀz < 0,    z ∈ K*        (K* = free × R₊ × SOC × PSD),

because a feasible (x, s) would give ``0 > bᵀz = xᵀAᵀz + sᵀz = sᵀz >= 0``. A solver's z is only
approximate, so it is checked here to tolerances scaled by the data: ``‖Aᵀz‖ <= tol·‖A‖·‖z‖``,
``bᵀz <= −tol·‖b‖·‖z‖`` and a distance to K* of at most ``tol·‖z‖``. The check also reports what the
approximate z still proves exactly: with z scaled to ``bᵀz = −1``, ``r = Aᵀz`` and ``z₋`` its part
outside K*, every feasible point has ``‖r‖‖x‖ + ‖z₋‖(‖b‖ + ‖A‖‖x‖) >= 1``, so none lies in the ball
``‖x‖ < excluded_radius``. lpvgen says "infeasible" only on a certificate that passes this check.
"""

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

log = logging.getLogger(__name__)

#: Relative tolerance of the certificate check (Clarabel's own tol_infeas_rel is 1e-8).
CERTIFICATE_TOLERANCE = 1e-7


@dataclass(frozen=True, eq=False)
class ConicData:
    """``Ax + s = b, s ∈ K`` with the cone sizes in Clarabel's order (zero, nonneg, soc..., psd...)."""

    A: sp.csc_matrix
    b: np.ndarray
    zero: int
    nonneg: int
    soc: tuple[int, ...]
    psd: tuple[int, ...]

    @classmethod
    def from_cvxpy(cls, problem) -> "ConicData":
        """The data cvxpy passes to Clarabel for ``problem`` (only these four cone kinds)."""
        import cvxpy as cp

        data = problem.get_problem_data(cp.CLARABEL)[0]
        dims = data["dims"]
        if dims.exp or dims.p3d or getattr(dims, "pnd", None):
            raise ValueError("only zero, non-negative, second-order and PSD cones are checked")
        return cls(sp.csc_matrix(data["A"]), np.asarray(data["b"], dtype=float), int(dims.zero),
                   int(dims.nonneg), tuple(int(d) for d in dims.soc), tuple(int(d) for d in dims.psd))

    def cones(self) -> list:
        """The cones as Clarabel objects."""
        import clarabel

        cones = []
        if self.zero:
            cones.append(clarabel.ZeroConeT(self.zero))
        if self.nonneg:
            cones.append(clarabel.NonnegativeConeT(self.nonneg))
        cones += [clarabel.SecondOrderConeT(d) for d in self.soc]
        cones += [clarabel.PSDTriangleConeT(d) for d in self.psd]
        return cones


@dataclass(frozen=True)
class FarkasCheck:
    """The check of a candidate certificate z (see the module docstring).

    Attributes
    ----------
    valid : bool
        All three conditions hold to :data:`CERTIFICATE_TOLERANCE`.
    dual_residual : float
        ``‖Aᵀz‖ / (‖A‖·‖z‖)``.
    objective : float
        ``bᵀz / (‖b‖·‖z‖)`` (negative for a certificate).
    cone_violation : float
        Distance of z to K*, over ``‖z‖``.
    excluded_radius : float
        No feasible x with ``‖x‖`` below this (exact consequence of z, ``0`` if it proves nothing).
    """

    valid: bool
    dual_residual: float
    objective: float
    cone_violation: float
    excluded_radius: float

    def describe(self) -> str:
        """One phrase for messages."""
        verdict = "checked" if self.valid else "rejected"
        return (f"Farkas certificate {verdict}: ‖Aᵀz‖/(‖A‖‖z‖) = {self.dual_residual:.1e}, "
                f"bᵀz/(‖b‖‖z‖) = {self.objective:.1e}, distance to K* {self.cone_violation:.1e}, "
                f"no solution with ‖x‖ < {self.excluded_radius:.3g}")


def _svec_to_matrix(v: np.ndarray, order: int) -> np.ndarray:
    """Clarabel's scaled upper triangle (column-wise) → symmetric matrix."""
    M = np.zeros((order, order))
    rows, cols = np.triu_indices(order)
    by_column = np.lexsort((rows, cols))  # column-wise order of the upper triangle
    rows, cols = rows[by_column], cols[by_column]
    values = np.where(rows == cols, v, v / np.sqrt(2.0))
    M[rows, cols] = values
    M[cols, rows] = values
    return M


def _soc_outside(v: np.ndarray) -> float:
    """Distance of v = (t, u) to the second-order cone ‖u‖ <= t."""
    t, norm_u = v[0], np.linalg.norm(v[1:])
    if norm_u <= t:
        return 0.0
    if norm_u <= -t:
        return float(np.linalg.norm(v))
    return float(abs(norm_u - t) / np.sqrt(2.0))


def dual_cone_violation(data: ConicData, z: np.ndarray) -> float:
    """Euclidean distance of z to K* (the zero cone's dual is free)."""
    squares = 0.0
    k = data.zero
    if data.nonneg:
        squares += float(np.sum(np.minimum(z[k:k + data.nonneg], 0.0) ** 2))
        k += data.nonneg
    for d in data.soc:
        squares += _soc_outside(z[k:k + d]) ** 2
        k += d
    for order in data.psd:
        size = order * (order + 1) // 2
        eig = np.linalg.eigvalsh(_svec_to_matrix(z[k:k + size], order))
        squares += float(np.sum(np.minimum(eig, 0.0) ** 2))  # svec is an isometry
        k += size
    return float(np.sqrt(squares))


def check_farkas(data: ConicData, z: np.ndarray, tolerance: float = CERTIFICATE_TOLERANCE) -> FarkasCheck:
    """Check the candidate infeasibility certificate z of ``data`` (see the module docstring)."""
    z = np.asarray(z, dtype=float)
    norm_z = float(np.linalg.norm(z))
    norm_A = float(sp.linalg.norm(data.A)) or 1.0
    norm_b = float(np.linalg.norm(data.b)) or 1.0
    if not np.all(np.isfinite(z)) or norm_z == 0.0:
        return FarkasCheck(False, float("inf"), 0.0, float("inf"), 0.0)
    r = data.A.T @ z
    bz = float(data.b @ z)
    outside = dual_cone_violation(data, z)
    residual, objective, violation = (float(np.linalg.norm(r)) / (norm_A * norm_z), bz / (norm_b * norm_z),
                                      outside / norm_z)
    radius = 0.0
    if bz < 0.0:  # scaled to bᵀz = −1
        r_n, out_n = float(np.linalg.norm(r)) / -bz, outside / -bz
        slack = 1.0 - out_n * norm_b
        radius = float("inf") if r_n + out_n * norm_A == 0.0 else max(slack, 0.0) / (r_n + out_n * norm_A)
    valid = residual <= tolerance and objective <= -tolerance and violation <= tolerance
    return FarkasCheck(bool(valid), residual, objective, violation, radius)


def infeasibility_certificate(problem, time_limit: float | None = None) -> tuple[str, FarkasCheck | None]:
    """Solve ``problem``'s conic data with Clarabel directly and check its certificate, if it returns one.

    Returns ``(status, check)``: Clarabel's status and the :class:`FarkasCheck` of its z when the status
    says primal infeasible (``None`` otherwise).
    """
    import clarabel

    from lpvgen.synthesis.lmi import SOLVER_OPTIONS

    data = ConicData.from_cvxpy(problem)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in SOLVER_OPTIONS["CLARABEL"].items():
        setattr(settings, key, value)
    if time_limit is not None:
        settings.time_limit = float(time_limit)
    n = data.A.shape[1]
    solver = clarabel.DefaultSolver(sp.csc_matrix((n, n)), np.zeros(n), data.A, data.b, data.cones(),
                                    settings)
    solution = solver.solve()
    status = str(solution.status)
    if "Infeasible" not in status or "Dual" in status:
        return status, None
    check = check_farkas(data, np.asarray(solution.z))
    log.info("Clarabel %s: %s", status, check.describe())
    return status, check


def synthesis_lmi_problem(dp, gamma: float | None, margin: float):
    """The LMIs (33)-(35) at γ with no bound on R̂, Ŝ: ``(problem, R̂, Ŝ, γ)``.

    With ``gamma = None`` γ is a variable and the problem minimises it (the bound-free γ infimum of the
    synthesis); with a number it is a feasibility problem.
    """
    import cvxpy as cp

    from lpvgen.synthesis.lmi import vertex_lmi_constraints

    n = dp.n
    variable = cp.Variable() if gamma is None else None
    level = variable if variable is not None else gamma
    R = cp.Variable((n, n), symmetric=True)
    S = cp.Variable((n, n), symmetric=True)
    eye = np.eye(n)
    coupling = cp.bmat([[R, eye], [eye, S]])
    constraints = vertex_lmi_constraints(dp, R, S, level, margin) + [(coupling + coupling.T) / 2 >> 0]
    objective = cp.Minimize(variable if variable is not None else 0)
    return cp.Problem(objective, constraints), R, S, variable


def prove_lmis_infeasible(dp, gamma: float | None = None, margin: float = 1e-8,
                          time_limit: float | None = None) -> tuple[str, FarkasCheck | None]:
    """Clarabel's status and checked certificate for "no R̂, Ŝ satisfy (33)-(35) at γ" (no ρ bound).

    ``gamma = None`` makes γ a free variable. A valid check proves that no common Lyapunov pair
    exists at this γ (at any γ) over the polytope's vertices, with the LMIs' strictness margin:
    no controller of lpvgen's (quadratic) kind achieves it, whatever ρ.
    """
    return infeasibility_certificate(synthesis_lmi_problem(dp, gamma, margin)[0], time_limit)
