"""Every bad input: one line naming the field or the cause and a fix, the right exit code, no
traceback, and nothing written (issue 7). docs/errors.md is this table in prose."""

import json
import subprocess
import sys
from dataclasses import dataclass

import pytest
from conftest import cached_design, pendulum_spec_text, servo_spec_text

from lpvgen.cli import main
from lpvgen.design import integrity_hash

BASE = pendulum_spec_text()

GENERAL = servo_spec_text("h_min = 0.01\nh_max = 0.03", """[[weights.input]]
gain = 1.0
[[weights.input]]
gain = 1.0
[[weights.output]]
gain = 0.5
zeros = [-3.0]
poles = [{pole}]
{extra}
[[weights.output]]
gain = 1.0
""")


@dataclass(frozen=True)
class Case:
    name: str
    command: str             # "design" or "emit"/"verify" (on a design file)
    spec: str | None         # spec text for design; None for design-file cases
    exit_code: int
    message: str             # a fragment the one-line message must contain
    design_edit: str = ""    # how to spoil the design file
    extra_args: tuple = ()


def r(old, new, count=1):
    return BASE.replace(old, new, count)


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
    Case("h_max_below_h_min", "design", r("h_max = 0.003", "h_max = 0.0005"), 2, "sampling.h_max = 0.0005 < h_min"),
    Case("order_below_one", "design", r("taylor_order = 2", "taylor_order = 0"), 2, "sampling.taylor_order = 0: must be >= 1"),
    Case("order_too_large", "design", r("taylor_order = 2", "taylor_order = 25"), 2, "sampling.taylor_order = 25: at most 20"),
    Case("full_box_too_big", "design", r("taylor_order = 2", "taylor_order = 11").replace('"reduced"', '"full"', 1), 2,
         "2^11 vertices"),
    Case("reduced_needs_h0_min", "design", r("h_max = 0.003", "h_max = 0.003\nh0 = 0.002"), 2,
         "sampling.h0 = 0.002: the reduced polytope needs h0 = h_min"),
    Case("pole_not_proportional", "design", GENERAL.format(pole="-0.015", extra="pole_offsets = [0.2]"), 2,
         "weights.output[0].pole_offsets[0] = 0.2 rad/s: a pole or zero of the variable part must be proportional to f"),
    Case("pole_complex", "design", GENERAL.format(pole='"-0.015+1j"', extra=""), 2, "weights.output[0].poles[0] = '-0.015+1j' is complex"),
    Case("pole_at_zero", "design", GENERAL.format(pole="0.0", extra=""), 2, "weights.output[0].poles[0] = 0: a pole at 0 is an integrator"),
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
    Case("solver_not_installed", "design", r('solver = "CLARABEL"', 'solver = "MOSEK"\nfallback_solvers = []'), 3,
         "MOSEK not installed"),
    Case("solver_time_limit", "design", r('solver = "CLARABEL"', 'solver = "CLARABEL"\nfallback_solvers = []\ntime_limit = 0.0001'), 3,
         "time limit reached"),
    Case("infeasible", "design", r("h_min = 0.001", "h_min = 0.5").replace("h_max = 0.003", "h_max = 1.0"), 3,
         "synthesis: numerical failure, not a proof of infeasibility: the LTI optimum at the frozen periods is finite"),
    Case("not_certified", "design", r("taylor_order = 2", "taylor_order = 1").replace("h_max = 0.003", "h_max = 0.05").replace(
        'solver = "CLARABEL"', 'solver = "CLARABEL"\nfallback_solvers = []'), 3,
         "Taylor order N = 1 is too low for [1, 50] ms: no common quadratic certificate of the exact sampled loop under switching was found"),
    Case("order_not_integer", "design", r("taylor_order = 2", 'taylor_order = "high"'), 2,
         'sampling.taylor_order = \'high\': expected an integer >= 1 or "auto"'),
    Case("design_corrupt", "emit", None, 2, "not valid JSON", design_edit="truncate"),
    Case("design_unknown_format", "emit", None, 2, "format 7 is not supported", design_edit="format"),
    Case("design_hash_mismatch", "verify", None, 2, "integrity hash does not match the content", design_edit="hash"),
    Case("design_spec_sha_mismatch", "verify", None, 2, "spec_sha256 does not match the embedded spec",
         design_edit="hash+rehash"),
    Case("design_missing_field", "emit", None, 2, "lyapunov: missing", design_edit="drop+rehash"),
    Case("emit_bad_prefix", "emit", None, 2, "prefix", extra_args=("--prefix", "9lives")),
    Case("emit_unwritable_folder", "emit", None, 2, "cannot", extra_args=("-o", "{tmp}/a_file/out")),
    Case("design_output_folder_missing", "design", BASE, 2, "does not exist", extra_args=("-o", "{tmp}/no/such/d.json")),
    Case("spec_file_missing", "design", None, 2, "no such spec file"),
    Case("design_file_missing", "emit", None, 2, "no such design file", design_edit="missing"),
]


@pytest.fixture(scope="module")
def design_json(tmp_path_factory):
    return cached_design(BASE).dumps()


def _prepare(case: Case, tmp_path, design_json: str):
    (tmp_path / "a_file").write_text("not a folder")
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
    assert case.message in errors[0], errors[0]
    assert "Traceback" not in captured.err
    assert _snapshot(tmp_path) == before, "something was written"


def test_error_table_is_documented():
    from pathlib import Path

    doc = (Path(__file__).resolve().parent.parent / "docs" / "errors.md").read_text()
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
