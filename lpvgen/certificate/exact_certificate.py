"""The exact-plant certificate: the bounded-real LMI on the continuum h ∈ [h_min, h_max].

The Taylor-vertex LMI of :mod:`lpvgen.certificate.verify` proves the L2 gain for the *Taylor model* of the
sampled plant. This module proves it for the **exact** ZOH plant ``e^{Ah}``, with the controller
blended by α(h) as implemented, under arbitrary switching of h, with the synthesis's common
Lyapunov matrix ``P̂``.

The closed-loop BRL matrix in the certificate's coordinates (:class:`~lpvgen.certificate.brl.CongruentBrl`),
Jacobi-scaled by a fixed diagonal ``D``, is affine in the ZOH matrices and in the monomials of α:

``F̃(h) = F̃₀ + Σ_ab Φ̃_ab(h) G_ab + Σ_q t(h)^q H_q``, ``Φ̃(h) = [e^{Ah} − I, ∫₀ʰe^{As}ds B]``,
``t = (h − h_min)/(h_max − h_min)``; the BRL at γ is ``F̃(h) − γc²E ≺ 0`` (c the scale of the w, z
blocks). Its derivatives are explicit: ``Φ^(p) = Φ Z^p`` with ``Φ = [e^{Ah}, ∫e^{As}ds B]`` and
``Z = [[A, B], [0, 0]]``, and the α part is a polynomial. On a cell ``|h − h_k| <= r``, with
``M = −(F̃(h_k) − γc²E) ≻ 0`` and ``W = M^{-1/2}``, Taylor's theorem to order ORDER = 3 and Weyl's
inequality prove the BRL on the whole cell when ``Σ_p r^p/p!‖W F̃^(p)(h_k) W‖₂ + ‖W‖₂²(R₄ + margin)
< 1``, where ``R₄ = r⁴/4!·(σ_G e^{‖sym A‖₂r} min(‖e^{Ah_k}‖_F‖[I 0]Z⁴‖₂, ‖e^{Ah_k}‖₂‖[I 0]Z⁴‖_F) +
Σ_q |(t^q)⁗|_max ‖H_q‖₂)`` bounds the remainder (σ_G the largest singular value of the map ``vec Φ ↦
vec F̃``, bounded from above through its Gram matrix, :func:`sensitivities`; Z, Φ and that map are
taken in the coordinates that balance A, by a diagonal similarity of
powers of 2, so that states in mixed units do not inflate ‖Z‖). The state factor is exact algebra,
not an estimate: Z's last rows are zero, so ``Φ^(4)(h_k + τ) = e^{A(h_k+τ)}[I 0]Z⁴``, and
``‖e^{Aτ}‖₂ <= e^{‖sym A‖₂|τ|}`` (the logarithmic norm of ±A); the input matrix B enters only
through ``[I 0]Z⁴ = [A⁴, A³B]``. The σ_G factor is also taken column by column of Φ when that is
smaller (:func:`column_sensitivity`). (Before, ``‖Φ(h_k)‖_F e^{‖Z‖r}‖Z⁴‖₂``: on the library plant
units07 ‖Z‖₂ = 3.45e6 from B while ‖sym A‖₂ = 100, so e^{‖Z‖r} was e^{54} on the first cells (r =
1.6e-5 s) and the proof held on none.) Weighting by W measures each derivative against the local
margin in its own directions: the synthesis's LMI is nearly singular, and an unweighted ``r‖F̃'‖``
bound would need ~1e5 cells. γ is fixed per pass at ``(1 + rtol)`` times the largest γ a cell centre
needs (a Schur complement on the γ-free blocks gives it without bisection); failing cells are split
in three until every cell holds. A single period (``h_min = h_max``) is one cell of radius 0,
evaluated directly (the expansion is not used). The grid kind's α is linear on each interval between
grid periods and not a polynomial over the range: each interval is proved on its own, as a two-vertex
simplex, with the same Lyapunov matrix (:func:`grid_intervals`).

What it rests on: exact arithmetic on the computed matrices, with a margin covering the rounding of
expm, the products and the eigenvalues: 1e-9 on the scaled matrix (whose diagonal is ~1) plus ten
times the largest disagreement of the expansion with a direct evaluation at five periods (measured
~1e-13 on the pendulum). It is not interval arithmetic.
"""

import functools
import logging
import time
from dataclasses import dataclass, replace
from math import factorial

import numpy as np
from numpy.polynomial import polynomial as npoly
from scipy.linalg import blas, eigh, expm, matrix_balance

from lpvgen.certificate.brl import CongruentBrl, LyapunovData, PairBrl, closed_loop
from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.controller import VertexMatrices
from lpvgen.synthesis.polytope import Polytope

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ExactProof:
    """What the exact-plant proof established.

    Attributes
    ----------
    gamma : float
        Every γ above this is proved on the continuum ``[h_min, h_max]`` (``inf``: none).
    gamma_grid : float
        The largest γ needed at a cell centre: the proof cannot go below it with this P̂.
    stable : bool
        ``F̃_JJ(h) ≺ 0`` on every cell: quadratic stability under arbitrary switching.
    worst_period : float
        The cell centre (s) that needs the largest γ.
    num_cells : int
        Cells of the final partition.
    num_evaluations : int
        Cells evaluated in all rounds.
    refinements : int
        Rounds of splitting.
    seconds : float
        Wall time.
    """

    gamma: float
    gamma_grid: float
    stable: bool
    worst_period: float
    num_cells: int
    num_evaluations: int
    refinements: int
    seconds: float

    def as_dict(self) -> dict:
        """A JSON-ready dict."""
        return dict(self.__dict__)


