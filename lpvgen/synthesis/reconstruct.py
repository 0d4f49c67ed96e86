"""Vertex controllers Θ_i from R̂, Ŝ (docs/numerics.md §4), in δ-form, and the implemented controller.

With ``X̂ = R̂`` and ``Ŷ = Ŝ`` fixed, the closed-loop δ bounded-real LMI becomes, after the congruence
``Π₁ = [[X̂, I], [Mᵀ, 0]]`` (``M Nᵀ = I − X̂Ŷ``), an LMI in the transformed controller variables
``(Â_K, B̂_K, Ĉ_K, D̂_K)`` of each vertex (the continuous-time change of variables of Gahinet-Chilali
applied to the δ-plant):

``[[𝒜 + 𝒜ᵀ, ℬ, 𝒞ᵀ, √h 𝒜ᵀ], [ℬᵀ, −γI, 𝒟ᵀ, √h ℬᵀ], [𝒞, 𝒟, −γI, 0], [√h 𝒜, √h ℬ, 0, −𝒫]] ≺ 0``,
``𝒜 = [[ÂX̂ + B̂2Ĉ_K, Â + B̂2D̂_KC2], [Â_K, ŶÂ + B̂_KC2]]``, ``ℬ = [[B̂1 + B̂2D̂_KD21], [ŶB̂1 + B̂_KD21]]``,
``𝒞 = [C1X̂ + D12Ĉ_K, C1 + D12D̂_KC2]``, ``𝒟 = D11 + D12D̂_KD21``, ``𝒫 = [[X̂, I], [I, Ŷ]]``.

It is solved per vertex: in closed form (the central solution of the elimination lemma,
:mod:`lpvgen.synthesis.explicit`) when that solution passes an eigenvalue check, else by one SDP minimising
γ_i. Because B2, C2, D12, D21 are constant (A2) the closed loop is affine in the controller, so
``K(α) = Σ α_i Θ_i`` keeps the bound over the polytope with the common Lyapunov matrix. The
controller matrices follow by inverting the change of variables.
"""

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lpvgen.runtime.errors import InfeasibleError
from lpvgen.synthesis.controller import VertexMatrices
from lpvgen.synthesis.explicit import AffineLmi, affine_cov_lmi, central_controller
from lpvgen.synthesis.lmi import (
    DIRECT_SOLVERS,
    DeltaPlant,
    LmiSolution,
    SolverReport,
    run_conic,
    run_solver,
    sdp_solver_for,
)
from lpvgen.synthesis.lyapunov import (
    factor_coupling,
    psd_sqrt,
    scaled_max_eigenvalue,
    smallest_gamma,
    threshold_gamma,
)

if TYPE_CHECKING:  # conic is imported where an SDP is built
    from lpvgen.solvers.conic import ConicProblem, Variable

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Reconstruction:
    """The raw vertex controllers K_i (synthesis coordinates) and the per-vertex γ_i.

    ``reports`` holds one solver report per SDP solved (none for an explicit vertex); ``methods``
    says per vertex how K_i was found: ``"explicit"`` or ``"sdp"``.
    """

    vertex_controllers: tuple[VertexMatrices, ...]
    vertex_gammas: tuple[float, ...]
    reports: tuple[SolverReport, ...]
    methods: tuple[str, ...] = ()


def _cov_lmi(dp: DeltaPlant, i: int, roots: tuple[np.ndarray, ...], At, Bt, Ct, DK, gamma):
    """The δ change-of-variables LMI of vertex i after the congruence ``D = diag(X̂^{-1/2}, Ŷ^{-1/2})``.

    The variables are scaled alike: ``Â_K = Ŷ^{1/2} Ã X̂^{1/2}``,
    ``B̂_K = Ŷ^{1/2} B̃``, ``Ĉ_K = C̃ X̂^{1/2}``. Then ``Dᵀ𝒫D = [[I, X̂^{-1/2}Ŷ^{-1/2}], [·, I]]`` has
    eigenvalues in ``1 ± 1/σ``: the LMI is well scaled even when X̂ and Ŷ span decades.
    ``roots`` is ``(X̂^{1/2}, X̂^{-1/2}, Ŷ^{1/2}, Ŷ^{-1/2})``, computed once for all vertices.
    """
    import cvxpy as cp

    A, B1, C1, D11 = dp.A[i], dp.B1[i], dp.C1[i], dp.D11[i]
    B2, C2, D12, D21 = dp.B2, dp.C2, dp.D12, dp.D21
    n, mw, pz = dp.n, B1.shape[1], C1.shape[0]
    Xh, Xih, Yh, Yih = roots
    # Blocks of Dᵀ 𝒜 D, Dᵀ ℬ, 𝒞 D with the scaled variables substituted.
    A11 = Xih @ A @ Xh + Xih @ B2 @ Ct
    A12 = Xih @ (A + B2 @ DK @ C2) @ Yih
    A21 = At
    A22 = Yh @ A @ Yih + Bt @ C2 @ Yih
    calA = cp.bmat([[A11, A12], [A21, A22]])
    calB = cp.vstack([Xih @ (B1 + B2 @ DK @ D21), Yh @ B1 + Bt @ D21])
    calC = cp.hstack([C1 @ Xh + D12 @ Ct, (C1 + D12 @ DK @ C2) @ Yih])
    calD = D11 + D12 @ DK @ D21
    coupling = Xih @ Yih
    calP = np.block([[np.eye(n), coupling], [coupling.T, np.eye(n)]])
    r = np.sqrt(dp.h_scale)
    Z = np.zeros
    lmi = cp.bmat([
        [calA + calA.T, calB, calC.T, r * calA.T],
        [calB.T, -gamma * np.eye(mw), calD.T, r * calB.T],
        [calC, calD, -gamma * np.eye(pz), Z((pz, 2 * n))],
        [r * calA, r * calB, Z((2 * n, pz)), -calP],
    ])
    return (lmi + lmi.T) / 2


