"""System norms through well-kept routines (slycot ``ab13dd`` via python-control).

python-control's ``norm(sys, 'inf')`` returns inf as soon as a pole lies within 1e-5 of the unit
circle. The h-independent weights of lpvgen have poles at ``e^{-1.5e-5}`` and closer, so we call
``control.linfnorm`` (slycot ``ab13dd``) directly. It computes the L∞ norm, which equals the
H∞ norm for a stable system and is finite for an unstable one without poles on the circle.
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
    import control  # imports matplotlib: only when a norm is computed, not on import of lpvgen

    system = control.StateSpace(A, B, C, D, dt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gain, _ = control.linfnorm(system, tol=tol)
    return float(gain)


def gain_db(gain: float | np.ndarray) -> float | np.ndarray:
    """Convert an absolute gain to dB (``20 log10``)."""
    return 20.0 * np.log10(gain)
