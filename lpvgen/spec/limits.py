"""The documented ranges of spec values (docs/spec.md, "Ranges"), checked where each value is read.

A number outside its range is bad input (exit 2, the field named), not a problem for the solver:
without these checks a 400-digit integer raised OverflowError, ``h_max = 1e308`` a LinAlgError and
``bandwidth = 1e300`` an A2 message that named no field.
"""

import math
from dataclasses import dataclass

from lpvgen.runtime.errors import SpecError

#: Largest magnitude of a gain or a model parameter.
MAX_MAGNITUDE = 1e9
#: Largest magnitude of a plant matrix entry: wider than MAX_MAGNITUDE, because states in mixed units
#: (µm beside km, mrad beside rad) legitimately give entries of 1e9 and more (benchmarks/plants, units03),
#: and states in units 10^±6 apart scale an entry of A by up to 1e12 (the synthesis works in unit-free
#: states, lpvgen.synthesis.augment.unit_free, and tests/pipeline/test_unit_invariance.py designs them).
MAX_MATRIX_ENTRY = 1e20
#: Smallest magnitude of a non-zero model parameter or a positive weight bound.
MIN_MAGNITUDE = 1e-9
#: Largest |frequency| of a weight pole/zero or a bandwidth (rad/s at h_min).
MAX_FREQUENCY = 1e6
#: Smallest positive frequency (rad/s at h_min).
MIN_FREQUENCY = 1e-6
#: Sampling periods (s).
MIN_PERIOD = 1e-6
MAX_PERIOD = 1e3


@dataclass(frozen=True)
class Range:
    """A closed interval ``[low, high]`` with the unit used in messages."""

    low: float
    high: float
    unit: str = ""

    def describe(self) -> str:
        """``[low, high] unit`` for a message."""
        unit = f" {self.unit}" if self.unit else ""
        return f"[{self.low:g}, {self.high:g}]{unit}"


PERIOD = Range(MIN_PERIOD, MAX_PERIOD, "s")
FREQUENCY = Range(MIN_FREQUENCY, MAX_FREQUENCY, "rad/s")
POSITIVE_BOUND = Range(MIN_MAGNITUDE, MAX_MAGNITUDE)


def finite_number(value: object, field: str, unit: str = "") -> float:
    """``value`` as a finite float, or a :class:`SpecError` naming ``field``.

    Parameters
    ----------
    value : object
        A TOML value (int or float; bool is refused).
    field : str
        Spec path for the message.
    unit : str
        Unit for the message.

    Returns
    -------
    float
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SpecError(f"{field} = {value!r}: expected a number")
    if isinstance(value, int) and abs(value) > MAX_MAGNITUDE:
        raise SpecError(f"{field} = {short_int(value)}: too large; give a number of magnitude at most "
                        f"{MAX_MAGNITUDE:g}{' ' + unit if unit else ''}")
    number = float(value)
    if not math.isfinite(number):
        raise SpecError(f"{field} = {number!r}: must be finite")
    return number


def in_range(value: float, field: str, allowed: Range) -> float:
    """``value`` if it lies in ``allowed``, else a :class:`SpecError` naming the field and the range."""
    if not allowed.low <= value <= allowed.high:
        raise SpecError(f"{field} = {value!r}: outside the supported range {allowed.describe()}; "
                        "see docs/spec.md (Ranges)")
    return value


def magnitude(value: float, field: str, allow_zero: bool = True) -> float:
    """``value`` if ``|value| <= MAX_MAGNITUDE`` (and, unless zero is allowed, ``>= MIN_MAGNITUDE``)."""
    size = abs(value)
    if size > MAX_MAGNITUDE or (size < MIN_MAGNITUDE and not (allow_zero and size == 0.0)):
        zero = "0 or " if allow_zero else ""
        raise SpecError(f"{field} = {value!r}: outside the supported range (|value| {zero}in "
                        f"[{MIN_MAGNITUDE:g}, {MAX_MAGNITUDE:g}]); see docs/spec.md (Ranges)")
    return value


def short_int(value: int) -> str:
    """An integer for a message, shortened if it has many digits."""
    text = str(value)
    return text if len(text) <= 24 else f"{text[:12]}…({len(text)} digits)"


#: Fewest and most periods of a grid (``sampling.grid_periods``).
MIN_GRID_PERIODS = 2
MAX_GRID_PERIODS = 129


def check_grid_periods(grid_periods: object) -> int:
    """``sampling.grid_periods`` as an int, or a :class:`SpecError` naming the field and the fix."""
    if isinstance(grid_periods, bool) or not isinstance(grid_periods, int):
        raise SpecError(f"sampling.grid_periods = {grid_periods!r}: expected an integer number of periods "
                        f"(>= {MIN_GRID_PERIODS}), e.g. 5")
    if not MIN_GRID_PERIODS <= grid_periods <= MAX_GRID_PERIODS:
        raise SpecError(f"sampling.grid_periods = {grid_periods}: must be between {MIN_GRID_PERIODS} and "
                        f"{MAX_GRID_PERIODS} (the C holds one table per period)")
    return int(grid_periods)
