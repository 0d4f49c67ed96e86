"""From a design to its fixed-point implementation: formats, integer tables, α(h), proved bounds.

:func:`plan_fixed_point` is the one place that decides every number of the fixed-point C:

1. the Q format of each controller input y_j from its range (``[[plant.outputs]] min/max``; a
   reference takes its tracked output's range): the most fractional bits that hold max(|min|, |max|);
2. the proved bounds of the scheduled controller for inputs in range under arbitrary period switching
   (:func:`lpvgen.codegen.fixedpoint.bounds.signal_bounds`): each state's format holds ``HEADROOM`` times
   its bound, each output's its actuator limits (or its bound, without limits);
3. the integer vertex tables and row shifts (:mod:`lpvgen.codegen.fixedpoint.tables`): no accumulator can
   overflow for any input words;
4. the integer α(h) for both time bases and its error (:mod:`lpvgen.codegen.fixedpoint.schedule`);
5. the rounding each update adds (final shift and blend), and the proved bound on |u_fixed − u_exact|
   and on the state error (:func:`lpvgen.codegen.fixedpoint.bounds.error_bound`), checked to fit each
   state's format (else the format loses a bit and the plan is made again).

The result is a frozen :class:`FixedPointPlan`; the C templates and the Python reference
(:mod:`lpvgen.codegen.fixedpoint.reference`) both read it, so they cannot disagree on a constant.
"""

import logging
import math
from dataclasses import dataclass

import numpy as np

from lpvgen.codegen.fixedpoint import bounds
from lpvgen.codegen.fixedpoint.arithmetic import QFormat, WordSize, frac_for_magnitude, word_size
from lpvgen.codegen.fixedpoint.schedule import (
    TimeBase,
    alpha_error_bound,
    check_polytope,
    seconds_time_base,
    tick_time_base,
)
from lpvgen.codegen.fixedpoint.tables import (
    QuantisedTables,
    RowGainTooLargeError,
    quantise,
    quantised_vertices,
)
from lpvgen.runtime.errors import NotCertifiedError, SpecError
from lpvgen.spec.signals import Signals, controller_inputs
from lpvgen.synthesis.controller import FLAG_STATE_OVERFLOW, FLAG_U_SATURATED, LPVController, VertexMatrices

log = logging.getLogger(__name__)

#: Each state's format holds this many times its proved bound (one bit of headroom for the error).
HEADROOM = 2.0

#: Formats tried per state: a state whose bound plus rounding error overflows loses a bit and the
#: error is bounded again (a coarser state rounds more, so this rarely needs more than one round).
MAX_FORMAT_ROUNDS = 3

#: Set by the fixed-point C (and the reference) when an input word lies outside its signal's range:
#: the overflow-freedom and the error bound are proved only for inputs in range.
FLAG_Y_OUT_OF_RANGE = 64


@dataclass(frozen=True)
class OutputClamp:
    """What bounds u_i's word: ``low``/``high`` integers and the flag set when it is clamped."""

    low: int
    high: int
    flag: int


