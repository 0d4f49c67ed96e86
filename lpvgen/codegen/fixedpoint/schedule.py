"""α(h) in integers: from a period in timer ticks (or in a Q format of seconds) to the vertex weights.

The period arrives as an unsigned count t of a time base (``*_set_period_ticks``: timer ticks at
``sampling.tick_hz``; ``*_set_period``: h in seconds as an unsigned Q format, ``h = t·2^-F``). The
reduced simplex (eq. 19) needs only the fraction
``s = (h − h_min)/(h_max − h_min) = (t − t_min)/(t_max − t_min)``, computed as
``s̃ = round_shift(t·K − M, q)`` with two integer constants K, M (int64 arithmetic, in both
precisions) and clamped to [0, 2^A], A = W − 2. Then, with p_0 = 2^A, p_1 = s̃ and
``p_n = round_shift(p_(n−1)·s̃, A)``, the weights are α_1 = p_0 − p_1, α_n = p_(n−1) − p_n, α_(N+1) = p_N:
they are non-negative and sum to exactly 2^A (a telescoping sum), so the blended controller is a
convex combination of the vertex tables before the blend's own rounding, and every bound that holds
on the simplex holds for it. Their distance to the exact α(h) is bounded by :func:`alpha_error_bound`.
The grid of periods (``polytope = "grid"``, M + 1 periods) takes the same s̃: ``σ = s̃·M``,
``i = min(σ >> A, M − 1)``, ``t̃ = σ − i·2^A``, ``α̃_i = 2^A − t̃``, ``α̃_(i+1) = t̃`` (every other 0): exactly
the hat functions at s̃/2^A, non-negative and summing to 2^A, so their error is M times the error of s̃.
The full box (eq. 14) is not implemented in fixed point.
"""

import math
from dataclasses import dataclass
from fractions import Fraction

from lpvgen.codegen.fixedpoint.arithmetic import WordSize, round_shift
from lpvgen.runtime.errors import SpecError
from lpvgen.synthesis.controller import FLAG_H_ABOVE_RANGE, FLAG_H_BELOW_RANGE, FLAG_OK, PERIOD_END_TOLERANCE
from lpvgen.synthesis.polytope import Polytope


@dataclass(frozen=True)
class TimeBase:
    """How a period count ``t`` (uint32) maps to the fraction s of the period range.

    Attributes
    ----------
    name : str
        ``"ticks"`` or ``"h"``.
    rate : Fraction
        Counts per second (``tick_hz``, or 2^F for h in Q format).
    lowest, highest : int
        ceil((h_min − τ)·rate) and floor((h_max + τ)·rate), τ = PERIOD_END_TOLERANCE·h_max (as the
        floating-point targets snap an h that close to an end): the counts in range; below and above
        are flagged. (h_min = 0.001 is a double a little above 1 ms; 1000 ticks of 1 MHz are in range.)
    scale, offset : int
        K and M of ``s̃ = round_shift(t·K − M, shift)``.
    shift : int
        q.
    """

    name: str
    rate: Fraction
    lowest: int
    highest: int
    scale: int
    offset: int
    shift: int

    def count(self, h: float) -> int:
        """The count nearest to the period ``h`` (s), for tests and examples."""
        return int(round(Fraction(h) * self.rate))


#: Products t·K of the period computation stay below 2^PERIOD_PRODUCT_BITS (int64 with margin).
PERIOD_PRODUCT_BITS = 62


def time_base(name: str, rate: Fraction, polytope: Polytope, word: WordSize) -> TimeBase:
    """The :class:`TimeBase` of ``rate`` counts per second for ``polytope``'s period range.

    Raises
    ------
    SpecError
        If h_max is more counts than a uint32 holds or no count lies in the range.
    """
    t_min, t_max = Fraction(polytope.h_min) * rate, Fraction(polytope.h_max) * rate
    tolerance = Fraction(PERIOD_END_TOLERANCE) * Fraction(polytope.h_max) * rate
    lowest, highest = max(0, math.ceil(t_min - tolerance)), math.floor(t_max + tolerance)
    if highest >= 1 << 32 or lowest > highest:
        raise SpecError(f"sampling.tick_hz = {float(rate)!r}: [h_min, h_max] is [{float(t_min)!r}, "
                        f"{float(t_max)!r}] ticks, which must hold a whole tick and fit a uint32")
    span = t_max - t_min
    if span == 0:
        return TimeBase(name, rate, lowest, highest, 0, 0, 0)
    shift = 0
    while True:  # the largest q with highest·K + |M| + 2^q < 2^62
        trial = shift + 1
        scale = round(Fraction(1 << (word.alpha_bits + trial)) / span)
        offset = round(t_min * Fraction(1 << (word.alpha_bits + trial)) / span)
        if highest * scale + abs(offset) + (1 << trial) >= 1 << PERIOD_PRODUCT_BITS or trial > 62:
            break
        shift = trial
    scale = round(Fraction(1 << (word.alpha_bits + shift)) / span)
    offset = round(t_min * Fraction(1 << (word.alpha_bits + shift)) / span)
    return TimeBase(name, rate, lowest, highest, scale, offset, shift)


def tick_time_base(polytope: Polytope, tick_hz: float, word: WordSize) -> TimeBase:
    """The time base of ``*_set_period_ticks``: timer ticks at ``tick_hz``."""
    return time_base("ticks", Fraction(tick_hz), polytope, word)


