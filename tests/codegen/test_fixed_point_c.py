"""The fixed-point C (--precision q31 | q15) against the integer-exact Python reference, bit for bit.

The closed loops of the floating-point equivalence tests (linear and nonlinear pendulum, the mixed
period profile with periods outside the range, a saturated run) are run twice, with the C through
cffi and with :class:`~lpvgen.codegen.fixedpoint.reference.FixedPointController`, behind the same real-valued
adapter: every u word, state word and flag must be equal. A fuzz run with inputs anywhere in range
and random periods compares the fixed-point output with the exact controller (float64, exact α(h)):
no overflow flag, and |u_fixed − u_exact| below the proved bound.
"""

import dataclasses
import hashlib
import shutil
import subprocess

import numpy as np
import pytest
from test_codegen_closed_loop import MixedProfile
from test_fixed_point import cached_plan, fixed_spec_text, small_controller

from lpvgen import analysis as sim
from lpvgen.analysis.plants import model_plant
from lpvgen.codegen import emit_c
from lpvgen.codegen.fixedpoint.adapter import RealValuedController
from lpvgen.codegen.fixedpoint.c_source import emit_fixed_c
from lpvgen.codegen.fixedpoint.cffi_build import build_fixed_controller
from lpvgen.codegen.fixedpoint.fuzz import fuzz_against_exact
from lpvgen.codegen.fixedpoint.plan import FLAG_Y_OUT_OF_RANGE, OutputClamp, plan_fixed_point
from lpvgen.codegen.fixedpoint.reference import FixedPointController
from lpvgen.spec.signals import Signal
from lpvgen.synthesis.controller import FLAG_STATE_OVERFLOW, FLAG_U_SATURATED, LPVController
from lpvgen.synthesis.polytope import Polytope

STRICT = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Wshadow",
          "-Werror")


@pytest.fixture(scope="module")
def fixed_design():
    from conftest import cached_design

    return cached_design(fixed_spec_text())


@pytest.fixture(scope="module")
def pendulum_plan(fixed_design):
    """The q31 plan of the pendulum (its bounds take a few seconds: once per module)."""
    return cached_plan("q31")


@pytest.fixture(scope="module")
def pendulum_c(fixed_design, pendulum_plan, tmp_path_factory):
    folder = tmp_path_factory.mktemp("q31")
    return _emitted(pendulum_plan, fixed_design.controller, fixed_design.spec.signals, folder, "t_pendulum")


def _emitted(plan, controller, signals, folder, prefix):
    emit_fixed_c(plan, controller, folder, prefix=prefix, signals=signals)
    return build_fixed_controller(folder, prefix)


def _same_run(plan, c_words, py_words, plant, profile_args, duration, reference):
    runs = []
    for words in (c_words, py_words):
        adapter = RealValuedController(words, plan)
        recorder = _Recorder(adapter)
        run = sim.run_loop(plant, recorder, MixedProfile(*profile_args), duration, reference, state_limit=None)
        runs.append((run, np.array(recorder.states)))
    (run_c, x_c), (run_py, x_py) = runs
    np.testing.assert_array_equal(run_c.u, run_py.u)
    np.testing.assert_array_equal(run_c.flags, run_py.flags)
    np.testing.assert_array_equal(x_c, x_py)
    return run_py


class _Recorder:
    """Records the controller's state words after every update."""

    def __init__(self, adapter):
        self.adapter = adapter
        self.states = []

    def reset(self):
        self.adapter.reset()
        self.states = []

    def set_period(self, h):
        return self.adapter.set_period(h)

    def output(self, y):
        return self.adapter.output(y)

    def update(self, y):
        flags = self.adapter.update(y)
        self.states.append(self.adapter.words.x.copy())
        return flags


@pytest.mark.parametrize("linear", [True, False], ids=["linear", "nonlinear"])
def test_q31_closed_loop_c_equals_the_reference_bit_for_bit(fixed_design, pendulum_plan, pendulum_c, linear):
    plan, c_words = pendulum_plan, pendulum_c
    poly = fixed_design.polytope
    plant = model_plant("t_pendulum", linear=linear)
    run = _same_run(plan, c_words, FixedPointController(plan), plant,
                    (poly.h_min, poly.h_max, (0.5 * poly.h_min, 1.5 * poly.h_max)), 10.0,
                    sim.square_reference(0.1, 8.0))
    assert len(run.u) >= 5000 and np.any(run.flags & 3), "the profile must leave the period range"
    assert not np.any(run.flags & FLAG_STATE_OVERFLOW)
    assert np.max(np.abs(run.y[:, 1])) < 0.3, "the pendulum must be kept"


