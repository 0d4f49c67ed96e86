"""Every bad input: one line naming the field or the cause and a fix, the right exit code, no
traceback, and nothing written. docs/errors.md is this table in prose."""

import json
import subprocess
import sys
from dataclasses import dataclass

import pytest
from conftest import cached_design, pendulum_spec_text, servo_spec_text, servo_weights

from lpvgen.cli.main import main
from lpvgen.pipeline.design import integrity_hash

BASE = pendulum_spec_text()


def _servo(pole: str, extra: str = "") -> str:
    """The general-kind servo over [10, 30] ms with its output weight's pole at ``pole``."""
    return servo_spec_text("h_min = 0.01\nh_max = 0.03", servo_weights(pole, extra))


@dataclass(frozen=True)
class Case:
    name: str
    command: str             # "design" or "emit"/"verify" (on a design file)
    spec: str | None         # spec text for design; None for design-file cases
    exit_code: int
    message: str             # a fragment the one-line message must contain
    design_edit: str = ""    # how to spoil the design file
    extra_args: tuple = ()
    argv: tuple = ()         # the whole command line instead ({tmp}: the test folder)


def r(old, new, count=1):
    return BASE.replace(old, new, count)


# ------------------------------------------------------------------ numbers, sizes and limits
BIG = "9" * 400


def _general(pole: str, gain: str = "0.5") -> str:
    return _servo(pole).replace("gain = 0.5", f"gain = {gain}")


def _plant(a: str, b: str = "[[0.0], [1.0]]", c: str = "[[1.0, 0.0]]", tracked: str = "[[1.0, 0.0]]") -> str:
    return r('model = "t_pendulum"', f"A = {a}\nB = {b}\nC = {c}").replace("tracked = [[0, 0, 1, 0]]",
                                                                        f"tracked = {tracked}")


def _params(line: str) -> str:
    return r("# [plant.params]", f"[plant.params]\n{line}\n#")


def _large_plant(n: int = 60) -> str:
    """A stable n-state plant: its synthesis SDP is estimated at about 9 GB."""
    import numpy as np
    from conftest import random_plant

    A, B, C = random_plant(np.random.default_rng(1), n, 1, 2, stable=True)
    fmt = lambda m: "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in row) + "]" for row in m) + "]"  # noqa: E731
    return _plant(fmt(A), fmt(B), fmt(C), fmt(np.ones((1, n))))


