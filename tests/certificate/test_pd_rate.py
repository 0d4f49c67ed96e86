"""The parameter-dependent certificate under a rate bound, against independent computations.

One small grid design (the servo, 3 grid periods over [50, 200] ms) with ``max_rate = 0.05`` s per
sample and ``lyapunov = "parameter_dependent"``: P(h) is proved only for the pairs (h_k, h_(k+1)) with
``|h_(k+1) − h_k| <= ν``. Checked here with the textbook discrete BRL at random admissible pairs (no
PairBrl, no δ-form), with the rate-bounded sequences of tests/switching_falsifier.py, and by
``lpvgen verify``'s re-proof.
"""

import json
from dataclasses import replace

import numpy as np
import pytest
import switching_falsifier as sf
from conftest import cached_design, rehashed, servo_spec_text, servo_weights

from lpvgen.certificate.brl import CongruentBrl, closed_loop
from lpvgen.certificate.pd_lyapunov import rate_band
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.polytope import grid_coordinates

RATE = 0.05
TEXT = servo_spec_text(f'h_min = 0.05\nh_max = 0.2\npolytope = "grid"\ngrid_periods = 3\nmax_rate = {RATE}',
                       servo_weights() + '[synthesis]\nlyapunov = "parameter_dependent"\ncertificate_periods = 20\n')


def test_the_band_of_each_matrix_holds_every_current_period_that_can_reach_it():
    """For random admissible pairs, every 𝒫_j that 𝒫(h_(k+1)) blends (α_j(h_(k+1)) > 0) has h_k in its
    band: the condition at the grid periods j of the bands covers the pair."""
    rng = np.random.default_rng(3)
    periods = np.linspace(0.05, 0.2, 5)
    for _ in range(2000):
        now = rng.uniform(0.05, 0.2)
        ahead = float(np.clip(now + rng.uniform(-RATE, RATE), 0.05, 0.2))
        alpha = grid_coordinates(ahead, 0.05, 0.2, len(periods))
        for j in np.flatnonzero(alpha > 0):
            low, high = rate_band(periods, int(j), RATE)
            assert low <= now <= high, (now, ahead, j)
    assert rate_band(periods, 0, RATE) == (0.05, pytest.approx(0.0875 + RATE))
    assert rate_band(periods, 2, None) == (0.05, 0.2)


@pytest.fixture(scope="module")
def rate_case():
    design = cached_design(TEXT)
    spec = parse_spec(TEXT)
    augmented = build_augmented_plant(replace(spec, sampling=replace(spec.sampling,
                                                                      grid_periods=design.polytope.num_vertices)))
    return design, augmented


def test_the_discrete_brl_holds_at_random_admissible_pairs(rate_case):
    """P at h_k, Q at h_(k+1) within ν, both blended from the stored matrices taken back to the loop's
    coordinates: the plain BRL holds at the proved γ, and fails at some admissible pair 5 % below it."""
    design, augmented = rate_case
    gamma, matrices = design.gamma.parameter_dependent, design.lyapunov.parameter_dependent
    assert gamma is not None and gamma < design.gamma.certified
    assert design.spec.sampling.switching.kind == "rate_bounded"
    raw = design.synthesis_controller.vertices
    brl = CongruentBrl.from_lyapunov(design.lyapunov, raw[0].A.shape[0])
    polytope = augmented.polytope
    Pi1_inv = np.linalg.inv(brl.Pi1)
    discrete = [brl.S_in.T @ Pi1_inv.T @ X @ Pi1_inv @ brl.S_in / brl.h_scale for X in matrices]

    def lyapunov_at(period):
        alpha = grid_coordinates(period, polytope.h_min, polytope.h_max, polytope.num_vertices)
        return sum(a * P for a, P in zip(alpha, discrete, strict=True))

    rng = np.random.default_rng(0)
    now = rng.uniform(polytope.h_min, polytope.h_max, 40)
    ahead = np.clip(now + rng.uniform(-RATE, RATE, 40), polytope.h_min, polytope.h_max)
    pairs = list(zip(now, ahead, strict=True)) + [(0.05, 0.1), (0.2, 0.15), (0.125, 0.175), (0.1, 0.05)]
    worst_at, worst_below = -np.inf, -np.inf
    for h_now, h_ahead in pairs:
        assert abs(h_ahead - h_now) <= RATE + 1e-15
        loop = closed_loop(augmented.exact_at_period(h_now), design.synthesis_controller.matrices_at(h_now))
        P, Q = lyapunov_at(h_now), lyapunov_at(h_ahead)
        worst_at = max(worst_at, sf.textbook_brl(loop, P, Q, gamma * (1 + 1e-6)))
        worst_below = max(worst_below, sf.textbook_brl(loop, P, Q, 0.95 * gamma))
    assert worst_at < 0.0
    assert worst_below > 0.0
    # the matrices kept use the bound: a step of 150 ms, outside the class, breaks the BRL at γ
    outside = closed_loop(augmented.exact_at_period(0.05), design.synthesis_controller.matrices_at(0.05))
    assert sf.textbook_brl(outside, lyapunov_at(0.05), lyapunov_at(0.2), gamma * (1 + 1e-6)) > 0.0


def test_no_rate_bounded_switching_beats_the_rate_bounded_gamma(rate_case):
    design, augmented = rate_case
    witness = sf.class_search(design, augmented, max_rate=RATE)
    assert witness.spectral_radius < 1.0
    assert 0.0 < witness.gain <= design.gamma.parameter_dependent, witness


def test_verify_re_proves_the_rate_bounded_gamma_and_refuses_an_edited_one(rate_case, tmp_path):
    from lpvgen.artifact.design_record import Design
    from lpvgen.cli.commands import _verify_parameter_dependent
    from lpvgen.runtime.errors import NotCertifiedError

    design, _ = rate_case
    path = design.save(tmp_path / "design.json")
    loaded = Design.load(path)
    assert json.loads(path.read_text())["switching"] == {"kind": "rate_bounded", "max_rate": RATE, "dwell": None}
    claimed = loaded.gamma.parameter_dependent
    assert _verify_parameter_dependent(loaded, build_augmented_plant(loaded.spec), str(path)) == \
        pytest.approx(claimed, rel=2e-4)
    data = json.loads(path.read_text())
    data["gamma"]["parameter_dependent"] = 0.99 * claimed
    edited = Design.loads(json.dumps(rehashed(data)))
    with pytest.raises(NotCertifiedError, match="gamma.parameter_dependent: the file claims"):
        _verify_parameter_dependent(edited, build_augmented_plant(edited.spec), "edited.json")
