"""The closed-loop bounded-real LMI in the certificate's coordinates (docs/numerics.md §5).

Shared by the Taylor-vertex check (:mod:`lpvgen.certificate.verify`) and the exact-plant proof
(:mod:`lpvgen.certificate.exact_certificate`): both must use the same closed loop, the same δ-form and the
same
congruence by ``Π₁`` of the synthesis's Lyapunov pair, so that their γ values are comparable.
"""

from dataclasses import dataclass, replace

import numpy as np

from lpvgen.synthesis.augment import GeneralizedPlant
from lpvgen.synthesis.controller import VertexMatrices
from lpvgen.synthesis.lyapunov import lyapunov_congruence


@dataclass(frozen=True, eq=False)
class LyapunovData:
    """The Lyapunov pair in the coordinates the controllers were built in.

    ``R = h_scale·T R̂ Tᵀ`` and ``S = T⁻ᵀ Ŝ T⁻¹ / h_scale`` are the pair of eqs. 33-35 in the
    coordinates of P'. ``exact`` is an optional fresh Lyapunov matrix of the exact-plant
    certificate, ``𝒫`` in the congruent coordinates of :class:`CongruentBrl` (None: the synthesis's).
    ``parameter_dependent`` holds the matrices 𝒫_i (one per grid period, the same congruent
    coordinates with ``exact`` as their first matrix) of the parameter-dependent proof, or None.
    """

    h_scale: float
    transform: np.ndarray
    R_hat: np.ndarray
    S_hat: np.ndarray
    exact: np.ndarray | None = None
    parameter_dependent: tuple[np.ndarray, ...] | None = None


def closed_loop(P: GeneralizedPlant, K: VertexMatrices) -> tuple[np.ndarray, ...]:
    """Closed loop of the generalised plant with K (``D'_yu = 0``): ``(A, B, C, D)`` from w to z."""
    A = np.block([[P.A + P.Bu @ K.D @ P.Cy, P.Bu @ K.C], [K.B @ P.Cy, K.A]])
    B = np.vstack([P.Bw + P.Bu @ K.D @ P.Dyw, K.B @ P.Dyw])
    C = np.hstack([P.Cz + P.Dzu @ K.D @ P.Cy, P.Dzu @ K.C])
    D = P.Dzw + P.Dzu @ K.D @ P.Dyw
    return A, B, C, D