LIMIT_CASES = [
    Case("big_integer_period", "design", r("h_max = 0.003", f"h_max = {BIG}"), 2, "sampling.h_max = 999999999999…(400 digits)"),
    Case("big_integer_weight", "design", r("M_S = 2.0", f"M_S = {BIG}"), 2, "weights.error.M_S = 999999999999…(400 digits)"),
    Case("big_integer_tracked", "design", r("tracked = [[0, 0, 1, 0]]", f"tracked = [[0, 0, {BIG}, 0]]"), 2,
         "problem.tracked[0][2] = 999999999999…(400 digits)"),
    Case("big_integer_parameter", "design", _params(f"m1 = {BIG}"), 2, "plant.params.m1 = 999999999999…(400 digits)"),
    Case("big_integer_pole", "design", _general(f"-{BIG}"), 2, "weights.output[0].poles[0] = -99999999999…(401 digits)"),
    Case("certificate_periods_huge", "design", r('solver = "CLARABEL"', 'solver = "CLARABEL"\ncertificate_periods = 1' + "0" * 400),
         2, "synthesis.certificate_periods = 100000000000…(401 digits): at most 100000"),
    Case("period_huge", "design", r("h_max = 0.003", "h_max = 1e308"), 2, "sampling.h_max = 1e+308: outside the supported range"),
    Case("plant_entry_huge", "design", _plant("[[1e300, 1.0], [0.0, -1.0]]"), 2, "plant.A[0][0] = 1e+300: outside the supported range"),
    Case("plant_mode_too_fast", "design", _plant("[[1e9, 1.0], [0.0, -1.0]]"), 2,
         "plant.A: an unstable mode with Re(λ)·h_max = 3e+06"),
    Case("parameter_tiny", "design", _params("m1 = 1e-300"), 2, "plant.params.m1 = 1e-300: outside the supported range"),
    Case("parameter_huge", "design", _params("g = 1e300"), 2, "plant.params.g = 1e+300: outside the supported range"),
    Case("integer_over_4300_digits", "design", r("M_S = 2.0", "M_S = " + "9" * 5001), 2,
         "a number has more than 4300 digits; no value needs that many (see docs/spec.md)"),
    Case("period_range_one_ulp", "design", r("h_max = 0.003", "h_max = 0.0010000000000000002"), 2,
         "sampling: h_max - h_min = 2.17e-19 s is narrower than 1e-06 x h_max"),
    Case("arrays_nested_deep", "design", r("M_U = 5.0", "M_U = " + "[" * 5000 + "]" * 5000), 2, "nested too deep"),
    Case("tables_nested_deep", "design", r("M_U = 5.0", "M_U = " + "{a=" * 3000 + "1" + "}" * 3000), 2, "nested too deep"),
    Case("pole_pair_not_a_number", "design", _general('["x", 0]'), 2, "weights.output[0].poles[0][0] = 'x': expected a number"),
    Case("bandwidth_huge", "design", r("bandwidth = 100.0", "bandwidth = 1e300"), 2,
         "problem.input_filter.bandwidth = 1e+300: outside the supported range"),
    Case("eps_S_huge", "design", r("eps_S = 0.01", "eps_S = 1e300"), 2, "weights.error.eps_S = 1e+300: outside the supported range"),
    Case("w_S_max_huge", "design", r("w_S_max = 1.5", "w_S_max = 1e300"), 2, "weights.error.w_S_max = 1e+300: outside the supported range"),
    Case("weight_corner_out_of_range", "design", r("w_S_max = 1.5", "w_S_max = 1e6"), 2,
         "weights.error: M_S·w_S_max = 2e+06 rad/s (a corner of W_e) is outside"),
    Case("matrix_nested_too_deep", "design", _plant("[[[1.0]]]", "[[1.0]]", "[[1.0]]", "[[1.0]]"), 2,
         "plant.A: entry [0][0] is a list"),
    Case("name_too_long", "design", r('name = "t_pendulum"', 'name = "' + "a" * 300 + '"'), 2, "is 300 characters long, at most 32"),
    Case("spec_too_large", "design", BASE + "#" * (1 << 20), 2, "larger than 1048576 bytes"),
    Case("spec_not_regular", "design", None, 2, "/dev/zero: not a regular file; give the spec file (.toml)",
         argv=("design", "/dev/zero", "-o", "{tmp}/d.json")),
    Case("sdp_too_large", "design", _large_plant(), 3, "the synthesis SDP is too large for synthesis.max_memory = 4 GB"),
    Case("sdp_over_max_memory", "design", r('solver = "CLARABEL"', 'solver = "CLARABEL"\nmax_memory = 0.1'), 3,
         "too large for synthesis.max_memory = 0.1 GB"),
    Case("max_memory_out_of_range", "design", r('solver = "CLARABEL"', 'solver = "CLARABEL"\nmax_memory = 1e9'), 2,
         "synthesis.max_memory = 1000000000.0: outside the supported range [0.1, 1024] GB"),
    Case("cli_bad_choice", "emit", None, 2, "lpvgen emit: error: argument --target: invalid choice: 'x'",
         extra_args=("--target", "x")),
    Case("cli_missing_argument", "design", None, 2, "lpvgen design: error: the following arguments are required: spec",
         argv=("design",)),
    Case("cli_extra_argument", "design", BASE, 2, "lpvgen design: error: unrecognized arguments: extra",
         argv=("design", "{tmp}/spec.toml", "extra", "-o", "{tmp}/d.json")),
    Case("cli_unknown_command", "design", None, 2, "lpvgen: error: unknown command 'desgin'; use one of design",
         argv=("desgin", "{tmp}/spec.toml")),
    Case("design_output_folder_slash", "design", BASE, 2, "-o {tmp}/newdir/: the folder does not exist",
         argv=("design", "{tmp}/spec.toml", "-o", "{tmp}/newdir/")),
]


