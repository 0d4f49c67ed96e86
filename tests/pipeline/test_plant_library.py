"""The quick subset of the badly scaled plant library (benchmarks/plants/library.py).

For each plant of ``QUICK``: the design must certify; γ_certified must not lie below the largest sb10dd
LTI anchor (that would be a false certificate, since the LPV controller frozen at a period is an LTI
controller); and the frozen closed loops at h_min and h_max, built here from the exact ZOH plant with
the test's own interconnection, must have H∞ norms <= γ_certified (within 1e-6: the certificate
covers the exact plant at every period) and above the proved Parrott lower bound.
The 4-state property-test reproducer (γ* ≈ 172 by sb10dd, once reported infeasible) is in the subset
and must land within 3 % of its anchor.

The failure reasons are tested on their own: a numerical failure names the LTI bound and never
advises relaxing weights, and an sb10dd failure is not turned into "infeasible".
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from lti_reference import closed_loop_matrices

from lpvgen.certificate.lti_bound import GammaBracket, LtiAnchor, frequency_lower_bound, gamma_bracket
from lpvgen.linear.norms import linf_norm_discrete
from lpvgen.pipeline.design import design
from lpvgen.pipeline.failure import synthesis_failure
from lpvgen.runtime.errors import NumericalFailureError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.conditioning import data_conditioning

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("plant_library_data", ROOT / "benchmarks" / "plants" / "library.py")
library = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(library)
PLANTS = {p.name: p for p in library.library()}


def test_the_library_has_the_issue_s_families_and_sizes():
    plants = list(PLANTS.values())
    assert len(plants) >= 50
    families = {p.family for p in plants}
    assert {"flexible", "time scales", "unstable", "mixed units", "MIMO", "non-square", "singular"} <= families
    assert max(p.n for p in plants) == 20
    # deterministic: a second call gives the same spec text
    assert [p.spec for p in library.library()] == [p.spec for p in plants]


def test_library_plants_are_as_badly_scaled_as_claimed(monkeypatch):
    """In the user's states (the synthesis works in unit-free ones, where the same plants are not)."""
    from lpvgen.synthesis import augment

    units = [p for p in PLANTS.values() if p.family == "mixed units"]
    unit_free = [data_conditioning(build_augmented_plant(parse_spec(p.spec))).spread_before for p in units[:3]]
    monkeypatch.setattr(augment, "unit_free", lambda plant: (plant, np.ones(plant.A.shape[0])))
    spreads = [data_conditioning(build_augmented_plant(parse_spec(p.spec))).spread_before for p in units[:3]]
    assert min(spreads) > 1e6 > max(unit_free)
    zetas = []
    for p in PLANTS.values():
        if p.family == "flexible":
            A = np.array(parse_spec(p.spec).problem.plant.A)
            lam = np.linalg.eigvals(A)
            lam = lam[np.abs(lam.imag) > 0]
            zetas.append(np.min(-lam.real / np.abs(lam)))
    assert min(zetas) == pytest.approx(1e-3, rel=1e-6)


@pytest.mark.parametrize("name", library.QUICK)
def test_quick_subset_certifies_above_the_lti_anchor(name):
    spec = parse_spec(PLANTS[name].spec, f"{name}.toml")
    augmented = build_augmented_plant(spec)
    bracket = gamma_bracket(augmented)
    result = design(spec, augmented)
    certified = result.gamma.certified
    assert np.isfinite(bracket.lower)
    # sb10dd's anchor is an achieved γ (an upper estimate of γ*): on these plants it is accurate
    assert certified >= bracket.lower * (1 - 1e-5), "a certified γ below the LTI optimum is a false certificate"
    for h in (augmented.polytope.h_min, augmented.polytope.h_max):
        plant = augmented.exact_at_period(h)
        loop = closed_loop_matrices(plant, result.synthesis_controller.matrices_at(h))
        assert np.max(np.abs(np.linalg.eigvals(loop[0]))) < 1.0
        frozen = linf_norm_discrete(*loop, h)
        assert frozen <= certified * (1 + 1e-6)
        # the proved (frequency-wise Parrott) lower bound lies below every achieved gain
        assert frequency_lower_bound(plant) <= frozen * (1 + 1e-9)
    if name == "prop4":  # the property-test reproducer: γ* ≈ 172, no longer "infeasible"
        assert bracket.lower == pytest.approx(172.0, rel=3e-3)
        assert certified <= bracket.lower * 1.03
        # (in the user's states its γ minimisation did not verify and the fixed-γ bisection from the anchor
        # certified it; in the unit-free states the γ minimisation verifies)


def test_a_plant_in_other_units_passes_a3_like_the_original():
    """The PBH test of A3 runs in balanced coordinates: states in units 10^±6 are not 'unobservable'."""
    for name in ("units00", "units03"):
        augmented = build_augmented_plant(parse_spec(PLANTS[name].spec))  # raised SpecError (A3) before
        assert augmented.order > PLANTS[name].n