def alpha_polynomials(polytope: Polytope) -> np.ndarray:
    """Coefficients ``a[i, q]`` with ``α_i(h) = Σ_q a[i, q] t^q``, ``t = (h − h_min)/(h_max − h_min)``.

    α(h) of both polytopes is a polynomial in h (degree N reduced, N(N+1)/2 full box); the
    coefficients are checked against :meth:`Polytope.coordinates` at five periods.
    """
    r, N = polytope.num_vertices, polytope.order
    span = polytope.h_max - polytope.h_min
    if polytope.kind == "grid" and r > 1:
        raise ValueError("the grid's α(h) is piecewise linear: expand it per interval (grid_intervals)")
    if r == 1 or span == 0.0:
        return np.ones((r, 1)) / r
    if polytope.kind == "reduced":
        polys = [npoly.polysub([1.0], [0.0, 1.0])]
        polys += [npoly.polysub([0.0] * n + [1.0], [0.0] * (n + 1) + [1.0]) for n in range(1, N)]
        polys.append(np.array([0.0] * N + [1.0]))
    else:
        lower, upper = polytope.vertices.min(axis=0), polytope.vertices.max(axis=0)
        delta = np.array([polytope.h_min - polytope.h0, span])  # δ(t) = δ_min + span·t
        s = []
        for j in range(N):
            power = npoly.polypow(delta, j + 1)
            width = upper[j] - lower[j]
            s.append(npoly.polysub(power, [lower[j]]) / width if width > 0 else np.zeros(1))
        polys = []
        for i in range(r):
            p = np.ones(1)
            for j in range(N):
                p = npoly.polymul(p, s[j] if (i >> j) & 1 else npoly.polysub([1.0], s[j]))
            polys.append(p)
    degree = max(len(p) for p in polys)
    coeffs = np.zeros((r, degree))
    for i, p in enumerate(polys):
        coeffs[i, :len(p)] = p
    for t in np.linspace(0.0, 1.0, 5):
        direct = polytope.coordinates(polytope.h_min + t * span)
        if np.max(np.abs(npoly.polyval(t, coeffs.T) - direct)) > 1e-9:
            raise RuntimeError("α(h) polynomial expansion disagrees with the polytope coordinates")
    return coeffs


#: Order of the Taylor expansion of F̃ in h on each cell (the next derivative is bounded globally).
ORDER = 3


