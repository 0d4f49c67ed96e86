"""Figures of merit of a closed-loop run: settling time, control increments, boundedness."""

import math

import numpy as np


def settling_time(t: np.ndarray, signal: np.ndarray, target: float, band: float = 0.05) -> float:
    """Time (s) after ``t[0]`` from which ``signal`` stays within the band around ``target``.

    The band is ``±band·|target − signal[0]|`` (5 % of the step by default); for a zero step it
    is ``±band·|target|``. Returns 0 if the signal is always inside, ``inf`` if the last sample
    is outside.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Times (s), starting at the step.
    signal : ndarray, shape (K,)
        The response.
    target : float
        Final value of the step.
    band : float
        Relative half-width of the band.

    """
    t = np.asarray(t, dtype=float)
    signal = np.asarray(signal, dtype=float)
    step = abs(target - signal[0])
    tolerance = band * (step if step > 0.0 else abs(target))
    outside = np.flatnonzero(np.abs(signal - target) > tolerance)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == len(t) - 1:
        return math.inf
    return float(t[last + 1] - t[0])


def max_control_increment(u: np.ndarray) -> float:
    """The largest ``|u_{k+1} − u_k|`` over consecutive samples and all inputs (input units)."""
    u = np.asarray(u, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    if u.shape[0] < 2:
        return 0.0
    return float(np.max(np.abs(np.diff(u, axis=0))))


def is_bounded(x: np.ndarray, limit: float) -> bool:
    """True if every state entry is finite and ``|x| <= limit`` (a bounded-state stability check)."""
    x = np.asarray(x, dtype=float)
    return bool(np.all(np.isfinite(x)) and np.max(np.abs(x), initial=0.0) <= limit)
