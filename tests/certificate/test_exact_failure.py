"""The cause of a failed exact-plant certificate follows from what was measured."""

import functools

import numpy as np
import pytest
from conftest import candidate_design, pendulum_range_text, pendulum_spec_text

from lpvgen.certificate import exact_certificate
from lpvgen.certificate.exact_certificate import ExactCertificate, ExactProof
from lpvgen.certificate.exact_failure import NEGLIGIBLE_REMAINDER, classify_exact_failure, taylor_remainder
from lpvgen.certificate.verify import certify
from lpvgen.pipeline.design import design
from lpvgen.runtime.errors import NotCertifiedError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.sampling import zoh


def _proof(gamma: float, grid: float) -> ExactProof:
    return ExactProof(gamma=gamma, gamma_grid=grid, stable=np.isfinite(gamma), worst_period=2e-3,
                      num_cells=0, num_evaluations=123, refinements=4, seconds=0.1)


def _exact(gamma: float, grid: float) -> ExactCertificate:
    return ExactCertificate(gamma, _proof(gamma, grid), None, None, 0.1)


@pytest.fixture(scope="module")
def augmented():
    return build_augmented_plant(parse_spec(pendulum_spec_text()))


def test_taylor_remainder_is_the_relative_gap_of_the_exact_and_taylor_discretisations(augmented):
    """Against the plain difference of the two discretisations at the far end of the range (N = 2)."""
    plant = augmented.continuous
    B = np.hstack([plant.Bw, plant.Bu])
    h = augmented.polytope.h_max
    A_e, B_e = zoh(plant.A, B, h)
    A_t, B_t = augmented.taylor.at_period(h)
    exact = np.hstack([A_e, B_e])
    direct = np.linalg.norm(exact - np.hstack([A_t, B_t]), 2) / np.linalg.norm(exact, 2)
    measured = taylor_remainder(augmented)
    # the grid includes h_max, and the remainder grows with δ = h − h_min: the end is the maximum
    assert measured == pytest.approx(direct, rel=1e-6)
    assert measured > 1e2 * NEGLIGIBLE_REMAINDER  # N = 2 over [1, 3] ms: not rounding level (9.3e-7)


def test_an_exact_gamma_within_the_tolerance_is_no_failure(augmented):
    assert classify_exact_failure(augmented, _exact(1.05, 1.04), 1.0, 0.10, remainder=1e-3) is None


def test_a_grid_that_needs_more_with_a_real_remainder_names_the_taylor_order(augmented):
    failure = classify_exact_failure(augmented, _exact(1.5, 1.4), 1.0, 0.10, remainder=1e-3)
    assert failure.cause == "taylor_remainder" and failure.order_too_low
    assert failure.message.startswith("Taylor order N = 2 is too low for [1, 3] ms (Taylor remainder "
                                      "‖Φ − Φ_N‖/‖Φ‖ = 0.001): the exact sampled plant is certified only "
                                      "for γ = 1.5")


def test_a_grid_that_needs_more_with_a_rounding_level_remainder_names_the_lyapunov_margin(augmented):
    failure = classify_exact_failure(augmented, _exact(1.5, 1.4), 1.0, 0.10, remainder=1e-12)
    assert failure.cause == "lyapunov_margin" and not failure.order_too_low
    assert "Taylor order N" not in failure.message and "N = 2 is not the cause" in failure.message
    assert "needs γ = 1.4 at h = 2 ms" in failure.message and "synthesis.backoff" in failure.message


def test_a_grid_within_the_tolerance_and_an_open_proof_names_the_conditioning(augmented):
    failure = classify_exact_failure(augmented, _exact(float("inf"), 1.02), 1.0, 0.10, remainder=1e-3)
    assert failure.cause == "proof_not_closed" and not failure.order_too_low
    assert "Taylor order N" not in failure.message
    assert "needs γ = 1.02 at its grid periods" in failure.message
    assert "reached no γ within its cell budget (123 cell evaluations)" in failure.message and "(conditioning)" in failure.message


def test_one_to_fifty_ms_with_n_1_stays_a_taylor_order_failure():
    """The pendulum over [1, 50] ms with N = 1: the remainder is measured at 0.12 (far from rounding)."""
    c = candidate_design(pendulum_range_text(0.05, 1))
    cert = certify(c.augmented, c.synthesis_controller.vertices, c.implemented, c.lyapunov,
                   max(c.vertex_gammas), num_periods=20)
    failure = cert.exact_failure
    assert failure.cause == "taylor_remainder" and not np.isfinite(failure.grid_gamma)
    # (A δ)²/2 with δ = 49 ms is of order 0.1 for the pendulum's fastest dynamics: a real remainder
    assert 1e-2 < failure.remainder < 1.0


