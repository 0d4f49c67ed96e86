"""Proved peak bounds of the scheduled controller: its signals, and the fixed-point error.

The controller ``x⁺ = A(α)x + B(α)y``, ``u = C(α)x + D(α)y``, ``A(α) = Σ α_i A_i``, is driven by any
input sequence with ``|y_j| <= y_max[j]`` and any α(h_k) in the simplex at every step (every period
sequence, arbitrary switching), from ``x(0) = 0``. The bounds are **upper** bounds of the suprema
over all those sequences, proved by a common invariant ellipsoid
(:mod:`lpvgen.codegen.fixedpoint.bounds_ellipsoid`): ``|x_j| <= √Q_jj``, and a row ``r x + s y`` of an
output or an increment is bounded by ``max_i (√(r_iQr_iᵀ) + Σ_k |s_ik| y_max_k)``: for fixed ``x,
y`` it is affine in α, so its supremum over the simplex is at a vertex. The state bound of each
coordinate is then tightened by its own ellipsoid (one small SDP per state).

The state coordinates are scaled by exact powers of two near the achieved LTI peaks
(:mod:`lpvgen.codegen.fixedpoint.bounds_lower`) before the SDP, so that its solution is of order one; the
ellipsoid is checked on the scaled data (exact, congruent to the original) and mapped back.

:func:`error_bound` bounds ``|u_fixed − u_exact|`` with the same machinery on the error system,
:func:`fixed_point_bounds` the fixed-point controller's own signals (exact bounds plus error);
:func:`~lpvgen.certificate.quantised_certificate.quantised_certificate` re-runs the exact-plant
certificate on the quantised vertex matrices.
"""

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lpvgen.codegen.fixedpoint.bounds_ellipsoid import (
    OUTWARD,
    Ellipsoid,
    check_ellipsoid,
    invariant_ellipsoid,
    power_of_two_scale,
    refine_per_coordinate,
    spectral_radius,
)
from lpvgen.codegen.fixedpoint.bounds_lower import achieved_peaks
from lpvgen.runtime.errors import NotCertifiedError
from lpvgen.synthesis.controller import VertexMatrices

log = logging.getLogger(__name__)

