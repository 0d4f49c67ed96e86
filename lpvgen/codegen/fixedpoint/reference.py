"""The integer-exact Python reference of the fixed-point C controller.

It does what the generated C does, operation for operation on integers, so the two agree bit for bit
(tests/codegen/test_fixed_point_c.py): the same clamping of the period count, the same α̃, the blend
``T_rj = round_shift(Σ_i α̃_i Θ_i,rj, A)``, the rows ``acc_r = Σ_j T_rj Z_j`` over ``Z = [X; Y]``, the
output ``u_i = clamp(round_shift(acc_i, s_i))`` and the update ``X_k = clamp(X_k + round_shift(acc_k, s_k))``,
the same flags. With the static anti-windup (``plan.anti_windup``) Z has nu more columns, the
clamped outputs sat(u) of the state before the update (0 while the outputs are computed, whose rows
have no coefficient there), which the state rows ``[A − I − EC, B, E]`` read. The products are numpy
int64: with the tables of :mod:`lpvgen.codegen.fixedpoint.tables` every accumulator is below
2^(2W−2) in magnitude (≤ 2^62 for q31), so no int64 operation wraps, and an integer sum is exact in
any order.
"""

import numpy as np

from lpvgen.codegen.fixedpoint.plan import FLAG_Y_OUT_OF_RANGE, FixedPointPlan
from lpvgen.codegen.fixedpoint.schedule import TimeBase, alpha_of_fraction, period_fraction
from lpvgen.synthesis.controller import FLAG_OK, FLAG_STATE_OVERFLOW


def _round_shift(values: np.ndarray, shifts: np.ndarray) -> np.ndarray:
    half = np.where(shifts > 0, np.left_shift(np.int64(1), np.maximum(shifts - 1, 0)), 0)
    return np.right_shift(values + half, shifts)


class _Polytope:
    """What :func:`integer_alpha` needs of the design's polytope."""

    def __init__(self, plan: FixedPointPlan) -> None:
        self.num_vertices = plan.num_vertices
        self.order = plan.polytope_order
        self.kind = plan.polytope_kind


