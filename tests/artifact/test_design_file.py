"""A tampered or inconsistent design.json never yields C.

Every edit of the issue is tried twice: as is (the integrity hash catches it, exit 2) and with the
hash recomputed, as someone writing the file by hand would (the reader's range checks, or the
re-check of the closed-loop spectral radius with the exact plant before emit, catch it: exit 2
or 3). Nothing is written in either case.
"""

import contextlib
import copy
import hashlib
import importlib
import io
import json
import math
import os

import pytest
from conftest import cached_design, pendulum_spec_text, rehashed
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lpvgen.cli.main import main
from lpvgen.pipeline.design import Design, integrity_hash
from lpvgen.runtime.errors import SpecError


@pytest.fixture(scope="module")
def design_data() -> dict:
    return json.loads(cached_design(pendulum_spec_text()).dumps())


def run(tmp_path, argv: list[str]) -> tuple[int, list[str]]:
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return code, stderr.getvalue().splitlines()


def emit_and_verify(tmp_path, data: dict | str, commands=("emit", "verify")) -> dict[str, tuple[int, str]]:
    path = tmp_path / "design.json"
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    results = {}
    for command in commands:
        out = tmp_path / f"out-{command}"
        argv = [command, str(path)] + (["-o", str(out)] if command == "emit" else [])
        code, lines = run(tmp_path, argv)
        assert len(lines) == 1 and lines[0].startswith(f"lpvgen {command}: error: "), lines
        assert not out.exists(), "C written for a design that does not re-check"
        results[command] = (code, lines[0])
    return results


def add_five_to_a00(data: dict) -> dict:
    data = copy.deepcopy(data)
    for vertex in data["controller"]["vertices"]:
        vertex["A"][0][0] += 5.0
    return data


def shift_period_range(data: dict) -> dict:
    data = copy.deepcopy(data)
    data["spec"] = data["spec"].replace("h_min = 0.001", "h_min = 0.011").replace("h_max = 0.003", "h_max = 0.013")
    data["spec_sha256"] = hashlib.sha256(data["spec"].encode()).hexdigest()
    return data


def swap_vertices(data: dict) -> dict:
    data = copy.deepcopy(data)
    for key in ("controller", "synthesis_controller"):
        vertices = data[key]["vertices"]
        vertices[0], vertices[2] = vertices[2], vertices[0]
    return data


TAMPERING = {"unstable_A": add_five_to_a00, "period_range_shifted": shift_period_range,
             "vertices_swapped": swap_vertices}


@pytest.mark.parametrize("edit", list(TAMPERING), ids=list(TAMPERING))
def test_a_tampered_design_is_refused_by_its_integrity_hash(tmp_path, design_data, edit):
    results = emit_and_verify(tmp_path, TAMPERING[edit](design_data))
    for code, line in results.values():
        assert code == 2 and "integrity hash does not match" in line, line


# Each is caught by the proof of the emitted vertices before anything is written: A + 5, and the range
# moved to 11-13 ms (the input filter is discretised at h_min), no longer match the rebuild from the
# synthesis controllers; with the vertices swapped (both controllers alike, so they still match) the
# emitted matrices have no certificate on the exact plant (spectral radius 1.00488932 on the grid).
TAMPERING_REASONS = {"unstable_A": "differ from the ones rebuilt from the synthesis controllers",
                     "period_range_shifted": "differ from the ones rebuilt from the synthesis controllers",
                     "vertices_swapped": "no common quadratic certificate"}


@pytest.mark.parametrize("edit", list(TAMPERING), ids=list(TAMPERING))
def test_a_tampered_design_with_a_correct_hash_is_not_emitted(tmp_path, design_data, edit):
    results = emit_and_verify(tmp_path, rehashed(TAMPERING[edit](design_data)))
    code, line = results["emit"]
    assert code == 3 and TAMPERING_REASONS[edit] in line and "no C written" in line, line
    assert results["verify"][0] == 3, results["verify"]


def test_verify_takes_the_period_range_from_the_spec(tmp_path, design_data):
    results = emit_and_verify(tmp_path, rehashed(shift_period_range(design_data)), commands=("verify",))
    code, line = results["verify"]
    assert code == 3 and "unstable" in line, line


def test_a_stale_sampling_copy_is_not_read(tmp_path, design_data):
    """Format-1 files stored the range twice; a copy (even nonsense) no longer decides anything."""
    data = copy.deepcopy(design_data)
    data["sampling"] = {"h_min": 0.011, "h_max": 0.013, "taylor_order": 1e300, "polytope": "full"}
    path = tmp_path / "design.json"
    path.write_text(json.dumps(rehashed(data)))
    code, lines = run(tmp_path, ["emit", str(path), "-o", str(tmp_path / "out")])
    assert code == 0, lines
    header = (tmp_path / "out" / "t_pendulum.h").read_text()
    assert "scheduled in [0.001, 0.003] s" in header and "Taylor order N = 2" in header


