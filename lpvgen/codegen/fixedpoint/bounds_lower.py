"""Achieved peaks: lower bounds of the worst-case peaks, to measure how loose the upper bounds are.

For a fixed (or periodically repeated) choice of vertices, ``x_j(N) = Σ_k g_k y_{N−1−k}`` with the
rows ``g_k = e_jᵀ A_{N−1}⋯A_{N−k} B_{N−1−k}``; the input ``y_t = y_max ⊙ sign(g_{N−1−t})`` is in
range and reaches ``Σ_k |g_k| y_max``: every partial sum is a peak that some admissible input
sequence *achieves*, so it is a lower bound of ``sup |x_j|``; for one vertex and a long horizon it
is the ℓ1 norm of the impulse response, the exact LTI peak. The same holds for ``u = Cx + Dy``
(the lag-0 row is ``D``). The sums are accumulated blockwise (``A^L`` times the previous block),
so a horizon of 10⁶ steps costs about a thousand small matrix products.
"""

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lpvgen.synthesis.controller import VertexMatrices


@dataclass(frozen=True)
class AchievedPeaks:
    """Peaks reached by admissible input and switching sequences (lower bounds of the suprema).

    Attributes
    ----------
    state, output, increment : ndarray
        Per state, per controller output, per state increment ``((A − I)x + By)_j``.
    pattern : tuple of tuple of int
        Per state, the vertex pattern (repeated periodically, most recent step first) that reached it.
    steps : int
        Longest horizon used.
    """

    state: np.ndarray
    output: np.ndarray
    increment: np.ndarray
    pattern: tuple[tuple[int, ...], ...]
    steps: int


#: Lags per block of the blockwise accumulation.
BLOCK = 4096
#: Stop when the last block adds less than this fraction of the sum (or at max_steps).
CONVERGED = 1e-10


def _pattern_peaks(vertices: Sequence[VertexMatrices], pattern: tuple[int, ...], y_max: np.ndarray,
                   max_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``Σ_k |g_k| y_max`` for states, outputs and increments under a periodic vertex pattern.

    ``pattern[0]`` is the vertex of the most recent step, ``pattern[1]`` the one before, ...; the
    output and increment use the matrices of ``pattern[0]`` at the final step.
    """
    p = len(pattern)
    A = [vertices[i].A for i in pattern]
    B = [vertices[i].B * y_max[None, :] for i in pattern]
    n = A[0].shape[0]
    last = vertices[pattern[0]]
    # rows of Φ(N, N−k) for k = 0..p·L − 1, one period block at a time: Φ_k = A_{0}⋯A_{k−1}
    lags = max(1, BLOCK // p) * p
    phis = [np.eye(n)]
    for k in range(1, lags):
        phis.append(phis[-1] @ A[(k - 1) % p])
    lift = phis[-1] @ A[(lags - 1) % p]          # Φ over one whole block of lags
    # columns: lag k, input l (the rows Φ_k B_k side by side)
    block = np.hstack([phis[k] @ B[k % p] for k in range(lags)])
    state = np.zeros(n)
    cx = np.zeros(last.C.shape[0])
    inc = np.zeros(n)
    A_inc = last.A - np.eye(n)
    steps = 0
    while steps < max_steps:
        add_state = np.abs(block).sum(axis=1)
        # u(N) = C x(N) + D y(N): lag k of x feeds lag k + 1 of u; the same for the increment
        cx += np.abs(last.C @ block).sum(axis=1)
        inc += np.abs(A_inc @ block).sum(axis=1)
        state += add_state
        steps += lags
        if np.all(add_state <= CONVERGED * state):
            break
        block = lift @ block
    output = cx + np.abs(last.D * y_max[None, :]).sum(axis=1)
    increment = inc + np.abs(last.B * y_max[None, :]).sum(axis=1)
    return state, output, increment, steps


def achieved_peaks(vertices: Sequence[VertexMatrices], y_max: np.ndarray, max_pattern: int = 2,
                   max_steps: int = 2_000_000) -> AchievedPeaks:
    """The largest peaks over every periodic vertex pattern of length <= ``max_pattern``.

    Parameters
    ----------
    vertices : sequence of VertexMatrices
        The controller's vertex matrices (each vertex is an admissible constant α).
    y_max : ndarray
        ``|y_j| <= y_max[j]``.
    max_pattern : int
        Longest periodic switching pattern tried (1: the LTI ℓ1 norm at each vertex).
    max_steps : int
        Horizon cap per pattern (the sums stop earlier once converged).

    Returns
    -------
    AchievedPeaks
        Lower bounds of ``sup_k |x_j(k)|``, ``|u_j(k)|`` and the increments, x(0) = 0.
    """
    y_max = np.asarray(y_max, dtype=float)
    n, nu = vertices[0].A.shape[0], vertices[0].C.shape[0]
    state, output, increment = np.zeros(n), np.zeros(nu), np.zeros(n)
    best: list[tuple[int, ...]] = [()] * n
    steps = 0
    r = len(vertices)
    for length in range(1, max_pattern + 1):
        for pattern in itertools.product(range(r), repeat=length):
            if length > 1 and len(set(pattern)) == 1:
                continue
            s, o, inc, used = _pattern_peaks(vertices, pattern, y_max, max_steps)
            steps = max(steps, used)
            for j in np.flatnonzero(s > state):
                best[j] = pattern
            state, output, increment = np.maximum(state, s), np.maximum(output, o), np.maximum(increment, inc)
    return AchievedPeaks(state, output, increment, tuple(best), steps)


def worst_input(vertices: Sequence[VertexMatrices], pattern: tuple[int, ...], y_max: np.ndarray, state: int,
                steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The vertex sequence and input sequence (forward in time) that reach the pattern's peak of ``state``.

    Used to check a peak by plain forward simulation: ``x_state(steps)`` then equals the sum of the
    first ``steps`` lags of :func:`achieved_peaks`.
    """
    p = len(pattern)
    n = vertices[0].A.shape[0]
    row = np.eye(n)[state]
    sequence = np.empty(steps, dtype=int)
    inputs = np.empty((steps, len(y_max)))
    for k in range(steps):                      # k = lag: time step steps − 1 − k
        i = pattern[k % p]
        t = steps - 1 - k
        sequence[t] = i
        inputs[t] = y_max * np.sign(row @ vertices[i].B)
        row = row @ vertices[i].A
    return sequence, inputs
