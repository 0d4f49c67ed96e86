"""Grid designs end to end: certificate, falsifier, refinement, polytope = "auto", design.json, cosim."""

import json
import logging

import numpy as np
import pytest
import switching_falsifier as sf
from conftest import cached_design, pendulum_spec_text, rehashed

from lpvgen.certificate.exact_certificate import grid_intervals
from lpvgen.pipeline import design as pipeline
from lpvgen.pipeline.design import Design
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant


@pytest.fixture(scope="module")
def grid_design():
    return cached_design(pendulum_spec_text(polytope="grid"))


def test_grid_design_is_certified_above_every_lower_bound(grid_design):
    g = grid_design.gamma
    assert grid_design.polytope.kind == "grid" and grid_design.certificate.passed
    assert g.certified >= g.frozen_loop_norm  # a frozen loop of this controller
    assert g.certified >= g.lti_optimum_lower  # no controller does better at the worst period
    assert g.lti_optimum is not None and g.certified >= 0.99 * g.lti_optimum  # the LTI upper bound, to tolerance
    # the grid's own vertex γ: the exact plant at the grid periods
    assert g.certified >= g.taylor_vertices * (1 - 1e-3)


def test_switching_falsifier_does_not_beat_the_grid_certificate(grid_design):
    augmented = build_augmented_plant(grid_design.spec)
    witness = sf.check_design(grid_design, augmented)
    assert witness.spectral_radius < 1.0 and witness.gain <= grid_design.gamma.certified, witness
    between = sf.periodic_search(grid_design, augmented, grid_size=9)  # the periods between the grid's too
    assert between.gain <= grid_design.gamma.certified, between


def test_grid_intervals_carry_the_hat_coordinates(grid_design):
    """Each interval of the proof is a two-vertex simplex whose α is the global hat function there."""
    augmented = build_augmented_plant(grid_design.spec)
    parts = grid_intervals(augmented, grid_design.synthesis_controller.vertices)
    periods = augmented.polytope.periods
    assert len(parts) == len(periods) - 1
    rng = np.random.default_rng(3)
    for i, (local, raw) in enumerate(parts):
        assert (local.polytope.h_min, local.polytope.h_max) == (periods[i], periods[i + 1])
        assert raw == grid_design.synthesis_controller.vertices[i:i + 2]
        for h in rng.uniform(periods[i], periods[i + 1], 20):
            glob = augmented.polytope.coordinates(float(h))
            np.testing.assert_allclose(glob[i:i + 2], local.polytope.coordinates(float(h)), atol=1e-12)
            assert np.all(np.delete(glob, [i, i + 1]) == 0.0)


def test_thin_margin_doubles_the_grid_and_keeps_the_lower_gamma(grid_design, monkeypatch, caplog):
    coarse = grid_design  # designed before the patch (the session caches designs by spec text)
    monkeypatch.setattr(pipeline, "AUTO_TOLERANCE", -1.0)  # every margin is thin
    monkeypatch.setattr(pipeline, "MAX_REFINED_GRID_PERIODS", 9)
    with caplog.at_level(logging.INFO, logger="lpvgen.pipeline.design"):
        result = pipeline.design(parse_spec(pendulum_spec_text(polytope="grid")))
    assert "polytope = grid: refined to 9 periods" in caplog.text
    assert result.timings["grids_tried"] == 2
    assert result.gamma.certified <= coarse.gamma.certified
    data = json.loads(result.dumps())
    assert data["polytope"] == {"kind": "grid", "grid_periods": result.polytope.num_vertices}
    assert Design.loads(result.dumps()).polytope.num_vertices == result.polytope.num_vertices


