"""design.json's gamma, solver and certificate as frozen dataclasses, with the same JSON form.

The two fixtures were written by ``lpvgen design`` at main 3f9fefe, before these types existed
(``tests/data/``: the pendulum, N = 2 reduced, and the general-kind servo with
``taylor_order = "auto"``, whose γ_certified < 1 leaves ``worst_channel`` null). They also carry the
names ``lti_lower_bound`` and ``conservatism_gap``, read as ``frozen_loop_norm`` and ``frozen_loop_gap``,
and a Lyapunov transform of the user's plant states, read as one of the unit-free states.
"""

import copy
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from lpvgen.certificate.results import CertificateSummary, GammaResult, SolverRecord, WorstChannel
from lpvgen.pipeline.design import Design, integrity_hash
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant

DATA = Path(__file__).resolve().parents[1] / "data"
FIXTURES = ["t_pendulum_3f9fefe.design.json", "servo_auto_3f9fefe.design.json"]


#: The keys renamed since the fixtures were written (old → new), in gamma and in certificate.
RENAMED = {"lti_lower_bound": "frozen_loop_norm", "conservatism_gap": "frozen_loop_gap"}


def _rehashed(data: dict) -> str:
    data = copy.deepcopy(data)
    data["integrity"] = integrity_hash(data)
    return json.dumps(data, indent=1, allow_nan=True) + "\n"


def _with_new_names(data: dict) -> dict:
    """``data`` with the keys of RENAMED renamed in gamma and certificate, each in its place, and its
    Lyapunov transform moved to the unit-free plant states (``plant_states`` added) and the switching
    class they were proved for stated (``switching``: arbitrary)."""
    data = copy.deepcopy(data)
    for block in ("gamma", "certificate"):
        data[block] = {RENAMED.get(key, key): value for key, value in data[block].items()}
    if "plant_states" not in data["lyapunov"]:
        d = build_augmented_plant(parse_spec(data["spec"])).state_scaling
        transform = np.array(data["lyapunov"]["transform"])
        transform[:d.size] /= d[:, None]  # x_user = diag(d) x: T_new = blkdiag(diag(1/d), I)·T_old
        data["lyapunov"] = {**data["lyapunov"], "transform": transform.tolist(), "plant_states": "unit_free"}
    if "switching" not in data:  # the class the guarantee is for: arbitrary, as every file of that time
        integrity = data.pop("integrity")
        data["switching"] = {"kind": "arbitrary", "max_rate": None, "dwell": None}
        data["integrity"] = integrity
    return data


@pytest.mark.parametrize("name", FIXTURES)
def test_a_design_file_written_before_the_types_loads_and_redumps_byte_identically(name):
    """But for the renamed keys: the same file with the new names in the old places, hashed again."""
    text = (DATA / name).read_text()
    design = Design.loads(text, name)
    raw = json.loads(text)
    assert "lti_lower_bound" in raw["gamma"] and "conservatism_gap" in raw["certificate"]
    assert design.dumps() == _rehashed(_with_new_names(raw))
    assert isinstance(design.gamma, GammaResult) and design.gamma.certified == raw["gamma"]["certified"]
    assert design.gamma.to_dict() == _with_new_names(raw)["gamma"] and design.gamma.extra == {}
    assert design.gamma.frozen_loop_norm == raw["gamma"]["lti_lower_bound"]
    assert design.gamma.frozen_loop_gap == raw["gamma"]["conservatism_gap"]
    assert design.certificate.frozen_loop_norm == raw["certificate"]["lti_lower_bound"]
    assert design.gamma.lti_optimum is None  # not in a file of that time
    assert isinstance(design.solver, SolverRecord) and design.solver.name == raw["solver"]["name"] == "CLARABEL"
    assert design.solver.vertex_gammas == tuple(raw["solver"]["vertex_gammas"])
    assert [r["stage"] for r in design.solver.reports] == [r["stage"] for r in raw["solver"]["reports"]]
    assert isinstance(design.certificate, CertificateSummary) and design.certificate.passed is True
    assert design.certificate.hinf_exact_max == raw["certificate"]["hinf_exact_max"]
    worst = raw["certificate"]["worst_channel"]
    if worst is None:
        assert design.certificate.worst_channel is None and design.gamma.certified < 1
    else:
        assert design.certificate.worst_channel == WorstChannel(index=worst["index"], gain=worst["gain"],
                                                                period=worst["period"])


