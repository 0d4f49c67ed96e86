"""Grid designs (``polytope = "grid"``) emitted: the C's hat coordinates, --check, cffi equivalence, fixed point."""

import dataclasses
import os
import shutil
from fractions import Fraction

import numpy as np
import pytest
from cbuild import build_c_controller
from conftest import cached_design, cached_fixed_plan, pendulum_spec_text
from test_codegen_closed_loop import _compare, _duration
from test_fixed_point import small_controller
from test_fixed_point_c import STRICT, _emitted, _fuzz

from lpvgen import analysis as sim
from lpvgen.analysis.plants import model_plant
from lpvgen.codegen import check, emit_c
from lpvgen.codegen.emit import emit, emit_fixed_point
from lpvgen.codegen.fixedpoint.plan import plan_fixed_point
from lpvgen.codegen.fixedpoint.reference import FixedPointController
from lpvgen.codegen.fixedpoint.schedule import alpha_error_bound, integer_alpha, period_fraction
from lpvgen.synthesis.controller import LPVController
from lpvgen.synthesis.polytope import Polytope


@pytest.fixture(scope="module")
def grid_design():
    return cached_design(pendulum_spec_text(polytope="grid"))


def test_c_coordinates_are_the_hat_functions(grid_design, tmp_path):
    """The emitted {prefix}_coordinates against numpy's linear interpolation of the unit vectors."""
    out = tmp_path / "c"
    emit_c(grid_design.controller, out, prefix="t_pendulum", signals=grid_design.spec.signals)
    header = (out / "t_pendulum.h").read_text()
    assert "grid of 5 periods" in header and "Taylor order" not in header.split("Arithmetic")[0]
    source = (out / "t_pendulum.c").read_text()
    assert "floor(" not in source.replace("floor(s)", "") and "#include <math.h>" not in source
    controller = build_c_controller(out, "t_pendulum")
    poly = grid_design.polytope
    grid = np.linspace(poly.h_min, poly.h_max, poly.num_vertices)
    rng = np.random.default_rng(1)
    for h in np.concatenate([rng.uniform(poly.h_min, poly.h_max, 300), grid, [0.5 * poly.h_min, 2 * poly.h_max]]):
        alpha = controller.coordinates(float(h))
        clamped = min(max(h, poly.h_min), poly.h_max)
        expected = [np.interp(clamped, grid, np.eye(len(grid))[i]) for i in range(len(grid))]
        np.testing.assert_allclose(alpha, expected, rtol=0, atol=1e-13)


def test_blended_controller_at_a_grid_period_is_that_vertex(grid_design):
    controller = grid_design.controller
    for i, h in enumerate(grid_design.polytope.periods):
        theta = controller.blend(grid_design.polytope.coordinates(float(h)), increment=True)
        np.testing.assert_allclose(theta, controller.vertices[i].increment_form(), rtol=0, atol=1e-12)


@pytest.mark.parametrize("precision", ["double", "single"])
def test_emit_check_passes_on_a_grid_design(grid_design, tmp_path, monkeypatch, precision):
    if not any(shutil.which(c) for c in ("gcc", "clang")):
        pytest.skip("no C compiler")
    monkeypatch.delenv("CC", raising=False)
    out = tmp_path / precision
    emit(grid_design, out, precision=precision)
    for result in check.check_folder(grid_design, out):
        assert result.measure.ratio <= check.SAFETY_FACTOR
        assert result.measure.one_step_ratio <= check.SAFETY_FACTOR
        if precision == "single":
            assert result.max_error > 1e-9
    assert "grid_periods: 5" in (out / "t_pendulum.h").read_text()


@pytest.mark.parametrize("precision, tolerance", [("double", 1e-12), ("single", 1e-4)])
def test_grid_closed_loop_c_equals_python(grid_design, tmp_path, precision, tolerance):
    plant = model_plant("t_pendulum", linear=False)
    _compare(grid_design, plant, sim.square_reference(0.1, 8.0), precision, tmp_path, _duration(grid_design),
             tolerance)


def _small_grid(periods: int):
    """The small fixed-point controller of test_fixed_point on a grid of ``periods`` periods."""
    controller, signals = small_controller()
    grid = Polytope.build("grid", 2, 0.001, 0.003, grid_periods=periods)
    vertices = tuple(controller.vertices[i % 3] for i in range(periods))
    return LPVController(grid, vertices, controller.input_names, controller.output_names,
                         controller.output_limits), signals


