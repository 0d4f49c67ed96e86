"""System norms through well-kept routines (slycot ``ab13dd``, called directly), guarded against bad scaling.

python-control's ``norm(sys, 'inf')`` returns inf as soon as a pole lies within 1e-5 of the unit
circle. The h-independent weights of lpvgen have poles at ``e^{-1.5e-5}`` and closer, so we call
slycot's ``ab13dd`` itself, with the arguments ``control.linfnorm`` would pass (identity E, scaling
``'S'``, D used only when non-zero). It computes the L∞ norm, which equals the H∞ norm for a
stable system and is finite for an unstable one without poles on the circle. Calling it directly
keeps python-control (and the matplotlib it imports, ~0.75 s) out of the design and emit paths.

**Guard against badly scaled data**. ab13dd under-reports the norm of badly scaled
realisations: on lightly damped 6-state systems whose states are put in units 10^k, k in [-6, 6],
it returned up to 2.5e-5 below the norm of the same system in its original coordinates (48 of 200
random cases; ``tests/linear/test_norms.py``), and on an sb10dd closed loop of the mixed-units library plant
units01 (cond A = 1e19, entries spread over 1e42) it disagreed with a frequency sweep by a factor
of 1.1-2, both wrong: in balanced coordinates ab13dd, a refined sweep and a Hamiltonian test agree to
1e-9 (docs/synthesis.md). So :func:`linf_norm_discrete`

1. applies the diagonal balancing of ``[[A, B], [C, 0]]`` first (LAPACK gebal, powers of 2: exact,
   the norm is unchanged in exact arithmetic), and
2. cross-checks ab13dd by evaluating the gain itself at ab13dd's peak frequency and at the angles
   of the poles (where lightly damped peaks are), and returns the largest: each evaluation is an
   achieved gain, so the result can only move up towards the true norm, never below it.

**The largest norm of many systems** (the certificate's period grid):
:func:`largest_linf_norm` returns what a loop of :func:`linf_norm_discrete` would, but skips ab13dd
on a system when :func:`may_reach_level` proves its norm below the running maximum.
"""

import functools
import logging
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lpvgen.linear.balancing import diagonally_balanced

log = logging.getLogger(__name__)

#: Relative excess of a sampled gain over ab13dd that is logged as an ab13dd under-estimate.
UNDERESTIMATE_TOLERANCE = 1e-7


def frequency_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                   angles: np.ndarray) -> np.ndarray:
    """Largest singular value of ``C(e^{jθ}I − A)⁻¹B + D`` at each angle θ (rad per sample).

    One batched solve and one batched SVD for all angles (the same LAPACK calls per angle as a
    loop). A pole on the unit circle at an angle gives ``inf`` there.
    """
    angles = np.asarray(angles, dtype=float)
    n = A.shape[0]
    if not len(angles) or not D.size:
        return np.zeros(len(angles))
    shifted = np.empty((len(angles), n, n), dtype=complex)
    shifted[:] = -A
    diagonal = np.arange(n)
    shifted[:, diagonal, diagonal] += np.exp(1j * angles)[:, None]
    try:
        G = C @ np.linalg.solve(shifted, np.broadcast_to(B, (len(angles), *B.shape))) + D
    except np.linalg.LinAlgError:  # a pole exactly at one of the angles: angle by angle
        return _frequency_gain_each(A, B, C, D, angles)
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def _frequency_gain_each(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                         angles: np.ndarray) -> np.ndarray:
    """:func:`frequency_gain` one angle at a time, ``inf`` where ``e^{jθ}I − A`` is singular."""
    n = A.shape[0]
    gains = np.empty(len(angles))
    for k, theta in enumerate(angles):
        try:
            G = C @ np.linalg.solve(np.exp(1j * theta) * np.eye(n) - A, B) + D
        except np.linalg.LinAlgError:
            gains[k] = np.inf
            continue
        gains[k] = np.linalg.svd(G, compute_uv=False)[0]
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
    system = _BalancedSystem.of(A, B, C, D)
    return system.norm(dt, tol) if system is not None else _static_norm(D)


