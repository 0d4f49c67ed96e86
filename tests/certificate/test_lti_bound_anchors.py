"""The LTI anchors (lpvgen.certificate.lti_bound) and the runner's false-certificate verdict.

Per frozen period the LTI optimum γ*(h) is bracketed by numbers of different kinds: sb10dd's and the
one-period synthesis LMI's achieved γ (upper bounds), the LMI's dual (an estimate from below) and the
frequency-wise Parrott bound (a proved lower bound). Each is checked against an independent
computation: ab13dd of a plant whose optimum is known in closed form, sb10dd, a simulated loop.
The verdict of benchmarks/plant_library.py must flag every kind of contradiction, however loose the
sb10dd anchor.
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from lti_reference import closed_loop_matrices

from lpvgen.certificate.lti_bound import (
    _parrott_at,
    frequency_grid,
    frequency_lower_bound,
    frequency_response,
    gamma_bracket,
    lmi_anchors,
    parrott_values,
    single_period_delta,
    swept_hinf_norm,
)
from lpvgen.linear.norms import linf_norm_discrete
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import GeneralizedPlant, build_augmented_plant
from lpvgen.synthesis.controller import VertexMatrices

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
_spec = importlib.util.spec_from_file_location("plant_library_runner", ROOT / "benchmarks" / "plant_library.py")
runner = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(runner)
PLANTS = {p.name: p for p in runner.load_library().library()}


def _random_plant(rng, n=4, mw=2, mu=1, pz=2, py=1, dyu=False) -> GeneralizedPlant:
    A = rng.normal(size=(n, n))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    return GeneralizedPlant(A, rng.normal(size=(n, mw)), rng.normal(size=(n, mu)), rng.normal(size=(pz, n)),
                            rng.normal(size=(pz, mw)), rng.normal(size=(pz, mu)), rng.normal(size=(py, n)),
                            rng.normal(size=(py, mw)), rng.normal(size=(py, mu)) if dyu else np.zeros((py, mu)))


def test_anchors_of_each_kind_bracket_sb10dd_on_an_unstable_plant():
    """unst02 at h_min and h_max: Parrott <= dual <= both achieved γ's, and the LMI's achieved γ within
    1e-5 of sb10dd's (two different methods reaching the same optimum)."""
    augmented = build_augmented_plant(parse_spec(PLANTS["unst02"].spec))
    sb10dd = gamma_bracket(augmented).anchors
    anchors = lmi_anchors(augmented)
    assert [(a.h, a.model) for a in anchors] == [(a.h, a.model) for a in sb10dd]
    for lmi, sb in zip(anchors, sb10dd, strict=True):
        assert 0 < lmi.lower < lmi.dual
        assert lmi.dual <= min(sb.gamma, lmi.upper) * (1 + 1e-5)
        assert lmi.upper == pytest.approx(sb.gamma, rel=1e-5)
        assert lmi.dual_deficit < 1e-9


def test_the_parrott_bound_is_the_optimum_when_the_controller_cannot_act():
    """With B_u = 0 and D_zu = 0 no controller changes z: γ* is the open-loop H∞ norm (ab13dd), and
    the frequency-wise bound must reach it (a looser bound than 1e-6 fails)."""
    rng = np.random.default_rng(3)
    P = _random_plant(rng)
    P = GeneralizedPlant(P.A, P.Bw, 0 * P.Bu, P.Cz, P.Dzw, 0 * P.Dzu, P.Cy, P.Dyw, P.Dyu)
    truth = linf_norm_discrete(P.A, P.Bw, P.Cz, P.Dzw, 0.01)
    assert frequency_lower_bound(P) == pytest.approx(truth, rel=1e-6)
    assert frequency_lower_bound(P) <= truth * (1 + 1e-9)       # ab13dd's own tolerance is 1e-10