@pytest.mark.parametrize("precision", ["q31", "q15"])
def test_fixed_point_grid_alpha_is_the_hat_function_at_the_integer_fraction(precision):
    controller, signals = _small_grid(5)
    plan = plan_fixed_point(controller, signals, 1e6, precision)
    assert plan.polytope_kind == "grid"
    word, poly, one = plan.word, controller.polytope, 2**plan.word.alpha_bits
    grid = np.linspace(0.0, 1.0, 5)
    worst = 0.0
    for count in range(plan.ticks.lowest - 3, plan.ticks.highest + 4):
        alpha, _ = integer_alpha(count, plan.ticks, poly, word)
        fraction, _ = period_fraction(count, plan.ticks, word)
        assert sum(alpha) == one and min(alpha) >= 0
        for i in range(5):  # exactly the hat function at s̃ / 2^A (a rational value)
            hat = Fraction(np.interp(fraction / one, grid, np.eye(5)[i])).limit_denominator(4 * one)
            assert Fraction(alpha[i], one) == hat
        h = min(max(count / 1e6, poly.h_min), poly.h_max)
        worst = max(worst, float(np.max(np.abs(np.array(alpha) / one - poly.coordinates(h)))))
    assert worst <= alpha_error_bound(plan.ticks, word, poly)
    assert worst > 0.0


@pytest.mark.parametrize("precision", ["q31", "q15"])
def test_fixed_point_grid_c_is_bit_exact_and_below_the_proved_bound(tmp_path, precision):
    controller, signals = _small_grid(5)
    plan = plan_fixed_point(controller, signals, 1e6, precision)
    c_words = _emitted(plan, controller, signals, tmp_path / precision, "small")
    worst = _fuzz(plan, controller, c_words, 5000, seed=7)
    assert np.all(worst <= plan.error_output), (worst, plan.error_output)
    reference = FixedPointController(plan)
    c_words.reset()
    for count in range(plan.ticks.lowest - 2, plan.ticks.highest + 3, 7):  # every interval, both ends
        assert reference.set_period_ticks(count) == c_words.set_period_ticks(count)
        y = np.array([f.low // 3 for f in plan.y_formats])
        assert np.array_equal(reference.step(y), c_words.step(y))


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
def test_fixed_point_grid_c_is_warning_free(tmp_path, compiler):
    import subprocess

    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} not installed")
    controller, signals = _small_grid(9)
    for precision in ("q31", "q15"):
        plan = plan_fixed_point(controller, signals, 1e6, precision)
        folder = tmp_path / precision
        from lpvgen.codegen.fixedpoint.c_source import emit_fixed_c

        emit_fixed_c(plan, controller, folder, prefix="small", signals=signals)
        extra = ["-DLPV_FIXED_Q15"] if precision == "q15" else []
        subprocess.run([compiler, *STRICT, *extra, "-c", "small.c", "-o", os.devnull], cwd=folder, check=True)
        assert "grid of 9 periods" in (folder / "small.h").read_text()


def test_fixed_point_q31_grid_design_emits_with_the_quantised_certificate(tmp_path):
    """The pendulum's fixed-point spec on a grid: the quantised controller is proved on the exact plant."""
    from test_fixed_point import fixed_spec_text

    text = fixed_spec_text().replace('polytope = "reduced"', 'polytope = "grid"')
    design = cached_design(text)
    assert design.polytope.kind == "grid"
    emitted = emit_fixed_point(design, tmp_path / "q31", precision="q31")
    header = (tmp_path / "q31" / "t_pendulum.h").read_text()
    assert "grid of" in header and "lpv_fx_alpha_reduced" not in (tmp_path / "q31" / "t_pendulum.c").read_text()
    plan = cached_fixed_plan(text, computed=emitted.plan)  # the emit's plan, kept for the PIL test
    c_words = _emitted(plan, design.controller, design.spec.signals, tmp_path / "cffi", "t_pendulum")
    worst = _fuzz(plan, design.controller, c_words, 3000, seed=2)
    assert np.all(worst <= plan.error_output)
    assert dataclasses.asdict(plan.ticks)  # the timer's time base is the reduced simplex's
