"""A fixed-point controller (the C through cffi, or the Python reference) behind the real-valued API.

:class:`RealValuedController` converts as firmware does: the period h (s) to timer ticks
(``round(h·tick_hz)``), each real input to its word (rounded to nearest, saturated to the word: an
ADC) and the output words back to real values. With it the closed-loop simulator
(:func:`lpvgen.analysis.run_loop`) runs a fixed-point controller like a floating-point one.
"""

import numpy as np

from lpvgen.codegen.fixedpoint.plan import FixedPointPlan


class RealValuedController:
    """``set_period(h)``, ``output(y)``, ``update(y)``, ``reset()`` in real units over a word controller.

    Parameters
    ----------
    words : object
        A :class:`~lpvgen.codegen.fixedpoint.reference.FixedPointController` or a
        :class:`~lpvgen.codegen.fixedpoint.cffi_build.FixedCController`.
    plan : FixedPointPlan
        Its plan (formats, tick rate).
    """

    def __init__(self, words, plan: FixedPointPlan) -> None:
        self.words = words
        self.plan = plan
        self._fracs = np.array([f.frac for f in plan.y_formats], dtype=float)
        self._u_fracs = np.array([f.frac for f in plan.u_formats], dtype=float)
        self.ticks: list[int] = []

    def reset(self) -> None:
        """Zero state, scheduled at h_min."""
        self.words.reset()
        self.ticks = []

    def set_period(self, h: float) -> int:
        """Schedule at the tick count nearest to ``h`` (s); returns the flags."""
        ticks = int(min(max(round(h * float(self.plan.ticks.rate)), 0), 2**32 - 1))
        self.ticks.append(ticks)
        return self.words.set_period_ticks(ticks)

    def to_words(self, y: np.ndarray) -> np.ndarray:
        """Real inputs to words: round to nearest, saturate to the word."""
        word = self.plan.word
        scaled = np.rint(np.ldexp(np.asarray(y, dtype=float), self._fracs.astype(int)))
        return np.clip(scaled, word.word_min, word.word_max).astype(np.int64)

    def output(self, y: np.ndarray) -> np.ndarray:
        """u (real units) from real inputs."""
        return np.ldexp(self.words.output(self.to_words(y)).astype(float), -self._u_fracs.astype(int))

    def update(self, y: np.ndarray) -> int:
        """The state update from real inputs; returns the flags."""
        return self.words.update(self.to_words(y))

    @property
    def flags(self) -> int:
        """The flags held."""
        return self.words.flags
