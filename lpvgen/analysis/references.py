"""References of the closed-loop runs: ``r(t)``, one entry per tracked signal."""

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lpvgen.runtime.errors import SpecError


@dataclass(frozen=True)
class SquareReference:
    """A square reference: ``+amplitude`` for the first half of each period, then ``−amplitude``.

    Attributes
    ----------
    amplitude : float
        Level, in the unit of the tracked signal.
    period_s : float
        Period (s).
    gains : tuple of float
        One entry per reference channel; channel ``i`` is ``gains[i]`` times the square wave.
    """

    amplitude: float
    period_s: float
    gains: tuple[float, ...] = (1.0,)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise SpecError(f"reference.period_s = {self.period_s!r}: must be a finite duration > 0 (s)")

    def __call__(self, t: float) -> np.ndarray:
        """The reference vector at time ``t`` (s)."""
        level = self.amplitude if math.fmod(t, self.period_s) < 0.5 * self.period_s else -self.amplitude
        return level * np.asarray(self.gains, dtype=float)


def square_reference(amplitude: float, period_s: float,
                     channels: int | Sequence[float] = 1) -> SquareReference:
    """A square reference of ±``amplitude`` with period ``period_s`` (s).

    Parameters
    ----------
    amplitude : float
        Level, in the unit of the tracked signal; the wave starts at ``+amplitude``.
    period_s : float
        Period (s).
    channels : int or sequence of float
        Number of reference channels that all carry the wave, or one gain per channel (e.g.
        ``(0.0, 1.0)`` for a controller that tracks two signals and should move only the second).
    """
    gains = (1.0,) * channels if isinstance(channels, int) else tuple(float(g) for g in channels)
    return SquareReference(float(amplitude), float(period_s), gains)
