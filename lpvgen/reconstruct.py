"""Vertex controllers Θ_i from R̂, Ŝ (docs/numerics.md §4), in δ-form, and the implemented controller.

With ``X̂ = R̂`` and ``Ŷ = Ŝ`` fixed, the closed-loop δ bounded-real LMI becomes, after the congruence
``Π₁ = [[X̂, I], [Mᵀ, 0]]`` (``M Nᵀ = I − X̂Ŷ``), an LMI in the transformed controller variables
``(Â_K, B̂_K, Ĉ_K, D̂_K)`` of each vertex (the continuous-time change of variables of Gahinet-Chilali
applied to the δ-plant):

``[[𝒜 + 𝒜ᵀ, ℬ, 𝒞ᵀ, √h 𝒜ᵀ], [ℬᵀ, −γI, 𝒟ᵀ, √h ℬᵀ], [𝒞, 𝒟, −γI, 0], [√h 𝒜, √h ℬ, 0, −𝒫]] ≺ 0``,
``𝒜 = [[ÂX̂ + B̂2Ĉ_K, Â + B̂2D̂_KC2], [Â_K, ŶÂ + B̂_KC2]]``, ``ℬ = [[B̂1 + B̂2D̂_KD21], [ŶB̂1 + B̂_KD21]]``,
``𝒞 = [C1X̂ + D12Ĉ_K, C1 + D12D̂_KC2]``, ``𝒟 = D11 + D12D̂_KD21``, ``𝒫 = [[X̂, I], [I, Ŷ]]``.

It is solved per vertex (minimising γ_i); because B2, C2, D12, D21 are constant (A2) the closed loop
is affine in the controller, so ``K(α) = Σ α_i Θ_i`` keeps the bound over the polytope with the
common Lyapunov matrix. The controller matrices follow by inverting the change of variables.
"""

import logging
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .augment import AugmentedPlant
from .controller import LPVController, VertexMatrices
from .errors import InfeasibleError
from .lmi import DeltaPlant, LmiSolution, SolverReport, run_solver
from .lyapunov import balancing_similarity, factor_coupling, psd_sqrt

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Reconstruction:
    """The raw vertex controllers K_i (synthesis coordinates) and the per-vertex γ_i."""

    vertex_controllers: tuple[VertexMatrices, ...]
    vertex_gammas: tuple[float, ...]
    reports: tuple[SolverReport, ...]


def _cov_lmi(dp: DeltaPlant, i: int, roots: tuple[np.ndarray, ...], At, Bt, Ct, DK, gamma):
    """The δ change-of-variables LMI of vertex i after the congruence ``D = diag(X̂^{-1/2}, Ŷ^{-1/2})``.

    The variables are scaled alike: ``Â_K = Ŷ^{1/2} Ã X̂^{1/2}``,
    ``B̂_K = Ŷ^{1/2} B̃``, ``Ĉ_K = C̃ X̂^{1/2}``. Then ``Dᵀ𝒫D = [[I, X̂^{-1/2}Ŷ^{-1/2}], [·, I]]`` has
    eigenvalues in ``1 ± 1/σ``: the LMI is well scaled even when X̂ and Ŷ span decades.
    ``roots`` is ``(X̂^{1/2}, X̂^{-1/2}, Ŷ^{1/2}, Ŷ^{-1/2})``, computed once for all vertices.
    """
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