@dataclass(frozen=True)
class FixedPointPlan:
    """Every number of one fixed-point controller.

    Attributes
    ----------
    word : WordSize
    y_formats, x_formats, u_formats : tuple of QFormat
        Inputs (references, then measurements), states and outputs.
    tables : QuantisedTables
        Row shifts and integer vertex tables ([C D; A − I B]).
    quantised : tuple of VertexMatrices
        The real controller the tables represent.
    u_clamps : tuple of OutputClamp
    ticks, seconds : TimeBase
        The time bases of ``*_set_period_ticks`` and ``*_set_period``.
    alpha_error : float
        Bound on |α̃_i − α_i(h)| for every count of both time bases.
    state_bound, output_bound : ndarray
        Proved sup |x_k| and |u_i| of the exact controller for inputs in range (bounds.signal_bounds).
    state_rounding, output_rounding : ndarray
        The rounding added per update to x_k and u_i (units of the signals).
    error_state, error_output : ndarray
        Proved sup |x_fixed − x_exact| and |u_fixed − u_exact| (bounds.error_bound).
    methods : tuple of str
        How the bounds were proved.
    polytope_order, num_vertices : int
        Taylor order N and vertex count r of the design's polytope.
    polytope_kind : str
        Its kind (``"reduced"`` or ``"grid"``): which α̃ the C computes.
    anti_windup : bool
        The state rows read the clamped outputs too: the tables' columns are x, y, then sat(u) in
        the outputs' formats, the state rows ``[A_i − I − EC, B_i, E]`` and the output rows
        ``[C, D_i, 0]`` (``quantised`` is then the equivalent linear controller ``Ã_i + ẼC̃``).
    anti_windup_gain : ndarray, shape (nx, nu), or None
        Ẽ, the anti-windup gain the tables realise (the real value of their sat(u) columns, the same
        at every vertex); None without anti-windup.
    """

    word: WordSize
    y_formats: tuple[QFormat, ...]
    x_formats: tuple[QFormat, ...]
    u_formats: tuple[QFormat, ...]
    tables: QuantisedTables
    quantised: tuple[VertexMatrices, ...]
    u_clamps: tuple[OutputClamp, ...]
    ticks: TimeBase
    seconds: TimeBase
    alpha_error: float
    state_bound: np.ndarray
    output_bound: np.ndarray
    state_rounding: np.ndarray
    output_rounding: np.ndarray
    error_state: np.ndarray
    error_output: np.ndarray
    methods: tuple[str, ...]
    polytope_order: int
    num_vertices: int
    polytope_kind: str = "reduced"
    anti_windup: bool = False
    anti_windup_gain: np.ndarray | None = None

    @property
    def nx(self) -> int:
        """Controller order."""
        return len(self.x_formats)

    @property
    def ny(self) -> int:
        """Inputs."""
        return len(self.y_formats)

    @property
    def nu(self) -> int:
        """Outputs."""
        return len(self.u_formats)

    @property
    def y_max(self) -> np.ndarray:
        """max(|min|, |max|) of each input's range."""
        return np.array([max(abs(f.to_value(f.low)), abs(f.to_value(f.high))) for f in self.y_formats])


def input_ranges(signals: Signals | None, ny: int) -> list[tuple[float, float]]:
    """The range of each controller input, or a one-line SpecError naming the missing field."""
    if signals is None:
        raise SpecError("plant.outputs: the fixed-point emit needs the range of every measured output; add "
                        "[[plant.outputs]] tables with min and max (docs/spec.md, Signals)")
    for j, output in enumerate(signals.outputs):  # the measurements first: a reference takes their ranges
        if output.range is None:
            raise SpecError(f"plant.outputs[{j}].min: missing (output {output.name!r}); the "
                            "fixed-point emit needs the range of every measured output: give min and max "
                            "in [[plant.outputs]] (docs/spec.md, Signals)")
    ranges = []
    for i, entry in enumerate(controller_inputs(signals)):
        if entry.signal.range is None:
            raise SpecError(f"problem.tracked[{i}]: the reference {entry.signal.name!r} has no range; "
                            "the fixed-point emit takes it from the measured output this row equals: "
                            "track a row of C equal to one of the named [[plant.outputs]]")
        ranges.append(entry.signal.range)
    if len(ranges) != ny:
        raise SpecError(f"signals: {len(ranges)} controller inputs named for a controller with {ny}; re-run "
                        "`lpvgen design`")
    return ranges


def _format(name: str, unit: str, magnitude: float, low: float, high: float, word: WordSize) -> QFormat:
    """The format with the most fractional bits that holds ``magnitude``, documenting [low, high] (exact)."""
    frac = frac_for_magnitude(magnitude, word.bits)
    low_int = max(word.word_min, math.ceil(low * 2.0**frac)) if math.isfinite(low) else word.word_min
    high_int = min(word.word_max, math.floor(high * 2.0**frac)) if math.isfinite(high) else word.word_max
    return QFormat(name, unit, frac, word.bits, low_int, high_int)