__all__ = ["ErrorBound", "SignalBounds", "error_bound", "fixed_point_bounds", "signal_bounds"]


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
    model_peak_output : ndarray or None
        What the bound's own model reaches: the error system with ``d`` free in its box, driven by
        the worst constant-vertex sequences, plus the output's rounding (a lower bound of what
        any method could prove from that model; ``output / model_peak_output`` is the method's
        looseness, the rest is the model's worst case against a real, non-adversarial rounding).
    """

    output: np.ndarray
    state: np.ndarray
    method: str
    model_peak_output: np.ndarray | None = None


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


def _sup_rows(ellipsoid: Ellipsoid | None, R: np.ndarray, S: np.ndarray, y_max: np.ndarray) -> np.ndarray:
    """``sup |(Rx + Sy)_j|`` over ``x ∈ ℰ``, ``|y| <= y_max``: ``√(r_jQr_jᵀ) + Σ_k |S_jk| y_max_k``."""
    value = np.abs(S) @ y_max * (1.0 + OUTWARD)
    return value + ellipsoid.support(R) if ellipsoid is not None else value


def _vertex_support(ellipsoid: Ellipsoid | None, rows: Sequence[np.ndarray], direct: Sequence[np.ndarray],
                    y_max: np.ndarray) -> np.ndarray:
    """``max_i sup |(R_i x + S_i y)_j|``: the sup over α of a row affine in α is at a vertex."""
    return np.max([_sup_rows(ellipsoid, R, S, y_max) for R, S in zip(rows, direct, strict=True)], axis=0)


def _spread_support(ellipsoid: Ellipsoid | None, rows: Sequence[np.ndarray], direct: Sequence[np.ndarray],
                    y_max: np.ndarray) -> np.ndarray:
    """``max_{i,k} sup |((R_i − R_k)x + (S_i − S_k)y)_j|`` (0 for one vertex)."""
    best = np.zeros(direct[0].shape[0])
    for i in range(len(rows)):
        for k in range(i + 1, len(rows)):
            best = np.maximum(best, _sup_rows(ellipsoid, rows[i] - rows[k], direct[i] - direct[k], y_max))
    return best


def box_ellipsoid(A_list: Sequence[np.ndarray], B_list: Sequence[np.ndarray], input_max: np.ndarray,
                  scale_hints: Sequence[np.ndarray], refine: bool = True) -> tuple[Ellipsoid, np.ndarray]:
    """The checked invariant ellipsoid of ``x⁺ = A(α)x + B(α)y``, ``|y_j| <= input_max[j]``.

    The states are scaled by the exact powers of two near a hint of their peaks and the inputs
    normalised; the ellipsoid is found and checked there, then mapped back (``Q = SQ̂S``). The
    hints are tried in turn, then a uniform scaling by the first hint's largest entry: each suits
    some systems (measured: the pendulum's controller solves only with its achieved peaks, its
    error system only uniformly, the motor's error system only with the shape of the controller's
    own bounds). Returns the ellipsoid and the per-state bounds, each tightened by its own
    ellipsoid when ``refine``. Raises :class:`NotCertifiedError` when no scaling gives a checked
    ellipsoid.
    """
    hints = [np.asarray(h, dtype=float) for h in scale_hints]
    scalings = [power_of_two_scale(h) for h in hints]
    scalings.append(power_of_two_scale(np.full(hints[0].shape, np.max(hints[0]))))
    for scale in scalings:
        A_hat = [A * (scale[None, :] / scale[:, None]) for A in A_list]
        B_hat = [B * input_max[None, :] / scale[:, None] for B in B_list]
        found, solve = invariant_ellipsoid(A_hat, B_hat)
        if found is not None:
            per_state = (refine_per_coordinate(found, A_hat, B_hat, solve) if refine else
                         found.support(np.eye(len(scale)))) * scale
            return found.scaled(scale), per_state
        log.debug("invariant ellipsoid: none found with the state scaling %s", scale)
    raise NotCertifiedError("signal bounds: no common invariant ellipsoid of the controller under "
                            "switching was found (the SDP failed or did not check)")


#: Longest periodic switching pattern of the achieved peaks that set the state scaling.
SCALING_PATTERN = 1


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
                                     [achieved.state])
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


def _perturbation(ellipsoid: Ellipsoid | None, exact: Sequence[np.ndarray],
                  exact_direct: Sequence[np.ndarray], quantised: Sequence[np.ndarray],
                  quantised_direct: Sequence[np.ndarray], y_max: np.ndarray, alpha_spread: float,
                  input_rounding: np.ndarray) -> np.ndarray:
    """Bound of ``|(R̃(α̃) − R(α))x + (S̃(α̃) − S(α))y + S̃(α̃)η|`` per row.

    Over ``x ∈ ℰ``, ``|y| <= y_max``, ``|η| <= input_rounding`` and the admissible α, α̃.

    ``R̃(α̃) − R(α) = Σα̃_i(R̃_i − R_i) + Σ(α̃_i − α_i)R_i``. The first sum is a convex combination
    (α̃ >= 0, Σα̃ = 1): at most the worst vertex. In the second, ``δ = α̃ − α`` sums to zero, so its
    positive and negative parts both sum to ``Σ|δ|/2`` and ``Σδ_iv_i <= Σ|δ|/2·(max v − min v)``;
    ``alpha_spread`` is that ``Σ|δ|/2``.
    """
    deltas = [q - e for q, e in zip(quantised, exact, strict=True)]
    delta_direct = [q - e for q, e in zip(quantised_direct, exact_direct, strict=True)]
    coefficient = _vertex_support(ellipsoid, deltas, delta_direct, y_max)
    blend = alpha_spread * _spread_support(ellipsoid, exact, exact_direct, y_max)
    rounding = np.max([np.abs(S) @ input_rounding for S in quantised_direct], axis=0) * (1.0 + OUTWARD)
    return coefficient + blend + rounding


def error_bound(vertices: Sequence[VertexMatrices], quantised_vertices: Sequence[VertexMatrices],
                y_max: np.ndarray, state_rounding: np.ndarray, output_rounding: np.ndarray,
                alpha_error: float, input_rounding: np.ndarray | None = None,
                signals: SignalBounds | None = None, saturation_gain: np.ndarray | None = None,
                clamp_rounding: np.ndarray | None = None) -> ErrorBound:
    """Bound ``sup_k |u_fixed(k) − u_exact(k)|`` over all inputs in range and all period sequences.

    The exact controller runs ``vertices`` blended by α; the fixed-point one runs
    ``quantised_vertices`` (the float64 values of its integer tables) blended by α̃, with
    ``α̃_i >= 0``, ``Σα̃_i = 1``, ``|α̃_i − α_i| <= alpha_error``, reads ``y + η`` with
    ``|η_j| <= input_rounding[j]`` and adds per update an error ``|r_j| <= state_rounding[j]`` to
    state j and ``|s_j| <= output_rounding[j]`` to ``u_j``. The error ``e = x_fixed − x_exact``
    obeys ``e⁺ = Ã(α̃)e + d``, ``d = (Ã(α̃) − A(α))x + (B̃(α̃) − B(α))y + B̃(α̃)η + r``, where
    ``x ∈ ℰ`` (the exact controller's invariant ellipsoid, :func:`signal_bounds`) bounds every
    ``|d_j|`` (:func:`_perturbation`). ``e`` is then bounded twice, and the smaller bound is kept
    per signal: in the norm of ℰ, which every ``Ã_i`` contracts by ``√(1 − τ_e)``
    (:func:`contraction_rate`, checked), and by the invariant ellipsoid of ``(Ã_i, I)`` with the input
    box ``|d|`` when its SDP solves. Then
    ``u_fixed − u_exact = C̃(α̃)e + (C̃(α̃) − C(α))x + (D̃(α̃) − D(α))y + D̃(α̃)η + s`` row by row.
    The actuator clamp is 1-Lipschitz, so the bound holds after it too.

    Parameters
    ----------
    vertices, quantised_vertices : sequence of VertexMatrices
        The exact and the quantised vertex matrices (same shapes, same order).
    y_max : ndarray
        ``|y_j| <= y_max[j]``.
    state_rounding, output_rounding : ndarray
        Per-update rounding bounds (per state, per output).
    alpha_error : float
        ``max_i |α̃_i − α_i|``.
    input_rounding : ndarray, optional
        ``|y_fixed,j − y_j|`` bound per input (default 0).
    signals : SignalBounds, optional
        :func:`signal_bounds` of ``vertices`` with ``y_max``, if already computed.
    saturation_gain : ndarray, shape (n, nu), optional
        With the static anti-windup: Ẽ, the quantised gain of the clamped outputs. The last nu
        inputs of the vertices are then sat(u) (``vertices`` are ``(A_i − EC, [B_i E], C, [D_i 0])``,
        :func:`lpvgen.codegen.fixedpoint.plan.anti_windup_vertices`) and the fixed-point controller
        feeds back its own clamped output; see :func:`saturation_error_system`.
    clamp_rounding : ndarray, shape (nu,), optional
        With ``saturation_gain``: how far inside the actuator limits the clamp words lie.

    Returns
    -------
    ErrorBound

    Raises
    ------
    NotCertifiedError
        A quantised vertex is not strictly stable, or no checked ellipsoid bounds the error.
    """
    y_max = _check_inputs(vertices, y_max)
    if len(quantised_vertices) != len(vertices):
        raise ValueError(f"error bound: {len(quantised_vertices)} quantised vertices for {len(vertices)}")
    n, nu, m = vertices[0].A.shape[0], vertices[0].C.shape[0], vertices[0].B.shape[1]
    state_rounding = np.broadcast_to(np.asarray(state_rounding, dtype=float), (n,))
    output_rounding = np.broadcast_to(np.asarray(output_rounding, dtype=float), (nu,))
    input_rounding = np.zeros(m) if input_rounding is None else np.broadcast_to(
        np.asarray(input_rounding, dtype=float), (m,))
    if not (0.0 <= alpha_error <= 1.0):
        raise ValueError(f"error bound: alpha_error must be in [0, 1], got {alpha_error!r}")
    alpha_spread = min(len(vertices) * alpha_error, 2.0) / 2.0
    if signals is None:
        signals = signal_bounds(vertices, y_max)
    elif n and (signals.ellipsoid is None or not np.isfinite(check_ellipsoid(
            signals.ellipsoid.shape, signals.ellipsoid.slack, signals.ellipsoid.multipliers,
            [v.A - np.eye(n) for v in vertices], [v.B * y_max[None, :] for v in vertices]))):
        raise ValueError("error bound: `signals` is not invariant for these vertices and y_max (pass the "
                         "signal_bounds of the same exact controller and ranges)")
    exact_x = signals.ellipsoid
    state_input = _perturbation(exact_x, [v.A for v in vertices], [v.B for v in vertices],
                                [q.A for q in quantised_vertices], [q.B for q in quantised_vertices], y_max,
                                alpha_spread, input_rounding) + state_rounding
    output_direct = _perturbation(exact_x, [v.C for v in vertices], [v.D for v in vertices],
                                  [q.C for q in quantised_vertices], [q.D for q in quantised_vertices], y_max,
                                  alpha_spread, input_rounding) + output_rounding
    if n == 0:
        return ErrorBound(output_direct, np.zeros(0), "static gain: coefficient and rounding errors")
    _check_inputs(quantised_vertices, y_max)
    if not np.any(state_input):
        # d = 0 at every step and e(0) = 0: the states agree exactly
        return ErrorBound(output_direct, np.zeros(n), "no state error (d = 0): coefficient and rounding "
                          "errors of the output only", output_rounding.copy())
    quantised_A = [q.A for q in quantised_vertices]
    quantised_C = [q.C for q in quantised_vertices]
    if saturation_gain is not None:
        quantised_A, quantised_C, state_input = saturation_error_system(
            quantised_vertices, saturation_gain, state_input, output_direct, clamp_rounding)
        rho = max(spectral_radius(A) for A in quantised_A)
        if not rho < 1.0:
            raise NotCertifiedError(
                f"error bound: the fixed-point anti-windup controller, with its outputs clamped or not, is "
                f"not strictly stable (spectral radius {rho:.9g} at a corner of the clamp's slope): its "
                "error is unbounded for some inputs in range; design E with problem.anti_windup_decay "
                "(docs/antiwindup.md)")
    error_system = [VertexMatrices(A, np.eye(n), C, np.zeros((nu, n)))
                    for A, C in zip(quantised_A, quantised_C, strict=True)]
    model_peaks = achieved_peaks(error_system, state_input, max_pattern=SCALING_PATTERN)
    # two valid bounds of e, each may fail: the per-state minimum of those that hold is kept
    candidates = []
    rate = contraction_rate(exact_x, quantised_A)
    if rate is not None:
        # s = ‖e‖ in ℰ's norm: s⁺ <= √(1 − τ_e)s + ‖d‖, ‖d‖ <= Σ_j |d_j|·‖e_j‖
        unit_norms = np.sqrt(np.maximum(np.diag(_inverse(exact_x.shape)), 0.0))
        drive = float(state_input @ unit_norms) * (1.0 + OUTWARD)
        peak = drive / (1.0 - np.sqrt(1.0 - rate)) * (1.0 + OUTWARD)
        candidates.append((np.sqrt(np.diag(exact_x.shape)) * peak * (1.0 + OUTWARD),
                           np.max([exact_x.support(C) for C in quantised_C], axis=0) * peak,
                           f"‖Ã_i‖ <= √(1 − {rate:.6g}) in the norm of ℰ (checked), "
                           "‖e‖ <= ‖d‖_max/(1 − √(1 − τ_e))"))
    try:
        # the controller's own bound shape, at the level of the error's peaks
        shape = signals.state * (np.max(model_peaks.state) / np.max(signals.state))
        error_ellipsoid, state_sdp = box_ellipsoid(quantised_A, [np.eye(n)] * len(quantised_A), state_input,
                                                   [model_peaks.state, shape], refine=False)
        error_output = np.max([error_ellipsoid.support(C) for C in quantised_C], axis=0)
        candidates.append((state_sdp, error_output,
                           f"invariant ellipsoid of the error system (τ = {error_ellipsoid.slack:.6g}, "
                           f"margin {error_ellipsoid.margin:.2g})"))
    except NotCertifiedError as error:
        log.info("error bound: %s", error)
    if saturation_gain is not None:
        found = _metric_error_ellipsoid(quantised_A, quantised_C, state_input, model_peaks.state)
        if found is not None:
            candidates.append(found)
    if not candidates:
        raise NotCertifiedError(
            "error bound: the quantised controller does not contract the exact controller's invariant "
            "ellipsoid at every vertex and no invariant ellipsoid of its error system was found (its "
            "coefficients are too coarse for the slow modes); use more fractional bits")
    state = np.min([c[0] for c in candidates], axis=0)
    output = np.min([c[1] for c in candidates], axis=0) + output_direct
    model = model_peaks.output + output_rounding
    method = ("error system e⁺ = Ã(α̃)e + d, |d| bounded on the exact controller's invariant ellipsoid ℰ; "
              "per signal the smaller of: " + "; ".join(c[2] for c in candidates))
    return ErrorBound(output, state, method, model)


def saturation_error_system(quantised_vertices: Sequence[VertexMatrices], gain: np.ndarray,
                            state_input: np.ndarray, output_input: np.ndarray,
                            clamp_rounding: np.ndarray | None) -> tuple[list, list, np.ndarray]:
    """The error recursion of the anti-windup controller: its vertex matrices and the box of its drive.

    Exact: ``x⁺ = A'(α)x + B(α)y + Eσ``, ``σ = sat(u)``, ``u = C(α)x``; fixed point:
    ``x̃⁺ = Ã'(α̃)x̃ + B̃(α̃)ỹ + Ẽσ̃ + r``, ``σ̃ = sat̃(ũ)`` (the clamp to the words, which lie within
    ``clamp_rounding`` inside the limits), ``ũ = C̃(α̃)x̃ + … + s``. With ``e = x̃ − x``:

        e⁺ = Ã'(α̃)e + d + Ẽ(σ̃ − σ),

    d the drive of the linear case with σ as one more input in the limits (bounded by
    ``state_input``). Each sat_j is monotone and 1-Lipschitz, so ``sat_j(a) − sat_j(b) = θ_j(a − b)``
    with θ_j ∈ [0, 1], and ``σ̃ − σ = Θ(ũ − u) + ρ``, Θ = diag(θ), |ρ| ≤ clamp_rounding;
    ``ũ − u = C̃(α̃)e + d_u`` with |d_u| ≤ ``output_input`` (the output's coefficient, blend and
    rounding errors). Hence

        e⁺ = (Ã'(α̃) + ẼΘC̃(α̃))e + d + ẼΘd_u + Ẽρ,
        |d + ẼΘd_u + Ẽρ| ≤ state_input + |Ẽ|(output_input + ρ_max).

    Ẽ is one matrix at every vertex (it is checked), so for fixed Θ the matrix is affine in α̃ and for
    fixed α̃ affine in Θ: it is a convex combination of ``Ã'_i + ẼΘ_cC̃_i`` over the vertices i and the
    corners Θ_c ∈ {0, 1}^nu (weights α̃_i·w_c(Θ) with w the multilinear interpolation weights of Θ).
    Θ may change at every step, so the error system is a switched polytopic system with
    ``r·2^nu`` vertices: the corner Θ = 0 is the saturated controller Ã' = Ã − ẼC̃, the corner Θ = I
    the unclamped linear controller Ã.

    Returns the vertex matrices, their output maps C̃ (one per matrix) and the drive's box.
    """
    gain = np.asarray(gain, dtype=float)
    n, nu = gain.shape
    for q in quantised_vertices:
        if not np.array_equal(q.B[:, -nu:], gain):
            raise ValueError("error bound: the anti-windup gain differs between the quantised vertices")
    rounding = np.zeros(nu) if clamp_rounding is None else np.asarray(clamp_rounding, dtype=float)
    drive = state_input + np.abs(gain) @ (output_input + rounding) * (1.0 + OUTWARD)
    matrices, outputs = [], []
    for corner in range(1 << nu):
        theta = np.diag([float(corner >> j & 1) for j in range(nu)])
        for q in quantised_vertices:
            matrices.append(q.A + gain @ theta @ q.C)
            outputs.append(q.C)
    return matrices, outputs, drive


def _metric_error_ellipsoid(matrices: list, outputs: list, drive: np.ndarray, peaks: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray, str] | None:
    """The invariant ellipsoid of the error system in the coordinates of a common metric of its matrices.

    The switched system of :func:`saturation_error_system` mixes the slow unclamped controller and the
    fast clamped one; its ellipsoid SDP in the diagonal scalings of :func:`box_ellipsoid` does not solve
    on the pendulum. A common metric P = LLᵀ of the matrices (an SDP, numpy-checked:
    :func:`lpvgen.synthesis.antiwindup_contraction.common_metric`) gives coordinates ζ = Lᵀe in which
    they are non-expanding; the ellipsoid is found and checked there (``ζ⁺ = LᵀML⁻ᵀζ + Lᵀd``, the
    same box on d); a row r of e is bounded by the support of ``rL⁻ᵀ`` in ζ. Returns a candidate of
    :func:`error_bound` or None.
    """
    from lpvgen.synthesis.antiwindup_contraction import common_metric

    P = common_metric(matrices)
    if P is None:
        return None
    L = np.linalg.cholesky(P)
    T, T_inv = L.T, np.linalg.inv(L.T)
    n = P.shape[0]
    transformed = [T @ M @ T_inv for M in matrices]
    try:
        found, _ = box_ellipsoid(transformed, [T] * len(matrices), drive, [np.full(n, float(np.max(peaks)))],
                                 refine=False)
    except NotCertifiedError as error:
        log.info("error bound in the metric's coordinates: %s", error)
        return _metric_norm_bound(transformed, T, T_inv, outputs, drive)
    # |r e| = |r L⁻ᵀ ζ|: supports of the rows mapped into ζ (their rounding is within OUTWARD)
    state = found.support(T_inv) * (1.0 + OUTWARD)
    output = np.max([found.support(C @ T_inv) for C in outputs], axis=0) * (1.0 + OUTWARD)
    return state, output, (f"invariant ellipsoid of the error system in the coordinates of its common metric "
                           f"(τ = {found.slack:.6g}, margin {found.margin:.2g})")


#: Added to the spectral norms of the error system in the metric's coordinates: the rounding of
#: ``LᵀML⁻ᵀ`` and of the singular values (cond(L) ≤ 1e3 as ``I ⪯ P ⪯ 1e6·I``, entries ≤ 1e-13 off).
NORM_ROUNDING = 1e-10


def _metric_norm_bound(transformed: list, T: np.ndarray, T_inv: np.ndarray, outputs: list, drive: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, str] | None:
    """The norm bound of the error in ζ = Lᵀe, where every matrix is a contraction: ``‖M̂‖₂ ≤ ρ < 1``.

    ``‖ζ⁺‖ ≤ ρ‖ζ‖ + ‖Lᵀd‖`` and ``‖Lᵀd‖ ≤ Σ_j |d_j|·‖Lᵀ_{:,j}‖``, so ``‖ζ‖ ≤ ‖Lᵀd‖_max/(1 − ρ)`` from
    ζ(0) = 0; a row r of e is then bounded by ``‖rL⁻ᵀ‖·‖ζ‖``. ρ is the largest singular value plus
    :data:`NORM_ROUNDING`. None if ρ ≥ 1.
    """
    rho = max(float(np.linalg.norm(M, 2)) for M in transformed) + NORM_ROUNDING
    if not rho < 1.0:
        return None
    push = float(drive @ np.linalg.norm(T, axis=0)) * (1.0 + OUTWARD)
    peak = push / (1.0 - rho) * (1.0 + OUTWARD)
    state = np.linalg.norm(T_inv, axis=1) * peak * (1.0 + OUTWARD)
    output = np.max([np.linalg.norm(C @ T_inv, axis=1) for C in outputs], axis=0) * peak * (1.0 + OUTWARD)
    return state, output, (f"norm bound in the coordinates of the error system's common metric (every "
                           f"corner contracts it by {rho:.9g})")


def _inverse(Q: np.ndarray) -> np.ndarray:
    """``Q⁻¹`` of a positive definite matrix, through its Jacobi-scaled Cholesky factor."""
    d = 1.0 / np.sqrt(np.diag(Q))
    L = np.linalg.cholesky(Q * d[:, None] * d[None, :])
    inv = np.linalg.inv(L)
    return (inv.T @ inv) * d[:, None] * d[None, :]


def contraction_rate(ellipsoid: Ellipsoid, A_list: Sequence[np.ndarray], steps: int = 40) -> float | None:
    """The largest checked τ_e with ``‖A_i x‖² <= (1 − τ_e)‖x‖²`` in the norm of ℰ, every vertex (None: none).

    The condition is the autonomous part of the ellipsoid's LMI in δ form,
    ``[[FQ + QFᵀ + τ_eQ, QFᵀ], [FQ, −Q]] ⪯ 0`` with ``F = A − I``, checked like the ellipsoid itself
    (:func:`~lpvgen.codegen.fixedpoint.bounds_ellipsoid.check_ellipsoid`); bisection on ``log τ_e`` from the
    ellipsoid's τ (which holds for the matrices the ellipsoid was proved for): upwards if it holds,
    downwards (to 1e-6 of it) if not.
    """
    n = ellipsoid.shape.shape[0]
    F_list = [A - np.eye(n) for A in A_list]
    none = [np.zeros((n, 0))] * len(F_list)

    def holds(tau: float) -> bool:
        return np.isfinite(check_ellipsoid(ellipsoid.shape, tau, np.zeros(0), F_list, none))

    if holds(ellipsoid.slack):
        lo, hi = ellipsoid.slack, 1.0
    else:
        lo, hi = ellipsoid.slack * 1e-6, ellipsoid.slack
        if not holds(lo):
            return None
    for _ in range(steps):
        mid = float(np.sqrt(lo * hi))
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return float(lo)


def fixed_point_bounds(quantised_vertices: Sequence[VertexMatrices], y_max: np.ndarray, signals: SignalBounds,
                       error: ErrorBound, input_rounding: np.ndarray | None = None) -> SignalBounds:
    """Bounds of the fixed-point controller's own signals: what its formats must hold.

    ``x_fixed = x + e`` and ``u_fixed = u + Δu`` give ``signals.state + error.state`` and
    ``signals.output + error.output``. The increment the fixed-point update adds is
    ``(Ã(α̃) − I)(x + e) + B̃(α̃)(y + η)``: its part in ``(x, y)`` is bounded on the exact controller's
    ellipsoid at the worst quantised vertex, the rest by ``max_i |Ã_i − I|·|e|_max + |B̃_i|·η_max``.

    Parameters
    ----------
    quantised_vertices : sequence of VertexMatrices
        The fixed-point controller's tables as float64 values.
    y_max : ndarray
        ``|y_j| <= y_max[j]``.
    signals : SignalBounds
        :func:`signal_bounds` of the exact vertices with ``y_max``.
    error : ErrorBound
        :func:`error_bound` of the quantised vertices against them.
    input_rounding : ndarray, optional
        ``|η_j|`` bound of the input conversion (default 0).

    Returns
    -------
    SignalBounds
        ``state``, ``output``, ``increment`` of the fixed-point controller (the achieved peaks are
        the exact controller's).
    """
    y_max = np.asarray(y_max, dtype=float)
    n = quantised_vertices[0].A.shape[0]
    eta = np.zeros_like(y_max) if input_rounding is None else np.asarray(input_rounding, dtype=float)
    increment = _vertex_support(signals.ellipsoid, [q.A - np.eye(n) for q in quantised_vertices],
                                [q.B for q in quantised_vertices], y_max)
    extra = np.max([np.abs(q.A - np.eye(n)) @ error.state + np.abs(q.B) @ eta for q in quantised_vertices],
                   axis=0) * (1.0 + OUTWARD)
    return SignalBounds(signals.state + error.state, signals.output + error.output, increment + extra,
                        f"exact controller's bounds plus the error bound ({signals.method}; {error.method})",
                        signals.achieved_state, signals.achieved_output, signals.achieved_increment)