def test_q31_saturated_and_out_of_range_runs_are_bit_exact(fixed_design, pendulum_plan, tmp_path):
    signals = dataclasses.replace(fixed_design.spec.signals, inputs=(Signal("force", "N", -0.15, 0.15),))
    controller = fixed_design.controller.with_output_limits(signals.input_limits)
    u_format = pendulum_plan.u_formats[0]  # Q1.30 holds ±0.15 N as well as ±1 N: only the clamp changes
    clamp = OutputClamp(u_format.to_integer(-0.15), u_format.to_integer(0.15), FLAG_U_SATURATED)
    plan = dataclasses.replace(pendulum_plan, u_clamps=(clamp,))
    c_words = _emitted(plan, controller, signals, tmp_path / "c", "t_pendulum")
    poly = fixed_design.polytope

    def reference(t):  # 0.05 rad steps, then 0.45 rad: outside theta_ref's range [-0.3, 0.3]
        return np.array([0.05 if int(t / 2.0) % 2 == 0 else -0.05]) if t < 4.0 else np.array([0.45])

    run = _same_run(plan, c_words, FixedPointController(plan), model_plant("t_pendulum", linear=True),
                    (poly.h_min, poly.h_max, (0.5 * poly.h_min, 1.5 * poly.h_max)), 4.5, reference)
    saturated = (run.flags & FLAG_U_SATURATED) != 0
    assert 0 < saturated.sum() < len(run.flags)
    assert np.any(run.flags & FLAG_Y_OUT_OF_RANGE) and not np.any(run.flags[: len(run.flags) // 2]
                                                                  & FLAG_Y_OUT_OF_RANGE)


def _fuzz(plan, controller, c_words, steps, seed):
    """max |u_fixed - u_exact| per output; the C must equal the reference and nothing may overflow."""
    result = fuzz_against_exact(plan, controller, (c_words,), steps=steps, seed=seed)
    assert result.mismatch_step is None, result.mismatch_step
    assert result.overflow_steps == 0
    return result.worst


def test_fuzz_in_range_never_overflows_and_stays_below_the_proved_error_bound(fixed_design, pendulum_plan,
                                                                            pendulum_c):
    plan = pendulum_plan
    worst = _fuzz(plan, fixed_design.controller, pendulum_c, 10_000, seed=3)
    assert np.all(worst <= plan.error_output), (worst, plan.error_output)
    assert np.all(worst > 0)


@pytest.mark.parametrize("precision, limited", [("q31", True), ("q15", True), ("q15", False)])
def test_small_controller_fuzz_is_bit_exact_and_below_the_bound(tmp_path, precision, limited):
    controller, signals = small_controller()
    if not limited:  # u then has a format from its proved bound and saturates to its word only
        signals = dataclasses.replace(signals, inputs=(Signal("u", "V"),))
        controller = controller.with_output_limits((None,))
    plan = plan_fixed_point(controller, signals, 1e6, precision)
    assert (plan.u_clamps[0].flag == FLAG_U_SATURATED) == limited
    c_words = _emitted(plan, controller, signals, tmp_path / precision, "small")
    worst = _fuzz(plan, controller, c_words, 10_000, seed=4)
    assert np.all(worst <= plan.error_output), (worst, plan.error_output)
    # the bound is not vacuous here: below 1 % of the output range (q31 far below)
    assert np.all(plan.error_output < (1e-2 if precision == "q15" else 1e-6) * 2.0)


def _strict_compile(compiler, folder, *extra):
    for source in ("small.c", "lpv_fixed.c", "main.c"):
        result = subprocess.run([compiler, *STRICT, *extra, "-c", str(folder / source), "-o",
                                 str(folder / (source + ".o"))], capture_output=True, text=True)
        assert result.returncode == 0, result.stderr


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
@pytest.mark.parametrize("precision", ["q31", "q15"])
def test_fixed_point_c_is_warning_free_and_reproducible(tmp_path, compiler, precision):
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} not installed")
    controller, signals = small_controller()
    plan = plan_fixed_point(controller, signals, 1e6, precision)
    for name in ("a", "b"):
        emit_fixed_c(plan, controller, tmp_path / name, prefix="small", signals=signals)
    digest = {name: hashlib.sha256(b"".join(p.read_bytes() for p in sorted((tmp_path / name).iterdir())))
              for name in ("a", "b")}
    assert digest["a"].hexdigest() == digest["b"].hexdigest()
    _strict_compile(compiler, tmp_path / "a", "-O2")


