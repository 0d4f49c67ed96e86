"""The frozen-h loop in the frequency domain (paper §V.D, eqs. 43-44, Fig. 6).

The loop of the exact ZOH plant with the implemented controller ``design.controller.at(h)``:
``S_e = e/r``, ``S_u·K1 = u/r`` and ``M·S_y·G = (M x)/d_u``, and the −3 dB bandwidth of ``S_e``.
"""

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from lpvgen.analysis.closed_loop import require_tracking
from lpvgen.linear.norms import gain_db
from lpvgen.synthesis.sampling import zoh

#: Half-power level of the sensitivity bandwidth: ``|S_e| = 1/√2`` (−3 dB).
HALF_POWER = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True, eq=False)
class Sensitivities:
    """Frozen-h closed-loop responses on the unit circle (eqs. 43-44).

    Attributes
    ----------
    h : float
        Sampling period (s).
    frequencies : ndarray, shape (F,)
        ω (rad/s), up to the Nyquist frequency π/h.
    S_e : ndarray, shape (F,)
        Largest singular value of ``e/r`` (absolute; e = r − Mx).
    S_u_K1 : ndarray, shape (F,)
        Largest singular value of ``u/r`` (input unit per tracked unit).
    M_S_y_G : ndarray, shape (F,)
        Largest singular value of ``M x/d_u`` (tracked unit per input unit).
    error_template : ndarray, shape (F,)
        ``γ_certified/|W_e(e^{jωh})|``: the bound that γ puts on ``S_e`` and ``M·S_y·G``.
    control_template : float
        ``γ_certified·M_U``: the bound that γ puts on ``S_u·K1``.
    """

    h: float
    frequencies: np.ndarray
    S_e: np.ndarray
    S_u_K1: np.ndarray
    M_S_y_G: np.ndarray
    error_template: np.ndarray
    control_template: float


def frozen_loop(design, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The closed loop of the exact ZOH plant and ``design.controller.at(h)`` at period ``h``.

    Inputs ``[r; d_u]`` (d_u adds to the plant input), outputs ``[e; u; M x]``, states
    ``(x, x_K)``. The implemented controller is strictly proper (it ends with the input filter),
    so the loop has no algebraic part.

    Returns
    -------
    A, B, C, D : ndarray
        Discrete closed-loop matrices at period ``h``.
    """
    require_tracking(design, "the sensitivity functions")
    plant, M = design.spec.plant, design.spec.problem.tracked
    K = design.controller.at(h)
    if np.any(K.D):
        raise ValueError("the implemented controller must be strictly proper (D_K = 0)")
    A_d, B_d = zoh(plant.A, plant.B, h)
    n, m, k = plant.A.shape[0], plant.B.shape[1], M.shape[0]
    nK = K.A.shape[0]
    B_r, B_y = K.B[:, :k], K.B[:, k:]
    Z = np.zeros
    A = np.block([[A_d, B_d @ K.C], [B_y @ plant.C, K.A + B_y @ plant.D @ K.C]])
    B = np.block([[Z((n, k)), B_d], [B_r, B_y @ plant.D]])
    C = np.block([[-M, Z((k, nK))], [Z((m, n)), K.C], [M, Z((k, nK))]])
    D = np.block([[np.eye(k), Z((k, m))], [Z((m, k)), Z((m, m))], [Z((k, k)), Z((k, m))]])
    return A, B, C, D


def _loop_response(loop, h: float, frequencies: np.ndarray) -> np.ndarray:
    A, B, C, D = loop
    eye = np.eye(A.shape[0])
    return np.array([C @ np.linalg.solve(np.exp(1j * w * h) * eye - A, B) + D for w in frequencies])


def _sigma_max(blocks: np.ndarray) -> np.ndarray:
    return np.linalg.svd(blocks, compute_uv=False)[:, 0]


def sensitivities(design, h: float, frequencies: np.ndarray | None = None,
                  augmented=None) -> Sensitivities:
    """``S_e``, ``S_u·K1`` and ``M·S_y·G`` of the frozen loop at period ``h`` (s).

    Parameters
    ----------
    design : Design
        A tracking design.
    h : float
        Period (s) in [h_min, h_max].
    frequencies : ndarray, optional
        ω (rad/s); default 600 log-spaced points from 1e-3 rad/s to π/h.
    augmented : AugmentedPlant, optional
        The design's augmented plant (for the W_e template); built if not given.
    """
    from lpvgen.synthesis.augment import build_augmented_plant

    if frequencies is None:
        frequencies = np.logspace(-3, math.log10(math.pi / h), 600)
    frequencies = np.asarray(frequencies, dtype=float)
    k, m = design.spec.problem.tracked.shape[0], design.spec.plant.B.shape[1]
    G = _loop_response(frozen_loop(design, h), h, frequencies)
    augmented = augmented or build_augmented_plant(design.spec)
    W = augmented.output_weight
    W_e = np.array([W.frequency_response(np.exp(1j * w * h))[:k, :k] for w in frequencies])
    smallest_W_e = np.linalg.svd(W_e, compute_uv=False)[:, -1]
    gamma = design.gamma.certified
    return Sensitivities(h=float(h), frequencies=frequencies, S_e=_sigma_max(G[:, :k, :k]),
                         S_u_K1=_sigma_max(G[:, k:k + m, :k]), M_S_y_G=_sigma_max(G[:, k + m:, k:]),
                         error_template=gamma / smallest_W_e,
                         control_template=gamma * design.spec.problem.M_U)


def sensitivity_bandwidth(design, h: float) -> float:
    """The −3 dB bandwidth of ``S_e`` (rad/s): the first ω where ``|S_e|`` rises to 1/√2.

    Found on a 2000-point log grid from 1e-4 rad/s to π/h, then refined by ``brentq``. NaN if
    ``|S_e|`` starts above 1/√2 or never reaches it below the Nyquist frequency.
    """
    loop = frozen_loop(design, h)
    k = design.spec.problem.tracked.shape[0]

    def level(w: float) -> float:
        return float(_sigma_max(_loop_response(loop, h, np.array([w]))[:, :k, :k])[0]) - HALF_POWER

    grid = np.logspace(-4, math.log10(math.pi / h), 2000)
    values = _sigma_max(_loop_response(loop, h, grid)[:, :k, :k]) - HALF_POWER
    above = np.flatnonzero(values >= 0.0)
    if above.size == 0 or above[0] == 0:
        return float("nan")
    i = above[0]
    return float(brentq(level, grid[i - 1], grid[i], xtol=1e-12, rtol=1e-10))


def figure_periods(design) -> tuple[float, float, float]:
    """The frozen periods of Fig. 6 and of the frequency table: h_min, mid-range and h_max (s)."""
    p = design.polytope
    return p.h_min, 0.5 * (p.h_min + p.h_max), p.h_max


def frequency_table(design, augmented=None) -> list[dict]:
    """Per frozen h of Fig. 6: S_e bandwidth, |S_e| at 1e-3 rad/s, peaks of S_u·K1 and M·S_y·G (dB)."""
    rows = []
    for h in figure_periods(design):
        s = sensitivities(design, h, augmented=augmented)
        rows.append({"h_s": h, "bandwidth_rad_s": sensitivity_bandwidth(design, h),
                     "S_e_low_frequency_dB": float(gain_db(s.S_e[0])),
                     "S_e_peak_dB": float(gain_db(np.max(s.S_e))),
                     "S_u_K1_peak_dB": float(gain_db(np.max(s.S_u_K1))),
                     "M_S_y_G_peak_dB": float(gain_db(np.max(s.M_S_y_G)))})
    return rows