CASES = [
    Case("toml_syntax", "design", BASE.replace('name = "t_pendulum"', 'name = "t_pendulum'), 2, "not valid TOML"),
    Case("unknown_key", "design", r("taylor_order = 2", "taylor_order = 2\ntaylor = 3"), 2, "sampling.taylor: unknown key"),
    Case("missing_key", "design", r("h_min = 0.001", ""), 2, "sampling.h_min: missing"),
    Case("wrong_type", "design", r("h_min = 0.001", 'h_min = "1 ms"'), 2, "sampling.h_min = '1 ms': expected a number"),
    Case("a_not_square", "design", r('model = "t_pendulum"', "A = [[0.0, 1.0]]\nB = [[0.0]]\nC = [[1.0, 0.0]]"), 2,
         "plant.A: is 1x2, must be square"),
    Case("b_rows", "design", r('model = "t_pendulum"', "A = [[0.0, 1.0], [0.0, -1.0]]\nB = [[1.0]]\nC = [[1.0, 0.0]]"), 2,
         "plant.B: has 1 rows, expected 2"),
    Case("c_cols", "design", r('model = "t_pendulum"', "A = [[0.0, 1.0], [0.0, -1.0]]\nB = [[0.0], [1.0]]\nC = [[1.0]]"),
         2, "plant.C: has 1 columns, expected 2"),
    Case("nan_in_matrix", "design", r('model = "t_pendulum"', "A = [[0.0, nan], [0.0, -1.0]]\nB = [[0.0], [1.0]]\nC = [[1.0, 0.0]]"),
         2, "plant.A: contains NaN or inf"),
    Case("inf_in_matrix", "design", r('model = "t_pendulum"', "A = [[0.0, 1.0], [0.0, -1.0]]\nB = [[0.0], [inf]]\nC = [[1.0, 0.0]]"),
         2, "plant.B: contains NaN or inf"),
    Case("h_min_not_positive", "design", r("h_min = 0.001", "h_min = 0.0"), 2, "sampling.h_min = 0.0: must be > 0"),
    Case("schedule_unknown", "design", r("taylor_order = 2", 'taylor_order = 2\nschedule = "late"'), 2,
         "sampling.schedule = 'late': use one of 'ahead', 'behind'"),
    Case("max_rate_not_positive", "design", r("h_max = 0.003", "h_max = 0.003\nmax_rate = 0.0"), 2,
         "sampling.max_rate = 0.0: must be > 0"),
    Case("max_rate_bounds_nothing", "design", r("h_max = 0.003", "h_max = 0.003\nmax_rate = 0.002"), 2,
         "sampling.max_rate = 0.002: not below h_max - h_min = 0.002 s, so it bounds no change of h; remove it "
         "(arbitrary switching) or give a smaller rate (s per sample)"),
    Case("dwell_too_short", "design", r("h_max = 0.003", "h_max = 0.003\ndwell = 1"), 2,
         "sampling.dwell = 1: must be >= 2 (samples h is held after each change; 1 is arbitrary switching); "
         "remove it or give 2 or more"),
    Case("dwell_not_integer", "design", r("h_max = 0.003", "h_max = 0.003\ndwell = 2.5"), 2,
         "sampling.dwell = 2.5: expected an integer"),
    Case("dwell_single_period", "design", r("h_max = 0.003", "h_max = 0.001\ndwell = 3"), 2,
         "sampling.dwell: a single period (h_max = h_min) never changes; remove it"),
    Case("design_switching_edited", "verify", None, 2, "switching: kind = 'dwell', max_rate = None, dwell = 4 is "
         "not the class of the spec's sampling.max_rate and dwell (arbitrary switching)", design_edit="switching+rehash"),
    Case("h_max_below_h_min", "design", r("h_max = 0.003", "h_max = 0.0005"), 2, "sampling.h_max = 0.0005 < h_min"),
    Case("order_below_one", "design", r("taylor_order = 2", "taylor_order = 0"), 2, "sampling.taylor_order = 0: must be >= 1"),
    Case("order_too_large", "design", r("taylor_order = 2", "taylor_order = 25"), 2, "sampling.taylor_order = 25: at most 20"),
    Case("full_box_too_big", "design", r("taylor_order = 2", "taylor_order = 11").replace('"reduced"', '"full"', 1), 2,
         "2^11 vertices"),
    Case("reduced_needs_h0_min", "design", r("h_max = 0.003", "h_max = 0.003\nh0 = 0.002"), 2,
         "sampling.h0 = 0.002: the reduced polytope needs h0 = h_min"),
    Case("pole_not_proportional", "design", _servo("-0.015", "pole_offsets = [0.2]"), 2,
         "weights.output[0].pole_offsets[0] = 0.2 rad/s: a pole or zero of the variable part must be proportional to f"),
    Case("pole_complex", "design", _servo('"-0.015+1j"'), 2, "weights.output[0].poles[0] = '-0.015+1j' is complex"),
    Case("pole_at_zero", "design", _servo("0.0"), 2, "weights.output[0].poles[0] = 0: a pole at 0 is an integrator"),
    Case("eps_S_not_positive", "design", r("eps_S = 0.01", "eps_S = 0.0"), 2, "weights.error.eps_S = 0.0: must be > 0"),
    Case("tracked_row_length", "design", r("tracked = [[0, 0, 1, 0]]", "tracked = [[0, 1, 0]]"), 2,
         "problem.tracked: rows have 3 entries, but the plant has 4 states"),
    Case("unstabilisable_plant", "design", r('model = "t_pendulum"', "A = [[1.0, 0.0], [0.0, -1.0]]\nB = [[0.0], [1.0]]\nC = [[1.0, 1.0]]").replace(
        "tracked = [[0, 0, 1, 0]]", "tracked = [[0.0, 1.0]]"), 2, "A3 violated: (A'_0, B'_u) is not stabilisable"),
    Case("unknown_model", "design", r('model = "t_pendulum"', 'model = "cart_pole"'), 2, "plant.model = 'cart_pole'"),
    Case("bad_model_parameter", "design", r("# [plant.params]", "[plant.params]\nlength = 0.3").replace(
        "# overrides, e.g.", "#"), 2, "plant.params.length"),
    Case("prefix_not_identifier", "design", r('name = "t_pendulum"', 'name = "t-pendulum"'), 2, "name = 't-pendulum': must be a C identifier"),
    Case("solver_unknown", "design", r('solver = "CLARABEL"', 'solver = "GUROBI"'), 2, "synthesis.solver = 'GUROBI'"),
    Case("solver_lower_case", "design", r('solver = "CLARABEL"', 'solver = "clarabel"'), 2,
         "synthesis.solver = 'clarabel': solver names are upper case; write 'CLARABEL'"),
    Case("fallback_solver_lower_case", "design", r('solver = "CLARABEL"', 'solver = "CLARABEL"\nfallback_solvers = ["scs"]'),
         2, "synthesis.fallback_solvers[0] = 'scs': solver names are upper case; write 'SCS'"),
    Case("lyapunov_unknown", "design", r("backoff = 0.01", 'backoff = 0.01\nlyapunov = "quadratic"'), 2,
         "synthesis.lyapunov = 'quadratic': use one of \"common\", \"parameter_dependent\""),
    Case("lyapunov_needs_grid", "design", r("backoff = 0.01", 'backoff = 0.01\nlyapunov = "parameter_dependent"'),
         2, 'synthesis.lyapunov = "parameter_dependent": only with polytope = "grid" (here \'reduced\')'),
    Case("solver_not_installed", "design", r('solver = "CLARABEL"', 'solver = "MOSEK"\nfallback_solvers = []'), 3,
         "MOSEK not installed"),
    Case("solver_time_limit", "design", r('solver = "CLARABEL"', 'solver = "CLARABEL"\nfallback_solvers = []\ntime_limit = 0.0001'), 3,
         "time limit reached"),
    Case("infeasible", "design", r("h_min = 0.001", "h_min = 0.5").replace("h_max = 0.003", "h_max = 1.0"), 3,
         "synthesis: numerical failure, not a proof of infeasibility: the LTI optimum at the frozen periods is finite"),
    Case("not_certified", "design", r("taylor_order = 2", "taylor_order = 1").replace("h_max = 0.003", "h_max = 0.05").replace(
        'solver = "CLARABEL"', 'solver = "CLARABEL"\nfallback_solvers = []'), 3,
         "Taylor order N = 1 is too low for [1, 50] ms (Taylor remainder ‖Φ − Φ_N‖/‖Φ‖ = 0.093): no common quadratic "
         "certificate of the exact sampled loop under switching was found"),
    Case("anti_windup_unknown", "design", r("input_disturbance = true", 'input_disturbance = true\nanti_windup = "dynamic"'),
         2, "problem.anti_windup = 'dynamic': use one of 'none', 'static'"),
    Case("anti_windup_general", "design", _servo("-0.03").replace('kind = "general"', 'kind = "general"\nanti_windup = "static"'),
         2, 'problem.anti_windup: only "none" with kind = "general"'),
    Case("anti_windup_no_limits", "design", r("input_disturbance = true", 'input_disturbance = true\nanti_windup = "static"').replace(
        'model = "t_pendulum"', 'model = "t_pendulum"\n[[plant.inputs]]\nname = "force"'), 2,
         'problem.anti_windup = "static": plant input 0 needs actuator limits with min < 0 < max'),
    Case("anti_windup_decay_range", "design", r("input_disturbance = true",
         'input_disturbance = true\nanti_windup = "static"\nanti_windup_decay = 1.0'), 2,
         "problem.anti_windup_decay = 1.0: must be in [0, 1) (the fraction of the largest decay of the clamped "
         "controller; docs/antiwindup.md)"),
    Case("grid_periods_out_of_range", "design", r('polytope = "reduced"', 'polytope = "grid"\ngrid_periods = 1'), 2,
         "sampling.grid_periods = 1: must be between 2 and 129 (the C holds one table per period)"),
    Case("grid_periods_not_integer", "design", r('polytope = "reduced"', 'polytope = "grid"\ngrid_periods = 4.5'), 2,
         "sampling.grid_periods = 4.5: expected an integer number of periods (>= 2), e.g. 5"),
    Case("grid_periods_without_grid", "design", r('polytope = "reduced"', 'polytope = "reduced"\ngrid_periods = 9'),
         2, 'sampling.grid_periods: only used with polytope = "grid" or "auto" (here \'reduced\'); remove it or set '
         'polytope = "grid"'),
    Case("grid_needs_h0_min", "design", r('polytope = "reduced"', 'polytope = "grid"\nh0 = 0.002'), 2,
         "sampling.h0 = 0.002: polytope = 'grid' needs h0 = h_min (h0 is the expansion point of a Taylor polytope); "
         "remove h0"),
    Case("grid_auto_order", "design", r('polytope = "reduced"', 'polytope = "grid"').replace(
        "taylor_order = 2", 'taylor_order = "auto"'), 2,
         'sampling.taylor_order = "auto": it chooses the order of a Taylor polytope, and polytope = \'grid\' designs '
         'on the exact plant; give an integer taylor_order or polytope = "reduced"'),
    Case("order_not_integer", "design", r("taylor_order = 2", 'taylor_order = "high"'), 2,
         'sampling.taylor_order = \'high\': expected an integer >= 1 or "auto"'),
    Case("design_corrupt", "emit", None, 2, "not valid JSON", design_edit="truncate"),
    Case("design_unknown_format", "emit", None, 2, "format 7 is not supported", design_edit="format"),
    Case("design_hash_mismatch", "verify", None, 2, "integrity hash does not match the content", design_edit="hash"),
    Case("design_spec_sha_mismatch", "verify", None, 2, "spec_sha256 does not match the embedded spec",
         design_edit="hash+rehash"),
    Case("design_missing_field", "emit", None, 2, "lyapunov: missing", design_edit="drop+rehash"),
    Case("emit_bad_prefix", "emit", None, 2, "prefix", extra_args=("--prefix", "9lives")),
    Case("emit_unwritable_folder", "emit", None, 2, "{tmp}/a_file is not a folder", extra_args=("-o", "{tmp}/a_file/out")),
    Case("design_output_folder_missing", "design", BASE, 2, "does not exist", extra_args=("-o", "{tmp}/no/such/d.json")),
    Case("spec_file_missing", "design", None, 2, "no such spec file"),
    Case("design_file_missing", "emit", None, 2, "no such design file", design_edit="missing"),
] + LIMIT_CASES