def starved_proofs(monkeypatch) -> list:
    """Give the continuum proof one cell, a budget of one evaluation and no γ raise; returns its proofs.

    (With 16 first cells the unit-free pendulum is proved without a refinement, so the budget alone
    would not starve it.)
    """
    proofs = []
    starved = functools.partial(exact_certificate.prove_exact, initial_cells=1, max_evaluations=1)

    def recording(*args, **kwargs):
        proofs.append(starved(*args, **kwargs))
        return proofs[-1]

    monkeypatch.setattr(exact_certificate, "prove_exact", recording)
    monkeypatch.setattr(exact_certificate, "MAX_GAMMA_RAISES", 0)
    return proofs


def test_a_proof_that_does_not_close_is_not_called_a_taylor_order_failure(monkeypatch):
    """The pendulum's own spec (certified at N = 2), with the continuum proof given no cell budget.

    The exact loop meets the Taylor-vertex γ at the grid periods (the certified design shows it), so
    the failure is the proof's: the error must say so, after every Lyapunov bound and solver was tried.
    """
    proofs = starved_proofs(monkeypatch)
    spec = parse_spec(pendulum_spec_text().replace('solver = "CLARABEL"',
                                                   'solver = "CLARABEL"\nfallback_solvers = []'))
    with pytest.raises(NotCertifiedError) as raised:
        design(spec)
    message = str(raised.value)
    assert "Taylor order N = " not in message, message
    assert message.startswith("exact-plant certificate: the exact sampled loop needs γ = "), message
    assert "(conditioning), not the Taylor order" in message and "synthesis.lyapunov_bound tried: " in message
    # no proof closed, and the synthesis's matrix meets γ at the grid periods (a fresh one may not)
    assert proofs and all(not np.isfinite(p.gamma) for p in proofs)
    assert np.isfinite(min(p.gamma_grid for p in proofs))
    assert getattr(raised.value, "exact_plant", False)


def test_a_time_limit_that_ends_the_other_attempts_is_named(monkeypatch):
    """The same starved proof, with synthesis.time_limit running out once the first certificate ran."""
    from lpvgen.runtime.deadline import Deadline

    proofs = starved_proofs(monkeypatch)
    monkeypatch.setattr(Deadline, "expired", lambda self: bool(proofs))
    spec = parse_spec(pendulum_spec_text().replace('solver = "CLARABEL"',
                                                   'solver = "CLARABEL"\ntime_limit = 600.0'))
    with pytest.raises(NotCertifiedError) as raised:
        design(spec)
    message = str(raised.value)
    assert message.startswith("exact-plant certificate: ") and "(conditioning)" in message, message
    assert message.endswith("or raise synthesis.time_limit (its 600 s ran out before the other Lyapunov "
                            "bounds and solvers were tried)"), message
    assert "synthesis.lyapunov_bound tried: 1e+05)" in message  # one attempt only


def test_a_fresh_sdp_that_returned_no_matrix_is_named_with_another_solver_as_a_fix(augmented):
    exact = ExactCertificate(float("inf"), _proof(float("inf"), float("inf")), None, None, 0.1,
                             fresh_method="congruence")
    failure = classify_exact_failure(augmented, exact, 1.0, 0.10, remainder=1e-3)
    assert failure.cause == "taylor_remainder"
    assert "(the fresh Lyapunov SDP on the exact loop, congruence, returned no matrix)" in failure.message
    assert failure.message.endswith('raise sampling.taylor_order (or set it to "auto") or synthesis.backoff '
                                    "or try another synthesis.solver")


def test_a_grid_design_that_needs_more_between_its_periods_names_the_grid():
    """polytope = "grid": the vertex LMI holds at the grid periods themselves (exact plants), so a loop that
    needs more between them is the grid's coarseness, whatever the Taylor remainder of the unused model."""
    grid = build_augmented_plant(parse_spec(pendulum_spec_text(polytope="grid")))
    failure = classify_exact_failure(grid, _exact(1.5, 1.4), 1.0, 0.10, remainder=1e-12)
    assert failure.cause == "grid_too_coarse" and failure.order_too_low
    assert failure.message == ("a grid of 5 periods is too coarse for [1, 3] ms: between its periods the exact "
                               "sampled loop needs γ = 1.4 at h = 2 ms with K(h) interpolated (grid periods: "
                               "γ = 1; accepted: +10 %); raise sampling.grid_periods or synthesis.backoff")
    unstable = classify_exact_failure(grid, _exact(float("inf"), float("inf")), 1.0, 0.10)
    assert unstable.cause == "grid_too_coarse" and "loop is not stable at h = 2 ms" in unstable.message
    assert classify_exact_failure(grid, _exact(1.05, 1.04), 1.0, 0.10) is None
