"""The realisation of the implemented controller: K followed by the input filter, in balanced coordinates.

What design.json stores as ``controller`` and the C tables hold is a function of the synthesis
controllers K_i and the spec's input filter alone, so :mod:`lpvgen.pipeline.design` builds it here and
:mod:`lpvgen.certificate.emitted_proof` rebuilds it to check a design file against itself (without importing
the synthesis).
"""

import numpy as np

from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.controller import VertexMatrices
from lpvgen.synthesis.lyapunov import balancing_similarity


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
