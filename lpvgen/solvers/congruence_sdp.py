"""SDPs in one symmetric matrix X whose LMIs are sums of congruences, by CVXOPT with a structured KKT solver.

The problem (the exact certificate's fresh-Lyapunov SDP):

``min cᵀs`` over a symmetric ``X`` (n×n) and scalars ``s``, subject to, for every LMI j,
``C_j + Σ_a w_ja L_jaᵀ X L_ja + Σ_i s_i M_ji ⪯ 0`` and the linear bounds ``s_i <= u_i``.

An interior-point method on the normal equations suits it: its unknowns (n(n+1)/2 + a few) are
few next to the entries of its cones, and every LMI depends on every entry of X, so the data of a
general-purpose solver is dense (76 % at plant order 16, where Clarabel's KKT factor took 43
iterations of ~9e9 flops). CVXOPT's cone LP (:func:`cvxopt.solvers.conelp`) takes the operator
``G`` as a function and a user KKT solver. At the scaling point ``W`` (``W_j(u) = r_jᵀ u r_j``), the
normal-equations matrix is ``H = Gᵀ(WᵀW)⁻¹G``, whose X block is, with ``V_j = (r_j r_jᵀ)⁻¹`` and
``K_jab = L_ja V_j L_jbᵀ``, ``Σ_j Σ_ab w_ja w_jb K_jab ⊗ K_jab`` restricted to symmetric X: n⁴
operations per LMI term pair instead of the (n²/2)²·(cone order)² of forming H from columns of G.
``G`` and ``Gᵀ`` are evaluated as matrix products, never stored.

Nothing returned here is trusted by the certificate: :func:`lpvgen.certificate.exact_certificate.prove_exact`
proves the X on the continuum of h in numpy.
"""

import logging
import time
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class CongruenceLmi:
    """``C + Σ_a weights[a]·L_aᵀ X L_a + Σ_i s_i·scalars[i] ⪯ 0``.

    Attributes
    ----------
    constant : ndarray
        C, symmetric (d×d).
    factors : ndarray
        The L_a, shape (terms, n, d).
    weights : ndarray
        The w_a (any sign), shape (terms,).
    scalars : ndarray
        The coefficient matrix of each scalar variable, shape (number of scalars, d, d), symmetric.
    """

    constant: np.ndarray
    factors: np.ndarray
    weights: np.ndarray
    scalars: np.ndarray

    def apply(self, X: np.ndarray) -> np.ndarray:
        """``Σ_a w_a L_aᵀ X L_a`` (d×d)."""
        return np.tensordot(self.weights, np.swapaxes(self.factors, 1, 2) @ (X @ self.factors), axes=1)

    def adjoint(self, Y: np.ndarray) -> np.ndarray:
        """The adjoint map ``Y ↦ Σ_a w_a L_a Y L_aᵀ`` (n×n) under the trace inner product."""
        return np.tensordot(self.weights, self.factors @ Y @ np.swapaxes(self.factors, 1, 2), axes=1)


@dataclass(frozen=True, eq=False)
class CongruenceResult:
    """What CVXOPT returned.

    Attributes
    ----------
    status : str
        ``"optimal"``, ``"optimal_inaccurate"`` (CVXOPT's ``unknown`` with a primal point whose
        residual is below 1e-5), ``"unknown"`` (a larger residual, only with ``any_point``), or the reason
        there is no point (``"infeasible"``, ``"solver_error: …"``).
    X : ndarray or None
        The matrix variable.
    scalars : ndarray or None
        The scalar variables.
    iterations : int or None
        Interior-point iterations.
    solve_time : float
        Wall time of the solve (s): CVXOPT reports none of its own.
    """

    status: str
    X: np.ndarray | None
    scalars: np.ndarray | None
    iterations: int | None
    solve_time: float


#: CVXOPT tolerances: Clarabel's defaults (gap and feasibility 1e-8; CVXOPT's own are 1e-7, 1e-6, 1e-7).
OPTIONS = {"show_progress": False, "abstol": 1e-8, "reltol": 1e-8, "feastol": 1e-8, "maxiters": 100}


