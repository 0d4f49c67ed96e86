"""Proved bounds behind the fixed-point controller: peaks, error bound, quantised certificate.

Every bound is compared with an independent computation: the ℓ1 norm of the impulse response by a
plain loop (exact LTI peak), exhaustive switching sequences on a small example, random switching
simulations, and a float simulation of a fixed-point controller with explicit rounding.
"""

import itertools

import numpy as np
import pytest
from conftest import cached_design, pendulum_spec_text

from lpvgen.certificate.quantised_certificate import quantised_certificate
from lpvgen.codegen.fixedpoint.bounds import error_bound, fixed_point_bounds, signal_bounds
from lpvgen.codegen.fixedpoint.bounds_ellipsoid import check_ellipsoid
from lpvgen.codegen.fixedpoint.bounds_lower import achieved_peaks, worst_input
from lpvgen.runtime.errors import NotCertifiedError
from lpvgen.synthesis.controller import VertexMatrices

#: Controller input ranges of the pendulum used here (the spec has no output ranges yet; my choice of
#: physically plausible values): θ_ref ±0.1 rad (the report's large step), z ±0.1 m (about the
#: sliding rod's travel), θ ±0.2 rad (beyond it the pendulum falls).
PENDULUM_Y_MAX = np.array([0.1, 0.1, 0.2])

# A small scheduled controller: two vertices with a common quadratic Lyapunov function, 2 inputs.
SMALL = (
    VertexMatrices(np.array([[0.9, 0.2], [0.0, 0.7]]), np.array([[1.0, 0.0], [0.5, 0.3]]),
                   np.array([[1.0, -0.5]]), np.array([[0.1, 0.0]])),
    VertexMatrices(np.array([[0.8, 0.0], [0.3, 0.85]]), np.array([[0.5, 0.2], [1.0, 0.0]]),
                   np.array([[0.7, 0.4]]), np.array([[0.0, 0.2]])),
)
SMALL_Y_MAX = np.array([1.0, 2.0])


def l1_peak(v: VertexMatrices, y_max: np.ndarray, steps: int = 3000) -> tuple[np.ndarray, np.ndarray]:
    """Exact LTI peaks of x and u by a plain loop over the impulse response (independent of bounds_lower)."""
    state = np.zeros(v.A.shape[0])
    output = np.abs(v.D) @ y_max
    G = v.B.copy()
    for _ in range(steps):
        state += np.abs(G) @ y_max
        output += np.abs(v.C @ G) @ y_max
        G = v.A @ G
    return state, output


def exhaustive_peak(vertices, y_max: np.ndarray, horizon: int) -> np.ndarray:
    """max over all 2^horizon vertex sequences and all inputs in range of |x_j(horizon)|, x(0) = 0."""
    n = vertices[0].A.shape[0]
    rows = np.eye(n)[:, None, :]                       # (state, leaves, n)
    total = np.zeros((n, 1))
    for _ in range(horizon):
        gains = np.stack([np.abs(rows @ v.B) @ y_max for v in vertices], axis=-1)   # (state, leaves, r)
        total = (total[:, :, None] + gains).reshape(n, -1)
        rows = np.stack([rows @ v.A for v in vertices], axis=2).reshape(n, -1, n)
    return total.max(axis=1)


def random_switching(vertices, y_max, steps, rng, alpha_error=0.0):
    """x, u, increments along random α sequences and bang-bang or uniform inputs; yields per-step arrays."""
    r = len(vertices)
    x = np.zeros(vertices[0].A.shape[0])
    for k in range(steps):
        alpha = rng.dirichlet(np.ones(r)) if k % 3 else np.eye(r)[rng.integers(r)]
        y = y_max * (np.sign(rng.standard_normal(len(y_max))) if k % 2 else rng.uniform(-1, 1, len(y_max)))
        A = sum(a * v.A for a, v in zip(alpha, vertices, strict=True))
        B = sum(a * v.B for a, v in zip(alpha, vertices, strict=True))
        C = sum(a * v.C for a, v in zip(alpha, vertices, strict=True))
        D = sum(a * v.D for a, v in zip(alpha, vertices, strict=True))
        yield x, C @ x + D @ y, (A - np.eye(len(x))) @ x + B @ y
        x = A @ x + B @ y


@pytest.fixture(scope="module")
def small_bounds():
    return signal_bounds(SMALL, SMALL_Y_MAX)