class FixedPointController:
    """The fixed-point controller of a :class:`FixedPointPlan`, in integers.

    Inputs and outputs are words in the plan's Q formats (``plan.y_formats``, ``plan.u_formats``);
    ``to_words``/``to_values`` convert. ``flags`` are the C's (``LPV_FLAG_*``, plus
    :data:`~lpvgen.codegen.fixedpoint.plan.FLAG_Y_OUT_OF_RANGE`).
    """

    def __init__(self, plan: FixedPointPlan) -> None:
        self.plan = plan
        word = plan.word
        self._vertex = np.array([plan.tables.array(i) for i in range(plan.num_vertices)])
        self._shifts = np.array(plan.tables.shifts, dtype=np.int64)
        self._y_low = np.array([f.low for f in plan.y_formats], dtype=np.int64)
        self._y_high = np.array([f.high for f in plan.y_formats], dtype=np.int64)
        self._u_low = np.array([c.low for c in plan.u_clamps], dtype=np.int64)
        self._u_high = np.array([c.high for c in plan.u_clamps], dtype=np.int64)
        self._u_flag = [c.flag for c in plan.u_clamps]
        self._polytope = _Polytope(plan)
        self._word = word
        self.reset()

    # ------------------------------------------------------------------ API of the C
    def reset(self) -> None:
        """``{prefix}_init``: zero state, scheduled at h_min (the lowest tick count)."""
        self.x = np.zeros(self.plan.nx, dtype=np.int64)
        self._blend(0)  # h_min
        self.flags = FLAG_OK
        self.u_unclamped = np.zeros(self.plan.nu, dtype=np.int64)
        self._y_last: np.ndarray | None = None

    def _blend(self, fraction: int) -> None:
        self.fraction = fraction
        self.alpha = np.array(alpha_of_fraction(fraction, self._polytope, self._word), dtype=np.int64)
        blended = np.tensordot(self.alpha, self._vertex, axes=1)
        bits = np.full(blended.shape, self._word.alpha_bits, dtype=np.int64)
        self.theta = _round_shift(blended, bits)

    def set_period_ticks(self, ticks: int) -> int:
        """``{prefix}_set_period_ticks``: the period in timer ticks (uint32); returns the flags."""
        return self._set(self.plan.ticks, int(ticks))

    def set_period_q(self, h_word: int) -> int:
        """``{prefix}_set_period``: the period as an unsigned Q0.F of seconds (uint32); returns the flags."""
        return self._set(self.plan.seconds, int(h_word))

    def _set(self, base: TimeBase, count: int) -> int:
        if not 0 <= count < 1 << 32:
            raise ValueError(f"period count {count} is not a uint32")
        fraction, flags = period_fraction(count, base, self._word)
        self._blend(fraction)
        self.flags = flags
        return flags

    def _inputs(self, y: np.ndarray) -> np.ndarray:
        y = np.asarray(y, dtype=np.int64).reshape(-1)
        if y.shape != (self.plan.ny,):
            raise ValueError(f"y has {y.size} entries, the controller {self.plan.ny}")
        if np.any(y < self.plan.word.word_min) or np.any(y > self.plan.word.word_max):
            raise ValueError(f"y {y} is not a vector of {self.plan.word.word_type}")
        if np.any(y < self._y_low) or np.any(y > self._y_high):
            self.flags |= FLAG_Y_OUT_OF_RANGE
        clamped = np.zeros(self.plan.nu if self.plan.anti_windup else 0, dtype=np.int64)
        return np.concatenate([self.x, y, clamped])

    def _output_rows(self, z: np.ndarray, flags: bool = True) -> np.ndarray:
        nu = self.plan.nu
        u = _round_shift(self.theta[:nu] @ z, self._shifts[:nu])
        if flags:
            self.u_unclamped = u.copy()  # the words before any clamp (int64: < 2^62 by construction)
        for i in range(nu):
            if u[i] < self._u_low[i] or u[i] > self._u_high[i]:
                u[i] = min(max(u[i], self._u_low[i]), self._u_high[i])
                if flags:
                    self.flags |= self._u_flag[i]
        return u

    def _update_rows(self, z: np.ndarray) -> None:
        nu, word = self.plan.nu, self.plan.word
        if self.plan.anti_windup:  # sat(u) of this state, as the output computed it (no flags again)
            z = z.copy()
            z[self.plan.nx + self.plan.ny:] = self._output_rows(z, flags=False)
        increment = _round_shift(self.theta[nu:] @ z, self._shifts[nu:])
        x = self.x + increment
        clamped = np.clip(x, word.word_min, word.word_max)
        if np.any(clamped != x):
            self.flags |= FLAG_STATE_OVERFLOW
        self.x = clamped

    def output(self, y: np.ndarray) -> np.ndarray:
        """``{prefix}_output``: u words from the y words."""
        return self._output_rows(self._inputs(y))

    def update(self, y: np.ndarray) -> int:
        """``{prefix}_update``: the state update; returns the flags."""
        self._update_rows(self._inputs(y))
        return self.flags

    def step(self, y: np.ndarray) -> np.ndarray:
        """``{prefix}_step``: output then update in one pass (the y range is checked once)."""
        z = self._inputs(y)
        u = self._output_rows(z)
        self._update_rows(z)
        return u

    def step_behind_ticks(self, y: np.ndarray, ticks_last: int) -> np.ndarray:
        """``{prefix}_step_behind_ticks``: the previous update over ``ticks_last``, then the output.

        As :meth:`lpvgen.synthesis.controller.LPVController.step_behind` (``ticks_last`` is ignored
        at the first call after :meth:`reset`); returns the u words.
        """
        if self._y_last is not None:
            self.set_period_ticks(ticks_last)
            self.update(self._y_last)
        u = self.output(y)
        self._y_last = np.asarray(y, dtype=np.int64).reshape(-1).copy()
        return u

    # ------------------------------------------------------------------ conversions
    def to_words(self, y: np.ndarray) -> np.ndarray:
        """Real inputs to words (rounded to nearest, saturated to the word)."""
        word = self.plan.word
        values = np.asarray(y, float)
        return np.array([min(max(f.to_integer(float(v)), word.word_min), word.word_max)
                         for f, v in zip(self.plan.y_formats, values, strict=True)], dtype=np.int64)

    def to_values(self, u: np.ndarray) -> np.ndarray:
        """Output words to real values."""
        return np.array([f.to_value(int(v)) for f, v in zip(self.plan.u_formats, u, strict=True)])

    @property
    def state_values(self) -> np.ndarray:
        """The state in real units."""
        return np.array([f.to_value(int(v)) for f, v in zip(self.plan.x_formats, self.x, strict=True)])