def test_the_results_are_frozen_all_the_way_down():
    design = Design.loads((DATA / FIXTURES[0]).read_text())
    for result, name in ((design.gamma, "certified"), (design.solver, "name"), (design.certificate, "passed")):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(result, name, None)
    with pytest.raises(TypeError):
        design.solver.options["backoff"] = 0.5  # type: ignore[index]
    with pytest.raises(TypeError):
        design.solver.reports[0]["status"] = "optimal"  # type: ignore[index]
    with pytest.raises(TypeError):
        design.certificate.exact["synthesis"]["gamma"] = 1.0  # type: ignore[index]
    assert isinstance(design.solver.vertex_gammas, tuple) and isinstance(design.certificate.failures, tuple)


def test_a_design_pickles_for_a_worker_process():
    """The report sends the design to worker processes; read-only mappings do not pickle by themselves."""
    import pickle

    design = Design.loads((DATA / FIXTURES[0]).read_text())
    again = pickle.loads(pickle.dumps(design))
    assert again == design and again.dumps() == design.dumps()
    assert again.certificate == design.certificate and again.certificate.worst_channel.index == 0
    with pytest.raises(TypeError):
        again.solver.options["backoff"] = 0.5  # type: ignore[index]


def test_unknown_keys_are_kept_and_absent_keys_stay_absent():
    """What format 1 allowed as plain dicts: a key this lpvgen does not know, an older file without a key."""
    data = json.loads((DATA / FIXTURES[0]).read_text())
    data["gamma"]["from_a_newer_lpvgen"] = 2.5
    data["solver"]["note"] = {"any": ["json"]}
    data["certificate"]["extra_check"] = [1, 2]
    del data["gamma"]["lti_lower_bound"], data["solver"]["reconstruction"], data["certificate"]["exact"]
    text = _rehashed(_with_new_names(data))
    design = Design.loads(text)
    assert design.gamma.extra == {"from_a_newer_lpvgen": 2.5} and design.gamma.frozen_loop_norm is None
    assert design.solver.extra == {"note": {"any": ("json",)}} and design.solver.reconstruction is None
    assert design.certificate.extra == {"extra_check": (1, 2)} and design.certificate.exact is None
    assert design.dumps() == text


@pytest.mark.parametrize(("path", "value", "message"), [
    (("solver", "vertex_gammas"), "x", "solver.vertex_gammas: 'x' is not a list"),
    (("solver", "vertex_gammas", 1), "x", "solver.vertex_gammas[1]: 'x' is not a number"),
    (("solver", "fallback_used"), None, "solver.fallback_used: is null"),
    (("solver", "options"), [1], "solver.options: [1] is not a JSON object"),
    (("certificate", "passed"), "yes", "certificate.passed: 'yes' is not true or false"),
    (("certificate", "num_periods"), 2.5, "certificate.num_periods: 2.5 is not an integer"),
    (("certificate", "worst_channel", "index"), True, "certificate.worst_channel.index: True is not an integer"),
    (("certificate", "worst_channel"), 3, "certificate.worst_channel: expected a JSON object"),
    (("gamma", "taylor_vertices"), "1.2", "gamma.taylor_vertices: '1.2' is not a finite number"),
])
def test_a_result_field_of_the_wrong_type_is_one_named_error(path, value, message):
    data = json.loads((DATA / FIXTURES[0]).read_text())
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    with pytest.raises(SpecError) as raised:
        Design.loads(_rehashed(data), "d.json")
    assert str(raised.value).startswith(f"d.json: {message}"), str(raised.value)
    assert str(raised.value).endswith("re-run `lpvgen design`")


def test_a_missing_worst_channel_field_is_named():
    data = json.loads((DATA / FIXTURES[0]).read_text())
    del data["certificate"]["worst_channel"]["gain"]
    with pytest.raises(SpecError, match=r"^d\.json: certificate\.worst_channel\.gain: missing"):
        Design.loads(_rehashed(data), "d.json")


