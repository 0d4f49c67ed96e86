"""Closed-loop equivalence of the generated C and the Python reference controller.

The same closed loop runs twice with the same period profile: once with the C controller compiled
through cffi (API mode), once with ``LPVController``; u is compared at every step. The controllers
are emitted with the spec's signals, so the C clamps u to the actuator limits as the Python does;
the saturated runs use limits tight enough that the clamp acts on a few per cent of the steps.
"""

import dataclasses
import math

import numpy as np
import pytest
from cbuild import build_c_controller
from conftest import cached_design, pendulum_spec_text, servo_spec_text, servo_weights

from lpvgen import analysis as sim
from lpvgen.analysis.plants import model_plant
from lpvgen.codegen import emit_c
from lpvgen.spec.document import parse_spec
from lpvgen.spec.signals import Signal
from lpvgen.synthesis.controller import FLAG_U_SATURATED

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


def _compare(design, plant, reference, precision, tmp_path, duration, tolerance, force_limit=None,
             steps=STEPS):
    """C against Python; with ``force_limit`` both clamp u to ±force_limit instead of the spec's limits."""
    prefix = design.name
    out = tmp_path / f"{prefix}_{precision}"
    signals, controller = design.spec.signals, design.controller
    if force_limit is not None:
        signals = dataclasses.replace(signals, inputs=(Signal("force", "N", -force_limit, force_limit),))
        controller = controller.with_output_limits(signals.input_limits)
    emit_c(design.controller, out, prefix=prefix, precision=precision, signals=signals)
    c_controller = build_c_controller(out, prefix)
    poly = design.polytope
    outside = (0.5 * poly.h_min, 1.5 * poly.h_max)
    run_c = _run(plant, c_controller, MixedProfile(poly.h_min, poly.h_max, outside), duration, reference)
    run_py = _run(plant, controller, MixedProfile(poly.h_min, poly.h_max, outside), duration, reference)
    assert len(run_c.u) == len(run_py.u) >= steps
    np.testing.assert_array_equal(run_c.h, run_py.h)
    np.testing.assert_array_equal(run_c.flags, run_py.flags)
    assert np.any(run_c.flags != 0), "the profile must leave the design range"
    error = np.abs(run_c.u - run_py.u) / (1.0 + np.abs(run_py.u))
    assert error.max() <= tolerance, error.max()
    assert np.all(np.isfinite(run_c.x)) and np.abs(run_c.x).max() < 1e3
    return run_c, run_py, error.max()


def _duration(design, steps=STEPS):
    # ``steps`` samples, each at most h_max (the outside periods are longer, so use the mean safely).
    return steps * 0.5 * (design.polytope.h_min + design.polytope.h_max) * 1.25


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-12), ("single", 1e-4)])
def test_linear_pendulum_closed_loop_c_equals_python(pendulum_design, tmp_path, precision, tolerance):
    plant = model_plant("t_pendulum", linear=True)
    reference = sim.square_reference(0.1, 8.0)
    _compare(pendulum_design, plant, reference, precision, tmp_path, _duration(pendulum_design), tolerance)


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-12), ("single", 1e-4)])
def test_nonlinear_pendulum_closed_loop_c_equals_python(pendulum_design, tmp_path, precision, tolerance):
    plant = model_plant("t_pendulum", linear=False)
    reference = sim.square_reference(0.1, 8.0)
    _compare(pendulum_design, plant, reference, precision, tmp_path, _duration(pendulum_design), tolerance)


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-12), ("single", 1e-4)])
def test_saturated_pendulum_closed_loop_c_equals_python(pendulum_design, tmp_path, precision, tolerance):
    limit = 0.15  # N: this run asks for up to 0.17 N
    plant = model_plant("t_pendulum", linear=True)
    steps = 2000  # the constant and sine segments of the profile; steps of θ at 0, 2 and 4 s
    run_c, run_py, _ = _compare(pendulum_design, plant, sim.square_reference(0.05, 4.0), precision, tmp_path,
                                _duration(pendulum_design, steps), tolerance, force_limit=limit, steps=steps)
    saturated = (run_py.flags & FLAG_U_SATURATED) != 0
    np.testing.assert_array_equal(saturated, np.abs(run_py.u[:, 0]) == limit)
    assert 0.001 < saturated.mean() < 0.2, saturated.mean()
    assert np.abs(run_c.u).max() == pytest.approx(limit, rel=1e-7)


def test_pendulum_spec_limits_reach_the_c(pendulum_design, tmp_path):
    out = tmp_path / "emitted"
    emit_c(pendulum_design.controller, out, prefix="t_pendulum", signals=pendulum_design.spec.signals)
    c_controller = build_c_controller(out, "t_pendulum")
    # A large θ error drives u far beyond the model's ±1 N: clamped, flagged, as in Python.
    y = np.array([0.0, 0.0, 2.0])
    for controller in (c_controller, pendulum_design.controller):
        controller.reset()
        for _ in range(50):
            u = controller.step(y, pendulum_design.polytope.h_min)
        assert u[0] == 1.0 or u[0] == -1.0
        assert controller.flags & FLAG_U_SATURATED
        controller.set_period(pendulum_design.polytope.h_min)
        assert controller.flags == 0  # set_period starts the flags afresh
    pendulum_design.controller.reset()