@pytest.fixture(scope="module")
def design_json(tmp_path_factory):
    return cached_design(BASE).dumps()


def _prepare(case: Case, tmp_path, design_json: str):
    (tmp_path / "a_file").write_text("not a folder")
    if case.argv:
        if case.spec is not None:
            (tmp_path / "spec.toml").write_text(case.spec)
        return [a.replace("{tmp}", str(tmp_path)) for a in case.argv]
    args = [a.replace("{tmp}", str(tmp_path)) for a in case.extra_args]
    if case.command == "design":
        spec = tmp_path / "spec.toml"
        if case.spec is not None:
            spec.write_text(case.spec)
        out = args[args.index("-o") + 1] if "-o" in args else str(tmp_path / "design.json")
        return ["design", str(spec), "-o", out] + [a for i, a in enumerate(args)
                                                    if a != "-o" and (i == 0 or args[i - 1] != "-o")]
    path = tmp_path / "design.json"
    data = json.loads(design_json)
    if case.design_edit == "format":
        data["format"] = 7
    elif case.design_edit.startswith("hash"):
        data["spec"] = data["spec"].replace("M_U = 5.0", "M_U = 50.0")
    elif case.design_edit.startswith("switching"):  # a class the spec does not declare
        data["switching"] = {"kind": "dwell", "max_rate": None, "dwell": 4}
    elif case.design_edit.startswith("drop"):
        del data["lyapunov"]
    if case.design_edit.endswith("+rehash"):  # a hand-made file with a correct integrity hash
        data["integrity"] = integrity_hash(data)
    text = json.dumps(data)
    if case.design_edit == "truncate":
        text = text[: len(text) // 2]
    if case.design_edit != "missing":
        path.write_text(text)
    if case.command == "verify":
        return ["verify", str(path)]
    out = ["-o", str(tmp_path / "out")] if "-o" not in args else []
    return ["emit", "--target", "c", str(path)] + out + args


def _snapshot(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_gives_one_named_line_and_writes_nothing(case, tmp_path, design_json, capsys):
    argv = _prepare(case, tmp_path, design_json)
    before = _snapshot(tmp_path)
    code = main(argv)
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if ": error: " in line]
    assert code == case.exit_code, captured.err
    assert len(errors) == 1, captured.err
    assert case.message.replace("{tmp}", str(tmp_path)) in errors[0], errors[0]
    assert "Traceback" not in captured.err
    assert _snapshot(tmp_path) == before, "something was written"


def test_error_table_is_documented():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "errors.md").read_text()
    for case in CASES:
        assert f"`{case.name}`" in doc, case.name
    assert len(CASES) >= 25


