"""Sampling-period model of a continuous plant (paper §II.A, eqs. 2-12).

* :func:`zoh` is the exact zero-order-hold discretisation by the block matrix exponential (eq. 4);
  :func:`zoh_periods` the same at many periods in one batched exponential.
* :class:`TaylorModel` is the factorised Taylor model around ``h0`` (eqs. 6-11). It is affine in
  ``H = (δ, δ², ..., δ^N)`` and can be evaluated at any ``H``, not only on the curve ``H(δ)``.
* :func:`approximation_error` is the criterion J_N of eq. 12.
"""

from dataclasses import dataclass
from math import factorial

import numpy as np
from scipy.linalg import expm

from lpvgen.linear.norms import linf_norm_discrete


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation ``(A_d, B_d)`` at period ``h`` (eq. 4).

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Continuous state matrix (1/s).
    B : ndarray, shape (n, m)
        Continuous input matrix.
    h : float
        Sampling period (s), ``h >= 0``.

    Returns
    -------
    A_d, B_d : ndarray
        ``A_d = e^{Ah}`` and ``B_d = ∫_0^h e^{Aτ} dτ B``.

    """
    A_d, B_d = zoh_periods(A, B, np.array([h], dtype=float))
    return A_d[0], B_d[0]


def zoh_periods(A: np.ndarray, B: np.ndarray, periods: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisations at many periods: one batched matrix exponential.

    ``A`` and ``B`` are those of :func:`zoh`; ``periods`` (shape (k,), s, each ``>= 0``) replaces its
    ``h``. Returns ``A_d`` of shape (k, n, n) and ``B_d`` of shape (k, n, m), :func:`zoh` at each
    period (``scipy.linalg.expm`` of the stacked block matrices).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A
    block[:n, n:] = B
    exp_block = expm(np.asarray(periods, dtype=float)[:, None, None] * block[None])
    return exp_block[:, :n, :n], exp_block[:, :n, n:]


def taylor_parameters(h: float | np.ndarray, h0: float, order: int) -> np.ndarray:
    """The parameter vector ``H(h) = (δ, δ², ..., δ^N)`` with ``δ = h - h0`` (eqs. 5, 27).

    Parameters
    ----------
    h : float or ndarray
        Sampling period(s) (s).
    h0 : float
        Expansion point (s).
    order : int
        Taylor order N.

    Returns
    -------
    ndarray, shape (N,) or (len(h), N)

    """
    delta = np.asarray(h, dtype=float) - h0
    powers = np.arange(1, order + 1)
    return delta[..., None] ** powers


@dataclass(frozen=True)
class TaylorModel:
    """Factorised Taylor model of order N around ``h0`` (eqs. 6-11).

    ``A_d(H) = A_h0 + Σ_i H_i A_h0 A^i / i!`` and ``B_d(H) = B_h0 + Σ_i H_i A_h0 A^{i-1} B / i!``,
    which is eq. 11 with eqs. 9-10 written as an affine function of ``H``.

    Attributes
    ----------
    h0 : float
        Expansion point (s).
    order : int
        Taylor order N.
    A_h0, B_h0 : ndarray
        Exact ZOH matrices at ``h0`` (eq. 7).
    A_terms : ndarray, shape (N, n, n)
        ``A_h0 A^i / i!`` for i = 1..N.
    B_terms : ndarray, shape (N, n, m)
        ``A_h0 A^{i-1} B / i!`` for i = 1..N.

    """

    h0: float
    order: int
    A_h0: np.ndarray
    B_h0: np.ndarray
    A_terms: np.ndarray
    B_terms: np.ndarray

    @classmethod
    def build(cls, A: np.ndarray, B: np.ndarray, h0: float, order: int) -> "TaylorModel":
        """Build the Taylor model of ``(A, B)`` around ``h0`` with order ``order``.

        Parameters
        ----------
        A, B : ndarray
            Continuous plant matrices.
        h0 : float
            Expansion point (s), ``h0 > 0``.
        order : int
            Taylor order N >= 1.

        """
        if order < 1:
            raise ValueError(f"taylor order must be >= 1, got {order}")
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
        A_h0, B_h0 = zoh(A, B, h0)
        A_terms, B_terms = [], []
        A_power_prev = np.eye(A.shape[0])  # A^{i-1}
        for i in range(1, order + 1):
            A_terms.append(A_h0 @ (A_power_prev @ A) / factorial(i))
            B_terms.append(A_h0 @ (A_power_prev @ B) / factorial(i))
            A_power_prev = A_power_prev @ A
        return cls(h0=float(h0), order=order, A_h0=A_h0, B_h0=B_h0,
                   A_terms=np.array(A_terms), B_terms=np.array(B_terms))

    def at_parameters(self, H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate ``(A_d(H), B_d(H))`` at any parameter vector ``H`` of length N.

        Parameters
        ----------
        H : ndarray, shape (N,)
            A point of the parameter space, e.g. a polytope vertex ω_i.

        """
        H = np.asarray(H, dtype=float).reshape(self.order)
        A_d = self.A_h0 + np.tensordot(H, self.A_terms, axes=1)
        B_d = self.B_h0 + np.tensordot(H, self.B_terms, axes=1)
        return A_d, B_d

    def at_period(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate the model on the curve, at ``H = (δ, ..., δ^N)`` with ``δ = h - h0``."""
        return self.at_parameters(taylor_parameters(h, self.h0, self.order))


def taylor_remainder(A: np.ndarray, B: np.ndarray, model: TaylorModel,
                     h: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A_exact(h) − A_taylor(h), B_exact(h) − B_taylor(h))`` without cancellation.

    Both differences are ``A_h0`` times the tail ``Σ_{i>N}`` of the series (9)-(10). The tail is
    summed directly while ``‖Aδ‖ <= 1/2``; subtracting two O(1) matrices instead would bury an
    error of 1e-14 under rounding. Outside that range it falls back to the plain difference.
    """
    delta = h - model.h0
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    if np.linalg.norm(A, 1) * abs(delta) > 0.5:
        A_exact, B_exact = zoh(A, B, h)
        A_taylor, B_taylor = model.at_period(h)
        return A_exact - A_taylor, B_exact - B_taylor
    n = A.shape[0]
    A_tail = np.zeros((n, n))
    B_tail = np.zeros_like(B)
    # term_i = (Aδ)^{i-1} δ / i!, so that A-term = A·term_i and B-term = term_i·B.
    term = np.eye(n) * delta
    for i in range(1, model.order + 1):
        term = term @ (A * delta) / (i + 1)
    for i in range(model.order + 1, model.order + 60):
        A_step, B_step = A @ term, term @ B
        A_tail += A_step
        B_tail += B_step
        if np.abs(A_step).max() <= 1e-18 * max(np.abs(A_tail).max(), 1e-300) and \
                np.abs(B_step).max() <= 1e-18 * max(np.abs(B_tail).max(), 1e-300):
            break
        term = term @ (A * delta) / (i + 1)
    return model.A_h0 @ A_tail, model.A_h0 @ B_tail


def approximation_error(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                        h_min: float, h_max: float, order: int, h0: float | None = None,
                        num_periods: int = 41) -> tuple[np.ndarray, np.ndarray]:
    """The Taylor error ``‖G_exact(h) − G_taylor(h)‖∞`` on a grid of h (eq. 12).

    J_N is the maximum of the returned errors. The norm is the discrete L∞ norm on the unit
    circle, computed by slycot ``ab13dd``; it is finite for unstable plants too.

    The error system is realised in the coordinates ``(x_e, ξ = x_e − x_t)``:
    ``ξ⁺ = A_t ξ + (A_e − A_t) x_e + (B_e − B_t) u`` and ``e = C ξ``. The naive block-diagonal
    realisation ``[C, −C]`` is a difference of two nearly equal systems, and ab13dd under-reports
    its norm (by 45 % at N = 3 on the pendulum, measured against a frequency sweep). ξ is also
    scaled by the size of the gap, so the gain is O(1): unscaled, ab13dd still under-reported
    J_3 at 2.2 ms by 5 dB.

    Parameters
    ----------
    A, B, C, D : ndarray
        Continuous plant.
    h_min, h_max : float
        Period range (s).
    order : int
        Taylor order N.
    h0 : float, optional
        Expansion point, default ``h_min``.
    num_periods : int
        Grid size.

    Returns
    -------
    periods, errors : ndarray
        The grid (s) and the error at each grid point (absolute gain).

    """
    h0 = h_min if h0 is None else h0
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    C = np.asarray(C, dtype=float).reshape(-1, A.shape[0])
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.asarray(D, dtype=float)
    model = TaylorModel.build(A, B, h0, order)
    n = A.shape[0]
    periods = np.linspace(h_min, h_max, num_periods)
    errors = np.empty_like(periods)
    for k, h in enumerate(periods):
        A_exact, B_exact = zoh(A, B, h)
        A_gap, B_gap = taylor_remainder(A, B, model, h)
        if not (np.any(A_gap) or np.any(B_gap)):
            errors[k] = 0.0
            continue
        # Scale ξ by the size of the gap so the system ab13dd sees has O(1) gain (it is ~1e-12).
        scale = max(np.abs(A_gap).max(), np.abs(B_gap).max())
        A_err = np.block([[A_exact, np.zeros((n, n))], [A_gap / scale, A_exact - A_gap]])
        B_err = np.vstack([B_exact, B_gap / scale])
        C_err = np.hstack([np.zeros_like(C), C])
        errors[k] = scale * linf_norm_discrete(A_err, B_err, C_err, np.zeros_like(D), h)
    return periods, errors
