"""Explicit vertex controllers: the central solution of the elimination lemma, no SDP.

With R̂, Ŝ and γ fixed, the change-of-variables LMI of one vertex
(:func:`lpvgen.synthesis.reconstruct._cov_lmi`)
is affine in the scaled controller variables ``Θ = [[Ã, B̃], [C̃, D̂_K]]``:
``Ψ(γ) + ΓΘΛ + (ΓΘΛ)ᵀ ≺ 0``. By the elimination lemma it is solvable exactly when both projections
of Ψ(γ) (onto ker Γᵀ and ker Λ) are negative definite, which is what (33)-(34) say of R̂, Ŝ at γ.
Iwasaki and Skelton (1994, "All controllers for the general H∞ control problem", Thm 2.3) give
every solution in closed form; the central one (their R = I/ρ, L = 0) is
``Θ = −ρ ΓᵀΦΛᵀ(ΛΦΛᵀ)⁻¹`` with ``Φ = (ρΓΓᵀ − Ψ)⁻¹ ≻ 0``. It costs a few factorisations of a
(4n + m_w + p_z)-square matrix instead of an interior-point solve with (n + m_u)(n + p_y)
unknowns. Nothing of it is trusted: :func:`lpvgen.synthesis.reconstruct.reconstruct` checks the LMI it
returns by eigenvalues, and falls back to the SDP where the check fails.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg import eigh

from lpvgen.synthesis.lmi import DeltaPlant


@dataclass(frozen=True, eq=False)
class AffineLmi:
    """The change-of-variables LMI of one vertex as ``Ψ(γ) + Γ Θ Λ + (Γ Θ Λ)ᵀ ≺ 0`` in numpy.

    ``Θ = [[Ã, B̃], [C̃, D̂_K]]`` are the scaled variables of :func:`_cov_lmi`; ``Ψ(γ) = psi0 − γ·E``
    where E is the identity on the w and z rows. Γ has full column rank (B2, D12) and Λ full row
    rank (C2, D21), the form of the elimination lemma.
    """

    psi0: np.ndarray
    gamma_rows: np.ndarray
    Gamma: np.ndarray
    Lambda: np.ndarray

    @cached_property
    def basis(self) -> np.ndarray:
        """``[U₁ U₂]``, orthonormal: U₁ spans range Γ, U₂ ker Γᵀ (the complete QR of Γ, computed once)."""
        return np.linalg.qr(self.Gamma, mode="complete")[0]

    def psi(self, gamma: float) -> np.ndarray:
        """Ψ(γ): the LMI at Θ = 0."""
        return self.psi0 - gamma * np.diag(self.gamma_rows)

    def at(self, theta: np.ndarray, gamma: float) -> np.ndarray:
        """The LMI matrix with the controller Θ at γ (negative definite when it holds)."""
        term = self.Gamma @ theta @ self.Lambda
        return self.psi(gamma) + term + term.T


def affine_cov_lmi(dp: DeltaPlant, i: int, roots: tuple[np.ndarray, ...]) -> AffineLmi:
    """The LMI of :func:`_cov_lmi` at vertex i, split into its constant and controller parts.

    With ``L_a = [[0, X̂^{-1/2}B2], [I, 0]]``, ``R_a = [[I, 0], [0, C2Ŷ^{-1/2}]]``,
    ``R_b = [[0], [D21]]`` and ``L_c = [0, D12]``, the controller enters ``𝒜`` as ``L_a Θ R_a``,
    ``ℬ`` as ``L_a Θ R_b``, ``𝒞`` as ``L_c Θ R_a`` and ``𝒟`` as ``L_c Θ R_b``; so
    ``Γ = [L_a; 0; L_c; √h L_a]`` and ``Λ = [R_a, R_b, 0, 0]``.
    """
    A, B1, C1, D11 = dp.A[i], dp.B1[i], dp.C1[i], dp.D11[i]
    B2, C2, D12, D21 = dp.B2, dp.C2, dp.D12, dp.D21
    n, mw, pz, mu, py = dp.n, B1.shape[1], C1.shape[0], B2.shape[1], C2.shape[0]
    Xh, Xih, Yh, Yih = roots
    Z = np.zeros
    calA = np.block([[Xih @ A @ Xh, Xih @ A @ Yih], [Z((n, n)), Yh @ A @ Yih]])
    calB = np.vstack([Xih @ B1, Yh @ B1])
    calC = np.hstack([C1 @ Xh, C1 @ Yih])
    coupling = Xih @ Yih
    calP = np.block([[np.eye(n), coupling], [coupling.T, np.eye(n)]])
    r = np.sqrt(dp.h_scale)
    psi0 = np.block([
        [calA + calA.T, calB, calC.T, r * calA.T],
        [calB.T, Z((mw, mw)), D11.T, r * calB.T],
        [calC, D11, Z((pz, pz)), Z((pz, 2 * n))],
        [r * calA, r * calB, Z((2 * n, pz)), -calP],
    ])
    gamma_rows = np.concatenate([Z(2 * n), np.ones(mw + pz), Z(2 * n)])
    L_a = np.block([[Z((n, n)), Xih @ B2], [np.eye(n), Z((n, mu))]])
    L_c = np.hstack([Z((pz, n)), D12])
    Gamma = np.vstack([L_a, Z((mw, n + mu)), L_c, r * L_a])
    R_a = np.block([[np.eye(n), Z((n, n))], [Z((py, n)), C2 @ Yih]])
    R_b = np.vstack([Z((n, mw)), D21])
    Lambda = np.hstack([R_a, R_b, Z((n + py, pz + 2 * n))])
    return AffineLmi((psi0 + psi0.T) / 2, gamma_rows, Gamma, Lambda)


def central_controller(lmi: AffineLmi, gamma: float, rho_factor: float = 2.0) -> np.ndarray | None:
    """The central solution Θ of ``Ψ(γ) + ΓΘΛ + (ΓΘΛ)ᵀ ≺ 0``, or None if the LMI has none at γ.

    ``Θ = −ρ ΓᵀΦΛᵀ(ΛΦΛᵀ)⁻¹`` with ``Φ = (ρΓΓᵀ − Ψ)⁻¹``. ρ is ``rho_factor`` times the smallest
    ρ that makes ``ρΓΓᵀ − Ψ`` positive definite: with ``[U₁ U₂]`` an orthonormal basis of
    range Γ and ker Γᵀ, that is the largest generalised eigenvalue of
    ``(Ψ₁₁ − Ψ₁₂Ψ₂₂⁻¹Ψ₂₁, (U₁ᵀΓ)(U₁ᵀΓ)ᵀ)``, and it exists when ``Ψ₂₂ = U₂ᵀΨU₂ ≺ 0`` (one of the
    two projections). Measured on the pendulum, the result does not depend on the factor
    between 1.01 and 100.

    Φ is never formed: in the basis ``[U₁ U₂]``, ``ρΓΓᵀ − Ψ = [[ρGGᵀ − Ψ₁₁, −Ψ₁₂], [−Ψ₂₁, −Ψ₂₂]]``
    (``G = U₁ᵀΓ``) is inverted by blocks, through the eigen-decomposition of ``−Ψ₂₂`` and the
    Cholesky factor of its Schur complement ``ρGGᵀ − (Ψ₁₁ − Ψ₁₂Ψ₂₂⁻¹Ψ₂₁)``, which is well
    conditioned at ``rho_factor`` = 2. A projection that is only just negative definite makes
    ``ρΓΓᵀ − Ψ`` itself nearly singular: on the 20-state flexible library plant flex08, vertex 1 has
    ``λ_max(Ψ₂₂) = −6.4e-9`` against ``λ_min = −328``, ``ρΓΓᵀ − Ψ`` has condition number 1e20, and
    its Cholesky factor (the former formula) failed at every γ step, where the blockwise inverse
    gives a Θ whose LMI holds with a Jacobi-scaled margin of 1.5e-9 (docs/synthesis.md).
    """
    psi = lmi.psi(gamma)
    basis = lmi.basis
    k = lmi.Gamma.shape[1]
    G = basis[:, :k].T @ lmi.Gamma
    rotated = basis.T @ psi @ basis
    rotated = (rotated + rotated.T) / 2
    psi11, psi12, psi22 = rotated[:k, :k], rotated[:k, k:], rotated[k:, k:]
    curvature, V = np.linalg.eigh(-psi22)  # −Ψ₂₂ = V diag(curvature) Vᵀ
    if curvature[0] <= 0.0:
        return None
    E = ((psi12 @ V) / curvature) @ V.T  # Ψ₁₂(−Ψ₂₂)⁻¹
    schur = psi11 + E @ psi12.T  # Ψ₁₁ − Ψ₁₂Ψ₂₂⁻¹Ψ₂₁
    schur = (schur + schur.T) / 2
    gram = G @ G.T
    try:
        rho = rho_factor * max(float(eigh(schur, gram, eigvals_only=True)[-1]), 1e-12)
        complement = rho * gram - schur
        np.linalg.cholesky(complement)
        # Φ = basis·Q̃⁻¹·basisᵀ with Q̃⁻¹ = [[C⁻¹, C⁻¹E], [EᵀC⁻¹, (−Ψ₂₂)⁻¹ + EᵀC⁻¹E]] (C = complement):
        # z = Q̃⁻¹L̃ᵀ for L̃ = Λ·basis = [L₁ L₂], then ΓᵀΦΛᵀ = Gᵀz_top and ΛΦΛᵀ = L̃z.
        L = lmi.Lambda @ basis
        L1, L2 = L[:, :k], L[:, k:]
        top = np.linalg.solve(complement, L1.T + E @ L2.T)
        bottom = V @ ((V.T @ L2.T) / curvature[:, None]) + E.T @ top
        gamma_phi_lambda = G.T @ top
        lambda_phi_lambda = L1 @ top + L2 @ bottom
        theta = -rho * np.linalg.solve((lambda_phi_lambda + lambda_phi_lambda.T) / 2, gamma_phi_lambda.T).T
    except np.linalg.LinAlgError:
        return None
    return theta if np.all(np.isfinite(theta)) else None
