"""Proved peak bounds of the scheduled controller: its signals, and the fixed-point error (issue 17).

The controller ``x⁺ = A(α)x + B(α)y``, ``u = C(α)x + D(α)y``, ``A(α) = Σ α_i A_i``, is driven by any
input sequence with ``|y_j| <= y_max[j]`` and any α(h_k) in the simplex at every step (every period
sequence, arbitrary switching), from ``x(0) = 0``. The bounds are **upper** bounds of the suprema
over all those sequences, proved by a common invariant ellipsoid
(:mod:`lpvgen.fixedpoint.bounds_ellipsoid`): ``|x_j| <= √Q_jj``, and a row ``r x + s y`` of an
output or an increment is bounded by ``max_i (√(r_iQr_iᵀ) + Σ_k |s_ik| y_max_k)``: for fixed ``x,
y`` it is affine in α, so its supremum over the simplex is at a vertex. The state bound of each
coordinate is then tightened by its own ellipsoid (one small SDP per state).

The state coordinates are scaled by exact powers of two near the achieved LTI peaks
(:mod:`lpvgen.fixedpoint.bounds_lower`) before the SDP, so that its solution is of order one; the
ellipsoid is checked on the scaled data (exact, congruent to the original) and mapped back.

:func:`error_bound` bounds ``|u_fixed − u_exact|`` with the same machinery on the error system;
:func:`quantised_certificate` (in :mod:`lpvgen.fixedpoint.bounds_certificate`) re-runs the
exact-plant certificate on the quantised vertex matrices.
"""

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..controller import VertexMatrices
from ..errors import NotCertifiedError
from .bounds_ellipsoid import (
    OUTWARD,
    Ellipsoid,
    invariant_ellipsoid,
    power_of_two_scale,
    refine_per_coordinate,
    spectral_radius,
)
from .bounds_lower import achieved_peaks

log = logging.getLogger(__name__)

__all__ = ["ErrorBound", "SignalBounds", "signal_bounds"]

#: Longest periodic switching pattern of the achieved peaks that set the state scaling.
SCALING_PATTERN = 1


@dataclass(frozen=True)
class SignalBounds:
    """Proved upper bounds of the controller's signals over all inputs in range and period sequences.

    Attributes
    ----------
    state : ndarray
        ``sup_k |x_j(k)|`` per state.
    output : ndarray
        ``sup_k |u_j(k)|`` per output (before the actuator clamp).
    increment : ndarray
        ``sup_k |((A − I)x + By)_j|`` per state (the increment the C update adds).
    method : str
        How they were proved.
    achieved_state, achieved_output, achieved_increment : ndarray
        Peaks that admissible sequences reach (lower bounds; bound / achieved is the looseness).
    ellipsoid : Ellipsoid or None
        The checked invariant ellipsoid behind the output and increment bounds (None: no states).
    """

    state: np.ndarray
    output: np.ndarray
    increment: np.ndarray
    method: str
    achieved_state: np.ndarray
    achieved_output: np.ndarray
    achieved_increment: np.ndarray
    ellipsoid: Ellipsoid | None = None

    def looseness(self) -> dict:
        """Bound / achieved per signal kind (the largest ratio; 1 is tight)."""
        def ratio(bound, achieved):
            keep = achieved > 0
            return float(np.max(bound[keep] / achieved[keep])) if np.any(keep) else 1.0

        return {"state": ratio(self.state, self.achieved_state),
                "output": ratio(self.output, self.achieved_output),
                "increment": ratio(self.increment, self.achieved_increment)}


@dataclass(frozen=True)
class ErrorBound:
    """Proved bound of the fixed-point error over all inputs in range and period sequences.

    Attributes
    ----------
    output : ndarray
        ``sup_k |u_fixed,j(k) − u_exact,j(k)|`` per output.
    state : ndarray
        ``sup_k |x_fixed,j(k) − x_exact,j(k)|`` per state.
    method : str
        How they were proved.
    """

    output: np.ndarray
    state: np.ndarray
    method: str


def _check_inputs(vertices: Sequence[VertexMatrices], y_max: np.ndarray) -> np.ndarray:
    if not vertices:
        raise ValueError("signal bounds: no vertex matrices")
    y_max = np.asarray(y_max, dtype=float)
    m = vertices[0].B.shape[1]
    if y_max.shape != (m,) or not np.all(np.isfinite(y_max)) or np.any(y_max < 0):
        raise ValueError(f"signal bounds: y_max must be {m} finite values >= 0, got {y_max!r}")
    for i, v in enumerate(vertices):
        rho = spectral_radius(v.A)
        if rho >= 1.0:
            raise NotCertifiedError(
                f"signal bounds: the controller is not strictly stable at vertex {i} (spectral radius "
                f"{rho:.9g}): its state is unbounded for some inputs in range, so no fixed-point scaling "
                "can exclude overflow")
    return y_max


