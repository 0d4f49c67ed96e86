"""``sampling.schedule``: which period the C is given, and why both classes are the certified loop.

"ahead": the C is given the interval ahead of each sample and runs set_period, output, update.
"behind": the C is given the measured interval that has just ended; ``{prefix}_step_behind`` runs the
previous sample's update over it, then the output. The output map of every implemented controller is
the input filter's (one C for every period, D = 0), so the behind run is the ahead run, sample for
sample: checked here on the Python reference and on the compiled C against independent runs, and the
loop's gain on the audit's pattern against γ_certified by the falsifier (tests/switching_falsifier.py,
code independent of the certificate). What the lagged use (set_period(h_last), then step) would cost is
measured too: it is not a loop the certificate covers.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import switching_falsifier as sf
from conftest import cached_design, pendulum_spec_text, rehashed

from lpvgen.artifact.design_record import Design
from lpvgen.codegen.build import build_controller
from lpvgen.codegen.emit import emit
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.controller import has_one_output_map

ROOT = Path(__file__).resolve().parents[2]
#: The pattern of the audit (s): two slow intervals, then three fast ones, repeated.
AUDIT_PATTERN = (3e-3, 3e-3, 1e-3, 1e-3, 1e-3)


def with_schedule(text: str, schedule: str) -> str:
    return text.replace('polytope = "reduced"', f'polytope = "reduced"\nschedule = "{schedule}"', 1)


@pytest.fixture(scope="module")
def behind_design():
    return cached_design(with_schedule(pendulum_spec_text(), "behind"))


def periods_and_inputs(design, steps: int = 400, seed: int = 3):
    """The audit's pattern repeated, and random controller inputs v_k = [r; y] (an open-loop replay)."""
    rng = np.random.default_rng(seed)
    periods = np.array([AUDIT_PATTERN[k % len(AUDIT_PATTERN)] for k in range(steps)])
    return periods, rng.standard_normal((steps, design.controller.ny))


def ahead_run(controller, periods, inputs) -> np.ndarray:
    """u_k with the controller given h_k, the interval ahead (set_period, output, update)."""
    controller.reset()
    return np.array([controller.step(v, h) for h, v in zip(periods, inputs, strict=True)])


def behind_run(controller, periods, inputs) -> np.ndarray:
    """u_k with the controller given h_(k-1), the interval that ended at sample k (step_behind)."""
    controller.reset()
    last = np.concatenate([[periods[0]], periods[:-1]])  # the first is ignored
    return np.array([controller.step_behind(v, h) for h, v in zip(last, inputs, strict=True)])


def test_schedule_defaults_to_ahead_and_refuses_other_values():
    assert parse_spec(pendulum_spec_text()).sampling.schedule == "ahead"
    assert parse_spec(with_schedule(pendulum_spec_text(), "behind")).sampling.schedule == "behind"
    with pytest.raises(SpecError, match=r"sampling.schedule = 'late': use one of 'ahead', 'behind'"):
        parse_spec(with_schedule(pendulum_spec_text(), "late"))


def test_every_implemented_controller_has_one_output_map():
    """u = C x with one C for every period and D = 0 (the input filter's state): what step_behind needs."""
    design = cached_design(pendulum_spec_text())
    assert has_one_output_map(design.controller.vertices)
    first = design.controller.vertices[0]
    edited = [first, type(first)(first.A, first.B, first.C * (1 + 1e-12), first.D)]
    assert not has_one_output_map(edited)


def test_a_behind_design_is_the_ahead_design(behind_design):
    """The schedule changes how the C is called, not the synthesis: the same controller and γ."""
    ahead = cached_design(pendulum_spec_text())
    assert behind_design.gamma.certified == ahead.gamma.certified
    for mine, theirs in zip(behind_design.controller.vertices, ahead.controller.vertices, strict=True):
        np.testing.assert_array_equal(mine.stacked(), theirs.stacked())


def test_step_behind_gives_the_u_of_the_interval_ahead_in_python(behind_design):
    """The reference's step_behind(v_k, h_(k-1)) against step(v_k, h_k) of a second controller: the same u
    to rounding (the output's blend of one C is at another period: |Δu| ≤ 1e-12 (1 + |u|))."""
    periods, inputs = periods_and_inputs(behind_design)
    ahead = ahead_run(behind_design.controller.with_output_limits(()), periods, inputs)
    behind = behind_run(behind_design.controller.with_output_limits(()), periods, inputs)
    assert np.all(np.abs(behind - ahead) <= 1e-12 * (1 + np.abs(ahead)))
    assert np.max(np.abs(ahead)) > 1.0  # a run that moves