def test_lti_bound_is_above_the_exact_l1_peak_and_close_to_it():
    v = VertexMatrices(np.array([[0.6, 0.3, 0.0], [-0.2, 0.7, 0.1], [0.0, 0.1, 0.5]]),
                       np.array([[1.0], [0.0], [0.5]]), np.array([[1.0, 1.0, -2.0]]), np.array([[0.3]]))
    y_max = np.array([2.0])
    bounds = signal_bounds([v], y_max)
    state, output = l1_peak(v, y_max)
    assert np.all(bounds.state >= state)
    assert np.all(bounds.output >= output)
    ratio = bounds.state / state
    print("LTI bound / exact ℓ1 peak: states", ratio.round(3), "output", (bounds.output / output).round(3))
    # measured 1.19-1.35 (states), 1.72 (output): a regression guard, loose enough not to be tuned
    assert np.all(ratio < 2.0) and np.all(bounds.output / output < 3.0)
    np.testing.assert_allclose(bounds.achieved_state, state, rtol=1e-9)


def test_small_bounds_hold_for_every_switching_sequence(small_bounds):
    horizon = 16
    exhaustive = exhaustive_peak(SMALL, SMALL_Y_MAX, horizon)
    assert np.all(small_bounds.state >= exhaustive)
    # switching matters here: the worst sequence beats every constant vertex over the same horizon
    lti = np.max([l1_peak(v, SMALL_Y_MAX, steps=horizon)[0] for v in SMALL], axis=0)
    assert np.all(exhaustive > lti * 1.01)
    # looseness against the best periodic pattern (length <= 3, run to convergence)
    achieved = achieved_peaks(SMALL, SMALL_Y_MAX, max_pattern=3).state
    print("bound / exhaustive (2^16 sequences):", (small_bounds.state / exhaustive).round(3),
          "bound / periodic switching:", (small_bounds.state / achieved).round(3))
    assert np.all(small_bounds.state >= achieved)
    assert np.all(small_bounds.state / achieved < 3.0)


def test_small_bounds_hold_under_random_switching(small_bounds):
    rng = np.random.default_rng(17)
    peak_x = peak_u = peak_inc = 0.0
    for x, u, inc in random_switching(SMALL, SMALL_Y_MAX, 20000, rng):
        assert np.all(np.abs(x) <= small_bounds.state)
        assert np.all(np.abs(u) <= small_bounds.output)
        assert np.all(np.abs(inc) <= small_bounds.increment)
        peak_x = max(peak_x, float(np.max(np.abs(x) / small_bounds.state)))
        peak_u = max(peak_u, float(np.max(np.abs(u) / small_bounds.output)))
        peak_inc = max(peak_inc, float(np.max(np.abs(inc) / small_bounds.increment)))
    print(f"random switching reaches {peak_x:.3f} (x), {peak_u:.3f} (u), {peak_inc:.3f} (increment) of the bounds")


def test_an_achieved_peak_is_reached_by_its_forward_simulation():
    peaks = achieved_peaks(SMALL, SMALL_Y_MAX, max_pattern=2, max_steps=400)
    for j, pattern in enumerate(peaks.pattern):
        sequence, inputs = worst_input(SMALL, pattern, SMALL_Y_MAX, j, 400)
        x = np.zeros(2)
        for i, y in zip(sequence, inputs, strict=True):
            assert np.all(np.abs(y) <= SMALL_Y_MAX)
            x = SMALL[i].A @ x + SMALL[i].B @ y
        assert x[j] == pytest.approx(peaks.state[j], rel=1e-9)


def test_the_check_refuses_an_ellipsoid_that_is_not_invariant(small_bounds):
    e = small_bounds.ellipsoid
    F_ok = [v.A - np.eye(2) for v in SMALL]
    B_ok = [v.B * SMALL_Y_MAX[None, :] for v in SMALL]
    assert check_ellipsoid(e.shape, e.slack, e.multipliers, F_ok, B_ok) > 0
    # a vertex that expands (ρ = 1.01) admits no invariant ellipsoid: the same numbers must fail
    F_bad = F_ok + [0.01 * np.eye(2)]
    assert check_ellipsoid(e.shape, e.slack, e.multipliers, F_bad, B_ok + [B_ok[0]]) == -np.inf
    # nor does the same ellipsoid with twice the multipliers' budget
    assert check_ellipsoid(e.shape, e.slack, 2 * e.multipliers, F_ok, B_ok) == -np.inf


def test_an_unstable_vertex_is_refused():
    bad = VertexMatrices(np.array([[1.0, 0.1], [0.0, 0.5]]), SMALL[0].B, SMALL[0].C, SMALL[0].D)
    with pytest.raises(NotCertifiedError, match="not strictly stable at vertex 1"):
        signal_bounds([SMALL[0], bad], SMALL_Y_MAX)


