"""The grid kind: hat-function coordinates, its exact vertex plants, its spec fields."""

import numpy as np
import pytest
from conftest import pendulum_spec_text
from scipy.linalg import expm

from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.polytope import Polytope


@pytest.mark.parametrize("periods", [2, 3, 5, 9, 17])
def test_hat_coordinates_are_linear_interpolation_of_the_unit_vectors(periods):
    """α_i(h) is numpy's piecewise-linear interpolation of the i-th unit vector over the grid periods."""
    poly = Polytope.build("grid", 2, 0.001, 0.003, grid_periods=periods)
    grid = np.linspace(0.001, 0.003, periods)
    assert poly.num_vertices == periods
    np.testing.assert_array_equal(poly.periods, grid)
    rng = np.random.default_rng(periods)
    for h in np.concatenate([rng.uniform(0.001, 0.003, 200), grid]):
        alpha = poly.coordinates(float(h))
        expected = np.array([np.interp(h, grid, np.eye(periods)[i]) for i in range(periods)])
        np.testing.assert_allclose(alpha, expected, rtol=0, atol=1e-12)
        assert alpha.sum() == pytest.approx(1.0, abs=1e-15) and alpha.min() >= 0.0
        assert np.count_nonzero(alpha) <= 2
    for i, h in enumerate(grid):  # at a grid period, the vertex itself
        np.testing.assert_allclose(poly.coordinates(float(h)), np.eye(periods)[i], atol=1e-12)


def test_grid_vertex_plants_are_the_exact_zoh_plant_at_the_grid_periods():
    spec = parse_spec(pendulum_spec_text(polytope="grid"))
    augmented = build_augmented_plant(spec)
    assert augmented.polytope.kind == "grid" and len(augmented.vertices) == spec.sampling.grid_periods
    plant = augmented.continuous
    B = np.hstack([plant.Bw, plant.Bu])
    n, m = B.shape
    for h, vertex in zip(augmented.polytope.periods, augmented.vertices, strict=True):
        block = np.zeros((n + m, n + m))
        block[:n, :n], block[:n, n:] = plant.A, B
        Phi = expm(h * block)  # independent ZOH
        expected = augmented.interconnect_discrete(Phi[:n, :n], Phi[:n, n:])
        np.testing.assert_allclose(vertex.A, expected.A, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(vertex.Bw, expected.Bw, rtol=1e-12, atol=1e-14)


def _sampling(extra: str, polytope: str = "grid") -> str:
    return pendulum_spec_text(polytope=polytope).replace(f'polytope = "{polytope}"',
                                                         f'polytope = "{polytope}"\n{extra}', 1)


@pytest.mark.parametrize("extra, message", [
    ("grid_periods = 1", "sampling.grid_periods = 1: must be between 2 and 129"),
    ("grid_periods = 1000", "sampling.grid_periods = 1000: must be between 2 and 129"),
    ("grid_periods = 4.5", "sampling.grid_periods = 4.5: expected an integer"),
    ('grid_periods = "9"', "sampling.grid_periods = '9': expected an integer"),
    ("grid_periods = true", "sampling.grid_periods = True: expected an integer"),
])
def test_bad_grid_periods_is_one_line_naming_the_field(extra, message):
    with pytest.raises(SpecError, match=message) as error:
        parse_spec(_sampling(extra))
    assert "\n" not in str(error.value)


def test_grid_fields_that_do_not_apply_are_refused():
    with pytest.raises(SpecError, match='sampling.grid_periods: only used with polytope = "grid"'):
        parse_spec(_sampling("grid_periods = 9", polytope="reduced"))
    auto_order = pendulum_spec_text(polytope="grid").replace("taylor_order = 2", 'taylor_order = "auto"')
    with pytest.raises(SpecError, match='sampling.taylor_order = "auto": it chooses the order of a Taylor'):
        parse_spec(auto_order)
    with pytest.raises(SpecError, match='sampling.h0 = 0.002: polytope = \'grid\' needs h0 = h_min'):
        parse_spec(_sampling("h0 = 0.002"))
    assert parse_spec(_sampling("grid_periods = 9")).sampling.grid_periods == 9
    assert parse_spec(_sampling("", polytope="auto")).sampling.auto_polytope
