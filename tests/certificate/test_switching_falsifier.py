"""Worst-case switching search against γ_certified, with code independent of the certificate.

The search (tests/switching_falsifier.py) imports nothing of lpvgen's certificate: it finds a gain some
switching signal attains, so it must never exceed γ_certified of a certified design, and it did exceed
the γ lpvgen used to certify on [1, 20] ms with N = 1.
"""

from pathlib import Path

import numpy as np
import pytest
import switching_falsifier as sf
from conftest import cached_design, candidate_design, pendulum_range_text, pendulum_spec_text
from test_codegen_closed_loop import SERVO

from lpvgen.artifact.design_record import Design
from lpvgen.synthesis.augment import build_augmented_plant

CONFIGS = [(2, "full"), (2, "reduced"), (4, "full"), (4, "reduced")]


def test_lifting_and_power_iteration_agree_on_a_fast_periodic_loop():
    """Two independent routes to the ℓ2 gain of one periodic loop: frequency sweep of the lifting
    and power iteration over a long horizon (a lower bound that converges for a fast loop)."""
    rng = np.random.default_rng(4)
    loops = []
    for _ in range(2):
        A = rng.standard_normal((3, 3))
        A *= 0.6 / np.max(np.abs(np.linalg.eigvals(A)))
        loops.append((A, rng.standard_normal((3, 2)), rng.standard_normal((2, 3)), 0.3 * rng.standard_normal((2, 2))))
    lifted_gain = sf.hinf_sweep(*sf.lifted(loops), points=800)
    finite = sf.finite_horizon_gain([loops[k % 2] for k in range(400)], iterations=200)
    assert finite <= lifted_gain * (1 + 1e-9)
    assert finite >= lifted_gain * (1 - 2e-3), (finite, lifted_gain)
    # the lifting of a constant pattern is the loop itself (ℓ2 gain = H∞ norm)
    single = sf.hinf_sweep(*loops[0], points=800)
    assert sf.hinf_sweep(*sf.lifted([loops[0], loops[0]]), points=800) == pytest.approx(single, rel=1e-3)


def test_the_old_certificate_of_1_to_20_ms_with_n_1_is_beaten_by_a_switching_sequence(monkeypatch):
    """lpvgen used to certify γ = 1.742 here (the Taylor-vertex LMI); a periodic switching does more.

    On the controller of the SDPs as cvxpy builds them (the one the issue-11 audit studied). The direct
    direct conic data gives another controller here (Taylor-vertex γ 1.747, exact-plant γ 3.79,
    still refused: tests/certificate/test_verify.py), on which this search finds only 1.486.
    """
    import conftest

    from lpvgen.synthesis import augment, lmi
    from lpvgen.synthesis import reconstruct as reconstruct_module

    text = pendulum_range_text(0.02, 1)
    # and in the user's plant states, as then (in the unit-free ones this search finds only 1.495)
    monkeypatch.setattr(augment, "unit_free", lambda plant: (plant, np.ones(plant.A.shape[0])))
    monkeypatch.setattr(lmi, "DIRECT_SOLVERS", ())
    monkeypatch.setattr(reconstruct_module, "DIRECT_SOLVERS", ())
    saved = conftest._CANDIDATES.pop(text, None)  # the session's cached candidate is the direct one
    try:
        candidate = candidate_design(text)
    finally:
        conftest._CANDIDATES.pop(text, None)
        if saved is not None:
            conftest._CANDIDATES[text] = saved
    old_gamma = max(candidate.vertex_gammas)  # what the vertex LMI proved: the old γ_certified
    assert 1.7 < old_gamma < 1.8
    witness = sf.check_design(candidate, candidate.augmented)
    assert witness.spectral_radius < 1.0
    assert witness.gain > 1.15 * old_gamma, witness
    # constant periods alone do not show it: the frozen worst case is below the old γ
    frozen = max(sf.hinf_sweep(*loop) for loop in sf.exact_loops(candidate, candidate.augmented, (1e-3, 2e-2)))
    assert frozen < old_gamma


@pytest.mark.parametrize("order, kind", CONFIGS)
def test_certified_pendulum_designs_pass_the_falsifier(order, kind):
    design = cached_design(pendulum_spec_text(order, kind))
    witness = sf.check_design(design, build_augmented_plant(design.spec))
    assert witness.spectral_radius < 1.0
    assert witness.gain <= design.gamma.certified, witness


def test_certified_general_kind_design_passes_the_falsifier():
    design = cached_design(SERVO)
    witness = sf.check_design(design, build_augmented_plant(design.spec))
    assert witness.spectral_radius < 1.0
    assert witness.gain <= design.gamma.certified, witness


ROOT = Path(__file__).resolve().parents[2]

#: The pattern of the audit (ms): two slow intervals, then three fast ones, repeated.
AUDIT_PATTERN = (3e-3, 3e-3, 1e-3, 1e-3, 1e-3)


def test_lagged_pattern_gives_each_step_the_previous_interval():
    assert sf.controller_periods((1.0, 2.0, 3.0), "ahead") == (1.0, 2.0, 3.0)
    assert sf.controller_periods((1.0, 2.0, 3.0), "lagged") == (3.0, 1.0, 2.0)
    with pytest.raises(ValueError):
        sf.controller_periods((1.0,), "late")


def test_pendulum_certificate_covers_the_interval_ahead_and_not_the_lagged_controller():
    """The bundled design: the C given the interval ahead stays below γ_certified on the audit's pattern.
    With the controller lagged one sample (set_period(h_last), then step) nothing is proved: another
    certified pendulum design (tests/data/t_pendulum_3f9fefe.design.json, γ_certified 1.1675) reaches
    7.0 on the same pattern. (The bundled controller's own lagged gain there is 1.04; benchmarks/schedule_cost.py
    finds 1.667 against its 1.166 on 1 ms ×9, 3 ms ×3.) step_behind
    (schedule = "behind") runs the first (tests/certificate/test_schedule.py)."""
    design = cached_design(pendulum_spec_text())
    assert design.spec.sampling.schedule == "ahead"
    augmented = build_augmented_plant(design.spec)
    loops = sf.exact_loops(design, augmented, AUDIT_PATTERN, sf.controller_periods(AUDIT_PATTERN, "ahead"))
    ahead = sf.hinf_sweep(*sf.lifted(loops), points=2000)
    horizon = [loops[k % len(loops)] for k in range(400)]
    # the time-domain lower bound agrees with the lifting from below
    assert sf.finite_horizon_gain(horizon) <= ahead * (1 + 1e-3)
    assert ahead <= design.gamma.certified
    other = Design.loads((ROOT / "tests" / "data" / "t_pendulum_3f9fefe.design.json").read_text())
    lagged = sf.exact_loops(other, build_augmented_plant(other.spec), AUDIT_PATTERN, sf.controller_periods(AUDIT_PATTERN, "lagged"))
    gain = sf.hinf_sweep(*sf.lifted(lagged), points=2000)
    horizon = [lagged[k % len(lagged)] for k in range(400)]
    assert sf.finite_horizon_gain(horizon) <= gain * (1 + 1e-3)
    assert gain > 2.0 * other.gamma.certified, (gain, other.gamma.certified)