def test_cli_error_in_a_subprocess_has_no_traceback(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(r("h_min = 0.001", "h_min = -1.0"))
    result = subprocess.run([sys.executable, "-m", "lpvgen", "design", str(spec), "-o",
                             str(tmp_path / "d.json")], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0 and "Traceback" not in result.stderr
    assert result.stderr.startswith("lpvgen design: error: sampling.h_min = -1.0: must be > 0")


# ------------------------------------------------------------------------ the CLI itself
def test_command_modules_do_not_import_the_cli():
    """The registry was an import cycle (cli → commands → cli); now the commands import the registry."""
    code = ("import sys, lpvgen.cli.commands, lpvgen.cli.commands_analysis; "
            "print('lpvgen.cli.main' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_verbose_is_accepted_after_the_subcommand(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(r("h_min = 0.001", "h_min = 0.0"))
    assert main(["design", str(spec), "-v", "-o", str(tmp_path / "d.json")]) == 2
    assert "sampling.h_min = 0.0: must be > 0" in capsys.readouterr().err


@pytest.fixture
def instant_design(monkeypatch):
    """`lpvgen design` without the synthesis: the cached pendulum design, after one slow stage."""
    import lpvgen.pipeline.design
    from lpvgen.runtime import progress

    def fake_design(spec):
        progress.stage_done("synthesis (CLARABEL)", 2.5)
        return cached_design(BASE)
    monkeypatch.setattr(lpvgen.pipeline.design, "design", fake_design)


def test_design_into_an_existing_folder_writes_design_json_inside(tmp_path, instant_design, capsys):
    (tmp_path / "spec.toml").write_text(BASE)
    (tmp_path / "out").mkdir()
    for target in (str(tmp_path / "out"), str(tmp_path / "out") + "/"):
        assert main(["design", str(tmp_path / "spec.toml"), "-o", target]) == 0
        assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["design.json"]
        assert json.loads((tmp_path / "out" / "design.json").read_text())["name"] == "t_pendulum"


def test_design_into_a_missing_folder_is_refused_before_the_synthesis(tmp_path, monkeypatch, capsys):
    import lpvgen.pipeline.design

    def must_not_run(spec):
        raise AssertionError("the synthesis ran although the output folder is missing")
    monkeypatch.setattr(lpvgen.pipeline.design, "design", must_not_run)
    (tmp_path / "spec.toml").write_text(BASE)
    assert main(["design", str(tmp_path / "spec.toml"), "-o", str(tmp_path / "no" / "d.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0] and "mkdir -p" in err[0]
    assert not (tmp_path / "no").exists()


def test_progress_line_of_a_slow_stage_shows_with_verbose_only_off_a_terminal(tmp_path, instant_design, capsys):
    (tmp_path / "spec.toml").write_text(BASE)
    args = ["design", str(tmp_path / "spec.toml"), "-o", str(tmp_path / "d.json")]
    assert main(args) == 0
    assert capsys.readouterr().err == ""
    assert main(args + ["-v"]) == 0
    assert "lpvgen design: synthesis (CLARABEL) 2.5 s" in capsys.readouterr().err.splitlines()


def test_design_passes_one_deadline_to_every_solve(monkeypatch):
    """time_limit covers the whole design: every synthesis attempt gets the same Deadline."""
    import lpvgen.pipeline.design
    from lpvgen.runtime.deadline import Deadline
    from lpvgen.runtime.errors import InfeasibleError
    from lpvgen.spec.document import parse_spec

    seen, left = [], []

    def failing_synthesise(augmented, solvers, options, time_limit):
        seen.append(time_limit)
        left.append(time_limit.remaining())  # when the solve is handed the clock, not after the design
        raise InfeasibleError("presolve failed")
    monkeypatch.setattr(lpvgen.pipeline.design, "synthesise", failing_synthesise)
    spec = parse_spec(r('solver = "CLARABEL"', 'solver = "CLARABEL"\ntime_limit = 7.5'))
    with pytest.raises(InfeasibleError):
        lpvgen.pipeline.design.design(spec)
    solvers = lpvgen.synthesis.solver_chain.solver_order(spec.synthesis)  # CLARABEL, then the fallbacks CVXOPT, SCS
    assert len(seen) == 3 * len(solvers) and all(t is seen[0] for t in seen)  # each solver × 3 bounds, one clock
    assert isinstance(seen[0], Deadline) and seen[0].limit == 7.5 and 0 < left[0] <= 7.5
    assert left == sorted(left, reverse=True)  # one clock, running down


def test_run_solver_starts_no_solve_once_the_deadline_has_passed(monkeypatch):
    import cvxpy as cp

    from lpvgen.runtime.deadline import Deadline
    from lpvgen.synthesis.lmi import run_solver

    calls = []
    monkeypatch.setattr(cp.Problem, "solve", lambda self, **kw: calls.append(kw))
    x = cp.Variable()
    problem = cp.Problem(cp.Minimize(x), [x >= 1])
    assert run_solver(problem, "CLARABEL", "gamma", Deadline.after(0.0)).status == "user_limit"
    assert calls == []
    run_solver(problem, "CLARABEL", "gamma", Deadline.after(100.0))
    assert 99.0 < calls[0]["time_limit"] <= 100.0  # the remainder, handed to Clarabel


def _mpl_env(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    (tmp_path / "not_a_folder").write_text("")
    env = {k: v for k, v in __import__("os").environ.items() if k not in ("MPLCONFIGDIR", "XDG_CACHE_HOME")}
    # a config folder that cannot be created, even by root: its parent is a file
    env.update(HOME=str(home), XDG_CONFIG_HOME=str(tmp_path / "not_a_folder" / "config"),
               TMPDIR=str(tmp_path))
    return home, env


def test_emit_with_an_unwritable_config_folder_prints_nothing_and_leaves_no_matplotlib_cache(tmp_path, design_json):
    home, env = _mpl_env(tmp_path)
    (tmp_path / "d.json").write_text(design_json)
    result = subprocess.run([sys.executable, "-m", "lpvgen", "emit", str(tmp_path / "d.json"), "-o",
                             str(tmp_path / "out")], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert not (home / ".cache" / "matplotlib").exists()


def test_a_plot_with_an_unwritable_config_folder_prints_no_matplotlib_complaint(tmp_path, design_json):
    _, env = _mpl_env(tmp_path)
    (tmp_path / "d.json").write_text(design_json)
    result = subprocess.run([sys.executable, "-m", "lpvgen", "simulate", str(tmp_path / "d.json"), "--duration",
                             "0.2", "--plot", str(tmp_path / "run.png")], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert (tmp_path / "run.png").read_bytes()[:4] == b"\x89PNG"
