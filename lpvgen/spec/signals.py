"""Named signals of a design: plant inputs u, measured outputs y, tracked rows, and w/z of the general kind.

One :class:`Signals` value travels with the :class:`~lpvgen.spec.document.Spec` (``spec.signals``) and is the
single source of the names, units and actuator limits that the C header, the Python reference
controller, the simulator, the plots and the reports use. Without ``[[plant.inputs]]`` /
``[[plant.outputs]]`` tables in the spec the names default to ``u0…``, ``y0…``, ``e0…`` (and ``w0…``,
``z0…``) with empty units and no limits.
"""

from dataclasses import dataclass
from typing import Any

import numpy as np

from lpvgen.runtime.errors import SpecError
from lpvgen.spec.identifiers import identifier_problem
from lpvgen.spec.tables import Table


@dataclass(frozen=True)
class Signal:
    """One named signal.

    Attributes
    ----------
    name : str
        A C identifier (it becomes an index macro in the generated header).
    unit : str
        Free text used in labels ("" when unknown).
    min, max : float or None
        Both or neither. For a plant input: its actuator limits (u is clamped to them). For a measured
        output: its range, the values y can take (``[[plant.outputs]] min/max``); a tracked row and its
        reference take the range of the output they equal. The fixed-point emit (docs/fixedpoint.md)
        derives every Q format from these ranges; the floating-point targets do not use output ranges.
    """

    name: str
    unit: str = ""
    min: float | None = None
    max: float | None = None

    @property
    def limited(self) -> bool:
        """Whether the signal has limits (actuator limits of an input, the range of an output)."""
        return self.min is not None and self.max is not None

    @property
    def range(self) -> tuple[float, float] | None:
        """``(min, max)``, or None when the signal has no limits."""
        return (self.min, self.max) if self.min is not None and self.max is not None else None

    def label(self) -> str:
        """``"name (unit)"``, or ``"name"`` without a unit: the text of a plot axis or a CSV column."""
        return f"{self.name} ({self.unit})" if self.unit else self.name


@dataclass(frozen=True)
class Signals:
    """All named signals of a design, in the order of the plant's matrices.

    Attributes
    ----------
    inputs : tuple of Signal
        Plant inputs u (one per column of B).
    outputs : tuple of Signal
        Measured outputs y (one per row of C).
    tracked : tuple of Signal
        Tracked signals of the tracking kind (one per row of ``problem.tracked``); empty for general.
    w, z : tuple of Signal
        Exogenous inputs and performance outputs of the general kind; empty for tracking.
    """

    inputs: tuple[Signal, ...]
    outputs: tuple[Signal, ...]
    tracked: tuple[Signal, ...] = ()
    w: tuple[Signal, ...] = ()
    z: tuple[Signal, ...] = ()

    @classmethod
    def defaults(cls, num_inputs: int, num_outputs: int, num_tracked: int = 0, num_w: int = 0,
                 num_z: int = 0) -> "Signals":
        """Default names ``u0…``, ``y0…``, ``e0…``, ``w0…``, ``z0…`` with no units and no limits."""
        def named(prefix: str, count: int) -> tuple[Signal, ...]:
            return tuple(Signal(f"{prefix}{i}") for i in range(count))

        return cls(named("u", num_inputs), named("y", num_outputs), named("e", num_tracked),
                   named("w", num_w), named("z", num_z))

    @property
    def input_limits(self) -> tuple[tuple[float, float] | None, ...]:
        """Per plant input, ``(min, max)`` or None."""
        return tuple((s.min, s.max) if s.limited else None for s in self.inputs)


# ------------------------------------------------------------------------------- spec tables
#: The TOML places of the signal tables, by the Signals field they fill.
SIGNAL_TABLE_FIELDS = {"inputs": "plant.inputs", "outputs": "plant.outputs",
                       "tracked": "problem.tracked_names", "w": "problem.w", "z": "problem.z"}


