"""The parameter-dependent Lyapunov certificate of a grid design, against independent computations.

One small grid design (the servo, 3 grid periods, module-scoped); its controllers are proved with
P(h) the hat blend of one matrix per grid period, for every pair (h_k, h_(k+1)) of the range.
"""

import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import switching_falsifier as sf
from conftest import cached_design, servo_spec_text, servo_weights

from lpvgen.certificate.brl import CongruentBrl, closed_loop
from lpvgen.certificate.lti_optimum import lti_optimum
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.polytope import grid_coordinates

TEXT = servo_spec_text('h_min = 0.05\nh_max = 0.2\npolytope = "grid"\ngrid_periods = 3',
                       servo_weights() + '[synthesis]\nlyapunov = "parameter_dependent"\ncertificate_periods = 20\n')


@pytest.fixture(scope="module")
def pd_case():
    """The design with ``synthesis.lyapunov = "parameter_dependent"``: its controllers, the proved 𝒫_i."""
    design = cached_design(TEXT)
    spec = parse_spec(TEXT)
    periods = design.polytope.num_vertices
    augmented = build_augmented_plant(replace(spec, sampling=replace(spec.sampling, grid_periods=periods)))
    raw = design.synthesis_controller.vertices
    brl = CongruentBrl.from_lyapunov(design.lyapunov, raw[0].A.shape[0])
    result = SimpleNamespace(gamma=design.gamma.parameter_dependent, matrices=design.lyapunov.parameter_dependent)
    return design, augmented, raw, brl, result


def test_the_pd_gamma_lies_between_the_lti_optimum_and_the_common_gamma(pd_case):
    """P(h) contains the common matrix (all 𝒫_i equal), and a constant period is an admissible sequence:
    the best LTI controller at any one period bounds every scheduled controller from below."""
    design, augmented, _, _, result = pd_case
    assert result.gamma is not None and np.isfinite(result.gamma)
    assert result.gamma < design.gamma.certified
    optimum = lti_optimum(augmented, "CLARABEL", design.spec.synthesis.lyapunov_bound)
    assert optimum.lower is not None
    assert result.gamma >= optimum.lower


def test_the_discrete_brl_holds_at_random_pairs_of_periods(pd_case):
    """The proved matrices, taken back to the loop's own coordinates, satisfy the plain discrete BRL
    ``AᵀQA − P …`` (P at h_k, Q at h_(k+1), both blended) at random pairs: independent of PairBrl's
    δ-form algebra. At a γ 5 % below the proved one some pair must fail (the bound is not loose)."""
    design, augmented, raw, brl, result = pd_case
    polytope = augmented.polytope
    h = brl.h_scale
    Pi1_inv = np.linalg.inv(brl.Pi1)
    # 𝒫 = Π₁ᵀP̂Π₁ and the discrete Lyapunov matrix of ξ = S_in x is P̂/h
    discrete = [brl.S_in.T @ Pi1_inv.T @ X @ Pi1_inv @ brl.S_in / h for X in result.matrices]

    def lyapunov_at(period):
        alpha = grid_coordinates(period, polytope.h_min, polytope.h_max, polytope.num_vertices)
        return sum(a * P for a, P in zip(alpha, discrete, strict=True))

    rng = np.random.default_rng(0)
    pairs = np.concatenate([rng.uniform(polytope.h_min, polytope.h_max, (30, 2)),
                            [[polytope.h_min, polytope.h_max], [polytope.h_max, polytope.h_min]]])
    worst_at, worst_below = -np.inf, -np.inf
    for now, ahead in pairs:
        loop = closed_loop(augmented.exact_at_period(now), design.synthesis_controller.matrices_at(now))
        P, Q = lyapunov_at(now), lyapunov_at(ahead)
        worst_at = max(worst_at, sf.textbook_brl(loop, P, Q, result.gamma * (1 + 1e-6)))
        worst_below = max(worst_below, sf.textbook_brl(loop, P, Q, 0.95 * result.gamma))
    assert worst_at < 0.0
    assert worst_below > 0.0


def test_no_periodic_switching_beats_the_pd_gamma(pd_case):
    """The worst periodic switching among the grid's periods and the midpoints (lifting, no lpvgen
    certificate code) attains a gain below the parameter-dependent γ."""
    design, augmented, _, _, result = pd_case
    witness = sf.periodic_search(design, augmented, grid_size=5)
    assert 0.0 < witness.gain <= result.gamma


def test_design_json_keeps_the_matrices_and_verify_re_proves_them(pd_case, tmp_path):
    """The matrices survive design.json; the CLI's re-proof gives the stored γ, and refuses an edited one."""
    from conftest import rehashed

    from lpvgen.artifact.design_record import Design
    from lpvgen.cli.commands import _verify_parameter_dependent
    from lpvgen.runtime.errors import NotCertifiedError

    design, augmented, _, _, result = pd_case
    path = design.save(tmp_path / "design.json")
    loaded = Design.load(path)
    assert loaded.gamma.parameter_dependent == result.gamma
    assert _verify_parameter_dependent(loaded, build_augmented_plant(loaded.spec), str(path)) == \
        pytest.approx(result.gamma, rel=2e-4)
    data = json.loads(path.read_text())
    data["gamma"]["parameter_dependent"] = 0.99 * result.gamma
    edited = Design.loads(json.dumps(rehashed(data)))
    with pytest.raises(NotCertifiedError, match="gamma.parameter_dependent: the file claims"):
        _verify_parameter_dependent(edited, build_augmented_plant(edited.spec), "edited.json")
