"""System norms through well-kept routines (slycot ``ab13dd``, called directly), guarded against bad scaling.

python-control's ``norm(sys, 'inf')`` returns inf as soon as a pole lies within 1e-5 of the unit
circle. The h-independent weights of lpvgen have poles at ``e^{-1.5e-5}`` and closer, so we call
slycot's ``ab13dd`` itself, with the arguments ``control.linfnorm`` would pass (identity E, scaling
``'S'``, D used only when non-zero). It computes the L∞ norm, which equals the H∞ norm for a
stable system and is finite for an unstable one without poles on the circle. Calling it directly
keeps python-control (and the matplotlib it imports, ~0.75 s) out of the design and emit paths.

**Guard against badly scaled data** (issue 18). ab13dd under-reports the norm of badly scaled
realisations: on lightly damped 6-state systems whose states are put in units 10^k, k in [-6, 6],
it returned up to 2.5e-5 below the norm of the same system in its original coordinates (48 of 200
random cases; ``tests/test_norms.py``), and on an sb10dd closed loop of the mixed-units library plant
units01 (cond A = 1e19, entries spread over 1e42) it disagreed with a frequency sweep by a factor
of 1.1-2, both wrong: in balanced coordinates ab13dd, a refined sweep and a Hamiltonian test agree to
1e-9 (docs/synthesis.md). So :func:`linf_norm_discrete`

1. applies the diagonal balancing of ``[[A, B], [C, 0]]`` first (LAPACK gebal, powers of 2: exact,
   the norm is unchanged in exact arithmetic), and
2. cross-checks ab13dd by evaluating the gain itself at ab13dd's peak frequency and at the angles
   of the poles (where lightly damped peaks are), and returns the largest: each evaluation is an
   achieved gain, so the result can only move up towards the true norm, never below it.
"""

import logging
import warnings

import numpy as np

log = logging.getLogger(__name__)

#: Relative excess of a sampled gain over ab13dd that is logged as an ab13dd under-estimate.
UNDERESTIMATE_TOLERANCE = 1e-7


def frequency_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                   angles: np.ndarray) -> np.ndarray:
    """Largest singular value of ``C(e^{jθ}I − A)⁻¹B + D`` at each angle θ (rad per sample).

    A pole on the unit circle at an angle gives ``inf`` there.
    """
    n = A.shape[0]
    gains = np.empty(len(angles))
    for k, theta in enumerate(angles):
        try:
            G = C @ np.linalg.solve(np.exp(1j * theta) * np.eye(n) - A, B) + D
        except np.linalg.LinAlgError:
            gains[k] = np.inf
            continue
        gains[k] = np.linalg.svd(G, compute_uv=False)[0] if G.size else 0.0
    return gains


def linf_norm_discrete(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, dt: float,
                       tol: float = 1e-10) -> float:
    """L∞ norm of the discrete system ``(A, B, C, D)`` on the unit circle.

    Parameters
    ----------
    A, B, C, D : ndarray
        Discrete state-space matrices.
    dt : float
        Sampling period (s); it does not change the norm, only the frequency of the peak.
    tol : float
        Relative tolerance of ``ab13dd``.

    Returns
    -------
    float
        The peak gain (absolute, not dB): ab13dd in balanced coordinates, raised to any larger gain
        found at its peak frequency or at the pole angles (see the module docstring).

    """
    from slycot import ab13dd

    from .augment import diagonally_balanced  # lazy: augment imports sampling, which imports this module

    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
    n, m, p = A.shape[0], D.shape[1], D.shape[0]
    if n == 0:
        return float(np.linalg.norm(D, 2)) if D.size else 0.0
    A, B, C = diagonally_balanced(A, B, C)
    jobd = "Z" if not np.any(D) else "D"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gain, peak = ab13dd("D", "I", "S", jobd, n, m, p, A, np.eye(n), B, C, D, tol)
    angles = np.concatenate([[0.0, np.pi, float(peak) * dt], np.abs(np.angle(np.linalg.eigvals(A)))])
    sampled = float(np.max(frequency_gain(A, B, C, D, angles[np.isfinite(angles)])))
    if sampled > gain * (1.0 + UNDERESTIMATE_TOLERANCE):
        log.info("ab13dd under-reported an L∞ norm: %.12g, a sampled gain is %.12g", gain, sampled)
    return float(max(gain, sampled))


def gain_db(gain: float | np.ndarray) -> float | np.ndarray:
    """Convert an absolute gain to dB (``20 log10``)."""
    return 20.0 * np.log10(gain)
