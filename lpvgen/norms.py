"""System norms through well-kept routines (slycot ``ab13dd``, called directly).

python-control's ``norm(sys, 'inf')`` returns inf as soon as a pole lies within 1e-5 of the unit
circle. The h-independent weights of lpvgen have poles at ``e^{-1.5e-5}`` and closer, so we call
slycot's ``ab13dd`` itself, with the arguments ``control.linfnorm`` would pass (identity E, scaling
``'S'``, D used only when non-zero). It computes the L∞ norm, which equals the H∞ norm for a
stable system and is finite for an unstable one without poles on the circle. Calling it directly
keeps python-control (and the matplotlib it imports, ~0.75 s) out of the design and emit paths.
"""

import warnings

import numpy as np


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
        The peak gain (absolute, not dB).

    """
    from slycot import ab13dd

    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
    n, m, p = A.shape[0], D.shape[1], D.shape[0]
    if n == 0:
        return float(np.linalg.norm(D, 2)) if D.size else 0.0
    jobd = "Z" if not np.any(D) else "D"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gain, _ = ab13dd("D", "I", "S", jobd, n, m, p, A, np.eye(n), B, C, D, tol)
    return float(gain)


def gain_db(gain: float | np.ndarray) -> float | np.ndarray:
    """Convert an absolute gain to dB (``20 log10``)."""
    return 20.0 * np.log10(gain)
