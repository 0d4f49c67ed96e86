import numpy as np
import pytest

from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import load_spec, parse_spec

BASE = {
    "name": 'name = "servo"',
    "plant": '[plant]\nA = [[0.0, 1.0], [0.0, -1.0]]\nB = [[0.0], [1.0]]\nC = [[1.0, 0.0]]',
    "sampling": '[sampling]\nh_min = 0.01\nh_max = 0.03\ntaylor_order = 2\npolytope = "reduced"',
    "problem": '[problem]\nkind = "tracking"\ntracked = [[1.0, 0.0]]\ninput_disturbance = true',
    "filter": "[problem.input_filter]\nbandwidth = 100.0",
    "error": "[weights.error]\nM_S = 2.0\neps_S = 0.01\nw_S_max = 1.5",
    "control": "[weights.control]\nM_U = 5.0",
    "synthesis": '[synthesis]\nsolver = "CLARABEL"',
}


def spec_text(**replace):
    parts = dict(BASE)
    parts.update(replace)
    return "\n".join(v for v in parts.values() if v is not None) + "\n"


def test_base_spec_parses_with_documented_defaults():
    spec = parse_spec(spec_text())
    assert spec.name == "servo" and spec.kind == "tracking"
    assert spec.sampling.h_min == 0.01 and spec.sampling.expansion_point == 0.01
    assert spec.problem.filter_bandwidth == 100.0 and spec.problem.M_U == 5.0
    assert spec.synthesis.solver == "CLARABEL" and spec.synthesis.backoff == 0.001
    np.testing.assert_array_equal(spec.plant.D, [[0.0]])
    assert len(spec.sha256) == 64 and spec.source == spec_text()


def test_example_pendulum_spec_loads():
    spec = load_spec("examples/t_pendulum/design.toml")
    assert spec.plant.model == "t_pendulum" and spec.plant.A.shape == (4, 4)


