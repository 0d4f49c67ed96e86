"""Specs written in Python: Spec.tracking / Spec.general, to_toml, and the API's names."""

import json

import control
import numpy as np
import pytest
from conftest import SERVO_PLANT, pendulum_spec_text, servo_spec_text

import lpvgen
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec

#: A first-order lag 1/(0.1 s + 1) with one tracked output: designs in a few seconds.
LAG = control.ss([[-10.0]], [[10.0]], [[1.0]], [[0.0]])
FAST = {"certificate_periods": 20}


def lag_spec(plant=LAG, **options):
    return lpvgen.Spec.tracking(plant, h=(0.01, 0.03), tracked=["level"], name="lag",
                                inputs=[lpvgen.Signal("valve", "%", 0.0, 100.0)],
                                outputs=[lpvgen.Signal("level", "m")],
                                weights={"M_S": 2.0, "w_S_max": 1.0, "M_U": 50.0}, taylor_order=1,
                                synthesis=FAST, **options)


def test_tracking_spec_from_statespace_equals_the_tuple_form():
    spec = lag_spec()
    assert lag_spec((LAG.A, LAG.B, LAG.C)).to_toml() == spec.to_toml()
    assert spec.kind == "tracking" and spec.sampling.taylor_order == 1
    np.testing.assert_array_equal(spec.problem.tracked, [[1.0]])
    assert spec.signals.inputs[0] == lpvgen.Signal("valve", "%", 0.0, 100.0)
    assert spec.signals.tracked[0] == lpvgen.Signal("level", "m")
    assert spec.problem.error_weights[0].w_S_max == 1.0 and spec.problem.M_U == 50.0


def test_to_toml_round_trips_through_load_spec(tmp_path):
    spec = lag_spec()
    path = tmp_path / "lag.toml"
    path.write_text(spec.to_toml(), encoding="utf-8")
    loaded = lpvgen.load_spec(path)
    assert loaded.sha256 == spec.sha256 and loaded.to_toml() == spec.to_toml()
    assert loaded.signals == spec.signals
    # a hand-written spec comes back verbatim, comments included
    pendulum = parse_spec(pendulum_spec_text())
    assert pendulum.to_toml() == pendulum_spec_text()


def _without_clock(value):
    """design.json content without wall-clock times (and the integrity hash that covers them)."""
    if isinstance(value, dict):
        return {k: _without_clock(v) for k, v in value.items()
                if k not in ("timings", "integrity", "seconds") and not k.endswith("_time")}
    if isinstance(value, list):
        return [_without_clock(v) for v in value]
    return value


def test_design_from_python_equals_design_from_its_toml(tmp_path):
    spec = lag_spec()
    path = tmp_path / "lag.toml"
    path.write_text(spec.to_toml(), encoding="utf-8")
    from_python = lpvgen.design(spec).to_dict()
    from_file = lpvgen.design(str(path)).to_dict()
    assert json.dumps(_without_clock(from_python)) == json.dumps(_without_clock(from_file))
    assert from_python["spec_sha256"] == spec.sha256


def test_floats_are_written_exactly():
    odd = control.ss([[-1.0 / 3.0]], [[0.1 + 0.2]], [[1e-7]], [[0.0]])
    spec = lpvgen.Spec.tracking(odd, h=(1e-3, 3e-3), tracked=[[1.0]], name="odd")
    assert spec.plant.A[0, 0] == -1.0 / 3.0 and spec.plant.B[0, 0] == 0.1 + 0.2 and spec.plant.C[0, 0] == 1e-7


def test_general_spec_from_a_partitioned_statespace():
    reference = parse_spec(servo_spec_text("h_min = 0.01\nh_max = 0.03"))
    P = reference.problem.plant
    plant = control.ss(P.A, np.hstack([P.Bw, P.Bu]), np.vstack([P.Cz, P.Cy]),
                       np.block([[P.Dzw, P.Dzu], [P.Dyw, P.Dyu]]))
    spec = lpvgen.Spec.general(plant, h=(0.01, 0.03), num_w=2, num_z=2, name="servo",
                               w=["load", "noise"], z=["position", "effort"])
    for key in ("A", "Bw", "Bu", "Cz", "Dzw", "Dzu", "Cy", "Dyw", "Dyu"):
        np.testing.assert_array_equal(getattr(spec.problem.plant, key), getattr(P, key), err_msg=key)
    assert [s.name for s in spec.signals.w] == ["load", "noise"] and spec.kind == "general"
    assert "Bw" in SERVO_PLANT


@pytest.mark.parametrize("call, message", [
    (lambda: lag_spec(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.01)), "plant: a discrete model"),
    (lambda: lpvgen.Spec.tracking(LAG, h=0.01, tracked=[[1.0]]), "h = 0.01: give the period range"),
    (lambda: lpvgen.Spec.tracking(LAG, h=(0.01, 0.03), tracked=["level"]), "tracked = 'level': not one of"),
    (lambda: lpvgen.Spec.tracking(LAG, h=(0.01, 0.03), tracked=[[1.0]], weights={"MS": 2.0}),
     "weights.MS: unknown weight"),
    (lambda: lpvgen.Spec.tracking(LAG, h=(0.03, 0.01), tracked=[[1.0]]), "sampling.h_max = 0.01 < h_min"),
    (lambda: lpvgen.Spec.tracking(LAG, h=(0.01, 0.03), tracked=[[1.0]], order=2), "order: unknown sampling"),
])
def test_bad_python_spec_raises_a_named_spec_error(call, message):
    with pytest.raises(SpecError, match=message.replace("(", r"\(")):
        call()


def test_the_public_api_names_the_pipeline_functions():
    import lpvgen.analysis.closed_loop
    import lpvgen.codegen.emit
    import lpvgen.pipeline.design
    from lpvgen import design, emit

    assert design is lpvgen.design is lpvgen.pipeline.design.design
    assert emit is lpvgen.emit is lpvgen.codegen.emit.emit
    assert lpvgen.Design is lpvgen.pipeline.design.Design
    assert lpvgen.simulate is lpvgen.analysis.simulate is lpvgen.analysis.closed_loop.simulate
    with pytest.raises(SpecError, match="no such spec file"):
        lpvgen.design("no/such/spec.toml")