# ------------------------------------------------------------------------------ range checks
def _controller_nx_minus_one(data: dict, key: str) -> None:
    block = data[key]
    block["nx"] -= 1
    for vertex in block["vertices"]:
        vertex["A"] = [row[:-1] for row in vertex["A"][:-1]]
        vertex["B"] = vertex["B"][:-1]
        vertex["C"] = [row[:-1] for row in vertex["C"]]


def _set(path: tuple, value):
    def edit(data: dict) -> None:
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return edit


def _drop_row(path: tuple):
    def edit(data: dict) -> None:
        target = data
        for key in path:
            target = target[key]
        target.pop()
    return edit


RANGE_CASES = {
    "nx_infinite": (_set(("controller", "nx"), math.inf), "controller.nx: inf is not an integer"),
    "nx_bool": (_set(("controller", "nx"), True), "controller.nx: True is not an integer"),
    "nx_string": (_set(("controller", "nx"), "7"), "controller.nx: '7' is not an integer"),
    "nx_wrong": (_set(("controller", "nx"), 6), "controller.nx: is 6, but the spec's augmented plant needs 7"),
    "synthesis_nx_minus_one": (lambda d: _controller_nx_minus_one(d, "synthesis_controller"),
                               "synthesis_controller.nx: is 5, but the spec's augmented plant needs 6"),
    "R_hat_wrong_shape": (_drop_row(("lyapunov", "R_hat")), "lyapunov.R_hat: is not a 6x6 matrix"),
    "R_hat_nan": (_set(("lyapunov", "R_hat", 0, 0), math.nan), "lyapunov.R_hat: has NaN or inf entries"),
    "R_hat_strings": (_set(("lyapunov", "R_hat", 0, 0), "1.0"), "lyapunov.R_hat: is not a 6x6 matrix of numbers"),
    "A_ragged": (_drop_row(("controller", "vertices", 1, "A", 2)), "controller.vertices[1].A: is not a 7x7 matrix"),
    "vertex_missing": (_drop_row(("controller", "vertices")), "controller.vertices: has 2 vertices, the spec's polytope 3"),
    "gamma_negative": (_set(("gamma", "certified"), -1.0), "gamma.certified: -1.0 is not a finite positive number"),
    "gamma_infinite": (_set(("gamma", "optimal"), math.inf), "gamma.optimal: inf is not a finite number"),
    "h_scale_zero": (_set(("lyapunov", "h_scale"), 0.0), "lyapunov.h_scale: 0.0 is not a finite positive number"),
    "solver_name": (_set(("solver", "name"), 5), "solver.name: 5 is not a string"),
    "input_names": (_set(("controller", "inputs"), ["r0"]), "controller.inputs: must be a list of 3 names"),
    "name_differs": (_set(("name",), "other"), "name: 'other' differs from the spec's name"),
    "lyapunov_not_object": (_set(("lyapunov",), [1, 2]), "lyapunov: expected a JSON object"),
    "transform_singular": (lambda d: d["lyapunov"].update(transform=[[0.0] * 6] * 6),
                           "lyapunov.transform: is singular"),
    "R_hat_negative": (lambda d: d["lyapunov"].update(R_hat=[[-x for x in row] for row in d["lyapunov"]["R_hat"]]),
                       "lyapunov.R_hat: is not positive definite"),
    "S_hat_zero": (lambda d: d["lyapunov"].update(S_hat=[[0.0] * 6] * 6), "lyapunov.S_hat: is not positive definite"),
    "S_hat_asymmetric": (_set(("lyapunov", "S_hat", 0, 1), 1.0), "lyapunov.S_hat: is not symmetric"),
    "entry_huge": (_set(("synthesis_controller", "vertices", 0, "C", 0, 0), 1e308),
                   "synthesis_controller.vertices[0].C: has entries beyond ±1e+15"),
    "gamma_huge": (_set(("gamma", "backoff"), 1e300), "gamma.backoff: 1e+300 is outside [-1e+15, 1e+15]"),
    "h_scale_tiny": (_set(("lyapunov", "h_scale"), 1e-300), "lyapunov.h_scale: 1e-300 is outside [1e-12, 1e+06]"),
}


@pytest.mark.parametrize("case", list(RANGE_CASES), ids=list(RANGE_CASES))
def test_every_field_is_range_checked_where_it_is_read(design_data, case):
    edit, message = RANGE_CASES[case]
    data = copy.deepcopy(design_data)
    edit(data)
    with pytest.raises(SpecError, match="re-run `lpvgen design`") as raised:
        Design.loads(json.dumps(rehashed(data)), "d.json")
    assert str(raised.value).startswith(f"d.json: {message}"), str(raised.value)