def _rounding(tables: QuantisedTables, row_formats, word: WordSize, y_formats,
              constant_columns_exact: bool = False) -> np.ndarray:
    """Per row, the rounding added per update in the row's unit.

    1/2 LSB of the final shift plus the blend's 1/2 coefficient LSB times the largest word of each
    column (the states are saturated to their words, the inputs in range to their ranges, the
    clamped outputs of the anti-windup columns to their clamps). With ``constant_columns_exact`` an
    entry that is the same integer at every vertex adds no blend rounding: the α̃_i sum to exactly
    2^A, so the blend is ``round_shift(Θ·2^A, A) = Θ`` (used for the anti-windup plans, whose output
    rows C and gain columns E are the same at every vertex; the plans without E keep the bound they
    were published with).
    """
    column_max = np.array([float(1 << (word.bits - 1))] * (tables.cols - len(y_formats)) +
                          [float(max(abs(f.low), abs(f.high))) for f in y_formats])
    varying = np.ones((tables.rows, tables.cols), dtype=bool)
    if constant_columns_exact and len(tables.tables) > 1:
        stacked = np.array([tables.array(i) for i in range(len(tables.tables))])
        varying = np.any(stacked != stacked[0], axis=0)
    result = []
    for r, fmt in enumerate(row_formats):
        blend = 0.5 * float(np.sum(column_max[varying[r]])) * 2.0 ** -tables.shifts[r]
        result.append((0.5 + blend) * fmt.lsb)
    return np.array(result)


def controller_has_metric_hint(message: str) -> bool:
    """Whether an error message already tells the user about ``problem.anti_windup_decay``."""
    return "anti_windup_decay" in message


def anti_windup_vertices(controller: LPVController) -> tuple[VertexMatrices, ...]:
    """The vertices of ``x⁺ = (A_i − EC)x + [B_i E][y; sat(u)]``, ``u = Cx + [D_i 0][y; sat(u)]``.

    The controller with its static anti-windup as a linear system with two bounded inputs: y in
    its range and sat(u) in the actuator limits. Without anti-windup, the controller's vertices.
    """
    E = controller.anti_windup
    if E is None:
        return controller.vertices
    E = np.asarray(E, dtype=float)
    zeros = np.zeros((controller.nu, controller.nu))
    return tuple(VertexMatrices(v.A - E @ v.C, np.hstack([v.B, E]), v.C, np.hstack([v.D, zeros]))
                 for v in controller.vertices)


def clamp_formats(u_formats: list[QFormat]) -> tuple[QFormat, ...]:
    """The anti-windup columns: sat(u) in the formats of the outputs, ranging over their clamps."""
    return tuple(QFormat(f"sat({f.name})", f.unit, f.frac, f.bits, f.low, f.high) for f in u_formats)


def clamp_rounding(u_formats: list[QFormat], limits_of) -> np.ndarray:
    """How far inside the actuator limits the clamp words lie (0 for limits that are words)."""
    out = []
    for fmt, limits in zip(u_formats, limits_of, strict=True):
        low, high = limits
        out.append(max(fmt.to_value(fmt.low) - low, high - fmt.to_value(fmt.high), 0.0))
    return np.array(out)


def _linear_equivalent(quantised: tuple[VertexMatrices, ...], ny: int) -> tuple[VertexMatrices, ...]:
    """``(Ã_i + ẼC̃_i, B̃_i, C̃_i, D̃_i)`` of anti-windup tables: the controller while u is not clamped."""
    return tuple(VertexMatrices(q.A + q.B[:, ny:] @ q.C, q.B[:, :ny], q.C, q.D[:, :ny]) for q in quantised)