def largest_linf_norm(systems: Sequence[tuple[np.ndarray, ...]], periods: Sequence[float],
                      tol: float = 1e-10) -> tuple[float, int]:
    """The largest :func:`linf_norm_discrete` of stable systems, and the first index reaching it.

    The result is the same as ``max(linf_norm_discrete(*s, h) for s, h in zip(systems, periods))``
    (the same ab13dd calls at the maximising system), but ab13dd runs only where it can matter:

    1. a lower bound of every norm is sampled at the angles ``0``, ``π`` and those of the poles;
    2. the systems are visited from the largest bound down. ab13dd runs at the first one, which sets
       the running maximum ``M``; at the others it runs only if their bound reaches
       ``ℓ = M (1 − LEVEL_MARGIN)`` or if :func:`may_reach_level` cannot show that ``ℓ`` is above
       their norm (one eigenvalue problem of the symplectic pencil, ≈ 5 × cheaper than ab13dd at
       36 states).

    A system skipped in step 2 has its norm below ``ℓ < M``, so it cannot be the maximum; systems
    within ``LEVEL_MARGIN`` of ``M`` are computed in full, so ties resolve as in the loop. Once
    ``M`` is infinite (a pole on the circle, within rounding) every later system is computed in full.

    Parameters
    ----------
    systems : sequence of (A, B, C, D)
        Discrete systems, each with ``A`` stable (spectral radius < 1).
    periods : sequence of float
        The sampling period of each system (only for :func:`linf_norm_discrete`'s peak frequency).
    tol : float
        Relative tolerance of ``ab13dd``.

    Returns
    -------
    norm, index : float, int
        The largest norm and the first index of a system with that norm; ``(0.0, -1)`` when
        ``systems`` is empty.
    """
    balanced = [_BalancedSystem.of(*system) for system in systems]
    bounds = np.array([s.sampled_bound() if s is not None else _static_norm(system[3])
                       for s, system in zip(balanced, systems, strict=True)])
    norms: dict[int, float] = {}
    best = -np.inf
    for k in np.argsort(-bounds, kind="stable"):
        system, level = balanced[k], best * (1.0 - LEVEL_MARGIN)
        if system is None:
            norms[k] = float(bounds[k])
        elif not norms or not np.isfinite(level) or bounds[k] >= level or system.may_reach_level(level):
            norms[k] = system.norm(float(periods[k]), tol)
        else:
            continue
        best = max(best, norms[k])
    if not norms:
        return 0.0, -1
    return best, min(k for k, norm in norms.items() if norm == best)


def may_reach_level(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, level: float) -> bool:
    """False only if ``level`` is shown to exceed the L∞ norm of the stable system ``(A, B, C, D)``.

    ``level`` is a singular value of ``G(e^{jθ})`` exactly when ``e^{jθ}`` is an eigenvalue of the
    pencil ``L − zM`` of :meth:`_BalancedSystem.may_reach_level`. With no pencil eigenvalue within
    ``CIRCLE_TOLERANCE`` of the unit circle and the gain below ``level`` at one angle, the largest
    singular value (continuous on the circle) stays below ``level`` everywhere. Any doubt (a singular
    pencil, an eigenvalue near the circle, a sampled gain at or above the level) returns True.
    """
    system = _BalancedSystem.of(A, B, C, D)
    if system is None:
        return _static_norm(D) >= level
    return system.sampled_bound() >= level or system.may_reach_level(level)


#: The level of the pencil test is the running maximum lowered by this fraction, so that a system
#: whose norm reaches the maximum crosses it by a clear margin (well separated circle eigenvalues).
LEVEL_MARGIN = 1e-6
#: A pencil eigenvalue with ``| |z| − 1 | <`` this counts as on the unit circle. The computed ones of a
#: crossing are within ~1e-12 of it; a level within ~0.1 % above the norm, or poles within ~1e-5 of the
#: circle, can also come this close (tests/linear/test_norms.py), which only costs a full ab13dd.
CIRCLE_TOLERANCE = 1e-6


def _static_norm(D: np.ndarray) -> float:
    return float(np.linalg.norm(D, 2)) if D.size else 0.0


