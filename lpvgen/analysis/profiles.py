"""Sampling-period profiles: the period ``h_k`` (s) a loop is given at each sample.

A profile is any object with ``h_min``, ``h_max`` and ``period(k, t)`` (:class:`PeriodProfile`). The
constructors :func:`constant_period`, :func:`sine_period` (paper Fig. 7), :func:`square_period`
(Fig. 8), :func:`random_period` and :func:`jitter_period` build the standard ones;
:func:`profile_by_name` picks one by the name ``lpvgen simulate --profile`` takes.
"""

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from lpvgen.runtime.errors import SpecError


class PeriodProfile(Protocol):
    """A sampling-period profile: the period ``h_k`` (s) of sample ``k`` taken at time ``t_k``."""

    @property
    def h_min(self) -> float:
        """Smallest period the profile can give (s)."""

    @property
    def h_max(self) -> float:
        """Largest period the profile can give (s)."""

    def period(self, k: int, t: float) -> float:
        """The interval (s) from sample ``k``, taken at ``t`` (s), to sample ``k + 1``."""


def _check_period_value(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise SpecError(f"profile.{name} = {value!r}: must be a finite period > 0 (s)")
    return value


def _check_period_range(h_min: float, h_max: float) -> None:
    _check_period_value("h_min", h_min)
    _check_period_value("h_max", h_max)
    if h_min > h_max:
        raise SpecError(f"profile: h_min = {h_min!r} s > h_max = {h_max!r} s; swap them")


@dataclass(frozen=True)
class ConstantPeriod:
    """A constant period ``h`` (s)."""

    h: float

    def __post_init__(self) -> None:
        _check_period_value("h", self.h)

    @property
    def h_min(self) -> float:
        """Smallest period (s)."""
        return self.h

    @property
    def h_max(self) -> float:
        """Largest period (s)."""
        return self.h

    def period(self, k: int, t: float) -> float:
        """The constant period (s)."""
        return self.h


@dataclass(frozen=True)
class SinePeriod:
    """``h(t) = mid + amp·sin(ω·t)``, with ``mid, amp`` the centre and half-width of the range.

    It starts at the middle of the range, rising, so with the paper's ω = 0.15 rad/s the period
    is largest near t = 10.5 s and smallest near t = 31.4 s, as the text about Fig. 7 describes.

    Attributes
    ----------
    h_min, h_max : float
        Period range (s).
    omega : float
        Angular frequency of the variation (rad/s). Default 0.15 (paper §V.E).

    """

    h_min: float
    h_max: float
    omega: float = 0.15

    def __post_init__(self) -> None:
        _check_period_range(self.h_min, self.h_max)
        if not (math.isfinite(self.omega) and self.omega >= 0.0):
            raise SpecError(f"profile.omega = {self.omega!r}: must be a finite frequency >= 0 (rad/s)")

    def period(self, k: int, t: float) -> float:
        """The period (s) at time ``t`` (s), clipped into [h_min, h_max] against rounding."""
        mid = 0.5 * (self.h_min + self.h_max)
        amp = 0.5 * (self.h_max - self.h_min)
        return min(max(mid + amp * math.sin(self.omega * t), self.h_min), self.h_max)


@dataclass(frozen=True)
class SquarePeriod:
    """A square wave: ``h_low`` for the first half of each ``period_s``, then ``h_high``.

    Attributes
    ----------
    h_low, h_high : float
        The two periods (s); the profile goes h_low → h_high → h_low → ...
    period_s : float
        Period of the square wave (s).

    """

    h_low: float
    h_high: float
    period_s: float

    def __post_init__(self) -> None:
        _check_period_value("h_low", self.h_low)
        _check_period_value("h_high", self.h_high)
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise SpecError(f"profile.period_s = {self.period_s!r}: must be a finite duration > 0 (s)")

    @property
    def h_min(self) -> float:
        """Smallest period (s)."""
        return min(self.h_low, self.h_high)

    @property
    def h_max(self) -> float:
        """Largest period (s)."""
        return max(self.h_low, self.h_high)

    def period(self, k: int, t: float) -> float:
        """``h_low`` if ``t mod period_s < period_s/2``, else ``h_high`` (s)."""
        return self.h_low if math.fmod(t, self.period_s) < 0.5 * self.period_s else self.h_high


@dataclass(frozen=True)
class RandomPeriod:
    """Piecewise-constant random levels, uniform in [h_min, h_max], a new one every ``hold_s``.

    The level of block ``j = floor(t / hold_s)`` is drawn from a generator seeded with
    ``(seed, j)``, so the profile is a pure function of ``t``.

    Attributes
    ----------
    h_min, h_max : float
        Period range (s).
    seed : int
        Non-negative seed.
    hold_s : float
        Duration of each level (s). Default 0.5.

    """

    h_min: float
    h_max: float
    seed: int = 0
    hold_s: float = 0.5

    def __post_init__(self) -> None:
        _check_period_range(self.h_min, self.h_max)
        if not (math.isfinite(self.hold_s) and self.hold_s > 0.0):
            raise SpecError(f"profile.hold_s = {self.hold_s!r}: must be a finite duration > 0 (s)")
        if self.seed < 0:
            raise SpecError(f"profile.seed = {self.seed!r}: must be >= 0")

    def period(self, k: int, t: float) -> float:
        """The level (s) of the block that contains ``t`` (s)."""
        block = int(math.floor(t / self.hold_s))
        rng = np.random.default_rng((self.seed, max(block, 0)))
        return float(rng.uniform(self.h_min, self.h_max))


@dataclass(frozen=True)
class JitterPeriod:
    """I.i.d. jitter: ``h_k`` uniform in ``[h_nominal − spread, h_nominal + spread]`` per sample.

    The draw of sample ``k`` comes from a generator seeded with ``(seed, k)``.

    Attributes
    ----------
    h_nominal : float
        Nominal period (s).
    spread : float
        Half-width of the jitter (s), ``0 <= spread < h_nominal``.
    seed : int
        Non-negative seed.

    """

    h_nominal: float
    spread: float
    seed: int = 0

    def __post_init__(self) -> None:
        _check_period_value("h_nominal", self.h_nominal)
        if not (math.isfinite(self.spread) and 0.0 <= self.spread < self.h_nominal):
            raise SpecError(f"profile.spread = {self.spread!r}: must lie in [0, h_nominal) = "
                            f"[0, {self.h_nominal!r}) s")
        if self.seed < 0:
            raise SpecError(f"profile.seed = {self.seed!r}: must be >= 0")

    @property
    def h_min(self) -> float:
        """Smallest period (s)."""
        return self.h_nominal - self.spread

    @property
    def h_max(self) -> float:
        """Largest period (s)."""
        return self.h_nominal + self.spread

    def period(self, k: int, t: float) -> float:
        """The period (s) of sample ``k``, independent of ``t``."""
        rng = np.random.default_rng((self.seed, int(k)))
        return float(rng.uniform(self.h_min, self.h_max))


def constant_period(h: float) -> ConstantPeriod:
    """A constant period ``h`` (s)."""
    return ConstantPeriod(h)


def sine_period(h_min: float, h_max: float, omega: float = 0.15) -> SinePeriod:
    """The paper's sinusoidal period between ``h_min`` and ``h_max`` (s) at ``omega`` (rad/s)."""
    return SinePeriod(h_min, h_max, omega)


def square_period(h_low: float, h_high: float, period_s: float) -> SquarePeriod:
    """The paper's square period: ``h_low`` then ``h_high`` (s), repeating every ``period_s`` (s)."""
    return SquarePeriod(h_low, h_high, period_s)


def random_period(h_min: float, h_max: float, seed: int = 0, hold_s: float = 0.5) -> RandomPeriod:
    """Random levels in [h_min, h_max] (s), a new one every ``hold_s`` (s)."""
    return RandomPeriod(h_min, h_max, seed, hold_s)


def jitter_period(h_nominal: float, spread: float, seed: int = 0) -> JitterPeriod:
    """I.i.d. per-sample jitter of ±``spread`` (s) around ``h_nominal`` (s)."""
    return JitterPeriod(h_nominal, spread, seed)


#: The profile names of :func:`profile_by_name` (and of ``lpvgen simulate --profile``).
PROFILES = ("constant", "sine", "square", "random", "jitter")


def profile_by_name(name: str, h_min: float, h_max: float, period: float | None = None, seed: int = 0,
                    sine_omega: float = 0.15, square_period_s: float = 24.0,
                    random_hold_s: float = 0.5) -> PeriodProfile:
    """The named period profile over the range [h_min, h_max] (s).

    ``constant``: ``period`` (default h_min); ``sine``: the paper's sinusoid (Fig. 7) at
    ``sine_omega``; ``square``: h_min then h_max, every ``square_period_s``; ``random``: uniform levels
    held ``random_hold_s``; ``jitter``: per-sample uniform around ``period`` (default the middle), as
    wide as the range allows.

    Raises
    ------
    SpecError
        An unknown name, a ``period`` outside the range or a negative seed (the message names the
        ``lpvgen simulate`` option).
    """
    if name not in PROFILES:
        raise SpecError(f"--profile {name!r}: use one of {', '.join(PROFILES)}")
    if period is not None and not (math.isfinite(period) and h_min <= period <= h_max):
        raise SpecError(f"--period {period!r}: must lie in the design's range [h_min, h_max] = "
                        f"[{h_min!r}, {h_max!r}] s")
    if seed < 0:
        raise SpecError(f"--seed {seed!r}: must be >= 0")
    if name == "constant":
        return constant_period(h_min if period is None else period)
    if name == "sine":
        return sine_period(h_min, h_max, sine_omega)
    if name == "square":
        return square_period(h_min, h_max, square_period_s)
    if name == "random":
        return random_period(h_min, h_max, seed, random_hold_s)
    nominal = 0.5 * (h_min + h_max) if period is None else period
    return jitter_period(nominal, min(nominal - h_min, h_max - nominal), seed)


def sample_schedule(profile: PeriodProfile, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """The sampling instants ``t_k`` and intervals ``h_k`` (s) of a profile over ``duration`` (s).

    ``t_0 = 0``, ``h_k = profile.period(k, t_k)``, ``t_{k+1} = t_k + h_k``, for every ``t_k <
    duration``; the last interval may end after ``duration``.
    """
    times, periods = [], []
    t, k = 0.0, 0
    while t < duration:
        h = float(profile.period(k, t))
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"profile gave h = {h!r} s at sample {k} (t = {t!r} s); need h > 0")
        times.append(t)
        periods.append(h)
        t += h
        k += 1
    return np.array(times), np.array(periods)