#: Relative steps above γ_backoff at which the explicit controller is tried, smallest first. At
#: γ_backoff itself the projections are only semi-definite (it is their threshold). A failed step
#: costs one QR and two Cholesky factorisations of the (4n + m_w + p_z)-square LMI.
EXPLICIT_GAMMA_STEPS = (1e-8, 3e-8, 1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 1e-3, 1e-2)
#: Margin on the Jacobi-scaled eigenvalues when an explicit controller is checked.
EXPLICIT_CHECK_MARGIN = 1e-9


#: ``method="auto"`` uses the explicit controllers when the per-vertex SDPs together have more
#: unknowns than this (r·(n + m_u)(n + p_y)); below it, the SDP. The pendulum designs of the README's
#: γ table and the report (at most 16 vertices × 63 unknowns = 1008) keep the SDP, whose controllers
#: hold the report's claims; the explicit ones certify with the same γ (to 1e-6, docs/benchmarks.md)
#: at 30-1000× less cost, but fail the pendulum's 60 s sine-profile tracking claim.
AUTO_SDP_UNKNOWNS = 1024


def sdp_unknowns(dp: DeltaPlant) -> int:
    """Unknowns of all the per-vertex reconstruction SDPs together: r·(n + m_u)(n + p_y)."""
    return dp.num_vertices * (dp.n + dp.B2.shape[1]) * (dp.n + dp.C2.shape[0])


def reconstruct(solution: LmiSolution, solver: str | None = None, margin: float = 1e-8,
                time_limit: float | None = None, method: str = "auto") -> Reconstruction:
    """Vertex controllers from the (balanced) Lyapunov pair of ``solution``.

    Parameters
    ----------
    solution : LmiSolution
        The back-off pair and the δ-plant in its coordinates.
    solver : str, optional
        cvxpy solver of the SDP, default the one that solved the LMIs.
    margin : float
        Strictness margin of the SDP's LMI.
    time_limit : float, optional
        Per-solve time limit (s).
    method : {"auto", "sdp", "explicit"}
        ``"sdp"``: one SDP per vertex, minimising γ_i. ``"explicit"``: the central solution of
        :mod:`lpvgen.synthesis.explicit` at the smallest γ of ``γ_backoff·(1 + EXPLICIT_GAMMA_STEPS)`` whose
        controller passes the eigenvalue check, and the SDP at a vertex where none does. The
        explicit controllers certify with the same γ (to 1e-6) at 30-1000× less cost, but on the
        pendulum they fail the report's 60 s sine-profile tracking claim (end-of-step error above
        the settling band). ``"auto"`` (default): explicit when the SDPs would have more than
        :data:`AUTO_SDP_UNKNOWNS` unknowns together, else the SDP (docs/benchmarks.md, section 1).
        Where the SDP's solver fails at a vertex, the explicit controller is used if it passes;
        where :func:`sdp_margin_reachable` shows that the SDP has no solution near γ_backoff, the
        explicit controller is tried first.

    Returns
    -------
    Reconstruction
        Controllers ``x_K⁺ = A_K x_K + B_K y``, ``u = C_K x_K + D_K y`` (y = controller input).
    """
    if method not in ("auto", "explicit", "sdp"):
        raise ValueError(f"unknown reconstruction method {method!r}")
    dp, X, Y = solution.delta_plant, solution.R_hat, solution.S_hat
    if method == "auto":
        method = "explicit" if sdp_unknowns(dp) > AUTO_SDP_UNKNOWNS else "sdp"
    solver = solver or sdp_solver_for(solution.solver)
    roots = psd_sqrt(X) + psd_sqrt(Y)
    undo = _ChangeOfVariables(dp, X, Y, roots)
    controllers, gammas, reports, methods = [], [], [], []
    for i in range(dp.num_vertices):
        lmi = affine_cov_lmi(dp, i, roots)
        vertex_method = method
        if method == "sdp" and not sdp_margin_reachable(lmi, solution.gamma_backoff, margin):
            log.info("vertex %d: no Θ meets the SDP's margin %.1e up to %.2f·γ_backoff; the explicit "
                     "controller first", i, margin, SDP_REACH_FACTOR)
            vertex_method = "explicit"
        found = None
        if vertex_method == "explicit":
            found = _explicit_vertex(lmi, solution.gamma_backoff)
        if found is not None:
            theta, gamma_i = found
            methods.append("explicit")
        else:
            if vertex_method == "explicit":
                log.info("vertex %d: no explicit controller passed the check; solving the SDP", i)
            try:
                theta, gamma_i, report = _sdp_vertex(dp, i, roots, lmi, solver, margin, time_limit)
                reports.append(report)
                methods.append("sdp")
            except InfeasibleError:
                # the SDP's solver failed (e.g. Clarabel's InsufficientProgress): the explicit
                # controller, which has its own eigenvalue check, if one passes it
                found = None
                if vertex_method != "explicit":
                    found = _explicit_vertex(lmi, solution.gamma_backoff)
                if found is None:
                    raise
                log.info("vertex %d: the SDP failed; the explicit controller passed its check", i)
                theta, gamma_i = found
                methods.append("explicit")
        controllers.append(undo.vertex(i, theta))
        gammas.append(gamma_i)
        log.info("vertex %d: γ_i = %.6g (%s)", i, gamma_i, methods[-1])
    return Reconstruction(tuple(controllers), tuple(gammas), tuple(reports), tuple(methods))