def _bracket(gamma: float) -> GammaBracket:
    return GammaBracket((LtiAnchor(1e-3, "exact", gamma, False, 1),))


def test_a_numerical_failure_names_the_lti_bound_and_gives_no_weight_advice():
    problems = ["no verified solution of the synthesis LMIs (CLARABEL numerical failure); relax the weights or "
                "the period range, or try another synthesis.solver"]
    error = synthesis_failure(problems, _bracket(171.97), None, ("CLARABEL", "SCS"), (1e5,))
    assert isinstance(error, NumericalFailureError) and error.exit_code == 3
    text = str(error)
    assert "numerical failure, not a proof of infeasibility" in text and "sb10dd achieves γ = 171.97" in text and "γ* >=" not in text
    assert "relax the weights" not in text and "CLARABEL, SCS" in text
    # the plant is balanced exactly before it is discretised: its state units change nothing to undo
    assert "rescale the plant states" not in text and "state units" in text


def test_never_infeasible_when_sb10dd_fails_and_plain_when_no_solver_ran():
    """A plant that passes A3 has a finite LTI optimum: an sb10dd failure is not a proof of anything."""
    error = synthesis_failure(["x (SCS infeasible)"], _bracket(float("inf")), None, ("SCS",), (1e5,))
    assert isinstance(error, NumericalFailureError)
    assert "passes A3, so its LTI optimum is finite; sb10dd found no LTI controller at h = 0.001 s" in str(error)
    missing = synthesis_failure(["no verified solution of the synthesis LMIs (MOSEK not installed)"],
                                _bracket(2.0), None, ("MOSEK",), (1e5,))
    assert not isinstance(missing, NumericalFailureError) and "MOSEK not installed" in str(missing)


def test_lti_anchor_does_not_depend_on_the_units_of_the_states():
    """γ* is invariant under a change of units; sb10dd alone is not (it found no controller at all on
    units01 before the anchors were computed in jointly balanced coordinates too)."""
    rng = np.random.default_rng(7)
    poles = np.array([0.8, -0.5, -3.0, -40.0])
    A, B, C = library.real_modes(poles, 1, 1, rng)
    exponents = np.array([-5.0, 4.0, 6.0, -2.0])
    plants = [library.generalised("same", "test", *core, np.random.default_rng(8), "")
              for core in ((A, B, C), library.change_units(A, B, C, exponents))]
    brackets = [gamma_bracket(build_augmented_plant(parse_spec(p.spec))) for p in plants]
    assert all(np.isfinite(b.lower) for b in brackets)
    assert brackets[1].lower == pytest.approx(brackets[0].lower, rel=1e-4)


def test_a_fallback_solver_that_is_not_installed_is_skipped(monkeypatch):
    import lpvgen.synthesis.solver_chain as chain
    from lpvgen.spec.document import SynthesisSpec

    monkeypatch.setattr(chain, "installed", lambda solver: solver != "CVXOPT")
    assert chain.solver_order(SynthesisSpec()) == ("CLARABEL", "SCS")
    assert chain.solver_order(SynthesisSpec(solver="CVXOPT", fallback_solvers=("CLARABEL",))) == ("CVXOPT", "CLARABEL")


def test_the_bound_free_infimum_estimate_lies_between_the_lti_anchor_and_the_bounded_optimum(monkeypatch):
    """The gap split's middle point: no LPV γ is below the LTI anchor, and dropping the bound ρ can only
    lower the γ minimum of the synthesis LMIs (lpvgen.synthesis.lmi.synthesise with ρ = 1e5) in the same (LAPACK)
    coordinates. (The synthesis also solves in exactly balanced ones: there its verified γ_opt is
    0.4807260, 1.6e-5 below the estimate's 0.4807339, since the bound-free problem is singular and its
    solver stops short of the infimum, so the comparison is made in the estimate's coordinates.)"""
    from lpvgen.certificate.lti_bound import lpv_infimum_estimate
    from lpvgen.synthesis import lmi
    from lpvgen.synthesis.lmi import LmiOptions, synthesise

    augmented = build_augmented_plant(parse_spec(PLANTS["unst02"].spec))
    estimate = lpv_infimum_estimate(augmented)
    monkeypatch.setattr(lmi, "exact_balancing_transform", lmi.balancing_transform)
    bounded = synthesise(augmented, ("CLARABEL",), LmiOptions())
    assert np.isfinite(estimate.gamma) and estimate.gamma_verified <= estimate.gamma * (1 + 1e-6)
    assert gamma_bracket(augmented).lower * (1 - 1e-5) <= estimate.gamma <= bounded.gamma_opt_verified * (1 + 1e-6)
