"""``lpvgen cosim``: a plant is lost by its signals' scale, not by max|x| in plant units.

The magnetic levitation in mm (tests/data/maglev_mm.toml) under the default settings: the old
default ``state_limit = 100`` (plant units) marked the LPV loop LOST half a second into a ±1.5 mm
square, because its velocity passed 100 mm/s (kept below as an explicit state_limit); the summary
then compared ISE over runs cut at different times and the response plot was stretched by the
diverged run.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lpvgen.cosim.output import response_figure, summary_markdown
from lpvgen.cosim.plant import LossTest
from lpvgen.cosim.run import LOST_MULTIPLE, cosim, loss_test
from lpvgen.cosim.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = """spec = "maglev_mm.toml"
duration = 1.5
seed = 1
[control]
wcet = 0.0002
exec = "uniform"
[scheduler]
period = 0.05
u_ref = 0.8
wcet = 0.00005
[[task]]
name = "vision"
period = 0.01
wcet = 0.006
exec = "lognormal"
[[task.load]]
t = 1.0
scale = 1.8
[reference]
kind = "square"
amplitude = 1.5
period = 1.0
"""


@pytest.fixture(scope="module")
def maglev_result():
    return cosim(parse_scenario(SCENARIO, "maglev.toml", ROOT / "tests" / "data"))


def test_the_lpv_loop_of_the_maglev_is_bounded_with_default_settings(maglev_result):
    controllers = maglev_result.metrics["controllers"]
    assert controllers["lpv"]["bounded"] is True and controllers["lpv"]["lost_at"] is None
    # |e| stays within two step heights: far from the loss bound of 100 x 1.5 mm
    assert controllers["lpv"]["max_abs_error"] < 2.5 * 1.5


def test_the_old_default_state_limit_would_have_lost_it_by_its_velocity():
    scenario = parse_scenario(SCENARIO.replace("seed = 1\n", "seed = 1\nstate_limit = 100.0\n"), "maglev.toml",
                              ROOT / "tests" / "data")
    lpv = cosim(replace(scenario, controllers=("lpv",))).metrics["controllers"]["lpv"]
    assert lpv["bounded"] is False and 0.3 < lpv["lost_at"] < 1.0
    assert lpv["lost_reason"].startswith("|x[1]| = ") and lpv["lost_reason"].endswith(" exceeds state_limit = 100")


def test_a_lost_run_says_when_and_which_signal_and_is_compared_over_the_common_horizon(maglev_result):
    controllers = maglev_result.metrics["controllers"]
    lost = controllers["fixed_hmin"]
    assert lost["bounded"] is False and 0.0 < lost["lost_at"] < 1.5
    assert lost["lost_reason"].startswith("position (mm) is ")
    assert lost["lost_reason"].endswith("from its reference, beyond 150 (100 x the reference amplitude 1.5)")
    # the common horizon is the earliest loss (fixed_hmax, the LTI design at h_max, is lost too)
    horizon = min(run["lost_at"] for run in controllers.values() if run["lost_at"] is not None)
    assert horizon <= lost["lost_at"]
    for run in controllers.values():
        assert run["common_horizon"] == horizon
    lpv = maglev_result.runs["lpv"]
    error = lpv.grid_error.reshape(len(lpv.grid_t), -1)
    step = lpv.grid_t[1] - lpv.grid_t[0]
    expected = float(np.sum(error[np.asarray(lpv.grid_t) < horizon] ** 2) * step)
    assert controllers["lpv"]["ise_common"] == pytest.approx(expected, rel=1e-9)
    assert controllers["lpv"]["ise_common"] < controllers["lpv"]["ise"]
    summary = summary_markdown(maglev_result)
    assert f"- `fixed_hmin` LOST the plant at t = {lost['lost_at']:.4g} s: position (mm) is" in summary
    assert f"ISE over the first {horizon:.4g} s (every run reached it)" in summary


def test_the_response_plot_is_not_stretched_by_the_lost_run(maglev_result):
    figure = response_figure(maglev_result)
    position, voltage = figure.axes[0], figure.axes[1]
    low, high = position.get_ylim()
    assert -3.0 < low < -1.5 and 1.5 < high < 3.0  # the ±1.5 mm reference and the kept runs, not ±150 mm
    assert voltage.get_ylim()[1] < 15.0  # the ±12 V actuator
    assert any("fixed_hmin (LOST at" in text.get_text() for text in position.get_legend().get_texts())


def test_the_loss_test_uses_the_reference_amplitude_the_ranges_and_an_explicit_state_limit():
    test = LossTest(("position (mm)",), np.array([300.0]), ("gap (mm)",), ((0, -50.0, 50.0),), None, "why")
    assert test.reason(np.array([0.0, 150.0]), np.array([1.0]), np.array([1.0])) is None  # a fast velocity
    assert test.reason(np.array([0.0]), np.array([301.0]), np.array([1.0])).startswith("position (mm) is 301")
    assert test.reason(np.array([0.0]), np.array([1.0]), np.array([60.0])) == "gap (mm) = 60 left [-50, 50] (why)"
    assert test.reason(np.array([np.nan]), np.array([0.0]), None) == "the plant state is not finite"
    limited = LossTest((), np.zeros(0), state_limit=10.0)
    assert limited.reason(np.array([0.0, -11.0]), np.zeros(0), None) == "|x[1]| = 11 exceeds state_limit = 10"
    assert LOST_MULTIPLE == 100.0


def test_the_default_loss_test_of_the_pendulum_leaves_its_model_test_in_charge():
    """The pendulum falls at |θ| = π/2 (its model's test); 100 x its 0.05 rad reference is 5 rad."""
    from conftest import cached_design, pendulum_spec_text

    design = cached_design(pendulum_spec_text())
    scenario = parse_scenario((ROOT / "examples/t_pendulum/cosim.toml").read_text(), "cosim.toml",
                              ROOT / "examples/t_pendulum")
    test = loss_test(design, scenario)
    assert test.state_limit is None and test.tracked_bounds.tolist() == [5.0]