def reconstruct(solution: LmiSolution, solver: str | None = None, margin: float = 1e-8,
                time_limit: float | None = None) -> Reconstruction:
    """Vertex controllers from the (balanced) Lyapunov pair of ``solution``: one small SDP per vertex.

    Parameters
    ----------
    solution : LmiSolution
        The back-off pair and the δ-plant in its coordinates.
    solver : str, optional
        cvxpy solver, default the one that solved the LMIs.
    margin : float
        Strictness margin of the LMI.
    time_limit : float, optional
        Per-solve time limit (s).

    Returns
    -------
    Reconstruction
        Controllers ``x_K⁺ = A_K x_K + B_K y``, ``u = C_K x_K + D_K y`` (y = controller input).
    """
    dp, X, Y = solution.delta_plant, solution.R_hat, solution.S_hat
    solver = solver or solution.solver
    n, py, mu = dp.n, dp.C2.shape[0], dp.B2.shape[1]
    M, N = factor_coupling(X, Y)
    M_inv_T = np.linalg.inv(M).T
    N_inv = np.linalg.inv(N)
    roots = psd_sqrt(X) + psd_sqrt(Y)
    X_half, Y_half = roots[0], roots[2]
    B2, C2, h = dp.B2, dp.C2, dp.h_scale
    controllers, gammas, reports = [], [], []
    for i in range(dp.num_vertices):
        A_var = cp.Variable((n, n))
        B_var = cp.Variable((n, py))
        C_var = cp.Variable((mu, n))
        D_var = cp.Variable((mu, py))
        gamma = cp.Variable()
        lmi = _cov_lmi(dp, i, roots, A_var, B_var, C_var, D_var, gamma)
        problem = cp.Problem(cp.Minimize(gamma), [lmi << -margin * np.eye(lmi.shape[0])])
        report = run_solver(problem, solver, f"reconstruct vertex {i}", time_limit)
        reports.append(report)
        if D_var.value is None:
            raise InfeasibleError(f"controller reconstruction failed at vertex {i} ({solver}: "
                                  f"{report.status}); try another synthesis.solver")
        # Undo the variable scaling of _cov_lmi, then the change of variables.
        A_cov, B_cov, C_cov = Y_half @ A_var.value @ X_half, Y_half @ B_var.value, C_var.value @ X_half
        D_K = D_var.value
        C_K = (C_cov - D_K @ C2 @ X) @ M_inv_T
        B_delta = N_inv @ (B_cov - Y @ B2 @ D_K)
        A_delta = N_inv @ (A_cov - Y @ (dp.A[i] + B2 @ D_K @ C2) @ X - Y @ B2 @ C_K @ M.T
                           - N @ B_delta @ C2 @ X) @ M_inv_T
        controllers.append(VertexMatrices(np.eye(n) + h * A_delta, h * B_delta, C_K, D_K))
        gammas.append(float(gamma.value))
        log.info("vertex %d: γ_i = %.6g (%s, %s)", i, gamma.value, solver, report.status)
    return Reconstruction(tuple(controllers), tuple(gammas), tuple(reports))


def implemented_controller(raw: tuple[VertexMatrices, ...],
                           augmented: AugmentedPlant) -> tuple[VertexMatrices, ...]:
    """K followed by the input filter F: the controller that is saved, simulated and emitted.

    States ``(x_K, x_F)``: ``x_F⁺ = A_F x_F + B_F (C_K x_K + D_K y)`` and ``u_p = C_F x_F`` (D = 0).
    """
    F = augmented.input_filter
    result = []
    for K in raw:
        nK, nF = K.A.shape[0], F.A.shape[0]
        A = np.block([[K.A, np.zeros((nK, nF))], [F.B @ K.C, F.A]])
        B = np.vstack([K.B, F.B @ K.D])
        C = np.hstack([np.zeros((F.C.shape[0], nK)), F.C])
        D = np.zeros((F.C.shape[0], K.B.shape[1]))
        result.append(VertexMatrices(A, B, C, D))
    return tuple(result)


def balanced_realisation(vertices: tuple[VertexMatrices, ...]
                         ) -> tuple[tuple[VertexMatrices, ...], np.ndarray | None]:
    """Apply one state similarity to every vertex: balance the sums of the vertex Gramians.

    A common T keeps ``K(α) = Σ α_i Θ_i`` exact (``T⁻¹(Σα_iA_i)T = Σα_i T⁻¹A_iT``) and the
    input-output map unchanged. In coordinates where ``Σ_i W_c,i = Σ_i W_o,i`` is diagonal the
    round-off noise is small at every vertex (Mullis-Roberts); measured on the pendulum in single
    precision, closed loop: designed coordinates 5.4e-4, balanced 5e-5 (docs/synthesis.md).
    Returns the vertices unchanged, and ``None``, if a vertex is not stable or the Gramians are
    not positive definite.
    """
    from scipy.linalg import solve_discrete_lyapunov

    n = vertices[0].A.shape[0]
    W_c, W_o = np.zeros((n, n)), np.zeros((n, n))
    try:
        for v in vertices:
            if np.max(np.abs(np.linalg.eigvals(v.A))) >= 1.0:
                return vertices, None
            W_c += solve_discrete_lyapunov(v.A, v.B @ v.B.T)
            W_o += solve_discrete_lyapunov(v.A.T, v.C.T @ v.C)
        T, sigma = balancing_similarity(W_c, W_o)
    except (np.linalg.LinAlgError, ValueError):
        return vertices, None
    if sigma[-1] <= 1e-12 * sigma[0]:
        return vertices, None
    T_inv = np.linalg.inv(T)
    return tuple(VertexMatrices(T_inv @ k.A @ T, T_inv @ k.B, k.C @ T, k.D) for k in vertices), T


def as_lpv_controller(vertices: tuple[VertexMatrices, ...], augmented: AugmentedPlant,
                      implemented: bool) -> LPVController:
    """Wrap vertex matrices with the polytope and signal names."""
    outputs = augmented.u_names if implemented else tuple(f"{u}_cmd" for u in augmented.u_names)
    return LPVController(augmented.polytope, vertices, augmented.y_names, outputs)