@pytest.mark.parametrize("offset", [1e-10, -1e-10, 2.9e-12, -2.9e-12, 0.0])
def test_period_just_past_an_end_is_scheduled_there_without_a_flag(pendulum_design, tmp_path, offset):
    out = tmp_path / "emitted"
    emit_c(pendulum_design.controller, out, prefix="t_pendulum", signals=pendulum_design.spec.signals)
    c_controller = build_c_controller(out, "t_pendulum")
    poly = pendulum_design.polytope
    within = abs(offset) <= 1e-9 * poly.h_max
    for end, flag in ((poly.h_min, 1), (poly.h_max, 2)):
        h = end + offset
        outside = (h < poly.h_min) if end == poly.h_min else (h > poly.h_max)
        for controller in (c_controller, pendulum_design.controller):
            flags = controller.set_period(h)
            assert flags == (flag if outside and not within else 0), (end, offset, flags)
            assert controller.period == (end if within or outside else h)
    pendulum_design.controller.reset()


SERVO = servo_spec_text('h_min = 0.01\nh_max = 0.03\ntaylor_order = 2\npolytope = "full"',
                        "[problem.input_filter]\nbandwidth = 30.0\n" + servo_weights("-0.03"))


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-12), ("single", 1e-4)])
def test_general_kind_design_closed_loop_c_equals_python(tmp_path, precision, tolerance):
    design = cached_design(SERVO)
    spec = design.spec.problem.plant
    plant = sim.LinearPlant(spec.A, spec.Bu, spec.Cy, spec.Dyu)
    x0 = np.array([0.3, -0.1])
    # General kind: the controller sees y only; the initial state excites the loop.
    prefix = design.name
    out = tmp_path / prefix
    emit_c(design.controller, out, prefix=prefix, precision=precision, signals=design.spec.signals)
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


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-12), ("single", 1e-4)])
def test_antiwindup_saturated_closed_loop_c_equals_python(pendulum_antiwindup_design, tmp_path, precision,
                                                          tolerance):
    # θ steps of 0.1 rad ask for up to 0.17 N; clamped at ±0.12 N (E does not depend on the size of
    # the limits: the LMIs are homogeneous in it) the clamp and the anti-windup term act on many steps
    design = pendulum_antiwindup_design
    assert design.controller.anti_windup is not None
    plant = model_plant("t_pendulum", linear=True)
    steps = 2000
    limit = 0.12
    run_c, run_py, _ = _compare(design, plant, sim.square_reference(0.05, 4.0), precision, tmp_path,
                                _duration(design, steps), tolerance, force_limit=limit, steps=steps)
    saturated = (run_py.flags & FLAG_U_SATURATED) != 0
    assert saturated.mean() > 0.02, saturated.mean()
    assert np.abs(run_c.u).max() == pytest.approx(limit, rel=1e-7)


def test_antiwindup_changes_the_c_state_only_while_saturated(pendulum_design, pendulum_antiwindup_design,
                                                             tmp_path):
    # the same linear design: without a clamp the two C controllers are the same controller
    h = pendulum_design.polytope.h_min
    outputs = []
    for name, design in (("plain", pendulum_design), ("aw", pendulum_antiwindup_design)):
        out = tmp_path / name
        emit_c(design.controller, out, prefix="t_pendulum", signals=design.spec.signals)
        c_controller = build_c_controller(out, "t_pendulum")
        small = [c_controller.step(np.array([1e-4 * math.sin(k / 50), 0.0, 0.0]), h)[0] for k in range(300)]
        large = [c_controller.step(np.array([0.0, 0.0, 2.0]), h)[0] for _ in range(50)]
        outputs.append((np.array(small), c_controller.state))
        assert max(abs(u) for u in large) == 1.0
        # the single-pass {prefix}_step against the reference's step, through the saturation
        python = design.controller
        python.reset()
        for k in range(300):
            python.step(np.array([1e-4 * math.sin(k / 50), 0.0, 0.0]), h)
        for _ in range(50):
            python.step(np.array([0.0, 0.0, 2.0]), h)
        scale = np.abs(python.state).max()
        np.testing.assert_allclose(c_controller.state, python.state, rtol=0, atol=1e-12 * scale)
        python.reset()
    np.testing.assert_allclose(outputs[0][0], outputs[1][0], rtol=0, atol=1e-13)
    assert np.abs(outputs[0][1] - outputs[1][1]).max() > 1e-3  # the clamp changed the AW state
