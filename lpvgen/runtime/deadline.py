"""One clock for the whole design: ``synthesis.time_limit`` covers every solve together.

Before, each SDP got the full ``time_limit``; a design runs a dozen solves (presolve, γ, back-off,
one reconstruction per vertex, retries), so it could take many times the limit.
"""

import time
from dataclasses import dataclass


@dataclass(frozen=True)
class Deadline:
    """A point in time (``time.monotonic``) by which the design must end.

    Attributes
    ----------
    limit : float
        The whole budget (s), for messages.
    end : float
        ``time.monotonic()`` at which it runs out.
    """

    limit: float
    end: float

    @classmethod
    def after(cls, seconds: float) -> "Deadline":
        """The deadline ``seconds`` from now."""
        return cls(float(seconds), time.monotonic() + float(seconds))

    def remaining(self) -> float:
        """Seconds left (0 once expired)."""
        return max(0.0, self.end - time.monotonic())

    def expired(self) -> bool:
        """Whether the time is up."""
        return self.remaining() <= 0.0


def seconds_left(time_limit: "float | Deadline | None") -> float | None:
    """The time a solve may take: a Deadline's remainder, a plain per-solve limit, or None (no limit)."""
    return time_limit.remaining() if isinstance(time_limit, Deadline) else time_limit