@dataclass(frozen=True, eq=False)
class _Expansion:
    """``F̃(h) = F0 + Σ Φ̃_ab G_ab + Σ t^q H_q`` (scaled), with what the bounds need.

    The Φ sensitivities (:attr:`sigma_G`, :attr:`column_bound`) are computed when the remainder bound
    first needs them: a proof that ends at its first grid (no γ) never does (order 32: 0.55 s). The
    G_ab are exactly symmetric, so only their upper triangles are kept (:class:`SymmetricStack`).
    """

    F0: np.ndarray            # (d, d)
    G: "SymmetricStack"       # n·(n+m) matrices (d, d)
    H: np.ndarray             # (Q, d, d)
    H_norms: np.ndarray       # (Q,)
    Z: np.ndarray
    growth: float             # ‖sym A‖₂ (A = Z's state block): ‖e^{Aτ}‖₂ <= e^{growth·|τ|}
    Zp_norms: np.ndarray      # ‖[I 0]Z^(ORDER+1)‖ = ‖[A^(ORDER+1), A^ORDER·B]‖, (spectral, Frobenius)
    J: np.ndarray             # indices of the γ-free blocks
    K: np.ndarray             # indices of the w, z blocks
    c2: float                 # scale² of the w, z blocks: the BRL is F̃ − γ·c2·E
    scale: np.ndarray         # the diagonal D of F̃ = D F D

    @functools.cached_property
    def _sensitivities(self) -> tuple[float, np.ndarray]:
        return sensitivities(self.G, len(self.G) // self.Z.shape[0])

    @property
    def sigma_G(self) -> float:
        """The largest singular value of ``vec Φ ↦ vec F̃`` (an upper bound, :func:`sensitivities`)."""
        return self._sensitivities[0]

    @functools.cached_property
    def column_bound(self) -> float:
        """``Σ_b σ_b‖([I 0]Z^(ORDER+1))_b‖₂``, σ_b the norm of Φ's column b ↦ F̃.

        See :func:`column_sensitivity`.
        """
        return column_sensitivity(self._sensitivities[1], self.Z, len(self.G) // self.Z.shape[0])


@dataclass(frozen=True, eq=False)
class SymmetricStack:
    """A stack of exactly symmetric (d×d) matrices kept as their upper triangles (row by row).

    Combinations ``Σ_i c_i G_i`` are one matrix product on the triangles, mirrored: the same sums
    as on the full matrices (each entry is the same dot product), at half the flops and memory.
    """

    upper: np.ndarray         # (len, d(d+1)/2)
    size: int

    @classmethod
    def of(cls, G: np.ndarray) -> "SymmetricStack":
        """The triangles of a stack G (len, d, d) whose matrices are symmetric."""
        rows, cols = np.triu_indices(G.shape[1])
        return cls(np.ascontiguousarray(G[:, rows, cols]), G.shape[1])

    def __len__(self) -> int:
        return self.upper.shape[0]

    @functools.cached_property
    def _indices(self) -> tuple[np.ndarray, np.ndarray]:
        return np.triu_indices(self.size)

    @functools.cached_property
    def diagonal(self) -> np.ndarray:
        """Positions of the diagonal entries among the triangle's."""
        rows, cols = self._indices
        return np.flatnonzero(rows == cols)

    def combine(self, coefficients: np.ndarray) -> np.ndarray:
        """``Σ_i c_ki G_i`` for each row k of ``coefficients`` (k, len): shape (k, d, d)."""
        values = coefficients @ self.upper
        rows, cols = self._indices
        out = np.empty((len(values), self.size, self.size))
        out[:, rows, cols] = values
        out[:, cols, rows] = values
        return out


def _expand(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
            gamma_scale: float, scale: np.ndarray | None = None) -> _Expansion:
    """The expansion of F̃ in Φ and t, scaled by ``scale`` (default :func:`jacobi_scale`'s)."""
    plant = augmented.continuous
    n, mw, mu = plant.A.shape[0], plant.Bw.shape[1], plant.Bu.shape[1]
    m = mw + mu
    Z, s = balanced_generator(plant.A, np.hstack([plant.Bw, plant.Bu]))
    coeffs = alpha_polynomials(augmented.polytope)
    zero_K = VertexMatrices(*(np.zeros_like(getattr(raw[0], k)) for k in "ABCD"))
    identity = np.hstack([np.eye(n), np.zeros((n, m))])

    def plant_at(phi: np.ndarray):
        return augmented.interconnect_discrete(phi[:, :n], phi[:, n:])

    base = plant_at(identity)
    F0 = brl.blocks(*closed_loop(base, zero_K))
    origin = plant_at(np.zeros((n, n + m)))
    loops = []
    for a in range(n):
        for b in range(n + m):
            E = np.zeros((n, n + m))
            E[a, b] = 1.0
            P = plant_at(E)
            # the Φ-dependent part of P' only (the weight rows are constant)
            Pd = type(P)(**{k: getattr(P, k) - getattr(origin, k) for k in P.__dict__})
            loops.append(closed_loop(Pd, zero_K))
    G = brl.blocks(*(np.array(part) for part in zip(*loops, strict=True)), linear=True)
    Pc = type(base)(**{k: getattr(base, k) if k in ("Bu", "Cy", "Dzu", "Dyw", "Dyu") else
                       np.zeros_like(getattr(base, k)) for k in base.__dict__})
    H = []
    for q in range(coeffs.shape[1]):
        Kq = VertexMatrices(*(sum(coeffs[i, q] * getattr(v, k) for i, v in enumerate(raw)) for k in "ABCD"))
        H.append(brl.blocks(*closed_loop(Pc, Kq), linear=True))
        if isinstance(brl, PairBrl):  # −Σ_i a_iq 𝒫_i/h: the current Lyapunov matrix, a polynomial in t
            H[-1] = H[-1] + brl.pair_term(coeffs[:, q], F0.shape[0], with_next=False)
    H = np.array(H)
    if isinstance(brl, PairBrl):
        F0 = F0 + brl.pair_term(np.zeros(len(raw)), F0.shape[0])  # 𝒬/h
    # Balanced coordinates of the expansion: with S = diag(s) balancing A (powers of 2, so exact) and
    # T = diag(S, I), Z = T Ẑ T⁻¹ and Φ(h) = S Φ̂(h) T⁻¹ with Φ̂ = [I 0]e^{Ẑh}; F̃ is unchanged if each
    # G_ab is weighted by s_a / t_b. States in mixed units (µm beside km) make ‖Z‖ huge while the
    # dynamics are slow: the remainder bound e^{‖Z‖r}‖Z⁴‖ then holds on no cell (units03: ‖A‖ 4.5e9,
    # balanced 100), and its exponential overflowed.
    t = np.concatenate([s, np.ones(m)])
    G *= (s[:, None] / t[None, :]).reshape(-1)[:, None, None]
    J_idx, K_idx = _block_indices(brl, base)
    d = jacobi_scale(augmented, raw, brl, gamma_scale) if scale is None else scale
    outer = d[:, None] * d[None, :]
    F0, H = F0 * outer, H * outer
    G *= outer                                               # in place: G is the largest array here
    G = SymmetricStack.of(G)
    H_norms = np.array([np.max(np.abs(np.linalg.eigvalsh(h))) for h in H])
    growth, power_norms = derivative_growth(Z, n)
    return _Expansion(F0, G, H, H_norms, Z, growth, power_norms, J_idx, K_idx, 1.0 / gamma_scale, d)


def _block_indices(brl: CongruentBrl, plant) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the γ-free blocks (J) and of the w, z blocks (K) of the BRL matrix of ``brl``."""
    n2 = brl.calP.shape[0]                                   # closed-loop order in brl's coordinates
    mwp = plant.Bw.shape[1] + plant.Cz.shape[0]
    return np.concatenate([np.arange(n2), np.arange(n2 + mwp, 2 * n2 + mwp)]), np.arange(n2, n2 + mwp)


def jacobi_scale(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
                 gamma_scale: float) -> np.ndarray:
    """The fixed diagonal scaling D of the BRL matrix: Jacobi at the midpoint, ``1/√γ_ref`` on w, z."""
    h_mid = 0.5 * (augmented.polytope.h_min + augmented.polytope.h_max)
    mid = np.abs(np.diag(_direct(augmented, raw, brl, h_mid)))
    d = 1.0 / np.sqrt(np.maximum(mid, 1e-12 * mid.max()))
    d[_block_indices(brl, augmented.vertices[0])[1]] = 1.0 / np.sqrt(gamma_scale)  # shapes only
    return d


def largest_singular_value_bound(gram: np.ndarray, frobenius_squared: float, inner: int) -> float:
    """An upper bound of ``σ_max(M)`` from the computed Gram matrix ``fl(MMᵀ)`` (upper triangle used).

    ``σ_max(M)² = λ_max(MMᵀ)``; the computed Gram matrix differs from ``MMᵀ`` by at most
    ``γ_k|M||M|ᵀ`` entrywise (k = ``inner``, the length of the rows of M), whose spectral norm is at
    most ``γ_k‖M‖_F²``, and the symmetric eigensolver is backward stable (``O(size·ε)`` relative).
    Both allowances are added, so the result is not below the exact value (the SVD it replaces
    carried the same size of rounding, unbounded). Forming the Gram matrix is one BLAS-3 product;
    bidiagonalising M (an SVD) is mostly BLAS-2 and costs ~10 times more (order 32: 19.8 s of 56).
    """
    eps = np.finfo(float).eps
    size = gram.shape[0]
    top = float(eigh(gram, lower=False, eigvals_only=True, subset_by_index=[size - 1, size - 1],
                     check_finite=False)[0])
    allowance = 1.01 * inner * eps * frobenius_squared
    return float(np.sqrt(max(top, 0.0) * (1.0 + 4.0 * size * eps) + allowance))


def sensitivities(G: SymmetricStack, n: int) -> tuple[float, np.ndarray]:
    """σ_G, the largest singular value of ``vec Φ ↦ vec F̃``, and σ_b of each column b of Φ alone.

    G holds one matrix per entry (a, b) of Φ (n rows), row-major. Both come from one Gram matrix
    ``⟨G_i, G_j⟩`` (Frobenius): on the triangles T, ``2·TTᵀ − T_dT_dᵀ`` (T_d the diagonal entries);
    column b's Gram matrix is its sub-matrix of the rows ``a·columns + b``. Each is an upper bound
    (:func:`largest_singular_value_bound`, with three times its rounding allowance for the difference).
    """
    flat, diagonal = G.upper, G.upper[:, G.diagonal]
    columns = len(G) // n
    gram = 2.0 * blas.dsyrk(1.0, flat.T, trans=1) - blas.dsyrk(1.0, diagonal.T, trans=1)   # upper triangle
    squares = 2.0 * np.einsum("ij,ij->i", flat, flat) - np.einsum("ij,ij->i", diagonal, diagonal)
    inner = 3 * G.size**2                                   # the allowance of a sum of this length
    sigma_G = largest_singular_value_bound(gram, float(squares.sum()), inner)
    per_column = squares.reshape(n, columns).sum(axis=0)
    sigmas = np.array([largest_singular_value_bound(gram[b::columns, b::columns], float(per_column[b]), inner)
                       for b in range(columns)])
    return sigma_G, sigmas


def column_sensitivity(sigmas: np.ndarray, Z: np.ndarray, n: int) -> float:
    """``Σ_b σ_b‖W_b‖₂``, the remainder's Φ factor taken column by column.

    σ_b is the largest singular value of the map from column b of Φ to vec F̃ (:func:`sensitivities`),
    W_b column b of ``W = [I 0]Z^(ORDER+1)``.

    ``‖Σ_ab Φ_ab G_ab‖₂ <= Σ_b σ_b‖Φ_b‖₂`` and ``Φ^(ORDER+1)_b(h + τ) = e^{A(h+τ)}W_b``, so
    ``‖e^{Ah}‖₂·e^{‖sym A‖₂|τ|}·Σ_b σ_b‖W_b‖₂`` bounds the Φ part of the remainder column by column.
    Where Φ's columns differ in size by decades (units07: ‖W_b‖ from 1e-2 to 1.9e12, σ_b from 8e5
    to 6.7e16, the largest σ_b where ‖W_b‖ = 1e8), it is smaller than ``σ_G‖Φ^(ORDER+1)‖_F`` (by
    6.8e4 on units07), whose σ_G pairs the most sensitive column with the largest one.
    """
    W = np.linalg.matrix_power(Z, ORDER + 1)[:n]
    return float(np.dot(sigmas, np.linalg.norm(W, axis=0)))


def balanced_generator(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(Ẑ, s)``: ``Ẑ = T⁻¹[[A, B], [0, 0]]T`` with ``T = diag(s, I)`` and s the gebal balancing of A.

    s holds powers of 2, so Ẑ is exact; ``[I 0]e^{Ẑh} = S⁻¹[e^{Ah}, ∫₀ʰe^{At}dt B]·T``.
    """
    n, m = A.shape[0], B.shape[1]
    s = matrix_balance(A, permute=False, separate=True)[1][0]
    t = np.concatenate([s, np.ones(m)])
    Z = np.zeros((n + m, n + m))
    Z[:n, :n], Z[:n, n:] = A, B
    return Z * t[None, :] / t[:, None], s


def derivative_growth(Z: np.ndarray, n: int) -> tuple[float, np.ndarray]:
    """``‖sym A‖₂`` and ``[‖W‖₂, ‖W‖_F]``, ``W = [I 0]Z^(ORDER+1)``, of ``Z = [[A, B], [0, 0]]``.

    With them, for ``Φ(h) = [I 0]e^{Zh}`` (see the module docstring), ``‖Φ^(ORDER+1)(h + τ)‖_F <=
    e^{‖sym A‖₂|τ|}·min(‖e^{Ah}‖_F‖W‖₂, ‖e^{Ah}‖₂‖W‖_F)`` (``‖XYW‖_F <= ‖X‖_F‖Y‖₂‖W‖₂`` and
    ``<= ‖X‖₂‖Y‖₂‖W‖_F``; the second is the smaller by up to √n when W is dominated by a large B).
    """
    A = Z[:n, :n]
    growth = float(np.linalg.norm((A + A.T) / 2, 2))
    W = np.linalg.matrix_power(Z, ORDER + 1)[:n]
    return growth, np.array([np.linalg.norm(W, 2), np.linalg.norm(W)])


def _direct(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
            h: float) -> np.ndarray:
    """F (unscaled) at h by the direct route: exact ZOH, P', K(α(h)), closed loop."""
    alpha = augmented.polytope.coordinates(h)
    K = VertexMatrices(*(sum(a * getattr(v, k) for a, v in zip(alpha, raw, strict=True)) for k in "ABCD"))
    F = brl.blocks(*closed_loop(augmented.exact_at_period(h), K))
    if isinstance(brl, PairBrl):
        F = F + brl.pair_term(alpha, F.shape[0])
    return F


def _taylor_terms(ex: _Expansion, polytope: Polytope, n: int, centres: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``F̃(h_k)``, its derivatives ``F̃^(p)(h_k)`` (p = 1..ORDER) and ``[‖e^{Ah_k}‖_F, ‖e^{Ah_k}‖₂]``."""
    span = polytope.h_max - polytope.h_min
    k = len(centres)
    exps = expm(centres[:, None, None] * ex.Z[None])[:, :n, :]          # Φ(h_k) = [A_d, B_d]
    phi_tilde = exps.copy()
    phi_tilde[:, :, :n] -= np.eye(n)
    t = (centres - polytope.h_min) / span if span > 0 else np.zeros_like(centres)
    Q = ex.H.shape[0]
    F = ex.F0[None] + ex.G.combine(phi_tilde.reshape(k, -1)) + \
        np.tensordot(t[:, None] ** np.arange(Q)[None, :], ex.H, axes=1)
    derivatives = []
    phi_p = exps
    for p in range(1, ORDER + 1):
        phi_p = phi_p @ ex.Z                                              # Φ^(p) = Φ Z^p
        coef = np.zeros((k, Q))
        if span > 0:
            for q in range(p, Q):
                coef[:, q] = _falling(q, p) * t ** (q - p) / span**p
        derivatives.append(ex.G.combine(phi_p.reshape(k, -1))
                           + np.tensordot(coef, ex.H, axes=1))
    state = exps[:, :, :n]
    norms = np.stack([np.linalg.norm(state, axis=(1, 2)), np.linalg.norm(state, 2, axis=(1, 2))], axis=1)
    return F, np.array(derivatives), norms


def _direct_terms(ex: _Expansion, augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
                  brl: CongruentBrl, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_taylor_terms` of the one cell (radius 0) of a single period, by the direct route.

    ``F̃(h)`` from the exact ZOH and the controller (:func:`_direct`), scaled; no derivative or
    remainder is needed at radius 0, so the proof rests on no expansion, and a single-period design
    cannot end in the self-check's internal error (:func:`_self_check`).
    """
    d = ex.scale
    F = (_direct(augmented, raw, brl, h) * d[:, None] * d[None, :])[None]
    return F, np.zeros((ORDER, *F.shape)), np.ones((1, 2))


def _falling(q: int, p: int) -> float:
    """q(q−1)…(q−p+1)."""
    return float(np.prod(np.arange(q - p + 1, q + 1))) if p <= q else 0.0


def _remainder_bound(ex: _Expansion, polytope: Polytope, phi_norms: np.ndarray,
                     radii: np.ndarray) -> np.ndarray:
    """``sup_{|τ|<=r} ‖F̃^(ORDER+1)(h_k + τ)‖₂ · r^(ORDER+1)/(ORDER+1)!`` per cell.

    ``phi_norms`` are ``[‖e^{Ah_k}‖_F, ‖e^{Ah_k}‖₂]`` per cell (:func:`_taylor_terms`); the Φ part is
    the smaller of the bounds of :func:`derivative_growth` and :func:`column_sensitivity`.
    """
    p = ORDER + 1
    span = polytope.h_max - polytope.h_min
    with np.errstate(over="ignore"):  # e^{‖sym A‖r} = inf: the cell is too wide for the bound, and is split
        whole = ex.sigma_G * np.min(phi_norms * ex.Zp_norms[None, :], axis=1)
        bound = np.minimum(whole, phi_norms[:, 1] * ex.column_bound) * np.exp(ex.growth * radii)
    if span > 0:
        bound = bound + sum(_falling(q, p) * ex.H_norms[q] for q in range(p, ex.H.shape[0])) / span**p
    return bound * radii**p / factorial(p)


def _cells_hold(ex: _Expansion, F: np.ndarray, derivatives: np.ndarray, remainder: np.ndarray,
                radii: np.ndarray, gamma: float) -> np.ndarray:
    """Per cell: whether ``F̃(h) − γc²E ≺ 0`` holds for every ``|h − h_k| <= r``.

    With ``M = −(F̃(h_k) − γc²E) ≻ 0`` and ``W = M^{-1/2}``, it holds when
    ``Σ_p r^p/p!‖W F̃^(p) W‖₂ + ‖W‖₂²·remainder < 1`` (Weyl on ``I − WΔW``; ``remainder`` includes
    the rounding allowance). The terms are not negative, so a cell whose sum has reached 1 fails
    whatever follows: the later terms are evaluated only on the cells still below 1.
    """
    M = -F
    M[:, ex.K, ex.K] += gamma * ex.c2
    w, V = np.linalg.eigh(M)
    ok = w[:, 0] > 0
    root = np.where(w > 0, 1.0 / np.sqrt(np.where(w > 0, w, 1.0)), 0.0)
    total = np.where(ok, remainder * np.where(ok, root[:, 0] ** 2, 0.0), np.inf)
    radii = np.broadcast_to(radii, total.shape)
    for p, Dp in enumerate(derivatives, start=1):
        live = np.flatnonzero(total < 1.0)
        if not len(live):
            break
        Vl, rl = V[live], root[live]
        Y = np.swapaxes(Vl, 1, 2) @ Dp[live] @ Vl * rl[:, :, None] * rl[:, None, :]
        norms = np.max(np.abs(np.linalg.eigvalsh(Y)), axis=1)
        total[live] = total[live] + radii[live]**p / factorial(p) * norms
    return ok & (total < 1.0)


def _schur_gamma(ex: _Expansion, F: np.ndarray, bound: float) -> np.ndarray:
    """Smallest γ with ``F + bI − γ·c2·E ≺ 0`` per matrix (``inf`` if ``F_JJ + bI`` is not ≺ 0)."""
    J, K = ex.J, ex.K
    FJJ = F[:, J][:, :, J]
    FKJ = F[:, K][:, :, J]
    FKK = F[:, K][:, :, K]
    lam, V = np.linalg.eigh(FJJ)
    gap = -(lam + bound)                                                  # > 0 when feasible
    ok = np.all(gap > 0, axis=1)
    W = FKJ @ V
    inv = np.where(gap > 0, 1.0 / np.where(gap > 0, gap, 1.0), 0.0)
    S = FKK + (W * inv[:, None, :]) @ np.swapaxes(W, 1, 2)
    top = np.linalg.eigvalsh((S + np.swapaxes(S, 1, 2)) / 2)[:, -1]
    gamma = (bound + top) / ex.c2
    return np.where(ok, np.maximum(gamma, 0.0), np.inf)


#: How often the γ tried may be raised by 1 + 10·rtol when the cell budget runs out.
MAX_GAMMA_RAISES = 20


def prove_exact(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
                gamma_scale: float, initial_cells: int = 16, rtol: float = 1e-4,
                max_evaluations: int = 20000, band: tuple[float, float] | None = None) -> ExactProof:
    """Prove the L2 gain of the exact sampled loop on the continuum of h, with one common P̂.

    Parameters
    ----------
    augmented : AugmentedPlant
        The polytopic augmented plant (its continuous part and weights define the exact loop).
    raw : tuple of VertexMatrices
        The synthesis controllers K_i, blended by α(h) as the implementation does.
    brl : CongruentBrl
        The coordinates and the common Lyapunov matrix (the synthesis's, or a fresh one).
    gamma_scale : float
        A γ of the right size (the Taylor-vertex γ): it only scales the w, z blocks.
    initial_cells : int
        Cells of the first uniform partition of [h_min, h_max].
    rtol : float
        The γ tried is ``(1 + rtol)`` times the largest γ needed at a cell centre; raised by that
        factor again whenever the cell budget runs out.
    max_evaluations : int
        Budget of cell evaluations per γ tried.
    band : (float, float), optional
        Prove the BRL for the periods of ``[low, high] ⊂ [h_min, h_max]`` only (the cells cover that
        band; α, the expansion and its self-check are still those of the whole range): the current
        periods from which a rate-bounded step can reach a given next matrix
        (:mod:`lpvgen.certificate.pd_lyapunov`). Default: the whole range.

    Returns
    -------
    ExactProof
    """
    polytope = augmented.polytope
    if polytope.kind == "grid" and polytope.num_vertices > 1:
        return _prove_grid(augmented, raw, brl, gamma_scale, initial_cells, rtol, max_evaluations, band)
    start = time.perf_counter()
    n = augmented.continuous.A.shape[0]
    h_min, h_max = polytope.h_min, polytope.h_max
    low, high = (h_min, h_max) if band is None else band
    if band is not None and not h_min <= low < high <= h_max:
        raise ValueError(f"band [{low!r}, {high!r}] is not a sub-interval of [{h_min!r}, {h_max!r}]")
    if h_max == h_min:
        centres, radii = np.array([h_min]), np.zeros(1)
    else:
        edges = np.linspace(low, high, initial_cells + 1)
        centres, radii = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
        # the end points are where the Taylor error peaks: make them centres of small cells too
        centres = np.concatenate([centres, [low, high]])
        radii = np.concatenate([radii, [0.0, 0.0]])
    scale = jacobi_scale(augmented, raw, brl, gamma_scale)  # one midpoint evaluation for both
    failing = _clearly_failing_period(augmented, raw, brl, scale, centres)
    if failing is not None:
        proof = ExactProof(gamma=float("inf"), gamma_grid=float("inf"), stable=False, worst_period=failing,
                           num_cells=0, num_evaluations=len(centres), refinements=0,
                           seconds=time.perf_counter() - start)
        log.info("exact-plant proof: no γ, the γ-free blocks are not negative definite at h = %.6g s "
                 "(%.3f s)", failing, proof.seconds)
        return proof
    ex = _expand(augmented, raw, brl, gamma_scale, scale)
    single = h_max == h_min  # one period, one cell of radius 0: the BRL there, evaluated directly
    margin = ROUNDING_MARGIN if single else _self_check(ex, augmented, raw, brl, n)
    evaluations, rounds, attempts, proven = 0, 0, 0, 0
    grid_best, grid_period = 0.0, h_min
    gamma = 0.0
    terms = (_direct_terms(ex, augmented, raw, brl, h_min) if single
             else _taylor_terms(ex, polytope, n, centres))
    fresh = True
    while True:
        F, derivatives, phi_norms = terms
        if fresh:
            evaluations += len(centres)
            point = _schur_gamma(ex, F, margin)
            worst = int(np.argmax(point))
            if point[worst] > grid_best:
                grid_best, grid_period = float(point[worst]), float(centres[worst])
            if not np.isfinite(grid_best):
                break
            gamma = max(gamma, grid_best * (1.0 + rtol))
        remainder = 0.0 if single else _remainder_bound(ex, polytope, phi_norms, radii)
        holds = _cells_hold(ex, F, derivatives, remainder + margin, radii, gamma)
        proven += int(np.sum(holds))
        centres, radii = centres[~holds], radii[~holds]
        terms = (F[~holds], derivatives[:, ~holds], phi_norms[~holds])
        if not len(centres):
            break
        if evaluations + 3 * len(centres) > max_evaluations or np.min(radii) < 1e-12 * h_max:
            # out of budget: the remaining cells are tried at a larger γ (every proven cell still holds)
            attempts += 1
            if attempts > MAX_GAMMA_RAISES:
                gamma = float("inf")
                break
            gamma *= 1.0 + 10 * rtol
            evaluations, fresh = 0, False
            continue
        r = radii / 3.0
        centres = np.concatenate([centres - 2 * r, centres, centres + 2 * r])
        radii = np.concatenate([r, r, r])
        terms = _taylor_terms(ex, polytope, n, centres)
        fresh = True
        rounds += 1
    if not np.isfinite(grid_best):
        gamma = float("inf")
    proof = ExactProof(
        gamma=float(gamma), gamma_grid=float(grid_best), stable=bool(np.isfinite(gamma)),
        worst_period=grid_period, num_cells=proven, num_evaluations=evaluations,
        refinements=rounds, seconds=time.perf_counter() - start)
    log.info("exact-plant proof: γ = %.9g (grid %.9g) on %d cells, %d rounds, %.3f s", proof.gamma,
             proof.gamma_grid, proof.num_cells, rounds, proof.seconds)
    return proof


def grid_intervals(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...]
                   ) -> list[tuple[AugmentedPlant, tuple[VertexMatrices, ...]]]:
    """The grid kind, interval by interval: each ``[h_i, h_(i+1)]`` as a two-vertex simplex of its own.

    On ``[h_i, h_(i+1)]`` the hat coordinates are ``α_i = 1 − t``, ``α_(i+1) = t`` with
    ``t = (h − h_i)/(h_(i+1) − h_i)``, the others 0: the coordinates of the reduced simplex of order 1
    on that interval, whose α is linear in t. So the proof on the continuum is the proof of each
    interval (cells aligned with the breakpoints, α expanded per interval) with the same Lyapunov
    matrix; the BRL at every h of every interval with one matrix is the arbitrary-switching bound on
    the whole range.
    """
    periods = augmented.polytope.periods
    parts = []
    for i in range(len(periods) - 1):
        local = Polytope.build("reduced", 1, float(periods[i]), float(periods[i + 1]))
        parts.append((replace(augmented, polytope=local, vertices=augmented.vertices[i:i + 2]), raw[i:i + 2]))
    return parts


def _prove_grid(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
                gamma_scale: float, initial_cells: int, rtol: float, max_evaluations: int,
                band: tuple[float, float] | None = None) -> ExactProof:
    """:func:`prove_exact` for the grid kind: every interval of :func:`grid_intervals`, one P̂.

    Every γ above the largest interval's γ holds on every interval, hence on the range. With
    ``band``, only the intervals that share more than a point with it, each on that common part (a
    point shared with one interval is a period of the interval on its other side, which is proved).
    """
    start = time.perf_counter()
    parts = grid_intervals(augmented, raw)
    cells = max(2, -(-initial_cells // len(parts)))
    proofs = []
    for index, (local, local_raw) in enumerate(parts):
        local_band = None
        if band is not None:
            low, high = max(band[0], local.polytope.h_min), min(band[1], local.polytope.h_max)
            if not low < high:
                continue
            if (low, high) != (local.polytope.h_min, local.polytope.h_max):
                local_band = (low, high)
        local_brl = brl.restricted(index, index + 2) if isinstance(brl, PairBrl) else brl
        proof = prove_exact(local, local_raw, local_brl, gamma_scale, cells, rtol, max_evaluations,
                            local_band)
        proofs.append(proof)
        if not np.isfinite(proof.gamma):
            break  # the range is not proved: the later intervals cannot change that
    worst = max(proofs, key=lambda p: p.gamma_grid)
    gamma = max(p.gamma for p in proofs)
    proof = ExactProof(gamma=float(gamma), gamma_grid=worst.gamma_grid, stable=all(p.stable for p in proofs),
                       worst_period=worst.worst_period, num_cells=sum(p.num_cells for p in proofs),
                       num_evaluations=sum(p.num_evaluations for p in proofs),
                       refinements=sum(p.refinements for p in proofs), seconds=time.perf_counter() - start)
    log.info("exact-plant proof on %d grid intervals: γ = %.9g (worst interval at %.6g s), %.3f s",
             len(parts), proof.gamma, proof.worst_period, proof.seconds)
    return proof


#: Largest eigenvalue of the γ-free blocks of the Jacobi-scaled BRL matrix (diagonal ~1), evaluated
#: directly at a centre of the first partition, above which the proof is not attempted: the expansion
#: agrees with the direct evaluation to ~1e-13 per entry (:func:`_self_check`), so it would find the
#: same blocks indefinite there, and the proof would end with no γ after the whole expansion (order
#: 32: 1.9 s, twice per design).
SCREEN_LEVEL = 1e-6


def _clearly_failing_period(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
                            scale: np.ndarray, centres: np.ndarray) -> float | None:
    """The first centre where the directly evaluated γ-free blocks have an eigenvalue above SCREEN_LEVEL.

    ``scale`` is :func:`jacobi_scale`'s. None when there is no such centre: the proof then runs. A
    centre found here only stops a proof that would fail (no γ is claimed), so it can never make the
    certificate claim more.
    """
    outer = scale[:, None] * scale[None, :]
    J, _ = _block_indices(brl, augmented.vertices[0])  # shapes only
    for h in centres:
        F = _direct(augmented, raw, brl, float(h)) * outer
        if np.linalg.eigvalsh(F[np.ix_(J, J)])[-1] > SCREEN_LEVEL:
            return float(h)
    return None


#: Rounding allowance on the Jacobi-scaled BRL matrix (its diagonal is ~1).
ROUNDING_MARGIN = 1e-9
#: Largest relative disagreement between the affine expansion and a direct evaluation before the
#: proof gives up (an internal error); below it, ten times the disagreement joins the margin.
EXPANSION_TOLERANCE = 1e-6
#: Periods of that self-check.
SELF_CHECK_PERIODS = 5


def _self_check(ex: _Expansion, augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
                brl: CongruentBrl, n: int) -> float:
    """The rounding allowance: the expansion against the direct closed loop at a few periods.

    Returns ``ROUNDING_MARGIN + 10·d·max|F̃_expanded − F̃_direct|`` (d the matrix size: a bound of the
    spectral norm by the entries); raises if the relative disagreement exceeds EXPANSION_TOLERANCE.
    """
    polytope = augmented.polytope
    worst = 0.0
    for h in np.linspace(polytope.h_min, polytope.h_max, SELF_CHECK_PERIODS):
        direct = _direct(augmented, raw, brl, h) * ex.scale[:, None] * ex.scale[None, :]
        exps = expm(h * ex.Z)[:n, :]
        phi = exps.copy()
        phi[:, :n] -= np.eye(n)
        span = polytope.h_max - polytope.h_min
        t = (h - polytope.h_min) / span if span > 0 else 0.0
        F = ex.F0 + ex.G.combine(phi.reshape(1, -1))[0] + \
            np.tensordot(t ** np.arange(ex.H.shape[0]), ex.H, axes=1)
        gap = float(np.max(np.abs(F - direct)))
        worst = max(worst, gap)
        if gap > EXPANSION_TOLERANCE * max(1.0, np.max(np.abs(direct))):
            raise RuntimeError(f"exact-plant certificate: the affine expansion is off by {gap:.3g} at "
                               f"h = {h:.6g} s")
    return ROUNDING_MARGIN + 10.0 * F.shape[0] * worst


@dataclass(frozen=True)
class ExactCertificate:
    """The exact-plant certificate: the best of the synthesis's P̂ and a fresh one.

    Attributes
    ----------
    gamma : float
        The smallest γ proved for the exact sampled loop under arbitrary switching (``inf``: none).
    synthesis : ExactProof
        The proof with the synthesis's Lyapunov matrix.
    fresh : ExactProof or None
        The proof with the matrix of :func:`~lpvgen.certificate.exact_lyapunov.fresh_lyapunov` (when tried).
    fresh_lyapunov : ndarray or None
        That matrix ``X`` (``𝒫`` in the congruent coordinates), if it gave ``gamma``.
    seconds : float
        Wall time, SDP included.
    solver_seconds : float
        The solve times the fresh SDP's solver reported (s; 0 when no SDP ran).
    fresh_method : str or None
        The fresh SDP's solver path (:func:`lpvgen.certificate.exact_lyapunov.fresh_method`), None when none
        ran.
    fresh_solvers : tuple of str
        On the ``"clarabel"`` path, the solver of each of its solves (``"DENSE-IPM"``, ``"CLARABEL"``).
    """

    gamma: float
    synthesis: ExactProof
    fresh: ExactProof | None
    fresh_lyapunov: np.ndarray | None
    seconds: float
    solver_seconds: float = 0.0
    fresh_method: str | None = None
    fresh_solvers: tuple[str, ...] = ()

    def as_dict(self) -> dict:
        """A JSON-ready summary (the matrix is stored with the Lyapunov data, not here)."""
        return {"gamma": self.gamma, "lyapunov": "fresh" if self.fresh_lyapunov is not None else "synthesis",
                "synthesis": self.synthesis.as_dict(),
                "fresh": None if self.fresh is None else self.fresh.as_dict(), "seconds": self.seconds,
                "solver_time": self.solver_seconds, "fresh_method": self.fresh_method,
                "fresh_solvers": list(self.fresh_solvers)}


#: The fresh SDP is tried when the synthesis's P̂ proves more than (1 + FRESH_TRIGGER)·γ_Taylor.
FRESH_TRIGGER = 1e-3
#: Periods of the fresh SDP (uniform on [h_min, h_max]).
FRESH_PERIODS = 9


def fresh_periods(polytope: Polytope) -> int:
    """Periods of the fresh SDP: :data:`FRESH_PERIODS`, or for a grid its periods and the midpoints between.

    The grid's vertex LMI already holds at its own periods; the loop between them (K interpolated) is
    where a common matrix must be found, so every interval has a period of the SDP inside it.
    """
    if polytope.kind == "grid":
        return max(FRESH_PERIODS, 2 * polytope.num_vertices - 1)
    return FRESH_PERIODS


def certify_exact(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], lyapunov: LyapunovData,
                  gamma_taylor: float, solver: str = "CLARABEL",
                  coordinates: CongruentBrl | None = None) -> ExactCertificate:
    """The exact-plant certificate of a design.

    The synthesis's P̂ is proved first; if it needs more than ``(1 + FRESH_TRIGGER)·γ_taylor``, a
    fresh common matrix is computed by a small SDP on the exact loop (or taken from
    ``lyapunov.exact``, saved by an earlier run) and proved in the same way; the smaller γ counts.
    If the fresh matrix proves no better than P̂, the SDP runs once more with a tighter bound on X
    (:data:`~lpvgen.certificate.exact_lyapunov.RETRY_BOUND`).

    Parameters
    ----------
    augmented : AugmentedPlant
        The augmented plant.
    raw : tuple of VertexMatrices
        The synthesis controllers.
    lyapunov : LyapunovData
        The synthesis's pair, and optionally a saved fresh matrix.
    gamma_taylor : float
        The Taylor-vertex γ (scale of the w, z blocks and the trigger of the fresh SDP).
    solver : str
        cvxpy solver of the fresh SDP.
    coordinates : CongruentBrl, optional
        The congruence and first Lyapunov matrix to prove with, for controllers whose states are
        not the synthesis's (the quantised controller of :mod:`lpvgen.certificate.quantised_certificate`);
        ``lyapunov.exact`` must then be None or in these coordinates. Default: the synthesis's pair.
    """
    from lpvgen.certificate.exact_lyapunov import BOUND, RETRY_BOUND, fresh_lyapunov

    start = time.perf_counter()
    scale_gamma = gamma_taylor if np.isfinite(gamma_taylor) and gamma_taylor > 0 else 1.0
    brl = coordinates if coordinates is not None else CongruentBrl.from_lyapunov(lyapunov, raw[0].A.shape[0])
    synthesis = prove_exact(augmented, raw, brl, scale_gamma)
    fresh, X = None, None
    solver_seconds, method, solvers = 0.0, None, ()
    if synthesis.gamma > scale_gamma * (1 + FRESH_TRIGGER):
        if lyapunov.exact is not None:
            fresh, X = _prove_candidate(augmented, raw, brl.with_lyapunov(lyapunov.exact), scale_gamma)
        else:
            polytope = augmented.polytope
            periods = np.linspace(polytope.h_min, polytope.h_max, fresh_periods(polytope))
            scale = jacobi_scale(augmented, raw, brl, scale_gamma)
            # X ⪯ BOUND·I first; if its X proves no better than P̂, once more with X ⪯ c·λ_max(𝒫)·I
            for bound in (BOUND, RETRY_BOUND * float(np.linalg.eigvalsh(brl.calP)[-1])):
                found = fresh_lyapunov(augmented, raw, brl, periods, scale, scale_gamma * (1 + FRESH_TRIGGER),
                                       solver, bound=bound)
                solver_seconds, method = solver_seconds + found.solver_seconds, found.method
                solvers += found.solvers
                proof, matrix = _prove_candidate(augmented, raw, found.coordinates, scale_gamma)
                if proof is not None and (fresh is None or proof.gamma < fresh.gamma):
                    fresh, X = proof, matrix
                if fresh is not None and fresh.gamma < synthesis.gamma:
                    break
                log.info("fresh Lyapunov matrix with X ⪯ %.3g I proves no better than the synthesis's", bound)
        if fresh is not None and fresh.gamma >= synthesis.gamma:
            X = None
    gamma = min(synthesis.gamma, fresh.gamma if fresh is not None else float("inf"))
    return ExactCertificate(float(gamma), synthesis, fresh, X, time.perf_counter() - start, solver_seconds,
                            method, solvers)


def _prove_candidate(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
                     candidate: CongruentBrl | None, gamma_scale: float
                     ) -> tuple[ExactProof | None, np.ndarray | None]:
    """The proof with a candidate Lyapunov matrix, and its 𝒫; (None, None) if it is not ≻ 0."""
    if candidate is None or not np.all(np.linalg.eigvalsh(candidate.calP) > 0):
        return None, None
    return prove_exact(augmented, raw, candidate, gamma_scale), candidate.calP
