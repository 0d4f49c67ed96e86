"""lpvgen.analysis and the `simulate`/`report` subcommands: figures, summary, CLI and the paper's claims.

One pendulum design, one set of closed-loop runs and one report folder are made per module (about
20-30 s in all, most of it the 60 s nonlinear runs behind the claims).
"""

import copy
import csv
import dataclasses
import json
import logging
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest
from matplotlib.image import imread

from lpvgen import analysis
from lpvgen.analysis import claims as claim_checks
from lpvgen.analysis import frequency, report, summary
from lpvgen.analysis import scenarios as scenarios_module
from lpvgen.analysis.plants import model_plant
from lpvgen.cli.main import main
from lpvgen.models import t_pendulum
from lpvgen.pipeline.design import design
from lpvgen.runtime.errors import SpecError
from lpvgen.runtime.outputs import MANIFEST_NAME
from lpvgen.spec.document import load_spec, parse_spec

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE_SPEC = ROOT / "examples" / "t_pendulum" / "design.toml"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FIGURES = ("fig5_taylor_error.png", "fig6_sensitivities.png", "fig7_sine_period.png", "fig8_square_period.png")


@pytest.fixture(scope="module")
def pendulum_design():
    return design(load_spec(EXAMPLE_SPEC))


@pytest.fixture(scope="module")
def design_file(pendulum_design, tmp_path_factory):
    return pendulum_design.save(tmp_path_factory.mktemp("design") / "design.json")


@pytest.fixture(scope="module")
def scenarios(pendulum_design):
    return analysis.run_scenarios(pendulum_design)


@pytest.fixture(scope="module")
def claims(pendulum_design, scenarios):
    return analysis.measure_claims(pendulum_design, scenarios)


@pytest.fixture(scope="module")
def report_dir(pendulum_design, scenarios, claims, tmp_path_factory):
    outdir = tmp_path_factory.mktemp("report") / "out"
    analysis.write_report(pendulum_design, outdir, scenarios, claims, dpi=60)
    return outdir


# ------------------------------------------------------------------------------ the report folder
@pytest.mark.parametrize("name", FIGURES)
def test_report_writes_each_figure_as_a_valid_png(report_dir, name):
    path = report_dir / name
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert np.ptp(image[..., :3]) > 0.5  # something is drawn, not a blank canvas


def test_report_folder_holds_only_report_files_and_no_temporaries(report_dir):
    assert sorted(p.name for p in report_dir.iterdir()) == sorted((*report.REPORT_FILES, MANIFEST_NAME))
    assert not [p for p in report_dir.parent.iterdir() if p.name.startswith(".")]


def test_summary_states_the_certified_gamma_of_the_design(report_dir, pendulum_design):
    summary = (report_dir / "summary.md").read_text(encoding="utf-8")
    assert f"{pendulum_design.gamma.certified:.6g}" in summary
    assert f"{pendulum_design.gamma.optimal:.6g}" in summary
    assert "Measured claims" in summary