def test_a_fresh_design_writes_the_same_keys_in_the_same_order(pendulum_design):
    """design() builds the types; design.json keeps the order of the file main wrote."""
    fresh = json.loads(pendulum_design.dumps())
    old = _with_new_names(json.loads((DATA / FIXTURES[0]).read_text()))
    for key in ("gamma", "solver", "certificate"):
        # keys added since that file are written after the old ones (gamma.exact_grid, ...); renamed
        # keys keep their place
        assert list(fresh[key])[:len(old[key])] == list(old[key]), key
    assert list(fresh["gamma"])[len(old["gamma"]):] == ["exact_grid", "lti_optimum", "lti_optimum_lower",
                                                        "lti_optimum_period"]
    assert list(fresh["certificate"]["worst_channel"]) == ["index", "gain", "period"]


def test_a_fresh_design_under_the_old_names_loads_with_the_same_values(pendulum_design):
    """A file of an lpvgen before the rename: the fresh design's JSON with lti_lower_bound and
    conservatism_gap (gamma and certificate, each in its place), hashed again, gives the same values
    under the new names and re-dumps as the fresh file."""
    fresh = json.loads(pendulum_design.dumps())
    old_names = {new: old for old, new in RENAMED.items()}
    data = copy.deepcopy(fresh)
    for block in ("gamma", "certificate"):
        data[block] = {old_names.get(key, key): value for key, value in data[block].items()}
    assert "frozen_loop_norm" not in data["gamma"] and "lti_lower_bound" in data["certificate"]
    old = Design.loads(_rehashed(data), "old.json")
    for block in ("gamma", "certificate"):
        for name in ("frozen_loop_norm", "frozen_loop_gap"):
            assert getattr(getattr(old, block), name) == fresh[block][name], (block, name)
    assert old.gamma == pendulum_design.gamma and old.certificate == pendulum_design.certificate
    assert old.dumps() == _rehashed(fresh)


def test_a_key_under_both_its_names_is_one_named_error():
    data = _with_new_names(json.loads((DATA / FIXTURES[0]).read_text()))
    data["gamma"]["lti_lower_bound"] = data["gamma"]["frozen_loop_norm"]
    with pytest.raises(SpecError, match=r"^d\.json: gamma\.frozen_loop_norm: given twice \(also as "
                       r"'lti_lower_bound', its older name\); re-run `lpvgen design`$"):
        Design.loads(_rehashed(data), "d.json")


def test_verify_of_a_result_of_the_wrong_type_is_one_line_and_exit_2(tmp_path, capsys):
    """docs/errors.md, ``design_result_type``."""
    from lpvgen.cli.main import main

    data = json.loads((DATA / FIXTURES[0]).read_text())
    data["solver"]["vertex_gammas"] = "x"
    path = tmp_path / "design.json"
    path.write_text(_rehashed(data))
    assert main(["verify", str(path)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"lpvgen verify: error: {path}: solver.vertex_gammas: 'x' is not a list; re-run `lpvgen design`"]


def test_an_older_file_s_lyapunov_transform_is_read_in_the_unit_free_states_and_still_verifies():
    """The fixture's transform maps the user's plant states; read as one of the unit-free states, its
    stored Lyapunov matrix proves the stored γ again (an independent check of the move)."""
    from lpvgen.certificate.verify import certify

    design = Design.loads((DATA / FIXTURES[0]).read_text())
    cert = certify(build_augmented_plant(design.spec), design.synthesis_controller.vertices,
                   design.controller.vertices, design.lyapunov, design.gamma.backoff,
                   design.spec.synthesis.certificate_periods)
    assert cert.passed and cert.gamma_certified == pytest.approx(design.gamma.certified, rel=1e-6)
    # the same proof with the transform left as stored fails: the move is what makes it hold
    raw = dataclasses.replace(design.lyapunov, transform=np.array(json.loads(
        (DATA / FIXTURES[0]).read_text())["lyapunov"]["transform"]))
    stale = certify(build_augmented_plant(design.spec), design.synthesis_controller.vertices,
                    design.controller.vertices, raw, design.gamma.backoff, design.spec.synthesis.certificate_periods)
    assert not (stale.passed and stale.gamma_certified == pytest.approx(design.gamma.certified, rel=1e-6))


def test_an_unknown_plant_states_marker_is_one_named_error():
    data = json.loads((DATA / FIXTURES[0]).read_text())
    data["lyapunov"]["plant_states"] = "user"
    with pytest.raises(SpecError, match=r"^d\.json: lyapunov\.plant_states: is 'user'; this lpvgen writes "
                                        r"'unit_free'; re-run `lpvgen design`$"):
        Design.loads(_rehashed(data), "d.json")