@dataclass(frozen=True, eq=False)
class CongruentBrl:
    """Builds the closed-loop δ-BRL with ``P̂ = Π₂Π₁⁻¹`` after the congruence by ``Π₁``.

    ``left`` is ``Π₂ᵀ`` for the synthesis's pair, ``XΠ₁⁻¹`` for another Lyapunov matrix
    (:meth:`with_lyapunov`). For a closed loop ``(A, B, C, D)`` in the coordinates of P' (plant
    states first, then the controller's), :meth:`blocks` returns the γ-free matrix
    ``F = [[𝒜 + 𝒜ᵀ, ℬ, 𝒞ᵀ, √h𝒜ᵀ], [ℬᵀ, 0, 𝒟ᵀ, √hℬᵀ], [𝒞, 𝒟, 0, 0], [√h𝒜, √hℬ, 0, −𝒫]]`` with
    ``𝒜 = leftÂΠ₁``, ``ℬ = leftB̂``, ``𝒞 = CΠ₁``, ``𝒫 = Π₁ᵀΠ₂``, ``Â = (S_in A S_out − I)/h``,
    ``B̂ = S_in B/h`` (``S_in``, ``S_out`` may be rectangular: a loop restricted to an invariant
    subspace, :mod:`lpvgen.certificate.quantised_certificate`). The BRL at γ is ``F − γE ≺ 0``, ``E``
    the identity on the w and z blocks
    (:meth:`gamma_mask`): the Schur form of ``Πᵀ(X + h VᵀP̂V)Π``, negative definite exactly when
    the discrete BRL ``[[AᵀP̂A − P̂, AᵀP̂B, Cᵀ], [·, BᵀP̂B − γI, Dᵀ], [C, D, −γI]] ≺ 0`` is
    (Sylvester's law), and P̂ itself (condition ~1e8) is never formed. ``F`` is affine in
    ``(A, B, C, D)``.
    """

    h_scale: float
    Pi1: np.ndarray
    left: np.ndarray
    calP: np.ndarray
    S_in: np.ndarray
    S_out: np.ndarray

    @classmethod
    def from_lyapunov(cls, lyapunov: LyapunovData, controller_order: int) -> "CongruentBrl":
        """The congruence of the synthesis's pair, for controllers of order ``controller_order``."""
        T = lyapunov.transform
        n, nK = T.shape[0], controller_order
        Z = np.zeros
        S_in = np.block([[np.linalg.inv(T), Z((n, nK))], [Z((nK, n)), np.eye(nK)]])
        S_out = np.block([[T, Z((n, nK))], [Z((nK, n)), np.eye(nK)]])
        Pi1, Pi2 = lyapunov_congruence(lyapunov.R_hat, lyapunov.S_hat)
        calP = Pi1.T @ Pi2
        return cls(float(lyapunov.h_scale), Pi1, Pi2.T, (calP + calP.T) / 2, S_in, S_out)

    def with_lyapunov(self, X: np.ndarray) -> "CongruentBrl":
        """The same coordinates with another Lyapunov matrix: ``𝒫 = X``, i.e. ``P̂ = Π₁⁻ᵀXΠ₁⁻¹``."""
        X = (X + X.T) / 2
        return CongruentBrl(self.h_scale, self.Pi1, X @ np.linalg.inv(self.Pi1), X, self.S_in, self.S_out)

    @property
    def lyapunov_block(self) -> np.ndarray:
        """``𝒫 = Π₁ᵀP̂Π₁`` (symmetrised): ``P̂ ≻ 0`` exactly when it is."""
        return self.calP

    def blocks(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
               linear: bool = False) -> np.ndarray:
        """The γ-free BRL matrix ``F`` of the closed loop ``(A, B, C, D)``.

        With ``linear=True`` only the linear part of the affine map ``(A, B, C, D) ↦ F`` (no ``−I``
        in ``Â`` and no ``−𝒫`` block): the map of a perturbation of the closed loop. A, B, C, D may
        carry leading batch axes (one closed loop each, the same for all four): F then has them too.
        """
        h = self.h_scale
        A_delta = _products(self.S_in, A, self.S_out)
        if not linear:
            A_delta = A_delta - np.eye(A_delta.shape[-1])  # S_in, S_out may also project
        A_delta = A_delta / h
        calA = _products(self.left, A_delta, self.Pi1)
        calB = _products(self.left, _products(self.S_in, B, None), None) / h
        calC = _products(None, _products(None, C, self.S_out), self.Pi1)
        m, p, n2 = B.shape[-1], C.shape[-2], calA.shape[-1]
        r = np.sqrt(h)
        w, z, x = n2, n2 + m, n2 + m + p       # the first index of the w, z and second state blocks
        F = np.zeros(A.shape[:-2] + (2 * n2 + m + p,) * 2)
        F[..., :w, :w] = calA + _t(calA)
        F[..., :w, w:z] = calB
        F[..., :w, z:x] = _t(calC)
        F[..., :w, x:] = r * _t(calA)
        F[..., w:z, :w] = _t(calB)
        F[..., w:z, z:x] = _t(D)
        F[..., w:z, x:] = r * _t(calB)
        F[..., z:x, :w] = calC
        F[..., z:x, w:z] = D
        F[..., x:, :w] = r * calA
        F[..., x:, w:z] = r * calB
        if not linear:
            F[..., x:, x:] = -self.lyapunov_block
        return F

    @staticmethod
    def gamma_mask(n_closed: int, m: int, p: int) -> np.ndarray:
        """Diagonal of ``E``: 1 on the w and z blocks, 0 on the two state blocks."""
        return np.concatenate([np.zeros(n_closed), np.ones(m + p), np.zeros(n_closed)])

    def lmi(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray):
        """``γ ↦ F − γE`` for the closed loop ``(A, B, C, D)``."""
        F = self.blocks(A, B, C, D)
        mask = self.gamma_mask(A.shape[0], B.shape[1], C.shape[0])
        return lambda gamma: F - gamma * np.diag(mask)


