"""The certificate checks what it claims, against independent computations."""

import numpy as np
import pytest
from lti_reference import closed_loop_matrices

from lpvgen.certificate.verify import certify
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.controller import VertexMatrices


def _blend(vertices, alpha):
    return VertexMatrices(*(sum(a * getattr(v, k) for a, v in zip(alpha, vertices, strict=True))
                            for k in "ABCD"))


def test_certificate_hinf_matches_a_frequency_sweep(pendulum_design):
    aug = build_augmented_plant(pendulum_design.spec)
    h = pendulum_design.certificate.hinf_exact_worst_period
    K = _blend(pendulum_design.synthesis_controller.vertices, aug.polytope.coordinates(h))
    A, B, C, D = closed_loop_matrices(aug.exact_at_period(h), K)
    assert np.max(np.abs(np.linalg.eigvals(A))) < 1
    peak = 0.0
    for w in np.concatenate([np.logspace(-7, np.log10(np.pi), 6000)]):
        G = C @ np.linalg.solve(np.exp(1j * w) * np.eye(A.shape[0]) - A, B) + D
        peak = max(peak, np.linalg.norm(G, 2))
    reported = pendulum_design.certificate.hinf_exact_max
    assert peak <= reported * (1 + 1e-6) and peak >= reported * (1 - 1e-3), (peak, reported)
    assert reported <= pendulum_design.gamma.certified


def test_closed_loop_is_stable_on_a_fresh_grid_with_the_exact_plant(pendulum_design):
    aug = build_augmented_plant(pendulum_design.spec)
    rng = np.random.default_rng(3)
    for h in rng.uniform(1e-3, 3e-3, 50):
        K = _blend(pendulum_design.synthesis_controller.vertices, aug.polytope.coordinates(h))
        A = closed_loop_matrices(aug.exact_at_period(h), K)[0]
        assert np.max(np.abs(np.linalg.eigvals(A))) < 1


def test_certificate_rejects_a_perturbed_controller(pendulum_design):
    aug = build_augmented_plant(pendulum_design.spec)
    raw = list(pendulum_design.synthesis_controller.vertices)
    raw[1] = VertexMatrices(raw[1].A, raw[1].B * 1.3, raw[1].C, raw[1].D)
    cert = certify(aug, tuple(raw), pendulum_design.controller.vertices, pendulum_design.lyapunov,
                   pendulum_design.gamma.backoff, num_periods=20)
    assert not cert.passed
    assert any("γ_certified" in f or "holds for no γ" in f for f in cert.failures), cert.failures


def test_certificate_passes_again_from_the_saved_data(pendulum_design):
    aug = build_augmented_plant(pendulum_design.spec)
    cert = certify(aug, pendulum_design.synthesis_controller.vertices, pendulum_design.controller.vertices,
                   pendulum_design.lyapunov, pendulum_design.gamma.backoff, num_periods=30)
    assert cert.passed, cert.failures
    assert abs(cert.gamma_certified - pendulum_design.gamma.certified) <= 1e-8 * cert.gamma_certified
    assert max(cert.vertex_lmi_margins) < 0


# ------------------------------------------------------------------ exact-plant certificate
def _exact_lmi_at(design, augmented, h, X=None):
    """The scaled exact-plant BRL at h built the direct way: exact ZOH, P', K(α(h)), closed loop."""
    from lpvgen.certificate.brl import CongruentBrl

    brl = CongruentBrl.from_lyapunov(design.lyapunov, design.synthesis_controller.nx)
    if X is not None:
        brl = brl.with_lyapunov(X)
    K = design.synthesis_controller.matrices_at(h)
    return brl.lmi(*closed_loop_matrices(augmented.exact_at_period(h), K))


def test_exact_certificate_holds_at_random_periods_between_its_cells(pendulum_design):
    """The claim is for the continuum: the exact-plant BRL at γ_certified, with the saved Lyapunov
    matrix, must be negative definite at periods the proof never evaluated."""
    from lpvgen.synthesis.lyapunov import scaled_max_eigenvalue

    aug = build_augmented_plant(pendulum_design.spec)
    gamma = pendulum_design.gamma.certified
    rng = np.random.default_rng(11)
    worst = -np.inf
    for h in np.concatenate([rng.uniform(1e-3, 3e-3, 60), [1e-3, 3e-3]]):
        lmi = _exact_lmi_at(pendulum_design, aug, h, pendulum_design.lyapunov.exact)
        assert scaled_max_eigenvalue(lmi(gamma)) < 0, h
        worst = max(worst, scaled_max_eigenvalue(lmi(gamma * (1 - 2e-3))))
    # and it is tight: 0.2 % less fails somewhere (the proof is not loose by more than that)
    assert worst > 0


