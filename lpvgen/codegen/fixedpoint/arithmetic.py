"""The integer arithmetic of the fixed-point controller: word sizes, Q formats, rounding shifts.

Two precisions share one arithmetic, parametrised by the word size W:

* ``q31``: W = 32, coefficients, state, inputs and outputs ``int32_t``, accumulators ``int64_t``;
* ``q15``: W = 16, ``int16_t`` words and ``int32_t`` accumulators.

A value v of a signal in Q format with ``frac`` fractional bits is the integer ``V = v·2^frac``
(rounded); ``frac`` may exceed W − 1 or be negative (a signal far below or above 1). Every rounding
is :func:`round_shift`, round half up, which the C runtime computes without implementation-defined
behaviour (an unsigned offset before the shift, c_runtime/lpv_fixed.h) and Python with ``>>`` (a floor
on negative ints too). These functions are the specification the C follows bit for bit.
"""

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

FixedPrecision = Literal["q31", "q15"]

#: The fixed-point precisions of ``lpvgen emit --precision``.
FIXED_PRECISIONS: tuple[str, ...] = ("q31", "q15")


@dataclass(frozen=True)
class WordSize:
    """The integer types of one precision.

    Attributes
    ----------
    precision : {"q31", "q15"}
    bits : int
        W, the bits of a word (coefficients, state, inputs, outputs, α).
    """

    precision: str
    bits: int

    @property
    def word_max(self) -> int:
        """2^(W−1) − 1, the largest word."""
        return (1 << (self.bits - 1)) - 1

    @property
    def word_min(self) -> int:
        """−2^(W−1), the smallest word."""
        return -(1 << (self.bits - 1))

    @property
    def accumulator_bits(self) -> int:
        """2W, the bits of an accumulator."""
        return 2 * self.bits

    @property
    def alpha_bits(self) -> int:
        """W − 2: α_i and the period fraction s are integers in [0, 2^(W−2)] (1 is representable)."""
        return self.bits - 2

    @property
    def max_shift(self) -> int:
        """The largest row shift (2W − 4): the rounding offset of :func:`round_shift` stays exact."""
        return 2 * self.bits - 4

    @property
    def word_type(self) -> str:
        """The C type of a word."""
        return f"int{self.bits}_t"

    @property
    def accumulator_type(self) -> str:
        """The C type of an accumulator."""
        return f"int{2 * self.bits}_t"


def word_size(precision: str) -> WordSize:
    """The :class:`WordSize` of ``"q31"`` or ``"q15"``.

    Raises
    ------
    ValueError
        For another precision.
    """
    if precision == "q31":
        return WordSize("q31", 32)
    if precision == "q15":
        return WordSize("q15", 16)
    raise ValueError(f"precision {precision!r}: use 'q31' or 'q15'")


def round_shift(value: int, shift: int) -> int:
    """``value / 2^shift`` rounded half up: ``floor((value + 2^(shift−1)) / 2^shift)``; ``value`` if 0."""
    if shift == 0:
        return value
    return (value + (1 << (shift - 1))) >> shift


def saturate(value: int, low: int, high: int) -> tuple[int, bool]:
    """``value`` clamped into [low, high], and whether it was clamped."""
    if value < low:
        return low, True
    if value > high:
        return high, True
    return value, False


@dataclass(frozen=True)
class QFormat:
    """The Q format of one signal, state or output: ``integer = value · 2^frac``.

    Attributes
    ----------
    name : str
        What the format is for (``"y[0] theta_ref"``, ``"x[3]"``, ``"u[0] force"``).
    unit : str
        The unit of the value ("" if unknown).
    frac : int
        Fractional bits; the scale of one LSB is ``2^-frac`` (in ``unit``).
    bits : int
        W, the word bits.
    low, high : int
        The integer range the value is documented to take (a signal's range, the proved bound of
        a state); outside it no overflow-freedom or error bound is claimed.
    """

    name: str
    unit: str
    frac: int
    bits: int
    low: int
    high: int

    @property
    def lsb(self) -> float:
        """The value of one LSB, ``2^-frac``."""
        return math.ldexp(1.0, -self.frac)

    @property
    def integer_bits(self) -> int:
        """The integer bits m of Qm.f (W − 1 − frac; negative when the value is far below 1)."""
        return self.bits - 1 - self.frac

    def describe(self) -> str:
        """``"Q3.28"``-style text with the scale: the header's and the docs' notation."""
        return f"Q{self.integer_bits}.{self.frac}"

    def to_integer(self, value: float) -> int:
        """``round(value·2^frac)`` (half away from zero, exact), without saturation."""
        exact = Fraction(value) * Fraction(2) ** self.frac
        half = Fraction(1, 2)
        return math.floor(exact + half) if exact >= 0 else -math.floor(-exact + half)

    def to_value(self, integer: int) -> float:
        """The real value of an integer of this format."""
        return math.ldexp(float(integer), -self.frac)


def frac_for_magnitude(magnitude: float, bits: int) -> int:
    """The most fractional bits f with ``magnitude·2^f <= 2^(W−1) − 1`` (capped at 2W).

    Parameters
    ----------
    magnitude : float
        The largest absolute value the format must hold (> 0; 0 gives the cap).
    bits : int
        W.
    """
    cap = 2 * bits
    if not magnitude > 0.0:
        return cap
    word_max = (1 << (bits - 1)) - 1
    frac = math.floor(math.log2(word_max / magnitude))
    while Fraction(magnitude) * Fraction(2) ** frac > word_max:  # log2 rounding
        frac -= 1
    while frac < cap and Fraction(magnitude) * Fraction(2) ** (frac + 1) <= word_max:
        frac += 1
    return min(frac, cap)