def seconds_time_base(polytope: Polytope, word: WordSize) -> TimeBase:
    """The time base of ``*_set_period``: h (s) as an unsigned Q0.F with the largest F that holds h_max."""
    frac = math.floor(math.log2((2**32 - 1) / polytope.h_max))
    while Fraction(polytope.h_max) * Fraction(2) ** frac >= 2**32:
        frac -= 1
    return time_base("h", Fraction(2) ** min(frac, 62), polytope, word)


def seconds_frac_bits(base: TimeBase) -> int:
    """F of the seconds time base (rate = 2^F)."""
    return base.rate.numerator.bit_length() - 1


def period_fraction(count: int, base: TimeBase, word: WordSize) -> tuple[int, int]:
    """s̃ (an integer in [0, 2^A]) for the count ``count``, and the flags.

    A count below ``lowest`` schedules at h_min (s̃ = 0) with ``FLAG_H_BELOW_RANGE``, above
    ``highest`` at h_max (s̃ = 2^A) with ``FLAG_H_ABOVE_RANGE``, as the floating-point targets do.
    """
    one = 1 << word.alpha_bits
    if count < base.lowest:
        return 0, FLAG_H_BELOW_RANGE
    if count > base.highest:
        return one, FLAG_H_ABOVE_RANGE
    if base.scale == 0:
        return 0, FLAG_OK
    fraction = round_shift(count * base.scale - base.offset, base.shift)
    return min(max(fraction, 0), one), FLAG_OK


def reduced_alpha(fraction: int, order: int, word: WordSize) -> list[int]:
    """α̃ of the reduced simplex (N + 1 entries, each ≥ 0, summing to 2^A) from s̃."""
    bits = word.alpha_bits
    powers = [1 << bits, fraction]
    for _ in range(2, order + 1):
        powers.append(round_shift(powers[-1] * fraction, bits))
    return [powers[n] - powers[n + 1] for n in range(order)] + [powers[order]]


def grid_alpha(fraction: int, num_periods: int, word: WordSize) -> list[int]:
    """α̃ of the grid of ``num_periods`` periods (each ≥ 0, summing to 2^A) from s̃: the hat functions."""
    bits, intervals = word.alpha_bits, num_periods - 1
    scaled = fraction * intervals
    i = min(scaled >> bits, intervals - 1)
    t = scaled - (i << bits)
    alpha = [0] * num_periods
    alpha[i], alpha[i + 1] = (1 << bits) - t, t
    return alpha


def alpha_of_fraction(fraction: int, polytope: Polytope, word: WordSize) -> list[int]:
    """α̃ (integers summing to 2^A, vertex order of the design) for the fraction s̃."""
    check_polytope(polytope)
    if polytope.num_vertices == 1:
        return [1 << word.alpha_bits]
    if polytope.kind == "grid":
        return grid_alpha(fraction, polytope.num_vertices, word)
    return reduced_alpha(fraction, polytope.order, word)


def integer_alpha(count: int, base: TimeBase, polytope: Polytope, word: WordSize) -> tuple[list[int], int]:
    """α̃ for a period count, and the flags."""
    fraction, flags = period_fraction(count, base, word)
    return alpha_of_fraction(fraction, polytope, word), flags


def check_polytope(polytope: Polytope) -> None:
    """Refuse a polytope the fixed-point α(h) does not implement (the full box with more than one vertex)."""
    if polytope.num_vertices > 1 and polytope.kind not in ("reduced", "grid"):
        raise SpecError("sampling.polytope = \"full\": the fixed-point emit implements the reduced simplex "
                        "and the grid only; use polytope = \"reduced\" or \"grid\", or a floating-point "
                        "--precision")


def fraction_error_bound(base: TimeBase, word: WordSize, polytope: Polytope) -> Fraction:
    """A bound on |s̃ − s| over every count in range (the constants' error plus the final rounding)."""
    if base.scale == 0:
        return Fraction(0)
    t_min = Fraction(polytope.h_min) * base.rate
    span = Fraction(polytope.h_max) * base.rate - t_min
    unit = Fraction(1 << (word.alpha_bits + base.shift))
    slope = abs(Fraction(base.scale) / unit - 1 / span)
    intercept = abs(Fraction(base.offset) / unit - t_min / span)
    return base.highest * slope + intercept + Fraction(1, 1 << (word.alpha_bits + 1))


def alpha_error_bound(base: TimeBase, word: WordSize, polytope: Polytope) -> float:
    """A bound on max_i |α̃_i/2^A − α_i(h)| for every count (in range or clamped) of ``base``.

    With e_s the bound on |s̃ − s| and ε = 2^-(A+1) the rounding of a product, |p_n − s^n| ≤ e_n with
    e_1 = e_s, e_n = e_(n−1) + e_s + ε (|s̃|, |s| ≤ 1); α_1 is off by at most e_1, α_n by e_(n−1) + e_n,
    α_(N+1) by e_N. Counts out of range give s̃ = 0 or 2^A exactly, the end they are scheduled at.
    """
    check_polytope(polytope)
    if polytope.num_vertices == 1:
        return 0.0
    fraction_error = fraction_error_bound(base, word, polytope)
    if polytope.kind == "grid":  # α̃/2^A is the hat function at s̃/2^A, M-Lipschitz in s
        return float(fraction_error * (polytope.num_vertices - 1)) * (1 + 1e-15)
    rounding = Fraction(1, 1 << (word.alpha_bits + 1))
    errors = [Fraction(0), fraction_error]
    for _ in range(2, polytope.order + 1):
        errors.append(errors[-1] + fraction_error + rounding)
    order = polytope.order
    worst = max([errors[1]] + [errors[n - 1] + errors[n] for n in range(2, order + 1)] + [errors[order]])
    return float(worst) * (1 + 1e-15)  # the float conversion rounds; stay above