def test_exact_gamma_is_between_the_frozen_lower_bound_and_the_taylor_vertex_gamma(pendulum_design):
    g = pendulum_design.gamma
    assert g.frozen_loop_norm <= g.certified
    assert g.certified <= g.taylor_vertices * 1.001  # measured: +0.003 % on the pendulum
    assert g.frozen_loop_gap == pytest.approx(g.certified / g.frozen_loop_norm - 1, rel=1e-12)


@pytest.mark.parametrize("kind, order", [("reduced", 1), ("reduced", 3), ("full", 2), ("full", 3)])
def test_alpha_polynomials_reproduce_the_polytope_coordinates(kind, order):
    from lpvgen.certificate.exact_certificate import alpha_polynomials
    from lpvgen.synthesis.polytope import Polytope

    h0 = 1e-3 if kind == "reduced" else 1.7e-3
    polytope = Polytope.build(kind, order, 1e-3, 3e-3, h0)
    coeffs = alpha_polynomials(polytope)
    for h in np.random.default_rng(order).uniform(1e-3, 3e-3, 20):
        t = (h - 1e-3) / 2e-3
        assert np.allclose(coeffs @ t ** np.arange(coeffs.shape[1]), polytope.coordinates(h), atol=1e-12)


def test_one_to_twenty_ms_with_n_1_is_refused_with_the_exact_plant_gamma():
    """The Taylor-vertex LMI holds (γ ≈ 1.74) but the exact sampled loop needs far more: not certified.

    The Taylor-vertex γ is the reconstruction's: its vertex-1 SDP ends ``optimal_inaccurate`` and lands
    between 1.7416 and 1.7475 depending on rounding (cvxpy or direct conic data),
    so it is checked against the reconstruction's own γ_i and the back-off level, not to 4 digits.
    """
    from conftest import candidate_design, pendulum_range_text

    c = candidate_design(pendulum_range_text(0.02, 1))
    cert = certify(c.augmented, c.synthesis_controller.vertices, c.implemented, c.lyapunov,
                   max(c.vertex_gammas), num_periods=20)
    backoff_level = c.gamma_opt * (1 + c.spec.synthesis.backoff)
    # the certificate's own Taylor-vertex γ: at most the reconstruction's (an SDP with margin), and
    # within 0.5 % of the back-off level (1.7411)
    assert backoff_level * (1 - 1e-3) <= cert.gamma_taylor_vertices <= max(c.vertex_gammas) * (1 + 1e-9)
    assert max(c.vertex_gammas) <= 1.005 * backoff_level
    failure = cert.exact_failure
    assert not cert.passed and failure.message == cert.failures[0]
    # the measured cause: the exact plant needs more than the Taylor vertices at the grid periods, and
    # the Taylor remainder of [A_d, B_d] over [1, 20] ms at N = 1 is far above rounding level
    assert failure.cause == "taylor_remainder" and failure.order_too_low
    assert failure.grid_gamma > 1.10 * cert.gamma_taylor_vertices
    assert failure.remainder > 1e-3
    assert failure.message.startswith("Taylor order N = 1 is too low for [1, 20] ms (Taylor remainder ")
    assert "the exact sampled plant is certified only for γ = " in failure.message
    assert "raise sampling.taylor_order" in failure.message
    # above the accepted +10 % of the Taylor-vertex γ. How far depends on the controller, which is
    # the reconstruction SDP's point of a face of optimal Θ: 6.07 for the controller the cvxpy-built
    # SDPs gave (the audit's best common P), 3.79 with Clarabel on lpvgen's conic data, 2.027 with the
    # dense normal-equations method (lpvgen.solvers.dense_sdp, docs/benchmarks.md).
    assert cert.gamma_certified > 1.10 * cert.gamma_taylor_vertices


def test_taylor_order_auto_raises_n_until_the_exact_certificate_agrees():
    from conftest import pendulum_range_text

    from lpvgen.pipeline.design import AUTO_TOLERANCE, Design, design
    from lpvgen.spec.document import parse_spec

    text = pendulum_range_text(0.02, "auto")
    result = design(parse_spec(text))
    assert result.polytope.order == 2  # N = 1 is refused (previous test)
    g = result.gamma
    assert g.certified <= g.taylor_vertices * (1 + AUTO_TOLERANCE)
    again = Design.loads(result.dumps())
    assert again.spec.sampling.taylor_order == 2 and again.spec.sampling.auto_order
    assert again == result


