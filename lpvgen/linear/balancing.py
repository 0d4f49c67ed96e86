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