def quantise(vertices, fraction_bits: int):
    step = 2.0 ** -fraction_bits
    return tuple(VertexMatrices(*(np.round(getattr(v, k) / step) * step for k in "ABCD")) for v in vertices)


def test_error_bound_covers_a_simulated_fixed_point_controller(small_bounds):
    bits, grid, alpha_error = 6, 2.0 ** -8, 2.0 ** -10
    quantised = quantise(SMALL, bits)
    bound = error_bound(SMALL, quantised, SMALL_Y_MAX, np.full(2, grid / 2), np.full(1, grid / 2),
                        alpha_error, signals=small_bounds)
    ranges = fixed_point_bounds(quantised, SMALL_Y_MAX, small_bounds, bound)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(20):
        x = np.zeros(2)
        x_fixed = np.zeros(2)
        for k in range(1500):
            alpha = rng.dirichlet(np.ones(2)) if k % 50 else np.eye(2)[rng.integers(2)]
            delta = rng.uniform(-1, 1) * alpha_error * np.array([1.0, -1.0])
            alpha_fixed = np.clip(alpha + delta, 0.0, 1.0)
            alpha_fixed /= alpha_fixed.sum()
            assert np.all(np.abs(alpha_fixed - alpha) <= alpha_error + 1e-15)
            y = SMALL_Y_MAX * np.sign(rng.standard_normal(2))
            u = sum(a * (v.C @ x + v.D @ y) for a, v in zip(alpha, SMALL, strict=True))
            u_fixed = np.round(sum(a * (q.C @ x_fixed + q.D @ y)
                                   for a, q in zip(alpha_fixed, quantised, strict=True)) / grid) * grid
            worst = max(worst, float(np.max(np.abs(u_fixed - u))))
            x = sum(a * (v.A @ x + v.B @ y) for a, v in zip(alpha, SMALL, strict=True))
            increment = sum(a * ((q.A - np.eye(2)) @ x_fixed + q.B @ y)
                            for a, q in zip(alpha_fixed, quantised, strict=True))
            assert np.all(np.abs(increment) <= ranges.increment) and np.all(np.abs(u_fixed) <= ranges.output)
            x_fixed = np.round((x_fixed + increment) / grid) * grid
            assert np.all(np.abs(x_fixed) <= ranges.state)
    assert worst <= bound.output[0]
    # the bound is above what its own model (d free in its box) reaches with constant vertices
    assert bound.output[0] >= bound.model_peak_output[0] > 0
    print(f"error bound {bound.output[0]:.4g}, its model reaches {bound.model_peak_output[0]:.4g}, "
          f"simulated {worst:.4g}: ratio {bound.output[0] / worst:.3g}")
    assert worst > 0.0


def test_error_bound_is_zero_without_quantisation_or_rounding(small_bounds):
    bound = error_bound(SMALL, SMALL, SMALL_Y_MAX, np.zeros(2), np.zeros(1), 0.0, signals=small_bounds)
    assert np.all(bound.output == 0.0) and np.all(bound.state == 0.0)
    # and it grows with each error source on its own
    for args in ((np.full(2, 1e-6), np.zeros(1), 0.0), (np.zeros(2), np.full(1, 1e-6), 0.0),
                 (np.zeros(2), np.zeros(1), 1e-6)):
        assert error_bound(SMALL, SMALL, SMALL_Y_MAX, *args, signals=small_bounds).output[0] > 0


# ------------------------------------------------------------------------------------ pendulum
@pytest.fixture(scope="module")
def pendulum_bounds():
    design = cached_design(pendulum_spec_text())
    return design, signal_bounds(design.controller.vertices, PENDULUM_Y_MAX)


def test_pendulum_bounds_hold_and_their_looseness_is_reported(pendulum_bounds):
    design, bounds = pendulum_bounds
    vertices = design.controller.vertices
    switching = achieved_peaks(vertices, PENDULUM_Y_MAX, max_pattern=2)
    assert np.all(bounds.state >= switching.state)
    assert np.all(bounds.output >= switching.output)
    assert np.all(bounds.increment >= switching.increment)
    looseness = bounds.state / switching.state
    print("pendulum bound / achieved (periodic switching ≤ 2): states", looseness.round(2),
          "u", (bounds.output / switching.output).round(2))
    rng = np.random.default_rng(1)
    for x, u, inc in random_switching(vertices, PENDULUM_Y_MAX, 3000, rng):
        assert np.all(np.abs(x) <= bounds.state) and np.all(np.abs(u) <= bounds.output)
        assert np.all(np.abs(inc) <= bounds.increment)