@dataclass(frozen=True)
class SignalTables:
    """The raw signal tables of a spec, taken out of ``[plant]`` and ``[problem]`` (None when absent)."""

    inputs: Any = None
    outputs: Any = None
    tracked: Any = None
    w: Any = None
    z: Any = None


def take_signal_tables(plant_table: Any, problem_table: Any) -> SignalTables:
    """Remove the signal keys from the ``[plant]`` and ``[problem]`` tables being read.

    Parameters
    ----------
    plant_table, problem_table : spec.Table
        The tables of :func:`lpvgen.spec.document.parse_spec`; their other keys are left for it.

    Returns
    -------
    SignalTables
    """
    return SignalTables(plant_table.take("inputs", None), plant_table.take("outputs", None),
                        problem_table.take("tracked_names", None), problem_table.take("w", None),
                        problem_table.take("z", None))


def _check_name(name: Any, where: str) -> str:
    problem = identifier_problem(name)
    if problem is not None:
        shown = repr(name) if not isinstance(name, str) or len(name) <= 40 else f"'{name[:12]}…'"
        raise SpecError(f"{where} = {shown}: {problem}; it names an index macro in the C")
    return name


def _check_unique(signals: tuple[Signal, ...], path: str) -> tuple[Signal, ...]:
    seen: dict[str, int] = {}
    for i, signal in enumerate(signals):
        key = signal.name.lower()  # the C macros are upper case
        if key in seen:
            raise SpecError(f"{path}[{i}].name = {signal.name!r}: duplicate of {path}[{seen[key]}] (names "
                            "are compared ignoring case, as they become upper-case macros); rename one")
        seen[key] = i
    return signals


def _count(value: Any, path: str, count: int, what: str, example: str) -> list:
    if not isinstance(value, list):
        raise SpecError(f"{path}: expected an array {example}, one per {what}")
    if len(value) != count:
        raise SpecError(f"{path}: {len(value)} entries, expected {count}; give one per {what}, in order")
    return value


#: What ``min``/``max`` mean in each table that takes them (for the error messages).
_LIMIT_MEANING = {"plant.inputs": "actuator limits in the input's unit",
                  "plant.outputs": "the range of the measured output, in its unit"}


def _signal_table(value: Any, path: str, count: int, what: str, limits: bool) -> tuple[Signal, ...]:

    result = []
    for i, item in enumerate(_count(value, path, count, what, f"of tables [[{path}]]")):
        table = Table(item, f"{path}[{i}]")
        name = _check_name(table.take("name"), table.field("name"))
        unit = table.string("unit", "")
        low = high = None
        if limits and ("min" in table.data or "max" in table.data):
            if "min" not in table.data or "max" not in table.data:
                missing = "min" if "min" not in table.data else "max"
                raise SpecError(f"{table.field(missing)}: missing; give both min and max "
                                f"({_LIMIT_MEANING[path]}) or neither")
            low, high = table.number("min"), table.number("max")
            if not low < high:
                raise SpecError(f"{table.field('min')} = {low!r} >= max = {high!r}: min must be < max")
        table.finish()
        result.append(Signal(name, unit, low, high))
    return _check_unique(tuple(result), path)


def _tracked(value: Any, count: int, outputs: tuple[Signal, ...], tracked: np.ndarray | None,
             output_matrix: np.ndarray | None, outputs_named: bool) -> tuple[Signal, ...]:
    """Tracked rows: the names given, else the output a row equals (if outputs are named), else e0…."""
    def equal_output(i: int) -> Signal | None:
        if tracked is not None and output_matrix is not None and outputs_named:
            for j, row in enumerate(output_matrix):
                if row.shape == tracked[i].shape and np.array_equal(row, tracked[i]):
                    return outputs[j]
        return None

    def tracked_signal(i: int, name: str | None) -> Signal:
        """The tracked row's signal: unit and range (and, unnamed, the name) of the output it equals."""
        output = equal_output(i)
        if output is None:
            return Signal(f"e{i}" if name is None else name)
        return Signal(output.name if name is None else name, output.unit, output.min, output.max)

    if value is None:
        return tuple(tracked_signal(i, None) for i in range(count))
    path = SIGNAL_TABLE_FIELDS["tracked"]
    names = _count(value, path, count, "tracked row", 'of names, e.g. ["angle"]')
    signals = tuple(tracked_signal(i, _check_name(name, f"{path}[{i}]")) for i, name in enumerate(names))
    return _check_unique(signals, path)