def block_coordinates(blocks: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the unknowns of a block-diagonal symmetric X.

    Each block's upper triangle, row by row (``np.triu_indices``), block after block.
    """
    rows, cols, start = [], [], 0
    for size in blocks:
        r, c = np.triu_indices(size)
        rows.append(r + start)
        cols.append(c + start)
        start += size
    return np.concatenate(rows), np.concatenate(cols)


#: Largest relative duality gap at which an ``unknown`` stop of CVXOPT still returns its point (with
#: ``any_point``): the library plant mimo02 stops so at γ 0.1145396 with a gap of 2e-6 and a primal
#: residual of 8e-4 (Clarabel: 0.1145405), and its pair verifies. A stall far from the optimum (a
#: large gap) gives no point.
UNKNOWN_GAP = 1e-3


class _Operator:
    """G, Gᵀ and the normal equations of the problem, on numpy arrays."""

    def __init__(self, lmis: list[CongruenceLmi], n: int, num_scalars: int, bounded: np.ndarray,
                 blocks: tuple[int, ...] | None = None) -> None:
        self.lmis, self.n, self.num_scalars = lmis, n, num_scalars
        self.bounded = bounded                     # indices of the scalars with an upper bound
        self.rows, self.cols = block_coordinates(blocks or (n,))
        self.num_x = len(self.rows)
        self.sizes = [lmi.constant.shape[0] for lmi in lmis]
        self.offsets = np.concatenate([[len(bounded)], len(bounded) + np.cumsum([d * d for d in self.sizes])])
        # ⟨E_k, Z⟩ for symmetric Z: Z_aa, or Z_ab + Z_ba = 2 Z_ab
        self.coordinate_weight = np.where(self.rows == self.cols, 1.0, 2.0)
        self._half = np.where(self.rows == self.cols, 0.5, 1.0)
        # the normal matrix's rows grouped by the column q of their coordinate (p, q): for each q, the
        # coordinates k and their rows p; and the flat indices r·n + s and s·n + r of every (r, s)
        self._by_column = [(k, self.rows[k]) for k in (np.flatnonzero(self.cols == q) for q in range(n))
                           if len(k)]
        self._direct = self.rows * n + self.cols
        self._swapped = self.cols * n + self.rows

    def matrix(self, x: np.ndarray) -> np.ndarray:
        X = np.zeros((self.n, self.n))
        X[self.rows, self.cols] = x[:self.num_x]
        X[self.cols, self.rows] = x[:self.num_x]
        return X

    def blocks(self, z: np.ndarray) -> list[np.ndarray]:
        """The symmetric matrices of the cone blocks of z (lower triangle read, as CVXOPT stores them)."""
        out = []
        for j, d in enumerate(self.sizes):
            Z = np.tril(z[self.offsets[j]:self.offsets[j + 1]].reshape(d, d, order="F"))
            out.append(Z + np.tril(Z, -1).T)
        return out

    def forward(self, x: np.ndarray) -> np.ndarray:
        """G x: the bounded scalars, then vec of each LMI's variable part."""
        X, s = self.matrix(x), x[self.num_x:]
        parts = [s[self.bounded]]
        for lmi in self.lmis:
            parts.append((lmi.apply(X) + np.tensordot(s, lmi.scalars, axes=1)).reshape(-1, order="F"))
        return np.concatenate(parts)

    def transpose(self, z: np.ndarray) -> np.ndarray:
        """Gᵀ z."""
        Y = np.zeros((self.n, self.n))
        s = np.zeros(self.num_scalars)
        s[self.bounded] += z[:len(self.bounded)]
        for lmi, Z in zip(self.lmis, self.blocks(z), strict=True):
            Y += lmi.adjoint(Z)
            s += np.einsum("kij,ij->k", lmi.scalars, Z)
        return np.concatenate([Y[self.rows, self.cols] * self.coordinate_weight, s])

    def normal_matrix(self, V: list[np.ndarray], linear: np.ndarray) -> np.ndarray:
        """``Gᵀ(WᵀW)⁻¹G``, ``(WᵀW)⁻¹ = V_j · V_j`` on the LMI blocks and ``diag(linear)`` on the bounds.

        The X block: ``vec F(X) = Σ_a w_a (L_aᵀ ⊗ L_aᵀ) vec X``, so the full-vec matrix is
        ``Σ_ab w_a w_b K_ab ⊗ K_ab`` with ``K_ab = L_a V L_bᵀ``: with ``S[q, s, p, r] = Σ_c w_c
        K_c[q, s] K_c[p, r]`` over the pairs c of every LMI, the four entries of each pair of
        coordinates ``E_k = e_p e_qᵀ + e_q e_pᵀ`` (``p <= q``) and ``E_l`` (``r <= s``) add to
        ``2(S[q, s, p, r] + S[p, s, q, r])`` (halved per diagonal E), and ``S[p, s, q, r] =
        S[q, r, p, s]``. So the rows of all k with the same q are one BLAS-3 product,
        ``Y_q[p, r, s] = Σ_c K_c[p, r]·w_c K_c[q, s]`` over the rows p of those k, read at
        ``(r, s)`` and ``(s, r)``: n products of (rows·n × pairs)(pairs × n), half the flops of
        forming all of S (n² × n²) and without gathering from it (order 68: 0.24 s a matrix,
        most of it the gathers from S's 171 MB).
        """
        m, n = self.num_x, self.n
        stacked, weights = [], []
        cross = np.zeros((m, self.num_scalars))
        H = np.empty((m + self.num_scalars,) * 2)
        H[m:, m:] = 0.0
        for lmi, Vj in zip(self.lmis, V, strict=True):
            LV = lmi.factors @ Vj                  # (terms, n, d)
            for a in range(len(lmi.weights)):
                for b in range(len(lmi.weights)):
                    stacked.append(LV[a] @ lmi.factors[b].T)
                    weights.append(lmi.weights[a] * lmi.weights[b])
            if lmi.scalars.shape[0]:
                VMV = Vj @ lmi.scalars @ Vj        # (scalars, d, d)
                for i, Y in enumerate(VMV):
                    cross[:, i] += lmi.adjoint(Y)[self.rows, self.cols] * self.coordinate_weight
                H[m:, m:] += np.einsum("kij,lji->kl", lmi.scalars, VMV)
        K = np.array(stacked)                      # (pairs, n, n)
        weighted = K * np.array(weights)[:, None, None]
        halves = 2.0 * self._half                  # 2·half_l; each row's half_k is applied below
        for k, p in self._by_column:
            q = self.cols[k[0]]
            Y = (K[:, p, :].reshape(len(K), -1).T @ weighted[:, q, :]).reshape(len(p), n * n)
            block = Y[:, self._direct]
            block += Y[:, self._swapped]
            H[k, :m] = block * self._half[k][:, None] * halves[None, :]
        H[:m, m:] = cross
        H[m:, :m] = cross.T
        H[m + self.bounded, m + self.bounded] += linear
        return H


def solve_congruence_sdp(lmis: list[CongruenceLmi], n: int, objective: np.ndarray,
                         upper: dict[int, float] | None = None,
                         blocks: tuple[int, ...] | None = None, any_point: bool = False) -> CongruenceResult:
    """Solve the SDP of the module docstring with CVXOPT's cone LP and the structured KKT solver.

    Parameters
    ----------
    lmis : list of CongruenceLmi
        The LMIs (each ``⪯ 0``); bounds on X are LMIs too (``L = I``).
    n : int
        Order of X.
    objective : ndarray
        c, one entry per scalar variable (X has no cost).
    upper : dict, optional
        ``{index of a scalar: its upper bound}``.
    blocks : tuple of int, optional
        X block-diagonal with blocks of these orders (summing to n): several symmetric matrix
        variables in one X, only the entries of the blocks unknown. Default: one block, X full.
    any_point : bool
        Return CVXOPT's last point also when it stopped with ``unknown`` and a larger residual but a
        relative duality gap <= :data:`UNKNOWN_GAP` (status ``"unknown"``), for a caller that checks
        every point itself (the synthesis: by eigenvalues).

    Returns
    -------
    CongruenceResult
    """
    from cvxopt import matrix, solvers

    upper = upper or {}
    bounded = np.array(sorted(upper), dtype=int)
    operator = _Operator(lmis, n, len(objective), bounded, blocks)
    m = operator.num_x
    c = matrix(np.concatenate([np.zeros(m), objective]))
    h = matrix(np.concatenate([[upper[i] for i in bounded]]
                              + [(-lmi.constant).reshape(-1, order="F") for lmi in lmis]))
    dims = {"l": len(bounded), "q": [], "s": operator.sizes}
    factorisations = [0]  # the iterations CVXOPT reached, if it raises

    def G(u, v, alpha=1.0, beta=0.0, trans="N"):
        given = np.array(u).ravel()
        product = operator.forward(given) if trans == "N" else operator.transpose(given)
        v[:] = matrix(alpha * product + (beta * np.array(v).ravel() if beta else 0.0))

    def kktsolver(W):
        factorisations[0] += 1
        rtis = [np.array(r) for r in W["rti"]]
        V = [rti @ rti.T for rti in rtis]
        di = np.array(W["di"]).ravel()
        H = operator.normal_matrix(V, di**2)
        try:
            factor = cho_factor(H, overwrite_a=True, check_finite=False)
        except LinAlgError as error:
            raise ArithmeticError("singular normal equations") from error

        def solve(x, y, z):
            bx, bz = np.array(x).ravel(), np.array(z).ravel()
            bz_blocks = operator.blocks(bz)
            scaled = np.concatenate([di**2 * bz[:len(bounded)]]
                                    + [(Vj @ B @ Vj).reshape(-1, order="F")
                                       for Vj, B in zip(V, bz_blocks, strict=True)])
            ux = cho_solve(factor, bx + operator.transpose(scaled), check_finite=False)
            residual = operator.forward(ux) - np.concatenate(
                [bz[:len(bounded)]] + [B.reshape(-1, order="F") for B in bz_blocks])
            # W uz = W⁻ᵀ(G ux − bz): diag(di) on the bounds, rtiᵀ(·)rti on the LMI blocks
            out = [di * residual[:len(bounded)]]
            for j, rti in enumerate(rtis):
                block = residual[operator.offsets[j]:operator.offsets[j + 1]].reshape(rti.shape, order="F")
                out.append((rti.T @ block @ rti).reshape(-1, order="F"))
            x[:] = matrix(ux)
            z[:] = matrix(np.concatenate(out))

        return solve

    start = time.perf_counter()
    try:
        found = solvers.conelp(c, G, h, dims, kktsolver=kktsolver, options=dict(OPTIONS))
    except (ArithmeticError, ValueError) as error:
        return CongruenceResult(f"solver_error: CVXOPT {error}", None, None, factorisations[0],
                                time.perf_counter() - start)
    seconds = time.perf_counter() - start
    status = found["status"]
    residual, gap = found["primal infeasibility"], found["relative gap"]
    stopped_with_point = status == "unknown" and found["x"] is not None
    if stopped_with_point and residual is not None and residual < 1e-5:
        status = "optimal_inaccurate"
    elif stopped_with_point and any_point and gap is not None and gap <= UNKNOWN_GAP:
        status = "unknown"  # the caller checks the point itself
    elif status != "optimal":
        status = {"primal infeasible": "infeasible", "dual infeasible": "unbounded"}.get(
            status, f"solver_error: CVXOPT {status}")
    log.debug("congruence SDP: %s in %d iterations, %.3f s (relative gap %s, primal residual %s)", status,
              found["iterations"], seconds, gap, residual)
    if status not in ("optimal", "optimal_inaccurate", "unknown"):
        return CongruenceResult(status, None, None, found["iterations"], seconds)
    x = np.array(found["x"]).ravel()
    return CongruenceResult(status, operator.matrix(x), x[m:], found["iterations"], seconds)