def test_unperturbed_quantisation_keeps_the_design_gamma(pendulum_design):
    result = quantised_certificate(pendulum_design, pendulum_design.controller.vertices)
    assert result.passed
    # the restricted loop is the design's loop up to rounding of the similarity: measured 8e-7
    assert result.gamma == pytest.approx(pendulum_design.gamma.certified, rel=1e-5)
    # its frozen-period check is the design's lower bound, on 9 periods instead of 200
    lower = pendulum_design.gamma.frozen_loop_norm
    assert lower * 0.99 <= result.frozen_gamma <= lower * (1 + 1e-6) and result.frozen_gamma < result.gamma


def test_fine_quantisation_keeps_the_certificate_and_coarse_loses_it(pendulum_design):
    """28 fractional bits keep the certificate, 16 lose it.

    Between them the proof is not monotone in the bits: for the controller of the dense reconstruction
    (lpvgen.solvers.dense_sdp) 20, 22, 26 and 28 bits are certified (γ 1.2109, 1.1777, 1.16878, 1.16875) but
    24 bits are not: the fresh X's γ-free blocks have a margin of 5e-7 and the proof's rounding
    allowance there is 8.7e-7 (the pendulum's singular tracking problem; docs/benchmarks.md). The
    controller of Clarabel's reconstruction failed at 20 bits and held at 22-28.
    """
    vertices = pendulum_design.controller.vertices
    fine = quantised_certificate(pendulum_design, quantise(vertices, 28))
    print(f"28 fractional bits: γ = {fine.gamma:.6g} (design {fine.design_gamma:.6g}, frozen {fine.frozen_gamma:.6g})")
    assert fine.passed and fine.frozen_gamma <= fine.gamma <= pendulum_design.gamma.certified * 1.01
    coarse = quantised_certificate(pendulum_design, quantise(vertices, 16))
    assert not coarse.passed and "fractional bits" in coarse.failure
    # Whether the frozen-period H∞ norm of the 16-bit loop is also above the accepted γ depends on the
    # point of the face of optimal controllers the reconstruction returned (1.158 with OpenBLAS's Haswell
    # kernel, above 1.179 with its SkylakeX kernel): the property is only that the proof gives up, and
    # that the frozen norm it reports is at least the unquantised loop's frozen maximum on its grid.
    print(f"16 fractional bits: frozen-period γ = {coarse.frozen_gamma:.6g}")
    assert coarse.frozen_gamma >= pendulum_design.gamma.frozen_loop_norm * 0.99


def test_the_quantised_loop_certificate_agrees_with_its_spectral_radius(pendulum_design):
    """Where the quantised loop is unstable at some frozen period, the certificate fails (the fewest
    fractional bits, from 12 down, that make it unstable: 12 for an earlier controller)."""
    from lpvgen.certificate.verify import _implemented_loop
    from lpvgen.synthesis.augment import build_augmented_plant
    from lpvgen.synthesis.sampling import zoh

    augmented = build_augmented_plant(pendulum_design.spec)
    plant = augmented.continuous
    for bits in range(12, 3, -1):
        quantised = quantise(pendulum_design.controller.vertices, bits)
        radius = 0.0
        for h in np.linspace(pendulum_design.polytope.h_min, pendulum_design.polytope.h_max, 11):
            alpha = pendulum_design.polytope.coordinates(h)
            K = VertexMatrices(*(sum(a * getattr(q, k) for a, q in zip(alpha, quantised, strict=True))
                                 for k in "ABCD"))
            A_d, B_d = zoh(plant.A, np.hstack([plant.Bw, plant.Bu]), h)
            loop = _implemented_loop(augmented, K, A_d, B_d[:, plant.Bw.shape[1]:])
            radius = max(radius, float(np.max(np.abs(np.linalg.eigvals(loop)))))
        if radius > 1.0:
            break
    assert radius > 1.0, "no word length from 12 bits down made the quantised loop unstable"
    assert not quantised_certificate(pendulum_design, quantised).passed


@pytest.mark.parametrize("bad", ["D", "count"])
def test_quantised_vertices_of_the_wrong_form_are_refused(pendulum_design, bad):
    vertices = list(pendulum_design.controller.vertices)
    if bad == "D":
        v = vertices[0]
        vertices[0] = VertexMatrices(v.A, v.B, v.C, v.D + 1e-3)
    else:
        vertices = vertices[:-1]
    with pytest.raises(ValueError, match="quantised certificate"):
        quantised_certificate(pendulum_design, vertices)