def test_the_lagged_use_gives_other_u_than_the_interval_ahead(behind_design):
    """set_period(h_(k-1)) then step: the update over the wrong interval changes u by far more than rounding."""
    periods, inputs = periods_and_inputs(behind_design)
    controller = behind_design.controller.with_output_limits(())
    ahead = ahead_run(controller, periods, inputs)
    last = np.concatenate([[periods[0]], periods[:-1]])
    lagged = ahead_run(controller, last, inputs)
    assert np.max(np.abs(lagged - ahead)) > 1e-3 * np.max(np.abs(ahead))


def test_the_emitted_step_behind_equals_the_c_given_the_interval_ahead(behind_design, tmp_path):
    """The compiled C: t_pendulum_step_behind(h_(k-1)) against set_period(h_k) + step, and against Python."""
    folder = emit(behind_design, tmp_path / "c")
    header = (folder / "t_pendulum.h").read_text()
    assert "t_pendulum_step_behind(&s, h_last, y, u)" in header and 'sampling.schedule = "behind"' in header
    c = build_controller(folder)
    periods, inputs = periods_and_inputs(behind_design)
    ahead = ahead_run(c, periods, inputs)
    behind = behind_run(c, periods, inputs)
    python = behind_run(behind_design.controller, periods, inputs)
    assert np.all(np.abs(behind - ahead) <= 1e-12 * (1 + np.abs(ahead)))
    assert np.all(np.abs(behind - python) <= 1e-12 * (1 + np.abs(python)))


def test_the_ahead_header_has_no_step_behind(tmp_path):
    header = (emit(cached_design(pendulum_spec_text()), tmp_path / "c") / "t_pendulum.h").read_text()
    assert "step_behind" not in header and "pass h = the interval ahead" in header


def test_the_audit_pattern_stays_below_gamma_certified_for_step_behind_and_not_for_the_lagged_use(
        behind_design):
    """The audit's pattern, (3, 3, 1, 1, 1) ms. step_behind runs the "ahead" pattern (the two runs above
    are equal), whose lifted gain must be ≤ γ_certified. The lagged use is not proved: on another
    certified pendulum design (tests/data/t_pendulum_3f9fefe.design.json) it reaches 7.0 against 1.1675."""
    augmented = build_augmented_plant(behind_design.spec)
    loops = sf.exact_loops(behind_design, augmented, AUDIT_PATTERN, sf.controller_periods(AUDIT_PATTERN, "ahead"))
    ahead = sf.hinf_sweep(*sf.lifted(loops), points=2000)
    assert ahead <= behind_design.gamma.certified, ahead
    assert sf.check_design(behind_design, augmented).gain <= behind_design.gamma.certified
    other = Design.loads((ROOT / "tests" / "data" / "t_pendulum_3f9fefe.design.json").read_text())
    lagged = sf.exact_loops(other, build_augmented_plant(other.spec), AUDIT_PATTERN,
                            sf.controller_periods(AUDIT_PATTERN, "lagged"))
    assert sf.hinf_sweep(*sf.lifted(lagged), points=2000) > 2.0 * other.gamma.certified


def test_verify_and_emit_name_the_behind_call(behind_design, tmp_path):
    path = behind_design.save(tmp_path / "design.json")
    run = subprocess.run([sys.executable, "-m", "lpvgen", "verify", str(path)], capture_output=True,
                         text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert "t_pendulum_step_behind runs the update of each sample a sample late" in run.stdout
    run = subprocess.run([sys.executable, "-m", "lpvgen", "emit", str(path), "-o", str(tmp_path / "c")],
                         capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert "for t_pendulum_step_behind given the interval behind" in run.stdout
    assert Design.load(path).spec.sampling.schedule == "behind"


def test_a_behind_file_whose_output_map_was_edited_is_refused(behind_design, tmp_path):
    """step_behind is the certified loop only with one output map: an edited C at one vertex is refused
    before any proof (the emitted proof's structure check, for every design)."""
    import json

    data = json.loads(behind_design.dumps())
    data["controller"]["vertices"][1]["C"][0][0] *= 1 + 1e-9
    path = tmp_path / "design.json"
    path.write_text(json.dumps(rehashed(data)))
    run = subprocess.run([sys.executable, "-m", "lpvgen", "verify", str(path)], capture_output=True,
                         text=True, cwd=ROOT)
    assert run.returncode == 3 and "Traceback" not in run.stderr
    assert "(it is the input filter's, the same at every vertex); the file was edited" in run.stderr
