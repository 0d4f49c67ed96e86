"""The switching class of the period sequences a design's guarantee is for (``max_rate``, ``dwell``).

A scheduler changes the period h from sample to sample. Without ``max_rate`` and ``dwell`` the class is
arbitrary switching: any sequence in [h_min, h_max]. ``max_rate = ν`` (s per sample) admits only
sequences with ``|h_(k+1) − h_k| <= ν``; ``dwell = D`` (samples) only sequences that hold h for at
least D samples after each change (the first value is not a change: it may be left at any sample).
Both together admit the sequences that satisfy both. docs/lyapunov.md says what each proof covers.
"""

from dataclasses import dataclass

import numpy as np

#: The kinds of :attr:`SwitchingClass.kind`, as design.json writes them.
KINDS = ("arbitrary", "rate_bounded", "dwell", "rate_bounded_dwell")
#: Relative slack of the rate check: a step within ``max_rate·(1 + RATE_SLACK)`` is inside the bound
#: (a period computed as ``h + ν`` in floating point may exceed it by an ulp).
RATE_SLACK = 1e-9


@dataclass(frozen=True)
class SwitchingClass:
    """The admissible period sequences: a rate bound (s per sample) and a dwell time (samples), each optional.

    Attributes
    ----------
    max_rate : float or None
        ``|h_(k+1) − h_k| <= max_rate``; None: no bound.
    dwell : int or None
        h held for at least ``dwell`` samples after each change; None: no dwell time.
    """

    max_rate: float | None = None
    dwell: int | None = None

    @property
    def kind(self) -> str:
        """One of :data:`KINDS`."""
        if self.max_rate is not None:
            return "rate_bounded_dwell" if self.dwell is not None else "rate_bounded"
        return "dwell" if self.dwell is not None else "arbitrary"

    @property
    def arbitrary(self) -> bool:
        """Whether every sequence in [h_min, h_max] is admitted."""
        return self.kind == "arbitrary"

    def describe(self) -> str:
        """The class in words: "arbitrary switching", "rate-bounded switching, |h_(k+1) - h_k| <= 1e-4 s"."""
        parts = []
        if self.max_rate is not None:
            parts.append(f"|h_(k+1) - h_k| <= {self.max_rate:.6g} s")
        if self.dwell is not None:
            parts.append(f"h held >= {self.dwell} samples after each change")
        if not parts:
            return "arbitrary switching"
        name = {"rate_bounded": "rate-bounded", "dwell": "dwell-time",
                "rate_bounded_dwell": "rate-bounded dwell-time"}[self.kind]
        return f"{name} switching, " + " and ".join(parts)

    def to_dict(self) -> dict:
        """design.json's ``switching``: ``{"kind": …, "max_rate": …, "dwell": …}`` (None: no bound)."""
        return {"kind": self.kind, "max_rate": self.max_rate, "dwell": self.dwell}

    def violations(self, periods) -> int:
        """Sample-to-sample changes of ``periods`` outside the class (each counted once).

        A change is outside when it is larger than ``max_rate``, or when it comes fewer than ``dwell``
        samples after the previous change (the first change is measured from nothing: the initial
        value may be left at any sample).
        """
        h = np.asarray(periods, dtype=float)
        if h.size < 2 or self.arbitrary:
            return 0
        bad = np.zeros(h.size - 1, dtype=bool)
        if self.max_rate is not None:
            bad |= np.abs(np.diff(h)) > self.max_rate * (1.0 + RATE_SLACK)
        if self.dwell is not None:
            changes = np.flatnonzero(h[1:] != h[:-1]) + 1
            early = changes[1:][np.diff(changes) < self.dwell]
            bad[early - 1] = True
        return int(np.count_nonzero(bad))

    def admits(self, periods) -> bool:
        """Whether the sequence ``periods`` is in the class."""
        return self.violations(periods) == 0


ARBITRARY = SwitchingClass()