def test_combinations_in_exhaustive_peak_match_a_direct_enumeration():
    """The tree enumeration of exhaustive_peak equals a plain loop over all sequences (horizon 6)."""
    horizon = 6
    direct = np.zeros(2)
    for sequence in itertools.product(range(2), repeat=horizon):
        rows = np.eye(2)
        total = np.zeros(2)
        for i in reversed(sequence):          # the most recent step first
            total += np.abs(rows @ SMALL[i].B) @ SMALL_Y_MAX
            rows = rows @ SMALL[i].A
        direct = np.maximum(direct, total)
    np.testing.assert_allclose(exhaustive_peak(SMALL, SMALL_Y_MAX, horizon), direct, rtol=1e-12)


def test_a_static_gain_has_exactly_the_worst_vertex_output_bound():
    vertices = [VertexMatrices(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[0.5, -2.0]])),
                VertexMatrices(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[1.5, 0.25]]))]
    bounds = signal_bounds(vertices, SMALL_Y_MAX)
    assert bounds.state.shape == (0,)
    # |D y| over the box, worst vertex: max(0.5 + 4, 1.5 + 0.5) = 4.5, rounded outwards by 1e-9
    assert bounds.output[0] == pytest.approx(4.5, rel=2e-9) and bounds.output[0] >= 4.5


@pytest.mark.parametrize("y_max", [np.array([1.0]), np.array([1.0, -1.0]), np.array([1.0, np.nan])])
def test_a_bad_input_range_is_refused(y_max):
    with pytest.raises(ValueError, match="y_max"):
        signal_bounds(SMALL, y_max)


@pytest.mark.parametrize("seed", range(4))
def test_random_small_systems_never_exceed_their_bounds(seed):
    """Random 2-vertex, 2-state systems (contractive in the 2-norm, so a common ellipsoid exists)."""
    rng = np.random.default_rng(100 + seed)
    vertices = []
    for _ in range(2):
        A = rng.standard_normal((2, 2))
        A *= rng.uniform(0.5, 0.95) / np.linalg.norm(A, 2)
        vertices.append(VertexMatrices(A, rng.standard_normal((2, 2)), rng.standard_normal((1, 2)),
                                       rng.standard_normal((1, 2))))
    y_max = rng.uniform(0.1, 3.0, 2)
    bounds = signal_bounds(vertices, y_max)
    assert np.all(bounds.state >= exhaustive_peak(vertices, y_max, horizon=12))
    assert np.all(bounds.state >= bounds.achieved_state) and np.all(bounds.output >= bounds.achieved_output)
    for x, u, inc in random_switching(vertices, y_max, 2000, rng):
        assert np.all(np.abs(x) <= bounds.state) and np.all(np.abs(u) <= bounds.output)
        assert np.all(np.abs(inc) <= bounds.increment)


def test_error_bound_refuses_signal_bounds_of_another_range(small_bounds):
    with pytest.raises(ValueError, match="not invariant"):
        error_bound(SMALL, SMALL, 2 * SMALL_Y_MAX, np.zeros(2), np.zeros(1), 0.0, signals=small_bounds)


def test_the_quantised_proof_restricts_the_loop_to_its_invariant_subspace(pendulum_design):
    """The proof of a quantised controller is of the loop on ``ε = x_F − C̃x = 0``: the columns of its
    ``S_out`` must span a subspace the closed loop maps into itself. With the emitted ``C̃`` quantised to
    12 bits, coordinates built from the balancing T alone (``C̃ = [0 I]T`` assumed) leave it by the
    rounding of C̃ (the proof was then of a compression of the loop); the emitted-C̃ coordinates do not."""
    from lpvgen.certificate.brl import closed_loop
    from lpvgen.certificate.quantised_certificate import (
        _balanced_transform,
        _filter_command,
        commanded_controller,
        restricted_coordinates,
    )
    from lpvgen.synthesis.augment import build_augmented_plant

    design = pendulum_design
    augmented = build_augmented_plant(design.spec)
    quantised = quantise(design.controller.vertices, 12)
    filter_A, filter_B_inverse = _filter_command(augmented)
    K = commanded_controller(quantised[0], filter_A, filter_B_inverse)
    A_loop = closed_loop(augmented.exact_at_period(augmented.polytope.h_min), K)[0]
    T = _balanced_transform(design, augmented)

    def leak(coordinates):
        S_out, S_in = coordinates.S_out, coordinates.S_in
        assert np.allclose(S_in @ S_out, np.eye(S_out.shape[1]), atol=1e-9)
        image = A_loop @ S_out
        return np.linalg.norm(image - S_out @ (S_in @ image)) / np.linalg.norm(image)

    assert leak(restricted_coordinates(design, augmented, T, quantised[0].C)) < 1e-12
    assert leak(restricted_coordinates(design, augmented, T, T[-filter_A.shape[0]:, :])) > 1e-6