def tree(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` with its bytes (None for folders)."""
    return {p.relative_to(folder).as_posix(): (None if p.is_dir() else p.read_bytes())
            for p in sorted(folder.rglob("*"))}


def test_report_refuses_a_folder_with_foreign_files(pendulum_design, scenarios, claims, tmp_path):
    (tmp_path / "notes.txt").write_text("keep me")
    with pytest.raises(SpecError, match=r"holds files lpvgen did not write \(notes.txt\)"):
        analysis.write_report(pendulum_design, tmp_path, scenarios, claims)
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
    analysis.write_report(pendulum_design, tmp_path, scenarios, claims, dpi=20, force=True)
    assert (tmp_path / "notes.txt").read_text() == "keep me" and (tmp_path / "summary.md").is_file()


def test_report_replaces_its_own_files_and_refuses_an_edited_one(pendulum_design, scenarios, claims, report_dir,
                                                                  tmp_path):
    rep = tmp_path / "rep"
    shutil.copytree(report_dir, rep)
    analysis.write_report(pendulum_design, rep, scenarios, claims, dpi=20)  # lpvgen's (manifest): replaced
    assert (rep / "fig5_taylor_error.png").read_bytes() != (report_dir / "fig5_taylor_error.png").read_bytes()
    (rep / "summary.md").write_text("my edit")
    with pytest.raises(SpecError, match=r"summary.md \(edited since lpvgen wrote it\) would be overwritten"):
        analysis.write_report(pendulum_design, rep, scenarios, claims, dpi=20, force=True)
    assert (rep / "summary.md").read_text() == "my edit"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


@pytest.mark.parametrize("mine", ["file", "folder"])
def test_report_never_replaces_a_summary_md_of_the_user(pendulum_design, scenarios, claims, tmp_path, mine):
    """rep/summary.md written by the user, or a folder rep/summary.md/ with a chapter inside: kept."""
    rep = tmp_path / "rep"
    rep.mkdir()
    if mine == "file":
        (rep / "summary.md").write_text("my summary")
    else:
        (rep / "summary.md").mkdir()
        (rep / "summary.md" / "thesis_chapter.tex").write_text("\\chapter{Results}")
    before = tree(rep)
    for force in (False, True):
        with pytest.raises(SpecError, match=r"summary.md \(not written by lpvgen\) would be overwritten"):
            analysis.write_report(pendulum_design, rep, scenarios, claims, dpi=20, force=force)
        assert tree(rep) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


def test_cli_report_refuses_a_users_summary_md_before_the_runs(design_file, tmp_path, capsys, monkeypatch):
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "summary.md").write_text("my summary")
    monkeypatch.setattr(report, "run_scenarios", lambda *a, **k: pytest.fail("ran before refusing"))
    assert main(["report", str(design_file), "-o", str(rep), "--force"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "summary.md (not written by lpvgen) would be overwritten" in err, err
    assert (rep / "summary.md").read_text() == "my summary"


def test_a_file_added_while_the_report_runs_is_kept(pendulum_design, scenarios, claims, report_dir, tmp_path,
                                                     monkeypatch):
    rep = tmp_path / "rep"
    shutil.copytree(report_dir, rep)
    drawn = report.summary_markdown

    def summary_while_the_user_saves_a_file(*args, **kwargs):
        (rep / "notes.txt").write_text("saved during the run")
        return drawn(*args, **kwargs)

    monkeypatch.setattr(report, "summary_markdown", summary_while_the_user_saves_a_file)
    analysis.write_report(pendulum_design, rep, scenarios, claims, dpi=20)
    assert (rep / "notes.txt").read_text() == "saved during the run"
    assert "notes.txt" not in json.loads((rep / MANIFEST_NAME).read_text())["files"]


def test_a_symlinked_report_folder_is_written_through_and_nothing_is_left_beside_it(
        pendulum_design, scenarios, claims, report_dir, tmp_path):
    target = tmp_path / "elsewhere" / "my_reports"
    target.parent.mkdir()
    shutil.copytree(report_dir, target)
    link = tmp_path / "work" / "rep"
    link.parent.mkdir()
    link.symlink_to(target, target_is_directory=True)
    analysis.write_report(pendulum_design, link, scenarios, claims, dpi=20)
    assert link.is_symlink() and (target / "summary.md").is_file()
    assert sorted(p.name for p in link.parent.iterdir()) == ["rep"]
    assert sorted(p.name for p in target.parent.iterdir()) == ["my_reports"]
    assert sorted(p.name for p in target.iterdir()) == sorted((*report.REPORT_FILES, MANIFEST_NAME))


def test_the_committed_figures_are_lpvgens_so_reproduce_py_can_rewrite_them():
    """examples/t_pendulum/figures carries the manifest of its files: a report may replace them."""
    report.check_output_folder(ROOT / "examples" / "t_pendulum" / "figures")


@pytest.mark.parametrize("special", ["fifo", "symlink to /dev/null"])
def test_report_into_a_fifo_or_device_is_refused_before_the_runs(design_file, tmp_path, capsys, monkeypatch,
                                                                  special):
    out = tmp_path / "rep"
    if special == "fifo":
        os.mkfifo(out)
    else:
        out.symlink_to("/dev/null")
    monkeypatch.setattr(report, "run_scenarios", lambda *a, **k: pytest.fail("ran before refusing"))
    assert main(["report", str(design_file), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a folder" in err, err
    assert os.path.lexists(out) and not out.is_file() and not out.is_dir()


# ------------------------------------------------------------------------------ frequency domain
def test_sensitivities_match_a_python_control_interconnection(pendulum_design):
    h = 2e-3
    A, B, C, D = t_pendulum.linearise()
    G = control.c2d(control.ss(A, B, C, D), h, method="zoh")
    P = control.ss(G.A, np.hstack([G.B, G.B]), C, np.zeros((2, 2)), h,
                   inputs=["u", "d"], outputs=["z", "theta"], name="P")
    Kh = pendulum_design.controller.at(h)
    K = control.ss(Kh.A, Kh.B, Kh.C, Kh.D, h, inputs=["r", "z", "theta"], outputs=["u"], name="K")
    loop = control.interconnect([P, K], inplist=["r", "d"], outlist=["theta", "u"])
    w = np.array([0.01, 0.3, 1.0, 5.0, 40.0, 700.0])
    s = frequency.sensitivities(pendulum_design, h, w)
    response = np.array([loop(np.exp(1j * wi * h)) for wi in w])  # (F, outputs, inputs)
    np.testing.assert_allclose(s.S_e, np.abs(1.0 - response[:, 0, 0]), rtol=1e-8)
    np.testing.assert_allclose(s.S_u_K1, np.abs(response[:, 1, 0]), rtol=1e-8)
    np.testing.assert_allclose(s.M_S_y_G, np.abs(response[:, 0, 1]), rtol=1e-8)


def test_bandwidth_is_the_first_half_power_crossing_of_S_e(pendulum_design):
    h = 1e-3
    bandwidth = frequency.sensitivity_bandwidth(pendulum_design, h)
    at = frequency.sensitivities(pendulum_design, h, np.array([bandwidth]))
    assert at.S_e[0] == pytest.approx(1 / math.sqrt(2), rel=1e-8)
    below = frequency.sensitivities(pendulum_design, h, np.logspace(-4, math.log10(bandwidth * 0.999), 400))
    assert np.all(below.S_e < 1 / math.sqrt(2))


# ------------------------------------------------------------------------------ simulation pieces
def test_runge_kutta_plant_matches_the_solve_ivp_plant(pendulum_design):
    reference = analysis.square_reference(0.05, 2.0)
    profile = analysis.random_period(1e-3, 3e-3, seed=3, hold_s=0.1)
    exact = analysis.run_loop(model_plant("t_pendulum"), pendulum_design.controller, profile, 1.5, reference)
    fast = analysis.run_loop(analysis.RungeKuttaPlant(model_plant("t_pendulum")), pendulum_design.controller,
                             profile, 1.5, reference)
    np.testing.assert_allclose(fast.x, exact.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.u, exact.u, rtol=0, atol=1e-9)


def test_schedule_on_change_leaves_the_run_bit_identical(pendulum_design):
    plant = model_plant("t_pendulum", linear=True)
    profile = analysis.square_period(1e-3, 3e-3, 0.05)
    reference = analysis.square_reference(0.05, 0.08)
    bare = analysis.run_loop(plant, pendulum_design.controller, profile, 0.3, reference)
    wrapped = analysis.run_loop(plant, analysis.ScheduleOnChange(pendulum_design.controller), profile, 0.3,
                                reference)
    np.testing.assert_array_equal(wrapped.u, bare.u)
    np.testing.assert_array_equal(wrapped.x, bare.x)


# ------------------------------------------------------------------------------ the simulate CLI
def test_simulate_cli_writes_a_csv_whose_rows_parse(design_file, pendulum_design, tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["simulate", str(design_file), "--profile", "square", "--duration", "0.4",
                 "-o", str(out)]) == 0
    with open(out, newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    signals = pendulum_design.spec.signals
    assert header[:2] == ["t (s)", "h (s)"] and f"u:{signals.inputs[0].label()}" in header
    assert f"tracked:{signals.tracked[0].label()}" in header and f"y:{signals.outputs[1].label()}" in header
    values = np.array([[float(v) for v in row] for row in body])
    assert values.shape == (400, len(header))
    assert np.all(np.isfinite(values))
    np.testing.assert_allclose(np.diff(values[:, 0]), 1e-3, rtol=1e-9)
    assert "wrote" in capsys.readouterr().out


def test_simulate_cli_plot_is_a_png(design_file, tmp_path):
    out = tmp_path / "run.png"
    assert main(["simulate", str(design_file), "--profile", "constant", "--period", "0.003",
                 "--plant", "linear", "--duration", "0.3", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == PNG_SIGNATURE


@pytest.mark.parametrize("arguments, field", [
    (["--profile", "zigzag"], "--profile"),
    (["--duration", "-1"], "--duration"),
    (["--duration", "soon"], "--duration"),
    (["--plant", "quantum"], "--plant"),
    (["--profile", "constant", "--period", "0.01"], "--period"),
    (["--profile", "sine", "--period", "0.002"], "--period"),
    (["--amplitude", "0"], "--amplitude"),
])
def test_simulate_cli_rejects_bad_arguments_with_one_line(design_file, tmp_path, capsys, arguments, field):
    code = main(["simulate", str(design_file), "-o", str(tmp_path / "x.csv"), *arguments])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and field in err
    assert not (tmp_path / "x.csv").exists()


def test_simulate_cli_needs_an_output(design_file, capsys):
    assert main(["simulate", str(design_file)]) == 2
    assert "-o run.csv" in capsys.readouterr().err


def test_report_cli_rejects_a_missing_design(tmp_path, capsys):
    assert main(["report", str(tmp_path / "none.json"), "-o", str(tmp_path / "rep")]) == 2
    assert "no such design file" in capsys.readouterr().err
    assert not (tmp_path / "rep").exists()


# ------------------------------------------------------------------------------ the paper's claims
def test_claims_are_measured_on_the_nonlinear_plant(claims):
    assert claims["plant"] == "nonlinear"


def test_settling_time_grows_with_the_period(claims):
    settling = claims["settling"]
    assert math.isfinite(settling["at_h_max_s"])
    assert settling["at_h_max_s"] > settling["at_h_min_s"] > 0.0
    assert settling["holds"]


def test_sensitivity_bandwidth_falls_as_the_period_grows(claims):
    bandwidth = claims["bandwidth"]
    assert bandwidth["at_h_min_rad_s"] > bandwidth["at_h_max_rad_s"] > 0.0
    assert bandwidth["holds"]


def test_period_switch_gives_no_larger_control_increment_than_elsewhere(claims):
    switching = claims["switching"]
    assert len(switching["switch_times_s"]) == 4  # 1 → 3 → 1 → 3 → 1 ms over 60 s
    assert switching["max_du_at_switch"] <= switching["max_du_elsewhere"]


@pytest.mark.parametrize("profile", ["sine", "square", "random"])
def test_loop_stays_bounded_and_tracking_under_a_varying_period(claims, profile):
    entry = claims["stability"][profile]
    assert not entry["diverged"]
    assert entry["duration_s"] >= 60.0
    assert entry["bounded"] and entry["holds"]


def test_claims_hold_lists_every_verdict(claims):
    assert analysis.claims_hold(claims) == {
        "settling": True, "bandwidth": True, "switching": True,
        "stability_sine": True, "stability_square": True, "stability_random": True}


# ------------------------------------------------------------------------------ failing claims
def _with_failure(claims: dict, profile: str = "sine") -> dict:
    failed = copy.deepcopy(claims)
    failed["stability"][profile]["holds"] = False
    failed["stability"][profile]["bounded"] = False
    return failed


def test_a_failing_claim_is_listed_first_in_the_summary(pendulum_design, claims):
    text = summary.summary_markdown(pendulum_design, _with_failure(claims))
    sections = [line for line in text.splitlines() if line.startswith("## ")]
    assert sections[0] == "## Failing claims"
    first = text.split("## Failing claims", 1)[1].split("##", 1)[0]
    assert "stability_sine" in first and "stability_square" not in first
    assert "## Failing claims" not in summary.summary_markdown(pendulum_design, claims)


def test_failed_claims_is_one_line_per_failure(claims):
    assert claim_checks.failed_claims(claims) == []
    failed = _with_failure(_with_failure(claims), "random")
    failed["settling"]["holds"] = False
    lines = claim_checks.failed_claims(failed)
    assert [line.split(":")[0] for line in lines] == ["settling", "stability_sine", "stability_random"]


@pytest.mark.parametrize("check, code", [(False, 0), (True, 3)])
def test_report_check_exits_3_with_one_stderr_line_per_failing_claim(design_file, claims, tmp_path, capsys,
                                                                    monkeypatch, check, code):
    failed = _with_failure(_with_failure(claims), "square")
    monkeypatch.setattr(report, "write_report", lambda *args, **kwargs: failed)
    arguments = ["report", str(design_file), "-o", str(tmp_path / "rep")] + (["--check"] if check else [])
    assert main(arguments) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2
    assert "stability_sine" in err[0] and "stability_square" in err[1]


def test_report_check_exits_0_when_every_claim_holds(design_file, claims, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(report, "write_report", lambda *args, **kwargs: claims)
    assert main(["report", str(design_file), "-o", str(tmp_path / "rep"), "--check"]) == 0
    assert capsys.readouterr().err == ""


def test_the_informational_run_that_leaves_its_bound_says_what_it_is(pendulum_design, caplog, monkeypatch):
    # A 1 rad step takes θ past 0.5 within the second; the other runs (±0.05 rad) stay far below.
    monkeypatch.setattr(scenarios_module, "STATE_LIMIT", 0.5)
    settings = analysis.ScenarioSettings(amplitude=0.05, reference_period_s=1.0, stability_duration_s=0.2,
                                         large_amplitude=1.0)
    with caplog.at_level(logging.WARNING, logger="lpvgen.analysis"):
        scenarios = analysis.run_scenarios(pendulum_design, settings, workers=1)
    large = scenarios.runs["large_amplitude"]
    assert large.diverged and 0.0 < large.end_time < 1.0
    assert np.max(np.abs(large.x)) <= 0.5 and not any(run.diverged for name, run in scenarios.runs.items()
                                                      if name != "large_amplitude")
    unit = pendulum_design.spec.signals.tracked[0].unit
    expected = (f"informational ±1{' ' + unit if unit else ''} run left the bound |x| ≤ 0.5 at "
                f"t = {large.end_time:.4g} s: kept as NOT bounded")
    assert [record.getMessage() for record in caplog.records] == [expected]


# ------------------------------------------------------------------------------ limits, names
def _with_signals(design_, signals):
    return dataclasses.replace(design_, spec=dataclasses.replace(design_.spec, signals=signals))


def test_simulate_saturates_u_at_the_spec_limits(pendulum_design):
    free = analysis.simulate(pendulum_design, "constant", 1.0, "linear", amplitude=0.05)
    limit = 0.5 * float(np.max(np.abs(free.u)))
    signals = pendulum_design.spec.signals
    limited = dataclasses.replace(signals, inputs=(dataclasses.replace(signals.inputs[0], min=-limit, max=limit),))
    run = analysis.simulate(_with_signals(pendulum_design, limited), "constant", 1.0, "linear", amplitude=0.05)
    assert np.max(np.abs(run.u)) == pytest.approx(limit, rel=0, abs=0)
    assert np.count_nonzero(np.abs(run.u) == limit) > 10
    unsaturated = analysis.simulate(_with_signals(pendulum_design, limited), "constant", 1.0, "linear",
                                    amplitude=0.05, saturate=False)
    np.testing.assert_array_equal(unsaturated.u, free.u)


MOTOR_SPEC = """name = "dc_motor"
[plant]
A = [[0.0, 1.0], [0.0, -20.0]]
B = [[0.0], [200.0]]
C = [[1.0, 0.0]]
D = [[0.0]]
[sampling]
h_min = 0.0005
h_max = 0.005
taylor_order = 2
polytope = "reduced"
[problem]
kind = "tracking"
tracked = [[1.0, 0.0]]
input_disturbance = true
[problem.input_filter]
bandwidth = 500.0
[weights.error]
M_S = 2.0
eps_S = 0.01
w_S_max = 20.0
[weights.control]
M_U = 5.0
"""


@pytest.fixture(scope="module")
def motor_design():
    from lpvgen.spec.signals import Signal, Signals

    named = Signals(inputs=(Signal("voltage", "V", -12.0, 12.0),), outputs=(Signal("angle", "rad"),),
                    tracked=(Signal("angle", "rad"),))
    return _with_signals(design(parse_spec(MOTOR_SPEC)), named)


def test_a_new_plant_gets_its_own_names_in_the_csv_figure_and_summary(motor_design, tmp_path):
    run = analysis.simulate(motor_design, "square", 1.0, amplitude=1.0, reference_period_s=0.5)
    run.to_csv(tmp_path / "run.csv")
    header = (tmp_path / "run.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header == ["t (s)", "h (s)", "r:angle (rad)", "y:angle (rad)", "u:voltage (V)", "x:x0", "x:x1",
                      "tracked:angle (rad)", "flags"]
    figure = analysis.response_figure(run, "motor", outputs=())
    labels = [axis.get_ylabel() for axis in figure.axes]
    assert labels == ["angle (rad)", "voltage (V)", "h [ms]"]
    settings = analysis.ScenarioSettings(reference_period_s=0.5, stability_duration_s=1.0, square_period_s=0.6)
    scenarios = analysis.run_scenarios(motor_design, settings, workers=1)
    measured = analysis.measure_claims(motor_design, scenarios)
    assert measured["units"] == {"tracked": "rad", "input": "V"}
    text = summary.summary_markdown(motor_design, measured)
    assert "±1 rad on angle" in text and "max abs voltage (V)" in text and "max abs angle (rad)" in text
    assert "θ" not in text and "theta" not in text and "(N)" not in text and " N elsewhere" not in text


GENERIC_CODE = sorted((ROOT / "lpvgen" / "analysis").glob("*.py")) + [ROOT / "lpvgen" / "cli" / "commands_analysis.py"]


@pytest.mark.parametrize("path", GENERIC_CODE, ids=lambda p: p.name)
def test_the_analysis_code_names_no_pendulum_signal(path):
    text = path.read_text(encoding="utf-8")
    for word in ("θ", "theta", "pendulum", "(N)", "[N]", "(rad)", "[rad]", " rad ", "N/rad", "rad/N"):
        assert word not in text, f"{path.name} mentions {word!r}"


def test_simulate_takes_a_design_file_as_well_as_a_design(design_file, pendulum_design):
    from_file = analysis.simulate(design_file, "square", 0.2, "linear")
    from_design = analysis.simulate(pendulum_design, "square", 0.2, "linear")
    np.testing.assert_array_equal(from_file.u, from_design.u)
    np.testing.assert_array_equal(from_file.r, 0.05)  # the pendulum's reference level (models/t_pendulum.py)


def test_importing_lpvgen_analysis_costs_nothing_beyond_lpvgen():
    code = ("import sys, lpvgen; before = set(sys.modules); import lpvgen.analysis as a; {use}"
            "print(sorted(set(sys.modules) - before - {{'lpvgen.analysis'}}))")
    added = subprocess.run([sys.executable, "-c", code.format(use="")], capture_output=True, text=True,
                           check=True).stdout.strip()
    assert added == "[]"
    used = subprocess.run([sys.executable, "-c", code.format(use="a.sine_period; ")], capture_output=True,
                          text=True, check=True).stdout
    assert "lpvgen.analysis.profiles" in used and "matplotlib" not in used and "scipy.linalg" not in used