def _vertex_support(ellipsoid: Ellipsoid | None, rows: Sequence[np.ndarray], direct: Sequence[np.ndarray],
                    y_max: np.ndarray) -> np.ndarray:
    """``max_i (√(r_iQr_iᵀ) + Σ_k |s_ik| y_max_k)`` per row, for the vertex rows ``r_i`` and ``s_i``."""
    best = np.zeros(direct[0].shape[0])
    for r, s in zip(rows, direct, strict=True):
        value = np.abs(s) @ y_max * (1.0 + OUTWARD)
        if ellipsoid is not None:
            value = value + ellipsoid.support(r)
        best = np.maximum(best, value)
    return best


def box_ellipsoid(A_list: Sequence[np.ndarray], B_list: Sequence[np.ndarray], input_max: np.ndarray,
                  scale_hint: np.ndarray) -> tuple[Ellipsoid, np.ndarray]:
    """The checked invariant ellipsoid of ``x⁺ = A(α)x + B(α)y``, ``|y_j| <= input_max[j]``.

    The states are scaled by the exact powers of two near ``scale_hint`` (expected peaks) and the
    inputs normalised; the ellipsoid is found and checked there, then mapped back
    (``Q = SQ̂S``). Returns it and the per-state bounds, each tightened by its own ellipsoid.
    Raises :class:`NotCertifiedError` when no λ gives a checked ellipsoid.
    """
    scale = power_of_two_scale(scale_hint)
    A_hat = [A * (scale[None, :] / scale[:, None]) for A in A_list]
    B_hat = [B * input_max[None, :] / scale[:, None] for B in B_list]
    found, solve = invariant_ellipsoid(A_hat, B_hat)
    if found is None:
        raise NotCertifiedError("signal bounds: no common invariant ellipsoid of the controller under "
                                "switching was found (the SDP failed or did not check)")
    per_state = refine_per_coordinate(found, A_hat, B_hat, solve) * scale
    return found.scaled(scale), per_state


def signal_bounds(vertices: Sequence[VertexMatrices], y_max: np.ndarray) -> SignalBounds:
    """Upper bounds of ``|x_j|``, ``|u_j|`` and the increments for all inputs in range, any switching.

    Parameters
    ----------
    vertices : sequence of VertexMatrices
        The implemented controller's vertex matrices (the emitted realisation ``x⁺ = Ax + By``,
        ``u = Cx + Dy``), blended by any α in the simplex at every step.
    y_max : ndarray
        ``|y_j| <= y_max[j]`` for every controller input (references, then measurements).

    Returns
    -------
    SignalBounds
        Proved bounds of ``sup_k |x_j(k)|``, ``|u_j(k)|``, ``|((A − I)x + By)_j|`` with ``x(0) = 0``,
        and the peaks admissible sequences achieve.

    Raises
    ------
    NotCertifiedError
        A vertex is not strictly stable, or no checked invariant ellipsoid was found.
    """
    y_max = _check_inputs(vertices, y_max)
    n = vertices[0].A.shape[0]
    achieved = achieved_peaks(vertices, y_max, max_pattern=SCALING_PATTERN)
    if n == 0:
        output = _vertex_support(None, [v.C for v in vertices], [v.D for v in vertices], y_max)
        return SignalBounds(np.zeros(0), output, np.zeros(0),
                            "static gain: Σ|D_ij|·y_max_j at the worst vertex", np.zeros(0),
                            achieved.output, np.zeros(0))
    ellipsoid, state = box_ellipsoid([v.A for v in vertices], [v.B for v in vertices], y_max,
                                     achieved.state)
    output = _vertex_support(ellipsoid, [v.C for v in vertices], [v.D for v in vertices], y_max)
    increment = _vertex_support(ellipsoid, [v.A - np.eye(n) for v in vertices], [v.B for v in vertices],
                                y_max)
    method = (f"common invariant ellipsoid under arbitrary switching (S-procedure per input channel, τ = "
              f"{ellipsoid.slack:.6g}, checked margin {ellipsoid.margin:.2g}), per-state ellipsoids; "
              "outputs and increments at the worst vertex")
    bounds = SignalBounds(state, output, increment, method, achieved.state, achieved.output,
                          achieved.increment, ellipsoid)
    log.info("signal bounds: bound/achieved state %.3g, output %.3g, increment %.3g",
             *bounds.looseness().values())
    return bounds
