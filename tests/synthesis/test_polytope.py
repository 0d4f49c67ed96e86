import numpy as np
import pytest

from lpvgen.runtime.errors import SpecError
from lpvgen.synthesis.polytope import Polytope
from lpvgen.synthesis.sampling import TaylorModel

H_MIN, H_MAX = 1e-3, 3e-3


@pytest.mark.parametrize("kind", ["full", "reduced"])
@pytest.mark.parametrize("order", range(1, 9))
def test_coordinates_are_convex_and_reproduce_H(kind, order):
    poly = Polytope.build(kind, order, H_MIN, H_MAX)
    assert poly.num_vertices == (2**order if kind == "full" else order + 1)
    rng = np.random.default_rng(order)
    for h in np.concatenate([rng.uniform(H_MIN, H_MAX, 1000), [H_MIN, H_MAX]]):
        alpha = poly.coordinates(h)
        assert alpha.min() >= 0.0
        assert abs(alpha.sum() - 1.0) <= 1e-13
        H = (h - H_MIN) ** np.arange(1, order + 1)
        reproduced = alpha @ poly.vertices
        scale = (H_MAX - H_MIN) ** np.arange(1, order + 1)
        # Relative to the size of each coordinate's range (δ_max^j), the natural scale of H_j.
        np.testing.assert_allclose(reproduced / scale, H / scale, rtol=0, atol=1e-13)


def test_full_box_vertices_follow_figure_1_order():
    poly = Polytope.build("full", 2, H_MIN, H_MAX)
    d = H_MAX - H_MIN
    np.testing.assert_allclose(poly.vertices, [[0, 0], [d, 0], [0, d**2], [d, d**2]])


def test_reduced_vertices_are_the_simplex_of_eq_19():
    poly = Polytope.build("reduced", 3, H_MIN, H_MAX)
    d = H_MAX - H_MIN
    np.testing.assert_allclose(poly.vertices, [[0, 0, 0], [d, 0, 0], [d, d**2, 0], [d, d**2, d**3]])
    # eq. 19: ν_{n+1} <= δ_max ν_n at every vertex
    for v in poly.vertices:
        assert np.all(v[1:] <= d * v[:-1] + 1e-30)


def test_full_box_with_interior_h0_contains_the_curve():
    poly = Polytope.build("full", 3, H_MIN, H_MAX, h0=2e-3)
    for h in np.linspace(H_MIN, H_MAX, 101):
        alpha = poly.coordinates(h)
        assert alpha.min() >= 0 and abs(alpha.sum() - 1) < 1e-14
        np.testing.assert_allclose(alpha @ poly.vertices, (h - 2e-3) ** np.arange(1, 4), atol=1e-18)


def test_reduced_needs_h0_at_h_min():
    with pytest.raises(SpecError, match="h0 = h_min"):
        Polytope.build("reduced", 2, H_MIN, H_MAX, h0=2e-3)


@pytest.mark.parametrize("h", [0.5e-3, 3.1e-3, np.nan, np.inf])
def test_period_outside_range_is_rejected(h):
    poly = Polytope.build("reduced", 2, H_MIN, H_MAX)
    with pytest.raises(ValueError, match="outside"):
        poly.coordinates(h)


def test_single_period_gives_one_vertex():
    poly = Polytope.build("full", 3, 2e-3, 2e-3)
    assert poly.num_vertices == 1
    np.testing.assert_array_equal(poly.coordinates(2e-3), [1.0])


@pytest.mark.parametrize("kind", ["full", "reduced"])
def test_blended_vertex_models_equal_taylor_model(kind, pendulum):
    A, B, _ = pendulum
    order = 3
    poly = Polytope.build(kind, order, H_MIN, H_MAX)
    model = TaylorModel.build(A, B, H_MIN, order)
    vertex_models = [model.at_parameters(w) for w in poly.vertices]
    for h in np.linspace(H_MIN, H_MAX, 57):
        alpha = poly.coordinates(h)
        A_blend = sum(a * Av for a, (Av, _) in zip(alpha, vertex_models, strict=True))
        B_blend = sum(a * Bv for a, (_, Bv) in zip(alpha, vertex_models, strict=True))
        A_t, B_t = model.at_period(h)
        np.testing.assert_allclose(A_blend, A_t, rtol=0, atol=1e-13)
        np.testing.assert_allclose(B_blend, B_t, rtol=0, atol=1e-15)