MALFORMED = [
    ("toml", dict(name='name = "servo'), r"not valid TOML"),
    ("unknown_top", dict(synthesis='[synthesis]\nsolver = "CLARABEL"\n[extra]\nx = 1'), r"^extra: unknown key"),
    ("unknown_nested", dict(sampling=BASE["sampling"] + "\nh_nom = 0.02"), r"^sampling.h_nom: unknown key"),
    ("missing_h_min", dict(sampling="[sampling]\nh_max = 0.03"), r"^sampling.h_min: missing"),
    ("wrong_type", dict(sampling='[sampling]\nh_min = "fast"\nh_max = 0.03'), r"^sampling.h_min = 'fast'"),
    ("A_not_square", dict(plant="[plant]\nA = [[0.0, 1.0]]\nB = [[0.0]]\nC = [[1.0, 0.0]]"),
     r"^plant.A: is 1x2, must be square"),
    ("B_rows", dict(plant="[plant]\nA = [[0.0, 1.0], [0.0, -1.0]]\nB = [[1.0]]\nC = [[1.0, 0.0]]"),
     r"^plant.B: has 1 rows, expected 2"),
    ("C_cols", dict(plant="[plant]\nA = [[0.0, 1.0], [0.0, -1.0]]\nB = [[0.0], [1.0]]\nC = [[1.0]]"),
     r"^plant.C: has 1 columns, expected 2"),
    ("ragged", dict(plant="[plant]\nA = [[0.0, 1.0], [0.0]]\nB = [[0.0], [1.0]]\nC = [[1.0, 0.0]]"),
     r"^plant.A: rows have different lengths"),
    ("nan", dict(plant="[plant]\nA = [[0.0, nan], [0.0, -1.0]]\nB = [[0.0], [1.0]]\nC = [[1.0, 0.0]]"),
     r"^plant.A: contains NaN or inf"),
    ("inf", dict(plant="[plant]\nA = [[0.0, 1.0], [0.0, -1.0]]\nB = [[0.0], [inf]]\nC = [[1.0, 0.0]]"),
     r"^plant.B: contains NaN or inf"),
    ("h_min_zero", dict(sampling="[sampling]\nh_min = 0.0\nh_max = 0.03"), r"^sampling.h_min = 0.0: must be > 0"),
    ("h_min_negative", dict(sampling="[sampling]\nh_min = -0.01\nh_max = 0.03"), r"^sampling.h_min"),
    ("h_max_below", dict(sampling="[sampling]\nh_min = 0.03\nh_max = 0.01"), r"^sampling.h_max = 0.01 < h_min"),
    ("order_zero", dict(sampling="[sampling]\nh_min = 0.01\nh_max = 0.03\ntaylor_order = 0"),
     r"^sampling.taylor_order = 0: must be >= 1"),
    ("order_huge", dict(sampling="[sampling]\nh_min = 0.01\nh_max = 0.03\ntaylor_order = 40"),
     r"^sampling.taylor_order = 40: at most"),
    ("order_word", dict(sampling='[sampling]\nh_min = 0.01\nh_max = 0.03\ntaylor_order = "max"'),
     r"^sampling.taylor_order = 'max': expected an integer >= 1 or \"auto\""),
    ("full_box_big", dict(sampling='[sampling]\nh_min = 0.01\nh_max = 0.03\ntaylor_order = 12\npolytope = "full"'),
     r"2\^12 vertices"),
    ("polytope_kind", dict(sampling='[sampling]\nh_min = 0.01\nh_max = 0.03\npolytope = "cube"'),
     r"^sampling.polytope = 'cube'"),
    ("reduced_h0", dict(sampling="[sampling]\nh_min = 0.01\nh_max = 0.03\nh0 = 0.02"),
     r"^sampling.h0 = 0.02: the reduced polytope needs h0 = h_min"),
    ("eps_S", dict(error="[weights.error]\nM_S = 2.0\neps_S = 0.0\nw_S_max = 1.5"),
     r"^weights.error.eps_S = 0.0: must be > 0"),
    ("tracked_len", dict(problem='[problem]\nkind = "tracking"\ntracked = [[1.0, 0.0, 0.0]]'),
     r"^problem.tracked: rows have 3 entries, but the plant has 2 states"),
    ("kind", dict(problem='[problem]\nkind = "regulation"\ntracked = [[1.0, 0.0]]'), r"^problem.kind = 'regulation'"),
    ("prefix", dict(name='name = "3pendulum"'), r"^name = '3pendulum': must be a C identifier"),
    ("prefix_keyword", dict(name='name = "double"'), r"^name = 'double': must be a C identifier"),
    ("solver", dict(synthesis='[synthesis]\nsolver = "GUROBI"'), r"^synthesis.solver = 'GUROBI'"),
    ("bool_matrix", dict(plant="[plant]\nA = [[0.0, true], [0.0, -1.0]]\nB = [[0.0], [1.0]]\nC = [[1.0, 0.0]]"),
     r"^plant.A: every entry must be a number"),
    ("model_unknown", dict(plant='[plant]\nmodel = "cartpole"'), r"^plant.model = 'cartpole'"),
    ("filter_bw", dict(filter="[problem.input_filter]\nbandwidth = -5.0"),
     r"^problem.input_filter.bandwidth = -5.0: must be > 0"),
    ("M_U_type", dict(control='[weights.control]\nM_U = "five"'), r"^weights.control.M_U = 'five'"),
    ("backoff", dict(synthesis="[synthesis]\nbackoff = 2.0"), r"^synthesis.backoff = 2.0"),
]