@pytest.mark.parametrize("acts", [True, False])
def test_the_batched_parrott_values_are_the_one_frequency_ones(acts):
    """parrott_values (what the bound uses) against _parrott_at frequency by frequency, with P12 of full
    rank and of rank 0 (B_u = D_zu = 0), and resolvent conditions that make some sides fail the
    accuracy test."""
    rng = np.random.default_rng(11)
    P = _random_plant(rng, n=5, mw=3, mu=2, pz=3, py=2)
    if not acts:
        P = GeneralizedPlant(P.A, P.Bw, 0 * P.Bu, P.Cz, P.Dzw, 0 * P.Dzu, P.Cy, P.Dyw, P.Dyu)
    thetas = frequency_grid(P.A, 300)
    G = frequency_response(P.A, np.hstack([P.Bw, P.Bu]), np.vstack([P.Cz, P.Cy]),
                           np.block([[P.Dzw, P.Dzu], [P.Dyw, P.Dyu]]), thetas)
    conditions = 10.0 ** rng.uniform(0, 12, len(thetas))
    mw, pz = 3, 3
    one = [_parrott_at(g[:pz, :mw], g[:pz, mw:], g[pz:, :mw], c) for g, c in zip(G, conditions, strict=True)]
    batched = parrott_values(G[:, :pz, :mw], G[:, :pz, mw:], G[:, pz:, :mw], conditions)
    assert 0 < np.count_nonzero(batched) < len(thetas)   # both outcomes of the accuracy test occur
    np.testing.assert_allclose(batched, one, rtol=1e-13, atol=0)


def test_the_parrott_bound_lies_below_a_controller_that_sb10dd_designed():
    """A proved lower bound must lie below the norm of every closed loop, here sb10dd's at 1.2 γ*."""
    import slycot

    rng = np.random.default_rng(5)
    P = _random_plant(rng)
    gamma = gamma_bracket.__globals__["lti_optimal_gamma"](P, 0.01)[0] * 1.2
    B, C = np.hstack([P.Bw, P.Bu]), np.vstack([P.Cz, P.Cy])
    D = np.block([[P.Dzw, P.Dzu], [P.Dyw, P.Dyu]])
    K = VertexMatrices(*slycot.sb10dd(4, 3, 3, 1, 1, gamma, A=P.A, B=B, C=C, D=D)[1:5])
    norm = linf_norm_discrete(*closed_loop_matrices(P, K), 0.01)
    assert frequency_lower_bound(P) <= norm * (1 + 1e-9)
    assert frequency_lower_bound(P) > 0.3 * norm        # and not a trivial number


def test_the_sweep_finds_the_peak_of_a_lightly_damped_mode():
    """ζ = 1e-3 at ω = 300 rad/s sampled at 1 ms: the peak is 0.3 mrad wide in θ; the sweep must
    agree with ab13dd to 1e-9 and never exceed it (a sweep value is an attained gain)."""
    from scipy.signal import cont2discrete

    w0, zeta, h = 300.0, 1e-3, 1e-3
    A = np.array([[0.0, 1.0], [-w0**2, -2 * zeta * w0]])
    Ad, Bd, Cd, Dd, _ = cont2discrete((A, np.array([[0.0], [1.0]]), np.array([[w0**2, 0.0]]), np.zeros((1, 1))), h)
    gain, theta = swept_hinf_norm(Ad, Bd, Cd, Dd)
    truth = linf_norm_discrete(Ad, Bd, Cd, Dd, h)
    assert gain == pytest.approx(truth, rel=1e-9) and gain <= truth * (1 + 1e-9)
    assert theta == pytest.approx(w0 * h, rel=1e-3)
    assert swept_hinf_norm(np.array([[1.01]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)))[0] == np.inf


