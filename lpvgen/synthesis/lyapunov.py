"""Shared algebra of the Lyapunov pair (R̂, Ŝ): factorisation, closed-loop matrix, LMI margins.

Used by the reconstruction and by the certificate, which must build the same closed-loop Lyapunov
matrix from the same R̂, Ŝ (the controller's state coordinates depend on the factors M, N).
"""

import numpy as np


def factor_coupling(R_hat: np.ndarray, S_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Factor ``M Nᵀ = I − R̂Ŝ`` by SVD, splitting the singular values evenly (docs/numerics.md §4)."""
    U, sigma, Vt = np.linalg.svd(np.eye(R_hat.shape[0]) - R_hat @ S_hat)
    root = np.sqrt(sigma)
    return U * root, Vt.T * root


def lyapunov_congruence(R_hat: np.ndarray, S_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(Π₁D, Π₂D)``: ``Π₁ = [[R̂, I], [Mᵀ, 0]]``, ``Π₂ = [[I, Ŝ], [0, Nᵀ]]``, ``D = diag(R̂^-½, Ŝ^-½)``.

    ``P̂ = Π₂Π₁⁻¹`` is the closed-loop Lyapunov matrix; ``(Π₁D)ᵀP̂(Π₁D) = [[I, R̂^{-1/2}Ŝ^{-1/2}], [·, I]]``
    is well conditioned. The reconstruction builds its LMI in exactly these coordinates.
    """
    n = R_hat.shape[0]
    M, N = factor_coupling(R_hat, S_hat)
    Z, eye = np.zeros((n, n)), np.eye(n)
    scale = np.block([[psd_sqrt(R_hat)[1], Z], [Z, psd_sqrt(S_hat)[1]]])
    Pi1 = np.block([[R_hat, eye], [M.T, Z]]) @ scale
    Pi2 = np.block([[eye, S_hat], [Z, N.T]]) @ scale
    return Pi1, Pi2


def psd_sqrt(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric square root of a positive definite matrix, and its inverse."""
    w, V = np.linalg.eigh((matrix + matrix.T) / 2)
    return (V * np.sqrt(w)) @ V.T, (V / np.sqrt(w)) @ V.T


def balancing_similarity(P: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T with ``T⁻¹PT⁻ᵀ = TᵀQT = diag(σ)`` for positive definite P, Q; returns ``(T, σ)``.

    The balanced-truncation construction: used for the Lyapunov pair (R̂, Ŝ) of the synthesis and
    for the Gramians of the implemented controller. Raises ``LinAlgError`` if P or Q is not
    positive definite.
    """
    L_P = np.linalg.cholesky((P + P.T) / 2)
    L_Q = np.linalg.cholesky((Q + Q.T) / 2)
    _, sigma, Vt = np.linalg.svd(L_Q.T @ L_P)
    return L_P @ Vt.T / np.sqrt(sigma), sigma


def scaled_max_eigenvalue(matrix: np.ndarray) -> float:
    """Largest eigenvalue of ``D^{-1/2} L D^{-1/2}`` with ``D = |diag L|``.

    The congruence keeps the sign of definiteness (Sylvester's law of inertia), and the eigenvalues of
    the Jacobi-scaled matrix are accurate even when L's diagonal spans decades.
    """
    L = (matrix + matrix.T) / 2
    d = np.sqrt(np.maximum(np.abs(np.diag(L)), 1e-300))
    return float(np.linalg.eigvalsh(L / d[:, None] / d[None, :])[-1])


def threshold_gamma(constant: np.ndarray, gamma_rows: np.ndarray) -> float | None:
    """The γ at which ``constant − γ·diag(gamma_rows)`` stops being negative definite, in closed form.

    ``gamma_rows`` is 1 on the rows γ enters and 0 elsewhere. With the rows split that way, the
    matrix is negative definite exactly when its γ-free block ``F₀₀`` is and ``γ`` exceeds the
    largest eigenvalue of the Schur complement ``F₁₁ − F₁₀F₀₀⁻¹F₀₁`` (which is returned). None when
    ``F₀₀`` is not negative definite (no γ works) or the rows are not such a mask.
    """
    F = (constant + constant.T) / 2
    gamma_rows = np.asarray(gamma_rows, dtype=float)
    ones = gamma_rows == 1.0
    if not np.all(ones | (gamma_rows == 0.0)) or not np.any(ones):
        return None
    F00, F01, F11 = F[np.ix_(~ones, ~ones)], F[np.ix_(~ones, ones)], F[np.ix_(ones, ones)]
    try:
        L = np.linalg.cholesky(-F00) if F00.size else np.zeros((0, 0))
    except np.linalg.LinAlgError:
        return None
    W = np.linalg.solve(L, F01) if F00.size else np.zeros((0, F11.shape[0]))
    schur = F11 + W.T @ W
    return float(np.linalg.eigvalsh((schur + schur.T) / 2)[-1])


def pencil_threshold(constant: np.ndarray, slope: np.ndarray) -> float | None:
    """:func:`threshold_gamma` of ``constant − γ·slope`` for a symmetric ``slope ⪰ 0`` (an estimate).

    A diagonal 0/1 ``slope`` is the mask itself; any other is first brought to one by the
    congruence with its eigenvectors, scaled by ``1/√λ`` on its range (eigenvalues within 1e-9 of
    the largest from 0 count as its kernel: a slope found as a difference of two LMIs has rounding
    there). None when no γ works or ``slope`` has a negative eigenvalue.
    Only an estimate for :func:`smallest_gamma`'s bracket, which checks it by eigenvalues.
    """
    diagonal = np.diag(slope)
    if not np.any(slope - np.diag(diagonal)) and np.all((diagonal == 0.0) | (diagonal == 1.0)):
        return threshold_gamma(constant, diagonal)
    values, vectors = np.linalg.eigh((slope + slope.T) / 2)
    if values.size == 0 or values[-1] <= 0.0 or values[0] < -1e-9 * values[-1]:
        return None
    range_ = values > 1e-9 * values[-1]
    T = vectors * np.where(range_, 1.0 / np.sqrt(np.where(range_, values, 1.0)), 1.0)
    return threshold_gamma(T.T @ constant @ T, range_.astype(float))


def blocks_threshold(constants: list[np.ndarray], slopes: list[np.ndarray]) -> float | None:
    """The largest :func:`pencil_threshold` over diagonal blocks (None if any block has none)."""
    values = [pencil_threshold(c, s) for c, s in zip(constants, slopes, strict=True)]
    return None if not values or any(v is None for v in values) else max(values)


#: Relative steps above an estimate of the threshold at which :func:`smallest_gamma` looks for its
#: upper end (the Jacobi-scaled margin puts the threshold a little above the unscaled one).
ESTIMATE_STEPS = (1e-9, 1e-7, 1e-5, 1e-3)


def smallest_gamma(lmi_of_gamma, gamma_high: float, tolerance: float = 1e-9,
                   margin: float = 0.0, estimate: float | None = None) -> float:
    """Smallest γ in ``(0, gamma_high·2^k]`` with ``scaled_max_eigenvalue(lmi_of_gamma(γ)) < -margin``.

    ``lmi_of_gamma(γ)`` returns one matrix, or a list of the diagonal blocks of one: each block is
    checked on its own (the largest eigenvalue of a block diagonal is the largest over its blocks,
    and the Jacobi scaling is per row), so r blocks cost r small eigen-decompositions instead of
    one large one. The LMIs of lpvgen are monotone in γ (a larger γ only adds ``−(Δγ)I`` blocks),
    so bisection finds the threshold. Returns ``inf`` if no γ up to 1e12 works.

    ``estimate`` (e.g. :func:`threshold_gamma`) only shortens the search: the bisection starts from
    ``[estimate·(1 − tolerance), estimate·(1 + step)]`` when the LMI fails at the first end and holds
    at the second (``step`` the first of :data:`ESTIMATE_STEPS` that holds), else from
    ``(0, gamma_high·2^k]``. Either way the result is a γ at which the LMI holds, within
    ``tolerance`` (relative) of the threshold.
    """
    failing = [0]  # the block that failed last is checked first: the answer is the same, and a
    # failing γ usually costs one eigen-decomposition instead of up to r

    def holds(gamma: float) -> bool:
        lmis = lmi_of_gamma(gamma)
        blocks = [lmis] if isinstance(lmis, np.ndarray) else lmis
        first = failing[0] if failing[0] < len(blocks) else 0
        for index in (first, *(i for i in range(len(blocks)) if i != first)):
            if not scaled_max_eigenvalue(blocks[index]) < -margin:
                failing[0] = index
                return False
        return True

    bracket = _bracket(holds, estimate, tolerance) if estimate is not None else None
    if bracket is not None:
        low, high = bracket
    else:
        high = gamma_high
        while not holds(high):
            high *= 2.0
            if high > 1e12:
                return float("inf")
        low = 0.0
    while high - low > tolerance * high:
        mid = 0.5 * (low + high)
        if holds(mid):
            high = mid
        else:
            low = mid
    return high


def _bracket(holds, estimate: float, tolerance: float) -> tuple[float, float] | None:
    """``(low, high)`` around ``estimate`` with the LMI failing at low and holding at high, or None."""
    if not (np.isfinite(estimate) and estimate > 0.0):
        return None
    low = estimate * (1.0 - tolerance)
    if holds(low):
        return None
    for step in ESTIMATE_STEPS:
        if holds(estimate * (1.0 + step)):
            return low, estimate * (1.0 + step)
    return None


def projected_lmis(dp, R_hat: np.ndarray, S_hat: np.ndarray, gamma: float) -> list[np.ndarray]:
    """The δ-form LMIs (33)-(34) of every vertex as numpy matrices (``≺ 0`` means satisfied).

    Returns ``[L_R(0), L_S(0), L_R(1), L_S(1), ...]`` (a side whose projection is empty is omitted).
    """
    from scipy.linalg import null_space

    N_R = null_space(np.hstack([dp.B2.T, dp.D12.T]))
    N_S = null_space(np.hstack([dp.C2, dp.D21]))
    h = dp.h_scale
    result = []
    for i in range(dp.A.shape[0]):
        A, B1, C1, D11 = dp.A[i], dp.B1[i], dp.C1[i], dp.D11[i]
        mw, pz = B1.shape[1], C1.shape[0]
        if N_R.shape[1]:
            V = np.vstack([A, C1])
            top = np.block([[A @ R_hat + R_hat @ A.T, R_hat @ C1.T], [C1 @ R_hat, -gamma * np.eye(pz)]])
            core = N_R.T @ (top + h * V @ R_hat @ V.T) @ N_R
            cross = N_R.T @ np.vstack([B1, D11])
            result.append(np.block([[core, cross], [cross.T, -gamma * np.eye(mw)]]))
        if N_S.shape[1]:
            V = np.vstack([A.T, B1.T])
            top = np.block([[A.T @ S_hat + S_hat @ A, S_hat @ B1], [B1.T @ S_hat, -gamma * np.eye(mw)]])
            core = N_S.T @ (top + h * V @ S_hat @ V.T) @ N_S
            cross = N_S.T @ np.vstack([C1.T, D11.T])
            result.append(np.block([[core, cross], [cross.T, -gamma * np.eye(pz)]]))
    return result