def signals_from_tables(tables: SignalTables, kind: str, num_inputs: int, num_outputs: int, *,
                        tracked: np.ndarray | None = None, output_matrix: np.ndarray | None = None,
                        num_w: int = 0, num_z: int = 0, model_signals: Signals | None = None) -> Signals:
    """Check the signal tables of a spec against the plant's dimensions and build :class:`Signals`.

    Parameters
    ----------
    tables : SignalTables
        As taken by :func:`take_signal_tables`.
    kind : {"tracking", "general"}
        The problem kind; ``problem.w``/``problem.z`` belong to the general kind only,
        ``problem.tracked_names`` to the tracking kind only.
    num_inputs, num_outputs : int
        Columns of B (Bu) and rows of C (Cy).
    tracked : ndarray, optional
        The tracked rows M (tracking kind): a row equal to a row of ``output_matrix`` takes that
        output's unit, and its name when no ``tracked_names`` are given and the outputs are named.
    output_matrix : ndarray, optional
        C of the plant.
    num_w, num_z : int
        Columns of Bw and rows of Cz (general kind).
    model_signals : Signals, optional
        The signals a built-in model supplies; a table in the spec replaces the model's.

    Returns
    -------
    Signals

    Raises
    ------
    SpecError
        On a wrong count, a duplicate or non-identifier name, ``min >= max``, one limit without
        the other, a NaN limit, or a table of the other kind.
    """
    if kind == "tracking":
        for key in ("w", "z"):
            if getattr(tables, key) is not None:
                raise SpecError(f"{SIGNAL_TABLE_FIELDS[key]}: only for kind = \"general\"; the tracking kind "
                                "names its signals with [[plant.inputs]], [[plant.outputs]], tracked_names")
    elif tables.tracked is not None:
        raise SpecError("problem.tracked_names: only for kind = \"tracking\"; the general kind names w and z "
                        "with [[problem.w]] and [[problem.z]]")
    defaults = model_signals or Signals.defaults(num_inputs, num_outputs)
    inputs = defaults.inputs if tables.inputs is None else _signal_table(
        tables.inputs, "plant.inputs", num_inputs, "plant input", limits=True)
    outputs = defaults.outputs if tables.outputs is None else _signal_table(
        tables.outputs, "plant.outputs", num_outputs, "measured output", limits=True)
    if kind == "general":
        unnamed = Signals.defaults(0, 0, num_w=num_w, num_z=num_z)
        w = unnamed.w if tables.w is None else _signal_table(tables.w, "problem.w", num_w,
                                                             "exogenous input w", False)
        z = unnamed.z if tables.z is None else _signal_table(tables.z, "problem.z", num_z,
                                                             "performance output z", False)
        return Signals(inputs, outputs, (), w, z)
    count = 0 if tracked is None else tracked.shape[0]
    named = tables.outputs is not None or model_signals is not None
    return Signals(inputs, outputs, _tracked(tables.tracked, count, outputs, tracked, output_matrix, named))


@dataclass(frozen=True)
class ControllerInput:
    """One entry of the controller's input vector: a reference or a measurement."""

    signal: Signal
    role: str  # "reference" or "measurement"


def controller_inputs(signals: Signals) -> tuple[ControllerInput, ...]:
    """The controller inputs: a reference ``<tracked>_ref`` per tracked row, then the measurements."""
    references = tuple(ControllerInput(Signal(f"{t.name}_ref", t.unit, t.min, t.max), "reference")
                       for t in signals.tracked)
    return references + tuple(ControllerInput(s, "measurement") for s in signals.outputs)
