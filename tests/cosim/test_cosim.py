"""`lpvgen cosim`: the generated C in the scheduled loop, against independent computations."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import cached_design, pendulum_spec_text

from lpvgen.analysis.loop import run_loop as simulate
from lpvgen.analysis.plants import LinearPlant
from lpvgen.analysis.profiles import ConstantPeriod
from lpvgen.analysis.references import SquareReference
from lpvgen.cli.main import main
from lpvgen.cosim.output import COSIM_FILES, metrics_json, write_outputs
from lpvgen.cosim.run import cosim, single_period_spec
from lpvgen.cosim.scenario import parse_scenario
from lpvgen.runtime.errors import SpecError
from lpvgen.runtime.outputs import MANIFEST_NAME
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.controller import FLAG_H_ABOVE_RANGE

ROOT = Path(__file__).resolve().parents[2]

LOADED = """duration = {duration}
seed = {seed}
plant = "linear"
controllers = {controllers}
[cpu]
policy = "{policy}"
[control]
wcet = 0.0004
exec = "uniform"
[scheduler]
period = 0.05
u_ref = 0.8
wcet = 0.0001
[[task]]
name = "vision"
period = 0.01
wcet = 0.006
exec = "lognormal"
[[task.load]]
t = 0.3
scale = 1.8
[reference]
amplitude = 0.05
period = 0.4
"""


def parsed(text):
    return parse_scenario('design = "unused.json"\n' + text)


def scenario(duration=0.8, seed=1, controllers=("lpv",), policy="fp", text=LOADED):
    body = text.format(duration=duration, seed=seed, controllers=json.dumps(list(controllers)), policy=policy)
    return parsed(body)


@pytest.fixture(scope="module")
def design():
    return cached_design(pendulum_spec_text())


@pytest.fixture(scope="module")
def loaded_run(design):
    return cosim(scenario(), design)


def test_control_u_equals_the_python_reference_replayed_on_the_recorded_trace(design, loaded_run):
    jobs = loaded_run.runs["lpv"].jobs
    periods = {job.h for job in jobs}
    assert len(periods) > 5 and min(periods) == design.polytope.h_min  # the load moved h
    assert max(periods) > 2.0 * design.polytope.h_min
    reference = design.controller
    reference.reset()
    u_python = np.array([reference.step(np.array(job.reference + job.y), job.h) for job in jobs])
    u_c = np.array([job.u for job in jobs])
    assert np.max(np.abs(u_c)) > 1e-3
    assert np.max(np.abs(u_c - u_python)) <= 1e-12 * np.max(np.abs(u_python))


def test_latency_comes_from_the_schedule_and_u_acts_at_completion(loaded_run):
    jobs = loaded_run.runs["lpv"].jobs
    latencies = np.array([job.latency for job in jobs])
    assert np.all(latencies >= 0.0002 - 1e-15) and np.all(latencies <= 0.0004 + 1e-15)  # [bcet, wcet]
    # Under RM the control task (shortest period) runs first: latency = its own execution time.
    demands = {j.index: j.demand for j in loaded_run.runs["lpv"].schedule.jobs if j.task == "control"}
    assert np.allclose(latencies, [demands[job.record.index] for job in jobs], rtol=0, atol=1e-15)


def test_the_feedback_scheduler_follows_its_rule(design, loaded_run):
    h_min, h_max = design.polytope.h_min, design.polytope.h_max
    samples = loaded_run.runs["lpv"].scheduler
    assert samples
    for s in samples:
        room = 0.8 - s.u_other
        expected = h_max if room <= 0 else min(h_max, max(h_min, 0.0004 / room))
        assert s.period == expected
    before = [s.u_other for s in samples if s.t <= 0.3]
    after = [s.u_other for s in samples if s.t > 0.35]
    assert np.mean(after) > 1.5 * np.mean(before)  # the load step is measured


def test_same_seed_same_metrics_json_byte_for_byte(design, loaded_run):
    again = cosim(scenario(), design)
    assert metrics_json(again) == metrics_json(loaded_run)
    other = cosim(scenario(seed=2), design)
    assert metrics_json(other) != metrics_json(loaded_run)


def test_metrics_match_the_recorded_trace(design, loaded_run):
    m = loaded_run.metrics["controllers"]["lpv"]
    run = loaded_run.runs["lpv"]
    assert m["jobs"] == len(run.jobs) and m["controller_code"] == "c" and m["bounded"] is True
    releases = [job.record.release for job in run.jobs]
    h = [job.interval for job in run.jobs[:-1]]  # the real intervals, release to release
    np.testing.assert_allclose(h, np.diff(releases), rtol=1e-9)
    assert m["mean_period"] == pytest.approx(np.mean(h), rel=1e-12)
    assert m["min_period"] == min(h) and m["max_period"] == max(h)
    assert m["c_flags"] == sum(1 for job in run.jobs if job.flags)
    busy = sum(s.end - s.start for s in run.schedule.segments)
    assert m["utilisation"] == pytest.approx(busy / 0.8, rel=1e-12)
    assert 0.5 < m["utilisation"] < 0.9


def test_output_folder_holds_every_file_and_the_same_metrics(loaded_run, tmp_path):
    out = write_outputs(loaded_run, tmp_path / "run", dpi=40)
    assert sorted(p.name for p in out.iterdir()) == sorted((*COSIM_FILES, MANIFEST_NAME))
    assert (out / "metrics.json").read_text() == metrics_json(loaded_run)
    data = json.loads((out / "metrics.json").read_text())
    assert data["format"] == 1 and list(data) == ["format", "scenario", "controllers"]
    rows = (out / "trace.csv").read_text().splitlines()
    assert rows[0].startswith("controller,job,release_s,start_s,finish_s,h_s,latency_s")
    assert len(rows) == 1 + len(loaded_run.runs["lpv"].jobs)


CONSTANT = """duration = 0.6
plant = "linear"
controllers = ["lpv_quantised"]
metrics_step = 0.002
[control]
wcet = 0.0004
latency = "zero"
[scheduler]
period = 0.05
u_ref = 0.8
quantise = [0.002]
[[task]]
name = "logger"
period = 0.005
wcet = 0.001
[reference]
amplitude = 0.05
period = 0.2
"""


def test_constant_load_gives_the_closed_loop_of_lpvgen_simulate_at_a_constant_period(design):
    result = cosim(parsed(CONSTANT), design)
    jobs = result.runs["lpv_quantised"].jobs
    assert {job.h for job in jobs} == {0.002} and len(jobs) == 300
    plant = design.spec.plant
    reference = simulate(LinearPlant(plant.A, plant.B, plant.C, plant.D), design.controller, ConstantPeriod(0.002),
                         0.6, SquareReference(0.05, 0.2))
    assert reference.t.size == len(jobs)
    u_c, y_c = np.array([job.u for job in jobs]), np.array([job.y for job in jobs])
    assert np.max(np.abs(u_c - reference.u)) <= 1e-9 * np.max(np.abs(reference.u))
    assert np.max(np.abs(y_c - reference.y)) <= 1e-9 * np.max(np.abs(reference.y))


def test_single_period_design_keeps_the_discrete_weights_of_the_lpv_design(design):
    spec = design.spec
    lpv = build_augmented_plant(spec)
    for h in (spec.sampling.h_min, spec.sampling.h_max):
        lti = build_augmented_plant(single_period_spec(spec, h))
        assert lti.polytope.num_vertices == 1 and lti.polytope.h_min == lti.polytope.h_max == h
        for name in ("output_weight", "input_filter"):
            ours, theirs = getattr(lti, name), getattr(lpv, name)
            for block in ("A", "B", "C", "D"):
                np.testing.assert_allclose(getattr(ours, block), getattr(theirs, block), rtol=1e-13, atol=1e-15)


def test_three_controllers_on_the_same_trace_flag_what_their_periods_deserve(design):
    result = cosim(scenario(duration=0.6, controllers=("lpv", "fixed_hmin", "fixed_hmax")), design)
    h_min, h_max = design.polytope.h_min, design.polytope.h_max
    runs, metrics = result.runs, result.metrics["controllers"]
    # fixed_hmin's C is an LTI design with h_min = h_max: every longer period is flagged above range.
    assert metrics["fixed_hmin"]["c_flags"] == sum(1 for j in runs["fixed_hmin"].jobs if j.h > h_min) > 50
    assert all(j.flags == FLAG_H_ABOVE_RANGE for j in runs["fixed_hmin"].jobs if j.h > h_min)
    assert metrics["lpv"]["c_flags"] == 0
    assert {j.h for j in runs["fixed_hmax"].jobs} == {h_max} and metrics["fixed_hmax"]["c_flags"] == 0
    # The same load trace: the background jobs' execution times are identical in every run.
    demands = [[(j.index, j.demand) for j in run.schedule.jobs if j.task == "vision"] for run in runs.values()]
    assert sorted(demands[0]) == sorted(demands[1]) == sorted(demands[2])
    assert metrics["fixed_hmax"]["utilisation"] < metrics["lpv"]["utilisation"]


OVERRUN = """duration = 0.1
plant = "linear"
controllers = ["lpv"]
[control]
wcet = 0.0035
[scheduler]
period = 0.05
u_ref = 0.8
"""


def test_a_late_control_job_delays_the_next_sample_and_leaves_the_certified_loop(design):
    """The design gives the C the interval ahead (the commanded period, h_min until the scheduler's first
    measurement, then h_max); every job overruns to 3.5 ms, so every step but the last is off the
    certified loop and counted."""
    assert design.spec.sampling.schedule == "ahead"
    result = cosim(parsed(OVERRUN), design)
    jobs, m = result.runs["lpv"].jobs, result.metrics["controllers"]["lpv"]
    for previous, job in zip(jobs, jobs[1:], strict=False):
        assert job.record.release == pytest.approx(previous.record.finish, abs=1e-15)
        assert previous.interval == pytest.approx(0.0035, rel=1e-12)
    assert {job.h for job in jobs} <= {design.polytope.h_min, design.polytope.h_max}
    assert jobs[-1].h == design.polytope.h_max and all(job.flags == 0 for job in jobs)
    assert m["deadline_misses"] == len(jobs) and m["c_flags"] == 0
    assert m["off_schedule_steps"] == len(jobs) - 1


def test_a_behind_design_is_given_the_measured_interval_and_flags_the_long_period(design):
    # The pendulum's design declared "behind" (the same controller): cosim calls step_behind with the
    # measured interval, here the overrun's 3.5 ms, beyond h_max
    sampling = replace(design.spec.sampling, schedule="behind")
    behind = replace(design, spec=replace(design.spec, sampling=sampling))
    result = cosim(parsed(OVERRUN), behind)
    jobs, m = result.runs["lpv"].jobs, result.metrics["controllers"]["lpv"]
    for job in jobs[1:]:
        assert job.h == pytest.approx(0.0035, rel=1e-12) and job.flags == FLAG_H_ABOVE_RANGE
    assert m["deadline_misses"] == len(jobs) and m["c_flags"] == len(jobs) - 1
    # every interval is 3.5 ms, beyond h_max: every step but the last leaves the certified range
    assert m["off_schedule_steps"] == len(jobs) - 1


def test_edf_runs_the_same_loop(design):
    result = cosim(scenario(duration=0.3, policy="edf"), design)
    assert result.metrics["controllers"]["lpv"]["bounded"] is True
    assert result.metrics["scenario"]["cpu"]["policy"] == "edf"


# ------------------------------------------------------------------ bad scenarios through the CLI
BAD = [
    ("cosim_unknown_key", "seed = 1\n", "seed = 1\nspeed = 2\n", "speed: unknown key"),
    ("cosim_unknown_control_key", "exec = \"uniform\"", "exec = \"uniform\"\nwcet_ms = 1", "control.wcet_ms: unknown key"),
    ("cosim_bad_policy", 'policy = "fp"', 'policy = "rr"', "cpu.policy = 'rr': use one of 'fp', 'edf'"),
    ("cosim_u_ref", "u_ref = 0.8", "u_ref = 1.5", "scheduler.u_ref = 1.5: must be in (0, 1]"),
    ("cosim_load_scale", "t = 0.3\nscale = 1.8", "t = 0.3\nscale = -1.0", "task[0].load[0].scale = -1.0: must be >= 0"),
    ("cosim_partial_priorities", 'name = "vision"', 'name = "vision"\npriority = 2', "control.priority: missing"),
    ("cosim_unknown_controller", '["lpv"]', '["lpv", "pid"]', "controllers = ['lpv', 'pid']"),
    ("cosim_no_design", 'design = "unused.json"\n', "", "design: give exactly one of"),
    ("cosim_design_missing", "", "", "no such design file"),
    ("cosim_sigma_huge", 'exec = "lognormal"', 'exec = "lognormal"\nsigma = 1e300',
     "task[0].sigma = 1e+300: must be in [0, 10]"),
    # Rates and durations that would run for hours: refused before any work, one line naming the field.
    ("cosim_task_period_tiny", "period = 0.01\nwcet = 0.006", "period = 1e-9\nwcet = 1e-10",
     "duration = 0.5 s with task[0].period = 1e-09 s: 5e+08 events in a run (5e+08 from task[0].period), "
     "at most 5e+05; shorten duration or lengthen the period (docs/cosim.md, Limits)"),
    ("cosim_scheduler_period_tiny", "period = 0.05\nu_ref = 0.8\nwcet = 0.0001", "period = 1e-9\nu_ref = 0.8",
     "with scheduler.period = 1e-09 s: 5e+08 events"),
    ("cosim_load_period_tiny", "t = 0.3\nscale = 1.8", "t = 0.3\nscale = 1.8\nperiod = 1e-9",
     "with task[0].period = 1e-09 s: 5e+08 events"),
    ("cosim_metrics_step_tiny", 'plant = "linear"', 'plant = "linear"\nmetrics_step = 1e-9',
     "with metrics_step = 1e-09 s: 5e+08 events"),
    ("cosim_duration_huge", "duration = 0.5", "duration = 1e6", "duration = 1e+06 s with task[0].period = 0.01 s"),
    ("cosim_too_many_tasks", "[reference]", "".join(f'[[task]]\nname = "t{i}"\nperiod = 1.0\nwcet = 0.001\n'
                                                    for i in range(2000)) + "[reference]",
     "task: 2001 [[task]] tables, at most 64 (docs/cosim.md, Limits)"),
]


@pytest.mark.parametrize("name, old, new, message", BAD, ids=[b[0] for b in BAD])
def test_bad_scenario_gives_one_named_line_exit_2_and_writes_nothing(name, old, new, message, tmp_path, capsys):
    text = 'design = "unused.json"\n' + LOADED.format(duration=0.5, seed=1, controllers='["lpv"]', policy="fp")
    assert old in text
    path = tmp_path / "scenario.toml"
    path.write_text(text.replace(old, new, 1))
    before = sorted(p.name for p in tmp_path.iterdir())
    code = main(["cosim", str(path), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if ": error: " in line]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("lpvgen cosim: error: ") and message in lines[0], lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_bad_scenarios_are_in_the_error_table():
    doc = (ROOT / "docs" / "errors.md").read_text()
    for name, *_ in BAD:
        assert f"`{name}`" in doc, name


def test_example_scenario_parses_and_moves_the_load_across_the_range():
    path = ROOT / "examples" / "t_pendulum" / "cosim.toml"
    example = parse_scenario(path.read_text(), str(path), path.parent)
    assert example.spec == path.parent / "design.toml" and example.duration == 30.0
    scales = [step.scale for task in example.tasks for step in task.load]
    assert max(scales) > 1.0 and scales[-1] == 1.0  # load rises, then falls back


def test_scenario_rejects_quantised_periods_outside_the_design_range(design):
    bad = parsed(CONSTANT.replace("[0.002]", "[0.002, 0.004]"))
    with pytest.raises(SpecError, match=r"scheduler.quantise: every period must lie in the design's"):
        cosim(bad, design)


def test_cosim_refuses_an_output_folder_that_holds_other_files(tmp_path, capsys):
    path = tmp_path / "scenario.toml"
    path.write_text('design = "unused.json"\n' + LOADED.format(duration=0.5, seed=1, controllers='["lpv"]',
                                                              policy="fp"))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("mine")
    code = main(["cosim", str(path), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "holds files lpvgen did not write (notes.txt)" in err, err
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["notes.txt"]


def test_cosim_refuses_a_users_file_of_a_cosim_name_before_the_run_and_force_passes_foreign_files(
        tmp_path, capsys):
    path = tmp_path / "scenario.toml"
    path.write_text('design = "unused.json"\n' + LOADED.format(duration=0.5, seed=1, controllers='["lpv"]',
                                                              policy="fp"))
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.md").write_text("mine")
    for extra in ([], ["--force"]):
        code = main(["cosim", str(path), "-o", str(out), *extra])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1, err
        assert "summary.md (not written by lpvgen) would be overwritten" in err, err
    (out / "summary.md").unlink()
    (out / "notes.txt").write_text("mine")
    assert main(["cosim", str(path), "-o", str(out), "--force"]) == 2
    assert "no such design file" in capsys.readouterr().err  # past the folder check: --force accepted
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_the_compile_step_without_cffi_is_one_error_line(design, tmp_path, monkeypatch):
    import sys

    from lpvgen.codegen.build import build
    from lpvgen.codegen.emit import emit
    from lpvgen.runtime.errors import LpvgenError

    folder = emit(design, tmp_path / "c")
    monkeypatch.setitem(sys.modules, "cffi", None)  # import cffi now raises ImportError
    with pytest.raises(LpvgenError, match=r"^cffi is not installed: .*; pip install cffi"):
        build(folder, extra_compile_args=("-std=c99", "-O1", "-DLPVGEN_NO_CFFI_TEST"))
    with pytest.raises(SpecError, match="emitted in double, not single"):
        build(folder, precision="single")


STARVED = """duration = 0.5
plant = "linear"
controllers = ["lpv"]
[control]
wcet = 0.0002
[scheduler]
period = 0.05
u_ref = 0.8
wcet = 0.0001
[[task]]
name = "hog"
period = 0.005
wcet = 0.003
[[task.load]]
t = 0.1
scale = 1.5
[[task.load]]
t = 0.2
scale = 1.0
"""


def test_a_starved_feedback_scheduler_keeps_being_released_and_measures_late(design):
    # Under RM the scheduler (T_fs = 50 ms) ranks below the hog (5 ms), whose jobs need 4.5 ms from
    # 0.1 s to 0.2 s: the scheduler's job of 0.1 s completes only after its next releases (this crashed).
    result = cosim(parsed(STARVED), design)
    run = result.runs["lpv"]
    jobs = {j.index: j for j in run.schedule.jobs if j.task == "scheduler"}
    assert jobs[1].release == 0.1 and jobs[1].finish > 0.2
    assert jobs[2].release == pytest.approx(0.15) and jobs[2].finish > jobs[1].finish
    assert len(run.scheduler) == len(jobs) == 9 and [s.t for s in run.scheduler] == sorted(j.finish for j in jobs.values())
    assert result.metrics["controllers"]["lpv"]["bounded"] is True
    assert all(not j.missed for j in run.schedule.jobs if j.task == "control")


def test_off_schedule_steps_count_what_the_design_does_not_certify():
    """Ahead: a real interval other than the period passed (a late job), or out of range; behind: only
    out of range (step_behind updates over the measured interval). The last job is not counted (it has
    no next release)."""
    from lpvgen.cosim.loop import ControlJob, off_schedule_steps

    def jobs(pairs):  # (period passed, real interval)
        return [ControlJob(None, h, (), (), (), 0, interval) for h, interval in pairs]

    late = jobs([(0.001, 0.001), (0.001, 0.0015), (0.002, 0.002), (0.002, 0.0035), (0.003, 0.01)])
    assert off_schedule_steps(late, "ahead", 0.001, 0.003) == 2
    assert off_schedule_steps(late, "behind", 0.001, 0.003) == 1
    on_time = jobs([(0.001, 0.001), (0.003, 0.003), (0.003 * (1 + 1e-12), 0.003)])
    assert off_schedule_steps(on_time, "ahead", 0.001, 0.003) == 0


def test_period_changes_outside_the_claimed_switching_class_are_counted_and_flagged(design, loaded_run):
    """The loaded scenario moves the period across the range; a design claiming |Δh| <= 50 µs per sample
    (the same controller) has the changes of the real intervals above it counted, by a plain loop here,
    and flagged in summary.md. The arbitrary-switching design has none."""
    from lpvgen.cosim.output import summary_markdown
    from lpvgen.spec.document import parse_spec

    plain = loaded_run.metrics["controllers"]["lpv"]
    assert plain["switching_class"] == "arbitrary" and plain["switching_violations"] == 0
    assert "outside the design's switching class" not in summary_markdown(loaded_run)
    text = pendulum_spec_text().replace("h_max = 0.003", "h_max = 0.003\nmax_rate = 5e-5", 1)
    claimed = replace(design, spec=parse_spec(text))
    result = cosim(scenario(), claimed)
    m = result.metrics["controllers"]["lpv"]
    intervals = [job.interval for job in result.runs["lpv"].jobs[:-1]]
    expected = sum(1 for a, b in zip(intervals, intervals[1:], strict=False) if abs(b - a) > 5e-5 * (1 + 1e-9))
    assert m["switching_class"] == "rate_bounded"
    assert m["switching_violations"] == expected > 0
    summary = summary_markdown(result)
    assert f"**`lpv`: {expected} period changes outside the design's switching class**" in summary
    assert list(m) == list(plain)  # the same keys, in the order of METRIC_KEYS