#: :func:`sdp_margin_reachable` looks up to this multiple of γ_backoff.
SDP_REACH_FACTOR = 1.01


def sdp_margin_reachable(lmi: AffineLmi, gamma_backoff: float, margin: float) -> bool:
    """False when no Θ can meet ``≺ −margin·I`` at any γ up to ``SDP_REACH_FACTOR·γ_backoff``.

    The projection of the LMI onto ker Γᵀ does not depend on Θ, and it only decreases with γ; if its
    largest eigenvalue at ``SDP_REACH_FACTOR·γ_backoff`` is above −margin, the SDP has no solution
    near γ_backoff. At vertex 1 of the library plant flex08 it is −9.3e-9 against the margin 1e-8,
    and CLARABEL spent 267 s on that SDP before it failed (docs/synthesis.md).
    """
    kernel = lmi.basis[:, lmi.Gamma.shape[1]:]
    projection = kernel.T @ lmi.psi(SDP_REACH_FACTOR * gamma_backoff) @ kernel
    return bool(np.linalg.eigvalsh((projection + projection.T) / 2)[-1] < -margin)


def _explicit_vertex(lmi: AffineLmi, gamma_backoff: float) -> tuple[np.ndarray, float] | None:
    """The first explicit Θ that satisfies the vertex's LMI ``lmi``, and its γ_i (None if none does)."""
    for step in EXPLICIT_GAMMA_STEPS:
        gamma = gamma_backoff * (1.0 + step)
        theta = central_controller(lmi, gamma)
        if theta is None or scaled_max_eigenvalue(lmi.at(theta, gamma)) >= -EXPLICIT_CHECK_MARGIN:
            continue
        gamma_i = smallest_gamma(lambda g, t=theta: lmi.at(t, g), gamma, tolerance=1e-10,
                                 margin=EXPLICIT_CHECK_MARGIN,
                                 estimate=threshold_gamma(lmi.at(theta, 0.0), lmi.gamma_rows))
        return theta, gamma_i
    return None


