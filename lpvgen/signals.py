"""Named signals of a design: plant inputs u, measured outputs y, tracked rows, and w/z of the general kind.

One :class:`Signals` value travels with the :class:`~lpvgen.spec.Spec` (``spec.signals``) and is the
single source of the names, units and actuator limits that the C header, the Python reference
controller, the simulator, the plots and the reports use. Without ``[[plant.inputs]]`` /
``[[plant.outputs]]`` tables in the spec the names default to ``u0…``, ``y0…``, ``e0…`` (and ``w0…``,
``z0…``) with empty units and no limits.
"""

from dataclasses import dataclass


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
        Actuator limits (plant inputs only); both or neither.
    """

    name: str
    unit: str = ""
    min: float | None = None
    max: float | None = None

    @property
    def limited(self) -> bool:
        """Whether the signal has actuator limits."""
        return self.min is not None and self.max is not None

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