@dataclass(frozen=True)
class _BalancedSystem:
    """A discrete system in the coordinates of :func:`~lpvgen.linear.balancing.diagonally_balanced`."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    pole_angles: np.ndarray

    @classmethod
    def of(cls, A, B, C, D) -> "_BalancedSystem | None":
        """Balance ``(A, B, C, D)`` once; None for a system without states."""
        A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
        if A.shape[0] == 0:
            return None
        A, B, C = diagonally_balanced(A, B, C)
        # a complex pair has one angle |arg λ|: each distinct angle once (the gain at it is the same)
        return cls(A, B, C, D, np.unique(np.abs(np.angle(np.linalg.eigvals(A)))))

    @functools.cached_property
    def sampled(self) -> float:
        """The largest gain at ``0``, ``π`` and the pole angles (inf at a pole on the circle)."""
        angles = np.concatenate([[0.0, np.pi], self.pole_angles])
        return float(np.max(frequency_gain(self.A, self.B, self.C, self.D, angles)))

    def sampled_bound(self) -> float:
        """:attr:`sampled`: a lower bound of the norm."""
        return self.sampled

    def norm(self, dt: float, tol: float) -> float:
        """ab13dd, raised to any larger gain sampled at its peak and at the pole angles."""
        from slycot import ab13dd

        A, B, C, D = self.A, self.B, self.C, self.D
        n, m, p = A.shape[0], D.shape[1], D.shape[0]
        jobd = "Z" if not np.any(D) else "D"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gain, peak = ab13dd("D", "I", "S", jobd, n, m, p, A, np.eye(n), B, C, D, tol)
        at_peak = np.array([float(peak) * dt])
        sampled = max(self.sampled, *frequency_gain(A, B, C, D, at_peak[np.isfinite(at_peak)]))
        if sampled > gain * (1.0 + UNDERESTIMATE_TOLERANCE):
            log.info("ab13dd under-reported an L∞ norm: %.12g, a sampled gain is %.12g", gain, sampled)
        return float(max(gain, sampled))

    def may_reach_level(self, level: float) -> bool:
        """False if the symplectic pencil at γ = ``level`` has no eigenvalue on the unit circle.

        With ``z x = A x + B u``, ``γ v = C x + D u`` and the adjoint ``q = z (Aᵀ q + Cᵀ v)``,
        ``γ u = Bᵀ q + Dᵀ v``, a pair of singular vectors ``(u, v)`` of ``G(z)`` at the singular
        value γ, ``|z| = 1``, is a non-zero null vector of ``L − zM`` with::

            L = [[A, 0, B, 0], [0, I, 0, 0], [C, 0, D, −γI], [0, Bᵀ, −γI, Dᵀ]]
            M = [[I, 0, 0, 0], [0, Aᵀ, 0, Cᵀ], [0, 0, 0, 0], [0, 0, 0, 0]]
        """
        from scipy.linalg import eigvals

        if not np.isfinite(level):
            return True  # no conclusion at an infinite or NaN level
        A, B, C, D = self.A, self.B, self.C, self.D
        n, m, p = A.shape[0], B.shape[1], C.shape[0]
        size = 2 * n + m + p
        L = np.zeros((size, size))
        M = np.zeros((size, size))
        L[:n, :n], L[:n, 2 * n:2 * n + m] = A, B
        L[n:2 * n, n:2 * n] = np.eye(n)
        L[2 * n:2 * n + p, :n], L[2 * n:2 * n + p, 2 * n:2 * n + m] = C, D
        L[2 * n:2 * n + p, 2 * n + m:] = -level * np.eye(p)
        L[2 * n + p:, n:2 * n], L[2 * n + p:, 2 * n:2 * n + m] = B.T, -level * np.eye(m)
        L[2 * n + p:, 2 * n + m:] = D.T
        M[:n, :n] = np.eye(n)
        M[n:2 * n, n:2 * n], M[n:2 * n, 2 * n + m:] = A.T, C.T
        alpha, beta = eigvals(L, M, homogeneous_eigvals=True)
        scale = max(np.linalg.norm(L, 1), np.linalg.norm(M, 1), 1.0)
        if np.any((np.abs(alpha) <= 1e-13 * scale) & (np.abs(beta) <= 1e-13 * scale)):
            return True  # a singular pencil: no conclusion
        with np.errstate(divide="ignore", invalid="ignore"):
            radius = np.abs(alpha) / np.abs(beta)
        return bool(np.any(np.abs(radius - 1.0) < CIRCLE_TOLERANCE))


def gain_db(gain: float | np.ndarray) -> float | np.ndarray:
    """Convert an absolute gain to dB (``20 log10``)."""
    return 20.0 * np.log10(gain)