def test_the_runner_s_own_closed_loop_matches_a_simulated_step_with_d_yu():
    rng = np.random.default_rng(11)
    P = _random_plant(rng, dyu=True)
    K = VertexMatrices(0.5 * rng.normal(size=(3, 3)), rng.normal(size=(3, 1)), rng.normal(size=(1, 3)),
                       0.3 * rng.normal(size=(1, 1)))
    A, B, C, D = runner.frozen_loop(P, K)
    x, xk, w = rng.normal(size=4), rng.normal(size=3), rng.normal(size=2)
    # one step, u solved from u = C_K x_K + D_K (C_y x + D_yw w + D_yu u)
    u = np.linalg.solve(np.eye(1) - K.D @ P.Dyu, K.C @ xk + K.D @ (P.Cy @ x + P.Dyw @ w))
    y = P.Cy @ x + P.Dyw @ w + P.Dyu @ u
    expected = np.concatenate([P.A @ x + P.Bw @ w + P.Bu @ u, K.A @ xk + K.B @ y])
    state = np.concatenate([x, xk])
    assert np.allclose(A @ state + B @ w, expected, rtol=1e-12, atol=1e-12)
    assert np.allclose(C @ state + D @ w, P.Cz @ x + P.Dzw @ w + P.Dzu @ u, rtol=1e-12, atol=1e-12)


def _record(**changes) -> dict:
    record = {"name": "x", "exit": 0, "gamma_certified": 1.0, "lti_lower": 0.9, "lti_anchor": 0.9,
              "lti_dual": 0.89, "lti_proved": 0.5, "anchors": [{"h": 1e-3, "model": "exact", "gamma": 0.9}],
              "frozen_sweep": [{"h": 1e-3, "gain": 0.95}, {"h": 2e-3, "gain": 0.97}],
              "frozen_norms": {"h_min": 0.95, "h_max": 0.97}}
    return {**record, **changes}


def test_the_verdict_flags_every_contradiction_and_no_loose_anchor_excuses_one():
    assert not runner.false_certificate(_record())
    # a frozen loop above γ_certified, at a period between h_min and h_max
    assert runner.false_certificate(_record(frozen_sweep=[{"h": 1e-3, "gain": 0.9}, {"h": 1.5e-3, "gain": 1.001}]))
    assert runner.false_certificate(_record(frozen_sweep=[{"h": 1e-3, "gain": "inf"}]))  # unstable
    # below the proved bound, although the frozen loop "shows" the sb10dd anchor loose (the old excuse)
    loose = _record(lti_proved=1.2, anchors=[{"h": 1e-3, "model": "exact", "gamma": 1.3}],
                    frozen_norms={"h_min": 0.95, "h_max": 0.97})
    assert runner.anchor_loose(loose) and runner.false_certificate(loose)
    assert runner.false_certificate(_record(lti_dual=1.001 / (1 - 2 * runner.DUAL_TOLERANCE)))
    assert not runner.false_certificate(_record(lti_dual=1.0 + 0.5 * runner.DUAL_TOLERANCE))
    # a record of an earlier run (sb10dd only): the old rule, with its loose-anchor exception
    legacy = {k: v for k, v in loose.items() if k not in ("lti_proved", "lti_dual", "lti_anchor", "frozen_sweep")}
    assert not runner.false_certificate(legacy)
    assert runner.false_certificate({**legacy, "frozen_norms": {"h_min": 1.2, "h_max": 1.3}})


def test_single_period_delta_keeps_the_lti_optimum_of_the_plant():
    """The one-vertex δ-form LMI's achieved γ is above sb10dd's optimum (both achieve it; sb10dd is the
    sharper: the LMI's margin 1e-8 costs 1e-4 here) and the same, to 3e-4, for the plant in badly
    scaled states (the gebal similarity of single_period_delta must not change γ*; what the margin
    costs depends on the coordinates: 7e-5 apart here)."""
    from lpvgen.certificate.lti_bound import lmi_upper_bound, lti_optimal_gamma

    rng = np.random.default_rng(2)
    P = _random_plant(rng)
    T = np.diag([1e4, 1.0, 1e-3, 10.0])
    Ti = np.linalg.inv(T)
    Q = GeneralizedPlant(T @ P.A @ Ti, T @ P.Bw, T @ P.Bu, P.Cz @ Ti, P.Dzw, P.Dzu, P.Cy @ Ti, P.Dyw, P.Dyu)
    optimum = lti_optimal_gamma(P, 0.01)[0]
    plain, _ = lmi_upper_bound(single_period_delta(P, 0.01))
    scaled, _ = lmi_upper_bound(single_period_delta(Q, 0.01))
    assert optimum * (1 - 1e-5) <= plain <= optimum * (1 + 1e-3)
    assert scaled == pytest.approx(plain, rel=3e-4) and scaled >= optimum * (1 - 1e-5)


