"""verify and emit prove the controller that goes into the C, at the γ they print.

Each edit below is made to a real design.json and its integrity hash recomputed, as docs/errors.md
describes (the hash guards against accidents, not against an edit). Before the emitted vertices were
proved themselves, every one of these was emitted with exit 0 (and verify accepted the controller
edits, because it proved the synthesis controllers, not the emitted ones).

The independent reference of an accepted design: its emitted vertices, mapped by this file's own
algebra into a controller of the augmented plant (the command that makes the plant's filter reproduce
the emitted output), closed with the exact ZOH plant (scipy expm, tests/switching_falsifier.py) at
frozen periods; the H∞ norm of each frozen loop from a frequency sweep is a gain that a constant
period attains, so a γ printed as certified must not be below it.
"""

import contextlib
import copy
import io
import json
import re

import numpy as np
import pytest
import switching_falsifier as sf
from conftest import cached_design, pendulum_spec_text, rehashed
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from lti_reference import closed_loop_matrices

from lpvgen.cli.main import main
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.controller import VertexMatrices


@pytest.fixture(scope="module")
def design_data() -> dict:
    return json.loads(cached_design(pendulum_spec_text()).dumps())


def run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def emit_and_verify(tmp_path, data: dict, precision: str = "double") -> dict:
    path = tmp_path / "design.json"
    path.write_text(json.dumps(data))
    out = tmp_path / "c"
    results = {"emit": run(["emit", str(path), "-o", str(out), "--precision", precision]),
               "verify": run(["verify", str(path)])}
    results["written"] = out.exists()
    results["header"] = (out / "t_pendulum.h").read_text() if (out / "t_pendulum.h").exists() else ""
    return results


def assert_refused(results: dict, reason: str) -> None:
    for command in ("emit", "verify"):
        code, _, err = results[command]
        lines = err.splitlines()
        assert code == 3 and len(lines) == 1 and reason in lines[0], (command, code, err)
        assert "Traceback" not in err and "internal error" not in err
    assert not results["written"], "C written for a design whose emitted controller is not proved"


def scale_every_vertex(key: str, matrix: str, factor: float):
    def edit(data: dict) -> dict:
        data = copy.deepcopy(data)
        for vertex in data[key]["vertices"]:
            vertex[matrix] = (np.array(vertex[matrix]) * factor).tolist()
        return data
    return edit


def set_entry(key: str, vertex: int, matrix: str, row: int, col: int, value: float):
    def edit(data: dict) -> dict:
        data = copy.deepcopy(data)
        data[key]["vertices"][vertex][matrix][row][col] = value
        return data
    return edit


def set_gammas(fields: tuple[str, ...], value: float):
    def edit(data: dict) -> dict:
        data = copy.deepcopy(data)
        for name in fields:
            data["gamma"][name] = value
        return data
    return edit