def test_the_fixed_point_header_states_the_switching_class_in_timer_ticks(tmp_path):
    """A rate bound ν in s per sample is |Δticks| ≤ ⌊ν·tick_hz⌋ (rounded down, so that it implies ν);
    the header says the class, and a C file using the macros compiles warning-free."""
    from lpvgen.spec.switching import SwitchingClass

    controller, signals = small_controller()
    plan = plan_fixed_point(controller, signals, 1e6, "q31")
    emit_fixed_c(plan, controller, tmp_path / "c", prefix="small", signals=signals,
                 switching=SwitchingClass(2.5e-5, 4))
    header = (tmp_path / "c" / "small.h").read_text()
    assert "Switching class the design claims: rate-bounded" in header
    use = tmp_path / "c" / "use.c"
    use.write_text('#include "small.h"\n'
                   "_Static_assert(SMALL_MAX_RATE_TICKS == 25u, \"25 us at 1 MHz\");\n"
                   "_Static_assert(SMALL_DWELL == 4, \"dwell\");\n"
                   "int small_use(void) { return (int)SMALL_MAX_RATE_TICKS; }\n")
    result = subprocess.run(["gcc", *[f for f in STRICT if f != "-std=c99"], "-std=c11", "-c", str(use), "-o",
                             str(use) + ".o"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    emit_fixed_c(plan, controller, tmp_path / "any", prefix="small", signals=signals)
    assert "SMALL_MAX_RATE_TICKS 0u" in (tmp_path / "any" / "small.h").read_text()


@pytest.mark.parametrize("precision", ["q31", "q15"])
def test_no_floating_point_in_the_fixed_point_build(tmp_path, precision):
    """Cortex-M3 soft-float build: no __aeabi_f*/__aeabi_d* helper (float arithmetic) is referenced."""
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("arm-none-eabi-gcc not installed")
    controller, signals = small_controller()
    plan = plan_fixed_point(controller, signals, 1e6, precision)
    folder = tmp_path / "c"
    emit_fixed_c(plan, controller, folder, prefix="small", signals=signals)
    flags = ("-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft", "-Os", "-DNDEBUG")
    symbols = []
    for source in ("small.c", "lpv_fixed.c"):
        obj = folder / (source + ".o")
        result = subprocess.run(["arm-none-eabi-gcc", *STRICT, *flags, "-c", str(folder / source), "-o", str(obj)],
                                capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
        nm = subprocess.run(["arm-none-eabi-nm", str(obj)], capture_output=True, text=True, check=True)
        symbols += nm.stdout.split()
    assert "small_step" in symbols
    floating = [s for s in symbols if s.startswith(("__aeabi_f", "__aeabi_d", "__aeabi_i2f", "__aeabi_i2d"))]
    assert floating == []
    # the check can fail: the floating-point target referencing soft-float helpers
    emit_c(controller, tmp_path / "float", prefix="small", precision="single", signals=signals)
    obj = tmp_path / "float" / "small.o"
    subprocess.run(["arm-none-eabi-gcc", "-std=c99", *flags, "-DLPV_USE_FLOAT", "-c",
                    str(tmp_path / "float" / "small.c"), "-o", str(obj)], check=True)
    assert "__aeabi_fmul" in subprocess.run(["arm-none-eabi-nm", str(obj)], capture_output=True, text=True).stdout


def test_float_emit_ignores_output_ranges_and_tick_hz(fixed_design, tmp_path):
    """The new spec keys change nothing in the floating-point C (its output stays byte-identical)."""
    plain = dataclasses.replace(fixed_design.spec.signals,
                                outputs=tuple(Signal(s.name, s.unit) for s in fixed_design.spec.signals.outputs),
                                tracked=tuple(Signal(s.name, s.unit) for s in fixed_design.spec.signals.tracked))
    for precision in ("double", "single"):
        emit_c(fixed_design.controller, tmp_path / f"r{precision}", prefix="t_pendulum", precision=precision,
               signals=fixed_design.spec.signals)
        emit_c(fixed_design.controller, tmp_path / f"p{precision}", prefix="t_pendulum", precision=precision,
               signals=plain)
        for path in sorted((tmp_path / f"r{precision}").iterdir()):
            assert path.read_bytes() == (tmp_path / f"p{precision}" / path.name).read_bytes(), path.name


def test_cli_emits_q31_with_the_proved_bound_and_the_quantised_certificate(fixed_design, tmp_path, capsys):
    from lpvgen.cli.main import main

    path = tmp_path / "design.json"
    path.write_text(fixed_design.dumps())
    assert main(["emit", str(path), "--precision", "q31", "-o", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "q31: proved |u_fixed - u_exact| <= " in out and "quantised controller certified, γ = " in out
    header = (tmp_path / "out" / "t_pendulum.h").read_text()
    for text in ("typedef int32_t t_pendulum_q;", "#define T_PENDULUM_Y_FRAC_THETA 32",
                 "#define T_PENDULUM_U_ERROR_LSB_FORCE", "int t_pendulum_set_period_ticks(", "gamma_quantised: 1.1"):
        assert text in header, text
    assert "float" not in (tmp_path / "out" / "t_pendulum.c").read_text()
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "CMakeLists.txt", "README.md", "lpv_fixed.c", "lpv_fixed.h", "lpvgen-manifest.json", "main.c", "t_pendulum.c",
        "t_pendulum.h"]


def test_full_box_polytope_is_refused_in_fixed_point():
    from lpvgen.runtime.errors import SpecError

    controller, signals = small_controller()
    box = Polytope.build("full", 2, 0.001, 0.003)
    vertices = controller.vertices + (controller.vertices[0],)
    full = LPVController(box, vertices, controller.input_names, controller.output_names, controller.output_limits)
    with pytest.raises(SpecError, match='sampling.polytope = "full": the fixed-point emit implements the reduced'):
        plan_fixed_point(full, signals, 1e6, "q31")


@pytest.mark.parametrize("precision", ["q31", "q15"])
def test_set_period_in_seconds_words_is_bit_exact_and_alpha_within_its_bound(tmp_path, precision):
    from lpvgen.codegen.fixedpoint.schedule import alpha_error_bound, integer_alpha

    controller, signals = small_controller()
    plan = plan_fixed_point(controller, signals, 1e6, precision)
    c_words = _emitted(plan, controller, signals, tmp_path / precision, "small")
    reference = FixedPointController(plan)
    base, word = plan.seconds, plan.word
    rng = np.random.default_rng(5)
    one = 2**word.alpha_bits
    worst = 0.0
    low = np.array([f.low for f in plan.y_formats])
    high = np.array([f.high for f in plan.y_formats])
    for _ in range(2000):
        count = int(rng.integers(base.lowest - 2**20, base.highest + 2**20))
        assert reference.set_period_q(count) == c_words.set_period_q(count)
        y = rng.integers(low, high + 1)
        assert np.array_equal(reference.step(y), c_words.step(y)) and np.array_equal(reference.x, c_words.x)
        alpha, flags = integer_alpha(count, base, controller.polytope, word)
        assert sum(alpha) == one and min(alpha) >= 0
        h = min(max(count / float(base.rate), controller.polytope.h_min), controller.polytope.h_max)
        worst = max(worst, float(np.max(np.abs(np.array(alpha) / one - controller.polytope.coordinates(h)))))
    assert worst <= alpha_error_bound(base, word, controller.polytope)


def test_q31_step_behind_ticks_is_bit_exact_and_gives_the_interval_ahead_run_within_its_bound(
        fixed_design, pendulum_plan, tmp_path):
    """sampling.schedule = "behind" in fixed point: the C's step_behind_ticks equals the reference's bit for
    bit, and its u differs from the run given the interval ahead by at most twice the proved error bound
    (both runs are within the bound of one exact loop: the output map is the same at every period)."""
    plan = pendulum_plan
    folder = tmp_path / "behind"
    emit_fixed_c(plan, fixed_design.controller, folder, prefix="t_pendulum", signals=fixed_design.spec.signals,
                 schedule="behind")
    assert "t_pendulum_step_behind_ticks(&s, ticks_last, y, u)" in (folder / "t_pendulum.h").read_text()
    c_words = build_fixed_controller(folder, "t_pendulum")
    behind, ahead = FixedPointController(plan), FixedPointController(plan)
    rng = np.random.default_rng(5)
    low, high = plan.ticks.lowest, plan.ticks.highest
    ticks = [(high, high, low, low, low)[k % 5] for k in range(600)]
    words = np.array([[rng.integers(f.low, f.high + 1) for f in plan.y_formats] for _ in ticks])
    u_behind, u_ahead = [], []
    for k, (tick, y) in enumerate(zip(ticks, words, strict=True)):
        last = ticks[k - 1] if k else tick
        u_c = c_words.step_behind_ticks(y, last)
        u_behind.append(behind.step_behind_ticks(y, last))
        assert np.array_equal(u_c, u_behind[-1]) and c_words.flags == behind.flags, k
        ahead.set_period_ticks(tick)
        u_ahead.append(ahead.step(y))
    difference = np.abs(np.array([behind.to_values(u) for u in u_behind])
                        - np.array([ahead.to_values(u) for u in u_ahead]))
    assert np.all(difference <= 2 * plan.error_output[None, :]), (difference.max(axis=0), plan.error_output)