def test_the_runner_s_direct_check_of_a_real_design_and_of_a_forged_certificate():
    """unst02 designed for real: its controller frozen at 5 periods, closed by the runner with the exact
    ZOH plant and swept, stays below γ_certified and agrees with ab13dd of lpvgen's own loop; the same
    record with γ_certified forged to just below the largest swept gain, or just below the LMI dual, is
    a false certificate although the sb10dd anchor is left as it was."""
    from lpvgen.certificate.verify import closed_loop
    from lpvgen.pipeline.design import design

    spec = parse_spec(PLANTS["unst02"].spec, "unst02.toml")
    augmented = build_augmented_plant(spec)
    result = design(spec, augmented)
    sweep = runner.frozen_sweep(augmented, result)
    assert [c["h"] for c in sweep] == pytest.approx(np.linspace(augmented.polytope.h_min,
                                                                augmented.polytope.h_max, runner.FROZEN_PERIODS))
    for check in sweep:
        lpvgen_loop = closed_loop(augmented.exact_at_period(check["h"]),
                                  result.synthesis_controller.matrices_at(check["h"]))
        assert check["gain"] == pytest.approx(linf_norm_discrete(*lpvgen_loop, check["h"]), rel=1e-9)
    bracket = gamma_bracket(augmented)
    record = {"name": "unst02", "exit": 0, "gamma_certified": result.gamma.certified, "lti_lower": bracket.lower,
              "anchors": [a.as_dict() for a in bracket.anchors], "frozen_sweep": sweep,
              "frozen_norms": {"h_min": sweep[0]["gain"], "h_max": sweep[-1]["gain"]},
              "lmi_anchors": [a.as_dict() for a in lmi_anchors(augmented)]}
    record.update(runner.anchor_summary(record))
    assert runner.certificate_contradictions(record) == []
    assert record["lti_proved"] < record["lti_dual"] <= record["lti_anchor"] * (1 + 1e-5)
    assert max(c["gain"] for c in sweep) <= result.gamma.certified
    forged = {**record, "gamma_certified": max(c["gain"] for c in sweep) * (1 - 1e-5)}
    assert runner.false_certificate(forged)
    assert runner.false_certificate({**record, "frozen_sweep": [], "gamma_certified": record["lti_dual"] * 0.999})


def test_the_parrott_bound_skips_the_frequencies_where_rounding_decides_it():
    """flex09 has an integrator (a pole at z = 1): at θ = 1e-12 ‖P12‖ = 3.2e15 against σ_min 0.22, and
    the projection computed in double precision gave 1.26, above the 0.174 that sb10dd's controller
    achieves at h_max (a "lower bound" above an achieved γ). Those frequencies are now skipped."""
    from lpvgen.certificate.lti_bound import lti_anchor

    augmented = build_augmented_plant(parse_spec(PLANTS["flex09"].spec))
    h = augmented.polytope.h_max
    P = augmented.exact_at_period(h)
    achieved = lti_anchor(P, h, "exact", relative_tolerance=1e-3).gamma
    lower = frequency_lower_bound(P)
    # sb10dd's achieved γ on this plant depends on OpenBLAS's kernel (0.156, 0.174 and 0.504 measured with
    # the Sandybridge, SkylakeX and Haswell kernels); the lower bound must sit below every one of them
    assert 0 < lower <= achieved
    assert lower < 0.156