def _quantise_coarsening_outputs(controller: LPVController, word: WordSize, u_formats: list[QFormat],
                                 x_formats: tuple[QFormat, ...],
                                 y_formats: tuple[QFormat, ...]) -> QuantisedTables:
    """:func:`quantise`; an output row whose gain needs a negative shift gets a coarser format.

    That happens in q15 when an output's LSB is much finer than the states' LSBs times the gain
    (the rounding of the states already makes u uncertain by more than its LSB): the output loses
    the fractional bits the shift lacks (``u_formats`` is updated in place, clamps included).
    """
    vertices = anti_windup_vertices(controller)
    while True:
        clamps = clamp_formats(u_formats) if controller.anti_windup is not None else ()
        columns = x_formats + y_formats + clamps
        try:
            return quantise(vertices, word, tuple(u_formats) + x_formats, columns)
        except RowGainTooLargeError as error:
            if error.row >= len(u_formats):
                raise
            old = u_formats[error.row]
            scale = 2 ** error.bits
            u_formats[error.row] = QFormat(old.name, old.unit, old.frac - error.bits, old.bits,
                                           -((-old.low) // scale), old.high // scale)


def plan_fixed_point(controller: LPVController, signals: Signals | None, tick_hz: float | None,
                     precision: str) -> FixedPointPlan:
    """The fixed-point implementation of ``controller`` in ``precision`` (see the module docstring).

    Parameters
    ----------
    controller : LPVController
        The implemented controller (``design.controller``).
    signals : Signals or None
        The spec's signals: every controller input needs a range.
    tick_hz : float or None
        ``sampling.tick_hz``.
    precision : {"q31", "q15"}
        The word size.

    Raises
    ------
    SpecError
        A range or tick_hz is missing, the polytope is the full box, or a gain does not fit the word.
    NotCertifiedError
        A state (or an output without limits) cannot hold its proved bound plus its proved error in
        its word, or no error bound can be proved (the quantised vertices do not contract).
    """
    word = word_size(precision)
    check_polytope(controller.polytope)
    ranges = input_ranges(signals, controller.ny)
    if tick_hz is None:
        raise SpecError("sampling.tick_hz: missing; the fixed-point emit takes the period in timer ticks: "
                        "give the timer frequency in Hz (docs/spec.md, [sampling])")
    entries = controller_inputs(signals)
    y_formats = tuple(_format(f"y[{j}] {e.signal.name}", e.signal.unit, max(abs(lo), abs(hi)), lo, hi, word)
                      for j, (e, (lo, hi)) in enumerate(zip(entries, ranges, strict=True)))
    y_max = np.array([max(abs(lo), abs(hi)) for lo, hi in ranges])
    limits_of = signals.input_limits if signals is not None else (None,) * controller.nu
    anti_windup = controller.anti_windup is not None
    exact = anti_windup_vertices(controller)
    if anti_windup:  # the state is driven by y and by sat(u), both bounded
        if any(limits is None for limits in limits_of):
            raise SpecError("problem.anti_windup = \"static\": every plant input needs actuator limits "
                            "(plant.inputs min/max) in the fixed-point C")
        y_max = np.concatenate([y_max, [max(abs(lo), abs(hi)) for lo, hi in limits_of]])
    try:
        signal = bounds.signal_bounds(exact, y_max)
    except NotCertifiedError as failure:
        if not anti_windup:
            raise
        raise NotCertifiedError(f"--precision {precision}: the anti-windup controller with its outputs "
                                f"clamped, x+ = (A - EC)x + B y + E sat(u), has no proved state bound "
                                f"({failure}); no C written; design E with problem.anti_windup_decay "
                                "(docs/antiwindup.md)") from None
    ticks = tick_time_base(controller.polytope, tick_hz, word)
    seconds = seconds_time_base(controller.polytope, word)
    alpha_error = max(alpha_error_bound(ticks, word, controller.polytope),
                      alpha_error_bound(seconds, word, controller.polytope))
    u_formats: list[QFormat] = []
    for i, (name, limits) in enumerate(zip(controller.output_names, limits_of, strict=True)):
        unit = signals.inputs[i].unit if signals is not None else ""
        label = signals.inputs[i].name if signals is not None else name
        if limits is None:
            fmt = _format(f"u[{i}] {label}", unit, HEADROOM * float(signal.output[i]), -math.inf, math.inf,
                          word)
        else:
            fmt = _format(f"u[{i}] {label}", unit, max(abs(limits[0]), abs(limits[1])), limits[0], limits[1],
                          word)
        u_formats.append(fmt)
    extra_bits = np.zeros(controller.nx, dtype=int)
    for _ in range(MAX_FORMAT_ROUNDS):
        x_formats = tuple(
            QFormat(f"x[{k}]", "",
                    frac_for_magnitude(HEADROOM * float(signal.state[k]), word.bits) - int(extra_bits[k]),
                    word.bits, word.word_min, word.word_max) for k in range(controller.nx))
        tables = _quantise_coarsening_outputs(controller, word, u_formats, x_formats, y_formats)
        row_formats = tuple(u_formats) + x_formats
        input_formats = y_formats + (clamp_formats(u_formats) if anti_windup else ())
        col_formats = x_formats + input_formats
        quantised = quantised_vertices(tables, row_formats, col_formats, controller.nx, controller.nu)
        rounding = _rounding(tables, row_formats, word, input_formats, constant_columns_exact=anti_windup)
        output_rounding, state_rounding = rounding[:controller.nu], rounding[controller.nu:]
        feedback = {} if not anti_windup else {
            "saturation_gain": quantised[0].B[:, len(y_formats):],
            "clamp_rounding": clamp_rounding(u_formats, limits_of)}
        try:
            error = bounds.error_bound(exact, quantised, y_max, state_rounding, output_rounding,
                                       alpha_error, signals=signal, **feedback)
        except NotCertifiedError as failure:
            hint = ("" if not anti_windup or controller_has_metric_hint(str(failure)) else
                    "; an anti-windup gain E designed for the region alone need not allow one: design with "
                    "problem.anti_windup_decay (docs/antiwindup.md)")
            raise NotCertifiedError(f"--precision {precision}: {failure}{hint}; no C written") from None
        room = np.array([f.to_value(word.word_max) for f in x_formats])
        needed = np.asarray(signal.state) + np.asarray(error.state)
        short = needed > room
        if not np.any(short):
            break
        extra_bits += short
    else:
        k = int(np.argmax(needed / room))
        raise NotCertifiedError(
            f"--precision {precision}: state x[{k}] needs |x| <= {needed[k]:.4g} (proved bound "
            f"{float(signal.state[k]):.4g} plus rounding error {float(error.state[k]):.4g}) but its "
            f"{word.bits}-bit format holds {room[k]:.4g}; no C written; use --precision q31 or a "
            "floating-point precision")
    x_formats = tuple(QFormat(f.name, f.unit, f.frac, f.bits,
                              -min(word.word_max, math.ceil(float(signal.state[k]) * 2.0**f.frac)),
                              min(word.word_max, math.ceil(float(signal.state[k]) * 2.0**f.frac)))
                      for k, f in enumerate(x_formats))
    u_clamps = [OutputClamp(f.low, f.high, FLAG_STATE_OVERFLOW if limits is None else FLAG_U_SATURATED)
                 for f, limits in zip(u_formats, limits_of, strict=True)]
    for i, (fmt, limits) in enumerate(zip(u_formats, limits_of, strict=True)):
        # an output without limits is saturated to its word: the proved u plus its error must fit
        needed = float(signal.output[i]) + float(error.output[i])
        if limits is None and needed > fmt.to_value(word.word_max):
            raise NotCertifiedError(
                f"--precision {precision}: output u[{i}] needs |u| <= {needed:.4g} (proved bound "
                f"{float(signal.output[i]):.4g} plus error {float(error.output[i]):.4g}) but its "
                f"{word.bits}-bit format holds {fmt.to_value(word.word_max):.4g}; no C written; give the "
                "input actuator limits (plant.inputs min/max) or use --precision q31")
    log.info("%s plan: x formats %s, u formats %s, error bound on u %s", precision,
             [f.describe() for f in x_formats], [f.describe() for f in u_formats], list(error.output))
    gain = None
    if anti_windup:
        gain = np.array(quantised[0].B[:, len(y_formats):], dtype=float)
        quantised = _linear_equivalent(quantised, len(y_formats))
    return FixedPointPlan(word, y_formats, x_formats, tuple(u_formats), tables, quantised, tuple(u_clamps),
                          ticks, seconds, alpha_error, np.asarray(signal.state, float),
                          np.asarray(signal.output, float), state_rounding, output_rounding,
                          np.asarray(error.state, float), np.asarray(error.output, float),
                          (signal.method, error.method), controller.polytope.order,
                          controller.polytope.num_vertices, controller.polytope.kind, anti_windup, gain)
