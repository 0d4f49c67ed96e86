"""Diagonal balancing of a state-space triple by a power-of-2 similarity (LAPACK gebal)."""

import numpy as np
from scipy.linalg import matrix_balance


def diagonally_balanced(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(T⁻¹AT, T⁻¹B, CT)`` with T diagonal (powers of 2) balancing ``|[[A, B], [C, 0]]|`` (LAPACK gebal).

    A similarity: eigenvalues, controllability and H∞ norms are unchanged. The PBH tolerance is relative
    to the matrix norms, so states in very different units would otherwise make a controllable mode look
    uncontrollable (plants with mixed units); sb10dd needs it too (lpvgen.certificate.lti_bound).
    """
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    M = np.zeros((n + max(m, p),) * 2)
    M[:n, :n], M[:n, n:n + m], M[n:n + p, :n] = np.abs(A), np.abs(B), np.abs(C)
    _, (scale, _) = matrix_balance(M, permute=False, separate=True)
    d = scale[:n]
    return (A * d[None, :]) / d[:, None], B / d[:, None], C * d[None, :]


def two_norm_scaling(A: np.ndarray, B: np.ndarray, C: np.ndarray, max_steps: int = 100) -> np.ndarray:
    """The diagonal d of the similarity ``(D⁻¹AD, D⁻¹B, CD)`` that balances ``[[A, B], [C, 0]]`` exactly.

    LAPACK's gebal (:func:`diagonally_balanced`) stops when no power-of-2 step improves a row by 5 %, so
    its result depends on where it starts: the same plant in other state units gets other coordinates.
    Here ``log d`` minimises ``Σ_ij M_ij² d_j²/d_i²`` over the state entries (M = [[A, B], [C, 0]]
    without its diagonal; the inputs' and outputs' d fixed at 1), a strictly convex function whose
    minimum balances every state's row and column 2-norms, by Newton's method to rounding. A diagonal
    change of the state units x' = Sx moves the minimiser by −log S and leaves the balanced triple
    unchanged (to rounding). A state with no other entry in its row or its column cannot be balanced
    and keeps d = 1.

    Parameters
    ----------
    A, B, C : ndarray
        The state-space triple (n × n, n × m, p × n).
    max_steps : int
        Newton steps at most.

    Returns
    -------
    ndarray, shape (n,)
        The positive scaling d (not rounded to powers of 2).
    """
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    W = np.zeros((n + m + p,) * 2)  # states, then inputs (columns), then outputs (rows)
    W[:n, :n] = A ** 2
    W[:n, n:n + m] = B ** 2
    W[n + m:, :n] = C ** 2
    np.fill_diagonal(W, 0.0)
    free = np.flatnonzero((W[:n].sum(axis=1) > 0) & (W[:, :n].sum(axis=0) > 0))
    y = np.zeros(W.shape[0])

    def squared_entries(values: np.ndarray) -> np.ndarray:
        """The balanced entries, squared, at log d = ``values``."""
        return W * np.exp(2.0 * (values[None, :] - values[:, None]))

    def gradient_of(E: np.ndarray) -> np.ndarray:
        # Σ_i (E_ij − E_ji) from the antisymmetric E − Eᵀ: a block of states that is balanced within
        # itself contributes exact zeros, so the few entries that fix the block's scale are not lost in
        # the rounding of its large internal norms (flex09's last mode moved by 6e-7 between unit sets)
        return 2.0 * (E - E.T).sum(axis=0)[free]

    for _ in range(max_steps):
        E = squared_entries(y)
        slope = gradient_of(E)
        H = -4.0 * (E + E.T)
        np.fill_diagonal(H, 4.0 * (E.sum(axis=0) + E.sum(axis=1)))
        H = H[np.ix_(free, free)]
        step = -np.linalg.lstsq(H, slope, rcond=None)[0]
        here, length = float(E.sum()), 1.0  # the cost at y
        trial = y.copy()
        trial[free] += step
        E_trial = squared_entries(trial)
        if float(E_trial.sum()) > here and np.linalg.norm(gradient_of(E_trial)) >= np.linalg.norm(slope):
            # backtracking while the cost must fall; the full Newton step is also taken when it shrinks
            # the gradient, since near the minimum the cost's rounding hides its decrease (a run that
            # stopped there left d 2e-9 from the minimiser in some unit sets and not in others)
            while length > 1e-12:
                length *= 0.5
                trial = y.copy()
                trial[free] += length * step
                if float(squared_entries(trial).sum()) <= here:
                    break
        y = trial
        if np.max(np.abs(length * step), initial=0.0) < 1e-13:
            break
    return np.exp(y[:n])