@pytest.mark.parametrize("replace, match", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_spec_gives_one_line_error_naming_the_field(replace, match):
    with pytest.raises(SpecError, match=match) as info:
        parse_spec(spec_text(**replace))
    assert "\n" not in str(info.value)


def test_pendulum_params_override_and_unknown_param():
    text = spec_text(plant='[plant]\nmodel = "t_pendulum"\n[plant.params]\nm1 = 0.25',
                     problem='[problem]\nkind = "tracking"\ntracked = [[0, 0, 1, 0]]')
    spec = parse_spec(text)
    assert spec.plant.params == {"m1": 0.25}
    bad = text.replace("m1 = 0.25", "mass = 0.25")
    with pytest.raises(SpecError, match=r"plant.params.mass"):
        parse_spec(bad)


def test_missing_file_is_a_spec_error(tmp_path):
    with pytest.raises(SpecError, match="no such spec file"):
        load_spec(tmp_path / "nope.toml")


# ------------------------------------------------------------- documented ranges
def _pendulum(old: str, new: str) -> str:
    from conftest import pendulum_spec_text

    text = pendulum_spec_text()
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize("old, edge, beyond, field", [
    ("h_min = 0.001", "h_min = 1e-6", "h_min = 0.9e-6", "sampling.h_min"),
    ("bandwidth = 100.0", "bandwidth = 1e6", "bandwidth = 1.01e6", "problem.input_filter.bandwidth"),
    ("M_U = 5.0", "M_U = 1e-9", "M_U = 0.9e-9", "weights.control.M_U"),
    ("M_U = 5.0", "M_U = 1e9", "M_U = 1000000001", "weights.control.M_U"),
    ('solver = "CLARABEL"', 'solver = "CLARABEL"\ncertificate_periods = 100000',
     'solver = "CLARABEL"\ncertificate_periods = 100001', "synthesis.certificate_periods"),
    ('solver = "CLARABEL"', 'solver = "CLARABEL"\nmax_memory = 1024', 'solver = "CLARABEL"\nmax_memory = 1025',
     "synthesis.max_memory"),
])
def test_a_value_at_the_edge_of_its_range_is_read_and_one_beyond_is_refused_naming_it(old, edge, beyond, field):
    parse_spec(_pendulum(old, edge))
    with pytest.raises(SpecError, match=f"^{field} = "):
        parse_spec(_pendulum(old, beyond))


def test_the_longest_period_is_read_for_a_plant_without_unstable_modes():
    from conftest import servo_spec_text

    parse_spec(servo_spec_text("h_min = 0.01\nh_max = 1000.0"))
    with pytest.raises(SpecError, match="^sampling.h_max = 1000.5: outside the supported range"):
        parse_spec(servo_spec_text("h_min = 0.01\nh_max = 1000.5"))


def test_edge_values_build_an_augmented_plant_without_overflow():
    """The ranges are safe: at their edges the augmented plant is finite (no NaN, no RuntimeWarning)."""
    import warnings

    from lpvgen.synthesis.augment import build_augmented_plant

    for old, new in [("bandwidth = 100.0", "bandwidth = 1e6"), ("w_S_max = 1.5", "w_S_max = 5e5"),
                     ("M_U = 5.0", "M_U = 1e-9"), ("h_min = 0.001", "h_min = 1e-6")]:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            augmented = build_augmented_plant(parse_spec(_pendulum(old, new)))
        assert all(np.all(np.isfinite(v.A)) and np.all(np.isfinite(v.Bw)) for v in augmented.vertices), new


def test_an_overflowing_vertex_is_named_instead_of_a_vertex_differing_from_itself():
    from dataclasses import replace

    from conftest import pendulum_spec_text

    from lpvgen.synthesis.augment import build_augmented_plant, check_assumptions

    vertices = build_augmented_plant(parse_spec(pendulum_spec_text())).vertices
    spoiled = (replace(vertices[0], Bu=vertices[0].Bu * np.nan),) + vertices[1:]
    with pytest.raises(SpecError, match="^the augmented plant overflows: Bu' has NaN or inf entries at vertex 0"):
        check_assumptions(spoiled)


def test_load_spec_reads_at_most_one_mebibyte(tmp_path):
    from lpvgen.spec.document import MAX_SPEC_BYTES

    spec = tmp_path / "s.toml"
    spec.write_bytes(b"# " + b"x" * MAX_SPEC_BYTES)
    with pytest.raises(SpecError, match="larger than 1048576 bytes"):
        load_spec(spec)
    with pytest.raises(SpecError, match="^/dev/zero: not a regular file; give the spec file"):
        load_spec("/dev/zero")
    spec.write_bytes(b"name = \"\xff\"")
    with pytest.raises(SpecError, match="not UTF-8 text"):
        load_spec(spec)


def test_taylor_order_auto_starts_at_one_and_is_flagged():
    spec = parse_spec(spec_text(sampling='[sampling]\nh_min = 0.01\nh_max = 0.03\ntaylor_order = "auto"'))
    assert spec.sampling.auto_order and spec.sampling.taylor_order == 1
    assert not parse_spec(spec_text()).sampling.auto_order