def test_zoh_periods_matches_scipy_cont2discrete_at_each_period():
    from scipy.signal import cont2discrete

    from lpvgen.synthesis.sampling import zoh_periods

    rng = np.random.default_rng(5)
    A, B = rng.standard_normal((4, 4)), rng.standard_normal((4, 2))
    periods = np.array([0.0, 1e-3, 0.37, 2.0])
    A_d, B_d = zoh_periods(A, B, periods)
    for k, h in enumerate(periods[1:], start=1):
        Ar, Br, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 2))), h, method="zoh")
        np.testing.assert_allclose(A_d[k], Ar, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(B_d[k], Br, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(A_d[0], np.eye(4))
    np.testing.assert_array_equal(B_d[0], np.zeros((4, 2)))


def test_batched_grid_radii_equal_the_radii_computed_one_period_at_a_time(pendulum_design):
    from lpvgen.certificate.verify import certificate_periods, grid_spectral_radii

    aug = build_augmented_plant(pendulum_design.spec)
    raw = pendulum_design.synthesis_controller.vertices
    weighted, implemented = grid_spectral_radii(aug, raw, pendulum_design.controller.vertices, 50)
    expected = 0.0
    for h in certificate_periods(aug, 50):
        A = closed_loop_matrices(aug.exact_at_period(h), _blend(raw, aug.polytope.coordinates(h)))[0]
        expected = max(expected, float(np.max(np.abs(np.linalg.eigvals(A)))))
    assert weighted == pytest.approx(expected, rel=1e-12)
    assert 0.0 < implemented < 1.0
    # the 200-period grid of the certificate saw the same implemented loops one at a time
    assert grid_spectral_radii(aug, raw, pendulum_design.controller.vertices, 200)[1] == pytest.approx(
        pendulum_design.certificate.implemented_spectral_radius, rel=1e-12)


def test_frozen_norms_equal_linf_norm_discrete_one_period_at_a_time(pendulum_design):
    """The grid maximum skips ab13dd where a level test shows the norm below the running maximum:
    the reported maxima, their periods and the worst channel are those of the old loop that called
    linf_norm_discrete at every period (the loops built here independently, by lti_reference)."""
    from lpvgen.certificate.verify import TAYLOR_CHECK_STRIDE, certificate_periods
    from lpvgen.linear.norms import linf_norm_discrete

    aug = build_augmented_plant(pendulum_design.spec)
    raw = pendulum_design.synthesis_controller.vertices
    cert = certify(aug, raw, pendulum_design.controller.vertices, pendulum_design.lyapunov,
                   pendulum_design.gamma.backoff, num_periods=30)
    periods = certificate_periods(aug, 30)
    exact = [closed_loop_matrices(aug.exact_at_period(h), _blend(raw, aug.polytope.coordinates(h))) for h in periods]
    norms = [linf_norm_discrete(*loop, h) for loop, h in zip(exact, periods, strict=True)]
    assert cert.hinf_exact_max == pytest.approx(max(norms), rel=1e-9)
    assert cert.hinf_exact_worst_period == periods[int(np.argmax(norms))]
    spots = [k for k in range(30) if k % TAYLOR_CHECK_STRIDE == 0 or k == 29]
    taylor = [closed_loop_matrices(aug.taylor_at_period(periods[k]), _blend(raw, aug.polytope.coordinates(periods[k])))
              for k in spots]
    assert cert.hinf_taylor_max == pytest.approx(max(linf_norm_discrete(*t, periods[k])
                                                     for t, k in zip(taylor, spots, strict=True)), rel=1e-9)
    assert cert.gamma_certified > 1  # so the worst channel is computed
    channel = [[linf_norm_discrete(A, B, C[i:i + 1], D[i:i + 1], periods[k])
                for k, (A, B, C, D) in ((k, exact[k]) for k in spots)] for i in range(exact[0][2].shape[0])]
    worst = int(np.argmax([max(c) for c in channel]))
    assert cert.worst_channel[0] == worst
    assert cert.worst_channel[1] == pytest.approx(max(channel[worst]), rel=1e-9)
    assert cert.worst_channel[2] == periods[spots[int(np.argmax(channel[worst]))]]