def _sdp_vertex(dp: DeltaPlant, i: int, roots: tuple[np.ndarray, ...], lmi: AffineLmi, solver: str,
                margin: float, time_limit: float | None) -> tuple[np.ndarray, float, SolverReport]:
    """Θ of vertex i minimising γ_i, by one SDP; raises InfeasibleError if the solver finds none.

    ``lmi`` is the vertex's :func:`lpvgen.synthesis.explicit.affine_cov_lmi` (solved directly: by
    :mod:`lpvgen.solvers.dense_sdp`, or Clarabel where that finds no solution);
    other solvers get :func:`_cov_lmi`'s cvxpy form of the same matrix from ``dp`` and ``roots``.
    """
    if solver in DIRECT_SOLVERS:
        return _conic_vertex(lmi, i, margin, time_limit)
    import cvxpy as cp

    n, py, mu = dp.n, dp.C2.shape[0], dp.B2.shape[1]
    A_var = cp.Variable((n, n))
    B_var = cp.Variable((n, py))
    C_var = cp.Variable((mu, n))
    D_var = cp.Variable((mu, py))
    gamma = cp.Variable()
    lmi = _cov_lmi(dp, i, roots, A_var, B_var, C_var, D_var, gamma)
    problem = cp.Problem(cp.Minimize(gamma), [lmi << -margin * np.eye(lmi.shape[0])])
    report = run_solver(problem, solver, f"reconstruct vertex {i}", time_limit)
    if D_var.value is None:
        raise InfeasibleError(f"controller reconstruction failed at vertex {i} ({solver}: "
                              f"{report.status}); try another synthesis.solver")
    theta = np.block([[A_var.value, B_var.value], [C_var.value, D_var.value]])
    return theta, float(gamma.value), report


def _conic_vertex(lmi: AffineLmi, i: int, margin: float,
                  time_limit: float | None) -> tuple[np.ndarray, float, SolverReport]:
    """:func:`_sdp_vertex` without cvxpy: ``min γ`` s.t. ``Ψ(γ) + ΓΘΛ + (ΓΘΛ)ᵀ ≺ −margin·I``.

    The dense normal-equations method of :mod:`lpvgen.solvers.dense_sdp` first (0.03 s against Clarabel's
    0.13 s on the pendulum's vertices, docs/benchmarks.md), Clarabel if it finds no solution.

    The LMI is :func:`lpvgen.synthesis.explicit.affine_cov_lmi`'s, the same matrix as :func:`_cov_lmi`'s.
    """
    problem, theta, gamma = vertex_problem(lmi, margin)
    result, report = run_conic(problem, f"reconstruct vertex {i}", time_limit, dense_first=True)
    if result is None or result.x is None:
        raise InfeasibleError(f"controller reconstruction failed at vertex {i} ({report.solver}: "
                              f"{report.status}); try another synthesis.solver")
    return theta.value(result.x), float(gamma.value(result.x)[0, 0]), report


def vertex_problem(lmi: AffineLmi, margin: float) -> tuple["ConicProblem", "Variable", "Variable"]:
    """The conic data of a vertex SDP, ``min γ`` s.t. ``Ψ(γ) + ΓΘΛ + (ΓΘΛ)ᵀ ⪯ −margin·I``.

    Returns the problem and its Θ and γ variables (their ``value(x)`` reads them from a solution).
    """
    from lpvgen.solvers.conic import ConicBuilder, congruence, scalar_times

    builder = ConicBuilder()
    gamma = builder.scalar()
    theta = builder.matrix(lmi.Gamma.shape[1], lmi.Lambda.shape[0])
    builder.lmi(lmi.psi0, [congruence(theta, lmi.Gamma, lmi.Lambda.T),
                           scalar_times(gamma, -np.diag(lmi.gamma_rows))], margin)
    return builder.problem([(gamma, 1.0)]), theta, gamma


class _ChangeOfVariables:
    """Undo the variable scaling of :func:`_cov_lmi`, then the change of variables (docs/numerics.md §4)."""

    def __init__(self, dp: DeltaPlant, X: np.ndarray, Y: np.ndarray, roots: tuple[np.ndarray, ...]):
        self.dp, self.X, self.Y = dp, X, Y
        self.M, self.N = factor_coupling(X, Y)
        self.M_inv_T = np.linalg.inv(self.M).T
        self.N_inv = np.linalg.inv(self.N)
        self.X_half, self.Y_half = roots[0], roots[2]

    def vertex(self, i: int, theta: np.ndarray) -> VertexMatrices:
        """K_i (discrete, ``A_K = I + h_s Â_K``) from the scaled variables Θ of vertex i."""
        dp, X, Y, M, N = self.dp, self.X, self.Y, self.M, self.N
        n, B2, C2, h = dp.n, dp.B2, dp.C2, dp.h_scale
        A_cov = self.Y_half @ theta[:n, :n] @ self.X_half
        B_cov = self.Y_half @ theta[:n, n:]
        C_cov = theta[n:, :n] @ self.X_half
        D_K = theta[n:, n:]
        C_K = (C_cov - D_K @ C2 @ X) @ self.M_inv_T
        B_delta = self.N_inv @ (B_cov - Y @ B2 @ D_K)
        A_delta = self.N_inv @ (A_cov - Y @ (dp.A[i] + B2 @ D_K @ C2) @ X - Y @ B2 @ C_K @ M.T
                                - N @ B_delta @ C2 @ X) @ self.M_inv_T
        return VertexMatrices(np.eye(n) + h * A_delta, h * B_delta, C_K, D_K)
