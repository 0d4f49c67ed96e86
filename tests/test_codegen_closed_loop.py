"""Closed-loop equivalence of the generated C and the Python reference controller (issue 6).

The same closed loop runs twice with the same period profile: once with the C controller compiled
through cffi (API mode), once with ``LPVController``; u is compared at every step.
"""

import math

import numpy as np
import pytest
from cbuild import build_c_controller
from conftest import cached_design, pendulum_spec_text, servo_spec_text

from lpvgen import analysis as sim
from lpvgen.codegen import emit_c
from lpvgen.models import t_pendulum
from lpvgen.spec import parse_spec

STEPS = 10_000


class MixedProfile:
    """Constant, sine, square and random segments, with periods outside [h_min, h_max] mixed in.

    The plant always advances by the true period; the controller clamps it and flags it.
    """

    def __init__(self, h_min: float, h_max: float, outside: tuple[float, float], seed: int = 0):
        self.h_lo, self.h_hi = h_min, h_max
        self.outside = outside
        self.rng = np.random.default_rng(seed)
        self.values = {}

    @property
    def h_min(self) -> float:
        return min(self.h_lo, self.outside[0])

    @property
    def h_max(self) -> float:
        return max(self.h_hi, self.outside[1])

    def period(self, k: int, t: float) -> float:
        if k not in self.values:
            mid, amp = 0.5 * (self.h_lo + self.h_hi), 0.5 * (self.h_hi - self.h_lo)
            segment = (k // 1000) % 5
            if segment == 0:
                value = self.h_lo
            elif segment == 1:
                value = mid + amp * math.sin(2 * math.pi * k / 700)
            elif segment == 2:
                value = self.h_lo if (k // 150) % 2 == 0 else self.h_hi
            elif segment == 3:
                value = float(self.rng.uniform(self.h_lo, self.h_hi))
            else:  # outside the design range, both sides
                value = self.outside[(k // 37) % 2]
            self.values[k] = value
        return self.values[k]


def _run(plant, controller, profile, duration, reference):
    return sim.run_loop(plant, controller, profile, duration, reference, state_limit=None)


def _compare(design, plant, reference, precision, tmp_path, duration, tolerance):
    prefix = design.name
    out = tmp_path / f"{prefix}_{precision}"
    emit_c(design.controller, out, prefix=prefix, precision=precision)
    c_controller = build_c_controller(out, prefix)
    poly = design.polytope
    outside = (0.5 * poly.h_min, 1.5 * poly.h_max)
    run_c = _run(plant, c_controller, MixedProfile(poly.h_min, poly.h_max, outside), duration, reference)
    run_py = _run(plant, design.controller, MixedProfile(poly.h_min, poly.h_max, outside), duration, reference)
    assert len(run_c.u) == len(run_py.u) >= STEPS
    np.testing.assert_array_equal(run_c.h, run_py.h)
    np.testing.assert_array_equal(run_c.flags, run_py.flags)
    assert np.any(run_c.flags != 0), "the profile must leave the design range"
    error = np.abs(run_c.u - run_py.u) / (1.0 + np.abs(run_py.u))
    assert error.max() <= tolerance, error.max()
    assert np.all(np.isfinite(run_c.x)) and np.abs(run_c.x).max() < 1e3
    return run_c, run_py, error.max()


def _duration(design):
    # STEPS samples, each at most h_max (the outside periods are longer, so use the mean safely).
    return STEPS * 0.5 * (design.polytope.h_min + design.polytope.h_max) * 1.25


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-12), ("single", 1e-4)])
def test_linear_pendulum_closed_loop_c_equals_python(pendulum_design, tmp_path, precision, tolerance):
    plant = t_pendulum.simulation_plant(linear=True)
    reference = sim.square_reference(0.1, 8.0)
    _compare(pendulum_design, plant, reference, precision, tmp_path, _duration(pendulum_design), tolerance)


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-12), ("single", 1e-4)])
def test_nonlinear_pendulum_closed_loop_c_equals_python(pendulum_design, tmp_path, precision, tolerance):
    plant = t_pendulum.simulation_plant(linear=False)
    reference = sim.square_reference(0.1, 8.0)
    _compare(pendulum_design, plant, reference, precision, tmp_path, _duration(pendulum_design), tolerance)


SERVO = servo_spec_text('h_min = 0.01\nh_max = 0.03\ntaylor_order = 2\npolytope = "full"', """[problem.input_filter]
bandwidth = 30.0
[[weights.input]]
gain = 1.0
[[weights.input]]
gain = 1.0
[[weights.output]]
gain = 0.5
zeros = [-3.0]
poles = [-0.03]
[[weights.output]]
gain = 1.0
""")


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-12), ("single", 1e-4)])
def test_general_kind_design_closed_loop_c_equals_python(tmp_path, precision, tolerance):
    design = cached_design(SERVO)
    spec = design.spec.problem.plant
    plant = sim.LinearPlant(spec.A, spec.Bu, spec.Cy, spec.Dyu)
    x0 = np.array([0.3, -0.1])
    # General kind: the controller sees y only; the initial state excites the loop.
    prefix = design.name
    out = tmp_path / prefix
    emit_c(design.controller, out, prefix=prefix, precision=precision)
    c_controller = build_c_controller(out, prefix)
    poly = design.polytope
    outside = (0.5 * poly.h_min, 1.5 * poly.h_max)
    duration = _duration(design)
    run_c = sim.run_loop(plant, c_controller, MixedProfile(poly.h_min, poly.h_max, outside), duration, None,
                         x0=x0, state_limit=None)
    run_py = sim.run_loop(plant, design.controller, MixedProfile(poly.h_min, poly.h_max, outside), duration,
                          None, x0=x0, state_limit=None)
    assert len(run_c.u) >= STEPS
    error = np.abs(run_c.u - run_py.u) / (1.0 + np.abs(run_py.u))
    assert error.max() <= tolerance, error.max()
    assert np.abs(run_c.x[-1]).max() < 1e-3 * np.abs(x0).max()  # the loop regulated x0 away
    del spec


def test_pendulum_design_spec_is_the_bundled_example(pendulum_design):
    assert pendulum_design.spec.source == pendulum_spec_text()
    assert parse_spec(pendulum_spec_text()).name == "t_pendulum"