REBUILD = "differ from the ones rebuilt from the synthesis controllers"
CASES = {
    "controller C x 1.05": (scale_every_vertex("controller", "C", 1.05), REBUILD),
    "controller B x 2": (scale_every_vertex("controller", "B", 2.0), REBUILD),
    "controller D entry 1e14": (set_entry("controller", 0, "D", 0, 0, 1e14), "controller: "),
    "gamma.certified 0.5": (set_gammas(("certified",), 0.5), "gamma.certified: the file claims 0.5"),
    "gamma.certified 1e-12": (set_gammas(("certified",), 1e-12), "gamma.certified: the file claims 1e-12"),
    "every gamma 0.1": (set_gammas(("optimal", "optimal_verified", "backoff", "taylor_vertices", "certified",
                                    "frozen_loop_norm"), 0.1), " 0.1"),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_an_edited_design_with_a_recomputed_hash_is_refused_by_emit_and_verify(tmp_path, design_data, case):
    edit, reason = CASES[case]
    assert_refused(emit_and_verify(tmp_path, rehashed(edit(design_data))), reason)


def test_the_fixed_point_emit_of_an_edited_design_is_one_line_not_an_internal_error(tmp_path, design_data):
    path = tmp_path / "design.json"
    path.write_text(json.dumps(rehashed(scale_every_vertex("controller", "B", 2.0)(design_data))))
    code, _, err = run(["emit", str(path), "-o", str(tmp_path / "q"), "--precision", "q31"])
    assert code == 3 and len(err.splitlines()) == 1 and REBUILD in err, err
    assert not (tmp_path / "q").exists()


def edit_spec(old: str, new: str):
    def edit(data: dict) -> dict:
        import hashlib

        data = copy.deepcopy(data)
        assert old in data["spec"]
        data["spec"] = data["spec"].replace(old, new)
        data["spec_sha256"] = hashlib.sha256(data["spec"].encode()).hexdigest()
        return data
    return edit


@pytest.mark.parametrize("old, new", [("h_max = 0.003", "h_max = 0.0032"), ("h_min = 0.001", "h_min = 0.0008")],
                         ids=["h_max 3.2 ms", "h_min 0.8 ms"])
def test_an_edited_embedded_spec_gets_the_same_answer_from_emit_and_verify(tmp_path, design_data, old, new):
    """Before, emit wrote C (exit 0) that verify rejected (exit 3): both must now refuse."""
    results = emit_and_verify(tmp_path, rehashed(edit_spec(old, new)(design_data)))
    assert results["emit"][0] == results["verify"][0] == 3, (results["emit"], results["verify"])
    assert not results["written"]


def test_an_unstable_vertex_with_a_two_period_grid_is_refused(tmp_path, design_data):
    """A vertex's A + 50·I with certificate_periods = 2: emit's old re-check was a grid the file sized."""
    data = edit_spec("[synthesis]", "[synthesis]\ncertificate_periods = 2")(design_data)
    for key in ("controller", "synthesis_controller"):
        A = np.array(data[key]["vertices"][1]["A"])
        data[key]["vertices"][1]["A"] = (A + 50.0 * np.eye(A.shape[0])).tolist()
    results = emit_and_verify(tmp_path, rehashed(data))
    assert results["emit"][0] == 3 and results["verify"][0] == 3 and not results["written"]


# ------------------------------------------------------------------------------ independent reference
def frozen_lower_bound(data: dict, num_periods: int = 5) -> float:
    """The largest frozen-period H∞ norm (frequency sweep) of the exact loop with the emitted vertices."""
    augmented = build_augmented_plant(parse_spec(data["spec"]))
    F = augmented.input_filter
    B_F_inverse = np.linalg.inv(F.B)
    vertices = [VertexMatrices(*(np.array(v[k], dtype=float) for k in "ABCD")) for v in data["controller"]["vertices"]]
    # u is the command that makes the plant's filter state x_F⁺ = A_F x_F + B_F u equal the emitted C x⁺
    commanded = [VertexMatrices(v.A, v.B, B_F_inverse @ (v.C @ v.A - F.A @ v.C), B_F_inverse @ (v.C @ v.B))
                 for v in vertices]
    plant = augmented.continuous
    n = plant.A.shape[0]
    B = np.hstack([plant.Bw, plant.Bu])
    block = np.zeros((n + B.shape[1],) * 2)
    block[:n, :n], block[:n, n:] = plant.A, B
    worst = 0.0
    polytope = augmented.polytope
    for h in np.linspace(polytope.h_min, polytope.h_max, num_periods):
        alpha = polytope.coordinates(float(h))
        K = VertexMatrices(*(sum(a * getattr(k, name) for a, k in zip(alpha, commanded, strict=True))
                             for name in "ABCD"))
        E = sf.expm(block * h)
        loop = closed_loop_matrices(augmented.interconnect_discrete(E[:n, :n], E[:n, n:]), K)
        worst = max(worst, sf.hinf_sweep(*loop))
    return worst


def header_gamma(header: str) -> float:
    return float(re.search(r"gamma_certified: (\S+)", header).group(1))


def test_an_edited_diagnostic_gamma_gets_the_same_answer_from_emit_and_verify(tmp_path, design_data):
    """gamma.frozen_loop_norm × 1.05 (found by the property test below): emit accepted it (the header and
    the proof do not use it) while verify refused it. Both accept it now, and verify prints its own
    frozen-period maximum, not the file's."""
    data = copy.deepcopy(design_data)
    data["gamma"]["frozen_loop_norm"] *= 1.05
    results = emit_and_verify(tmp_path, rehashed(data))
    assert results["emit"][0] == 0 and results["verify"][0] == 0, (results["emit"], results["verify"])
    assert f"frozen-period norm of this loop {design_data['gamma']['frozen_loop_norm']:.6g}" in results["verify"][1]


def test_the_header_gamma_is_the_proof_of_the_emitted_controller(tmp_path, design_data):
    results = emit_and_verify(tmp_path, design_data)
    assert results["emit"][0] == 0 and results["verify"][0] == 0
    gamma = header_gamma(results["header"])
    lower = frozen_lower_bound(design_data)
    assert lower <= gamma, (lower, gamma)
    assert f"γ = {gamma:.6g} for the emitted controller" in results["verify"][1]
    assert f"γ_certified = {gamma:.6g}, proved for the emitted vertex matrices" in results["emit"][1]


FIELDS = st.sampled_from([("controller", m) for m in "ABC"] + [("synthesis_controller", m) for m in "ABCD"]
                         + [("gamma", None), ("lyapunov", "R_hat"), ("lyapunov", "S_hat"), ("lyapunov", "exact")])
FACTORS = st.sampled_from([1 + 1e-12, 1 + 1e-7, 1 - 1e-4, 1.05, 2.0, -1.0, 0.0, 1e3])


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(field=FIELDS, factor=FACTORS, which=st.integers(0, 10_000))
def test_a_random_edit_is_refused_or_proved_at_the_gamma_printed(tmp_path_factory, design_data, field, factor,
                                                                 which):
    data = copy.deepcopy(design_data)
    key, name = field
    if key == "gamma":
        names = sorted(k for k, v in data["gamma"].items() if isinstance(v, float))
        target = names[which % len(names)]
        data["gamma"][target] *= factor
    elif key == "lyapunov":
        if data["lyapunov"][name] is None:
            return
        matrix = np.array(data["lyapunov"][name])
        i, j = np.unravel_index(which % matrix.size, matrix.shape)
        matrix[i, j] *= factor
        matrix[j, i] = matrix[i, j]  # stays symmetric, as the reader requires
        data["lyapunov"][name] = matrix.tolist()
    else:
        vertices = data[key]["vertices"]
        vertex = vertices[which % len(vertices)]
        matrix = np.array(vertex[name])
        if matrix.size == 0:
            return
        i, j = np.unravel_index(which % matrix.size, matrix.shape)
        matrix[i, j] *= factor
        vertex[name] = matrix.tolist()
    results = emit_and_verify(tmp_path_factory.mktemp("edit"), rehashed(data))
    emit_code, verify_code = results["emit"][0], results["verify"][0]
    assert emit_code in (0, 2, 3) and verify_code in (0, 2, 3)
    for command in ("emit", "verify"):
        assert "internal error" not in results[command][2] and "Traceback" not in results[command][2]
    if emit_code == 0:
        gamma = header_gamma(results["header"])
        assert frozen_lower_bound(data) <= gamma
        assert verify_code == 0 and f"γ = {gamma:.6g} for the emitted controller" in results["verify"][1]
    else:
        assert not results["written"]


def test_emit_refuses_a_folder_before_designing_or_proving(tmp_path, monkeypatch):
    """A folder emit would refuse costs neither a design nor a proof: spec.toml into a folder of foreign
    files, and a design file into a FIFO, are refused (exit 2) before either runs."""
    import os

    import lpvgen.certificate.emitted_proof
    import lpvgen.pipeline.design

    saved = cached_design(pendulum_spec_text()).dumps()

    def must_not_run(*args, **kwargs):
        raise AssertionError("the work ran before the output folder was checked")

    monkeypatch.setattr(lpvgen.pipeline.design, "design", must_not_run)
    monkeypatch.setattr(lpvgen.certificate.emitted_proof, "prove_emitted", must_not_run)
    spec = tmp_path / "spec.toml"
    spec.write_text(pendulum_spec_text())
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    code, _, err = run(["emit", str(spec), "-o", str(busy)])
    assert code == 2 and "holds files lpvgen did not write" in err, err
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    path = tmp_path / "design.json"
    path.write_text(saved)
    code, _, err = run(["emit", str(path), "-o", str(fifo)])
    assert code == 2 and "FIFO" in err, err