@pytest.mark.parametrize(("text", "message"), [
    ("[" * 100_000 + "]" * 100_000, "JSON nested too deeply"),
    ('{"format": 1, "x": ' + "9" * 5000 + "}", "not valid JSON"),
    ('{"format": 1e400}', "format inf is not supported"),
    ("[1, 2]", r"not a design file \(expected a JSON object\)"),
    ('{"format": 1}', "no integrity hash"),
])
def test_malformed_json_is_one_named_error(text, message):
    with pytest.raises(SpecError, match=message):
        Design.loads(text, "d.json")


def test_a_large_integer_field_is_refused_after_the_hash(design_data):
    data = copy.deepcopy(design_data)
    data["controller"]["nx"] = 10 ** 400
    with pytest.raises(SpecError, match=r"controller.nx: 1000.* is not an integer in \[1, 100000\]"):
        Design.loads(json.dumps(rehashed(data)), "d.json")


@pytest.mark.parametrize("source", ["/dev/zero", "folder"])
def test_emit_of_a_device_or_a_folder_is_refused_at_once(tmp_path, source):
    path = "/dev/zero" if source == "/dev/zero" else str(tmp_path)
    code, lines = run(tmp_path, ["emit", path, "-o", str(tmp_path / "out")])
    assert code == 2 and len(lines) == 1 and "not a regular file" in lines[0], lines


def test_a_design_file_over_the_size_cap_is_refused(tmp_path, monkeypatch):
    path = tmp_path / "design.json"
    path.write_text(" " * 2000 + "{}")
    monkeypatch.setattr(importlib.import_module("lpvgen.artifact.design_record"), "MAX_DESIGN_BYTES", 1000)
    with pytest.raises(SpecError, match="larger than 1000 bytes"):
        Design.load(path)


def test_the_hash_covers_every_field_and_the_file_round_trips(design_data, tmp_path):
    text = json.dumps(design_data, indent=1)
    assert Design.loads(text).dumps() == cached_design(pendulum_spec_text()).dumps()
    for key in design_data:
        if key == "integrity":
            continue
        data = copy.deepcopy(design_data)
        data[key] = "changed"
        assert integrity_hash(data) != design_data["integrity"], key


# ------------------------------------------------------------------------------------- fuzz
def _leaf_paths(value, path=()):
    if isinstance(value, dict):
        for key, child in value.items():
            yield from _leaf_paths(child, (*path, key))
    elif isinstance(value, list) and value:
        yield path
        for index in {0, len(value) - 1}:
            yield from _leaf_paths(value[index], (*path, index))
    else:
        yield path


REPLACEMENTS = st.one_of(st.none(), st.booleans(), st.integers(-10, 10), st.sampled_from([math.inf, math.nan, 1e308]),
                         st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=5), st.just([]),
                         st.just({}), st.just([[1.0]]))


#: 40 examples in CI; more with e.g. LPVGEN_FUZZ_EXAMPLES=2000 pytest tests/artifact/test_design_file.py -k mutations
FUZZ_EXAMPLES = int(os.environ.get("LPVGEN_FUZZ_EXAMPLES", "40"))


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_mutations_give_a_named_exit_and_never_uncertified_c(tmp_path_factory, design_data, data):
    mutated = copy.deepcopy(design_data)
    paths = sorted(set(_leaf_paths(mutated)), key=repr)
    path = data.draw(st.sampled_from([p for p in paths if p and p[0] != "integrity"]))
    target = mutated
    for key in path[:-1]:
        target = target[key]
    if data.draw(st.booleans()) and isinstance(target, dict):
        del target[path[-1]]
    else:
        target[path[-1]] = data.draw(REPLACEMENTS)
    if data.draw(st.integers(0, 4)) > 0:
        mutated = rehashed(mutated)
    folder = tmp_path_factory.mktemp("fuzz")
    source = folder / "design.json"
    source.write_text(json.dumps(mutated))
    out = folder / "out"
    code, lines = run(folder, ["emit", str(source), "-o", str(out)])
    assert code in (0, 2, 3), (path, lines)
    assert not any("Traceback" in line for line in lines)
    if code == 0:
        assert (out / "lpvgen-manifest.json").is_file()
    else:
        assert len(lines) == 1 and lines[0].startswith("lpvgen emit: error: "), (path, lines)
        assert not out.exists()
    assert sorted(p.name for p in folder.iterdir()) == sorted(["design.json"] + (["out"] if code == 0 else []))