def test_auto_keeps_the_lower_certified_gamma_of_reduced_and_grid():
    reduced = cached_design(pendulum_spec_text())
    grid = cached_design(pendulum_spec_text(polytope="grid"))
    auto = cached_design(pendulum_spec_text(polytope="auto"))
    g = auto.gamma
    assert g.certified_reduced == pytest.approx(reduced.gamma.certified, rel=1e-6)
    assert g.certified_grid == pytest.approx(grid.gamma.certified, rel=1e-6)
    assert g.certified == min(g.certified_reduced, g.certified_grid)
    assert auto.polytope.kind == ("reduced" if g.certified_reduced <= g.certified_grid else "grid")
    loaded = Design.loads(auto.dumps())
    assert loaded.polytope.kind == auto.polytope.kind and loaded.spec.sampling.auto_polytope
    assert json.loads(auto.dumps())["polytope"]["kind"] == auto.polytope.kind


def test_design_file_stores_the_grid_and_refuses_an_edit(grid_design):
    data = json.loads(grid_design.dumps())
    assert data["polytope"] == {"kind": "grid", "grid_periods": 5}
    assert Design.loads(grid_design.dumps()).polytope.periods.tolist() == grid_design.polytope.periods.tolist()
    edited = rehashed(data)
    edited["polytope"]["kind"] = "full"
    with pytest.raises(SpecError, match=r"polytope.kind: is 'full'; the spec's polytope = 'grid' gives 'grid'"):
        Design.loads(json.dumps(rehashed(edited)))
    edited = rehashed(data)
    edited["polytope"]["grid_periods"] = 9
    with pytest.raises(SpecError, match="has 5 vertices, the spec's polytope 9"):
        Design.loads(json.dumps(rehashed(edited)))
    missing = rehashed({k: v for k, v in data.items() if k != "polytope"})
    with pytest.raises(SpecError, match="polytope"):
        Design.loads(json.dumps(missing))
    # a file of the paper's polytope has no such key and reads as before
    assert "polytope" not in json.loads(cached_design(pendulum_spec_text()).dumps())
    default = json.loads(cached_design(pendulum_spec_text().replace('polytope = "reduced"', "")).dumps())
    assert default["polytope"] == {"kind": "grid", "grid_periods": 5}  # the default's kind is recorded


def test_cosim_runs_the_grid_c_and_equals_the_python_reference(grid_design):
    from test_cosim import scenario

    from lpvgen.cosim.run import cosim

    run = cosim(scenario(), grid_design)
    jobs = run.runs["lpv"].jobs
    assert len({job.h for job in jobs}) > 5  # the period moves across the grid's intervals
    reference = grid_design.controller
    reference.reset()
    u_python = np.array([reference.step(np.array(job.reference + job.y), job.h) for job in jobs])
    u_c = np.array([job.u for job in jobs])
    assert np.max(np.abs(u_c)) > 1e-3
    assert np.max(np.abs(u_c - u_python)) <= 1e-12 * np.max(np.abs(u_python))
    assert run.metrics["controllers"]["lpv"]["bounded"] is True


def test_an_older_file_whose_spec_names_no_polytope_reads_as_the_reduced_simplex():
    """Files written when the default was "reduced" have no polytope record: they read as what they are."""
    import hashlib

    reduced = cached_design(pendulum_spec_text())
    data = json.loads(reduced.dumps())
    line = next(t for t in data["spec"].splitlines() if t.startswith("polytope"))
    data["spec"] = data["spec"].replace(line + "\n", "")  # the spec as an older lpvgen took it: no polytope
    data["spec_sha256"] = hashlib.sha256(data["spec"].encode("utf-8")).hexdigest()
    assert not parse_spec(data["spec"]).sampling.polytope_given
    assert parse_spec(data["spec"]).sampling.polytope == "grid"  # what it would design today
    loaded = Design.loads(json.dumps(rehashed(data)))
    assert loaded.polytope.kind == "reduced" and loaded.polytope.num_vertices == 3
    assert loaded.controller.vertices[1].A.tolist() == reduced.controller.vertices[1].A.tolist()
    assert "polytope" not in json.loads(loaded.dumps())  # written again, byte for byte as before