@dataclass(frozen=True, eq=False)
class PairBrl(CongruentBrl):
    """The BRL of one step with a parameter-dependent Lyapunov matrix: 𝒫(h_k) now, 𝒬 = ``calP`` next.

    The discrete BRL ``[[AᵀQ̂A − P̂, …]]`` of a step from h_k to h_(k+1) differs from the common one
    (:class:`CongruentBrl` with ``𝒫 = 𝒬``) only in its first diagonal block, by ``(𝒬 − 𝒫(h_k))/h``
    (``AᵀQ̂A − P̂ = (Q̂ − P̂) + h(ÂᵀQ̂ + Q̂Â + hÂᵀQ̂Â)``). ``current`` holds 𝒫_i per vertex of the
    current period's blend: ``𝒫(h_k) = Σ α_i(h_k)𝒫_i`` with the controller's own coordinates α.
    F is affine in 𝒬 and in the 𝒫_i, so for a P(h) affine between grid periods the condition for
    every h_(k+1) of an interval holds when it holds with 𝒬 at the interval's two ends.
    """

    current: tuple[np.ndarray, ...] = ()

    @classmethod
    def of(cls, base: CongruentBrl, next_matrix: np.ndarray,
           current: tuple[np.ndarray, ...]) -> "PairBrl":
        """The coordinates of ``base`` with ``𝒬 = next_matrix`` and the current 𝒫_i."""
        moved = base.with_lyapunov(next_matrix)
        return cls(moved.h_scale, moved.Pi1, moved.left, moved.calP, moved.S_in, moved.S_out,
                   tuple((P + P.T) / 2 for P in current))

    def restricted(self, start: int, stop: int) -> "PairBrl":
        """The same step with the current blend over the vertices ``start:stop`` (one grid interval)."""
        return replace(self, current=self.current[start:stop])

    def pair_term(self, weights: np.ndarray, size: int, with_next: bool = True) -> np.ndarray:
        """``(𝒬·[with_next] − Σ_i w_i 𝒫_i)/h`` in the first diagonal block of a ``size``×``size`` matrix."""
        n2 = self.calP.shape[0]
        block = sum(w * P for w, P in zip(weights, self.current, strict=True))
        block = (self.calP if with_next else 0.0) - block
        out = np.zeros((size, size))
        out[:n2, :n2] = block / self.h_scale
        return out


def _t(M: np.ndarray) -> np.ndarray:
    """The transpose of each matrix of a stack (the last two axes)."""
    return np.swapaxes(M, -1, -2)


def _products(left: np.ndarray | None, M: np.ndarray, right: np.ndarray | None) -> np.ndarray:
    """``left @ M @ right`` (either may be None) for one matrix M or a stack of them.

    A stack is multiplied as one tall matrix product (BLAS-3) instead of numpy's matmul broadcast of
    a fixed matrix over a stack, which does not call BLAS (order 32: 0.95 s against 0.07 s).
    """
    if M.ndim == 2:
        out = M if left is None else left @ M
        return out if right is None else out @ right
    batch, rows, cols = M.shape[:-2], M.shape[-2], M.shape[-1]
    out = M.reshape(-1, rows, cols)
    if left is not None:                    # left·M_i for every i: (M_iᵀ leftᵀ)ᵀ, one product
        out = (np.swapaxes(out, 1, 2).reshape(-1, rows) @ left.T).reshape(len(out), cols, -1)
        out = np.swapaxes(out, 1, 2)
        rows = left.shape[0]
    if right is not None:
        out = (np.ascontiguousarray(out).reshape(-1, cols) @ right).reshape(len(out), rows, -1)
    return out.reshape(batch + out.shape[-2:])
