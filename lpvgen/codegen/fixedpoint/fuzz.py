"""Random replay of a fixed-point controller against the exact one: inputs anywhere in range.

:func:`fuzz_against_exact` drives the fixed-point controller(s) and the exact controller (float64
arithmetic, the exact α(h) of h = ticks / tick_hz, no actuator clamp; with the static anti-windup its
update sees the clamp, as the fixed-point one does) with the same uniformly random
input words in range and random tick counts in range (held for 1 to 49 samples), and measures
``max |u_fixed − u_exact|`` per output against the plan's proved bound, u_fixed being the output
words before the actuator clamp (the accumulator rounded; the bound is on it, and the clamp is
1-Lipschitz). Every fixed-point controller given must agree bit for bit with the first (the Python
reference). Used by tests/codegen/test_fixed_point_c.py (10⁴ steps) and benchmarks/fixedpoint_fuzz.py
(10⁶).
"""

from dataclasses import dataclass

import numpy as np

from lpvgen.codegen.fixedpoint.plan import FixedPointPlan
from lpvgen.codegen.fixedpoint.reference import FixedPointController
from lpvgen.synthesis.controller import FLAG_STATE_OVERFLOW, LPVController


@dataclass(frozen=True)
class FuzzResult:
    """What a fuzz run measured.

    Attributes
    ----------
    steps : int
    worst : ndarray
        max |u_fixed − u_exact| per output (the fixed-point u without the actuator clamp).
    bound : ndarray
        The plan's proved bound per output.
    overflow_steps : int
        Steps at which a state or an unclamped output saturated (FLAG_STATE_OVERFLOW).
    mismatch_step : int or None
        The first step at which another controller differed from the reference (None: bit-exact).
    """

    steps: int
    worst: np.ndarray
    bound: np.ndarray
    overflow_steps: int
    mismatch_step: int | None

    @property
    def ratio(self) -> np.ndarray:
        """measured / bound per output."""
        return self.worst / self.bound


def fuzz_against_exact(plan: FixedPointPlan, controller: LPVController, others=(), steps: int = 10_000,
                       seed: int = 0) -> FuzzResult:
    """Replay random in-range inputs and periods (see the module docstring).

    Parameters
    ----------
    plan : FixedPointPlan
        The fixed-point controller.
    controller : LPVController
        The exact controller the plan was made of.
    others : sequence
        Further word controllers of the same plan (e.g. the C through cffi), compared bit for bit
        with the Python reference (clamps included).
    steps : int
        Samples.
    seed : int
        Seed of the inputs and periods.

    Returns
    -------
    FuzzResult
    """
    rng = np.random.default_rng(seed)
    reference = FixedPointController(plan)
    exact = LPVController(controller.polytope, controller.vertices, controller.input_names,
                          controller.output_names,
                          controller.output_limits if controller.anti_windup is not None else (),
                          anti_windup=controller.anti_windup)
    for other in others:
        other.reset()
    low = np.array([f.low for f in plan.y_formats])
    high = np.array([f.high for f in plan.y_formats])
    lsb_y = np.array([f.lsb for f in plan.y_formats])
    lsb_u = np.array([f.lsb for f in plan.u_formats])
    worst = np.zeros(plan.nu)
    overflow, mismatch, hold = 0, None, 0
    for k in range(steps):
        if hold == 0:
            ticks = int(rng.integers(plan.ticks.lowest, plan.ticks.highest + 1))
            reference.set_period_ticks(ticks)
            for other in others:
                other.set_period_ticks(ticks)
            exact.set_period(ticks / float(plan.ticks.rate))
            hold = int(rng.integers(1, 50))
        hold -= 1
        y = rng.integers(low, high + 1)
        u_reference = reference.step(y)
        for other in others:
            if mismatch is None and not (np.array_equal(other.step(y), u_reference)
                                         and np.array_equal(other.x, reference.x)
                                         and other.flags == reference.flags):
                mismatch = k
        values = y * lsb_y
        u_exact = exact.output_unclamped(values)
        exact.update(values)
        worst = np.maximum(worst, np.abs(reference.u_unclamped * lsb_u - u_exact))
        if reference.flags & FLAG_STATE_OVERFLOW:
            overflow += 1
    return FuzzResult(steps, worst, np.asarray(plan.error_output, float), overflow, mismatch)
