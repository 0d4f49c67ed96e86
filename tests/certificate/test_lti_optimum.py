"""γ*_LTI, the best LTI controller at the worst period (lpvgen/certificate/lti_optimum.py), and the one
warning that says what the gap to it costs.

Independent references: the designed loop frozen at each grid period (one LTI controller there, so its
norm is at least γ*(h)), the Lagrange dual of the one-period LMIs solved by CVXOPT (an estimate of γ*(h)
from below), and an sb10dd controller built just above the reported value, closed by this file's own
interconnection and checked by a frequency sweep.
"""

import importlib.util
import logging
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lpvgen.certificate.lti_bound import balanced, dual_estimate, frequency_lower_bound, single_period_delta
from lpvgen.certificate.lti_optimum import SCREEN_TOLERANCE, gap_warning, lti_optimum
from lpvgen.cli.commands import gamma_lines
from lpvgen.linear.norms import linf_norm_discrete
from lpvgen.pipeline.design import design
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.controller import VertexMatrices
from lpvgen.synthesis.exact_grid import WARN_RATIO

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("plant_library_plants", ROOT / "benchmarks" / "plants" / "library.py")
_library = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_library)
PLANTS = {p.name: p for p in _library.library()}


def frozen_loop(P, K):
    """w → z of the plant P closed by u = K(y), written out here (D_yu = 0 for the exact ZOH plant)."""
    assert not np.any(P.Dyu)
    A = np.block([[P.A + P.Bu @ K.D @ P.Cy, P.Bu @ K.C], [K.B @ P.Cy, K.A]])
    B = np.vstack([P.Bw + P.Bu @ K.D @ P.Dyw, K.B @ P.Dyw])
    C = np.hstack([P.Cz + P.Dzu @ K.D @ P.Cy, P.Dzu @ K.C])
    return A, B, C, P.Dzw + P.Dzu @ K.D @ P.Dyw


def blended(design_result, h: float):
    """The synthesis controller of a design frozen at h (its α(h) blend of the vertex controllers)."""
    alpha = design_result.polytope.coordinates(h)
    vertices = design_result.synthesis_controller.vertices
    return VertexMatrices(*(sum(a * getattr(v, name) for a, v in zip(alpha, vertices, strict=True))
                               for name in ("A", "B", "C", "D")))


def swept_gain(A, B, C, D) -> float:
    """max σ̄ on 20001 frequencies of (0, π] plus the pole angles: a gain the loop attains."""
    poles = np.angle(np.linalg.eigvals(A))
    thetas = np.unique(np.concatenate([np.linspace(1e-6, np.pi, 20001), np.abs(poles)]))
    z = np.exp(1j * thetas)[:, None, None]
    G = C[None] @ np.linalg.solve(z * np.eye(len(A))[None] - A[None], np.broadcast_to(B, (len(thetas), *B.shape)))
    return float(np.max(np.linalg.norm(G + D[None], 2, axis=(1, 2))))


def test_on_the_pendulum_no_frozen_loop_beats_the_lti_optimum(pendulum_design):
    """γ*(h) <= ‖designed loop at h‖ at every period (the frozen LPV controller is one LTI controller),
    compared at the periods of γ*_LTI's own grid; and lower <= γ*_LTI <= frozen_loop_norm <= γ_certified.
    The achieved γ at each period is an upper estimate of γ*(h): above the designed loop it would mean
    the LTI machinery found a worse controller than the design's own, a defect of it."""
    g = pendulum_design.gamma
    augmented = build_augmented_plant(pendulum_design.spec)
    optimum = lti_optimum(augmented, pendulum_design.solver.name,
                          pendulum_design.solver.options["lyapunov_bound_used"])
    assert optimum.failure is None and optimum.upper == max(optimum.achieved)
    for h, achieved in zip(optimum.periods, optimum.achieved, strict=True):
        plant = augmented.exact_at_period(h)
        norm = linf_norm_discrete(*frozen_loop(plant, blended(pendulum_design, h)), h)
        assert frequency_lower_bound(plant) <= achieved <= norm, (h, achieved, norm)
    # the stored values (the design's time cap, not reached on the pendulum) are the same computation
    assert g.lti_optimum == pytest.approx(optimum.upper, rel=SCREEN_TOLERANCE)
    assert g.lti_optimum_period == optimum.period == augmented.polytope.h_min
    assert 0 < g.lti_optimum_lower <= g.lti_optimum <= g.frozen_loop_norm <= g.certified
    # measured: 1.0524 (the one-period LMI; sb10dd alone achieves 1.0957) against the loop's 1.134
    assert g.certified / g.lti_optimum < WARN_RATIO


@pytest.mark.parametrize("name", ["flex00", "flex02"])
def test_the_lti_optimum_at_one_period_agrees_with_the_dual_and_an_sb10dd_controller(name):
    """At h_min of two lightly damped library plants (regular problems: the dual is usable there):

    * the Lagrange dual (CVXOPT, the clipped dual point of lti_bound.dual_estimate) estimates γ*(h)
      from below to ~deficit·‖Ŝ‖ (1e-12 here): the achieved upper value may not be below it by more
      than 1e-6, nor above it by more than the screen's tolerance;
    * the Parrott bound is proved below it;
    * an sb10dd controller at 1.002 × the value exists, and its loop, closed and swept here, stays
      below that γ (so the value is not a γ no controller reaches)."""
    import slycot

    augmented = build_augmented_plant(parse_spec(PLANTS[name].spec))
    h = augmented.polytope.h_min
    optimum = lti_optimum(augmented, "CLARABEL", 1e4, num_periods=1)
    assert optimum.periods == (h,) and optimum.period == h
    plant = augmented.exact_at_period(h)
    dual, deficit, _ = dual_estimate(single_period_delta(plant, h))
    assert deficit < 1e-9
    assert dual * (1 - 1e-6) <= optimum.upper <= dual * (1 + SCREEN_TOLERANCE), (optimum.upper, dual)
    assert optimum.lower == pytest.approx(frequency_lower_bound(plant), rel=1e-9)
    assert optimum.lower < optimum.upper
    gamma = 1.002 * optimum.upper
    P = balanced(plant)
    n, mw, mu, pz, py = P.sizes
    Ak, Bk, Ck, Dk = slycot.sb10dd(n, mw + mu, pz + py, mu, py, gamma, A=P.A, B=np.hstack([P.Bw, P.Bu]),
                                   C=np.vstack([P.Cz, P.Cy]),
                                   D=np.block([[P.Dzw, P.Dzu], [P.Dyw, P.Dyu]]))[1:5]
    loop = frozen_loop(P, VertexMatrices(Ak, Bk, Ck, Dk))
    assert np.max(np.abs(np.linalg.eigvals(loop[0]))) < 1
    assert optimum.upper <= swept_gain(*loop) <= gamma, (optimum.upper, swept_gain(*loop), gamma)


def test_a_plant_far_above_the_lti_optimum_is_told_once_what_costs_it(caplog):
    """flex02 (benchmarks/plants/library.py): γ_certified 364 against γ*_LTI 0.1071 (the one-period
    LMIs; sb10dd 0.10718): one warning splits the ratio into the polytope (against the exact grid) and
    one Lyapunov function for every period, and the design's line prints the ratio. γ*_LTI is below the
    exact grid (its periods are every other one of the grid's: each one-period LMI is a relaxation of
    the grid's, up to the screen's tolerance) and above the proved Parrott bound."""
    with caplog.at_level(logging.WARNING, logger="lpvgen"):
        result = design(parse_spec(PLANTS["flex02"].spec))
    g = result.gamma
    assert 0 < g.lti_optimum_lower <= g.lti_optimum <= g.exact_grid * (1 + SCREEN_TOLERANCE)
    assert g.lti_optimum == pytest.approx(0.10712, rel=2 * SCREEN_TOLERANCE)
    ratio = g.certified / g.lti_optimum
    assert ratio > 1000
    warnings = [r.getMessage() for r in caplog.records if "best LTI controller" in r.getMessage()]
    assert len(warnings) == 1, warnings
    assert f"is {ratio:.3g}× the best LTI controller" in warnings[0]
    assert f"the Taylor polytope costs {g.certified / g.exact_grid:.3g}×" in warnings[0]
    assert f"one Lyapunov function for every period {g.exact_grid / g.lti_optimum:.3g}×" in warnings[0]
    assert not [r for r in caplog.records if "polytope" in r.getMessage() and r.getMessage() != warnings[0]]
    assert f"γ_certified is {ratio:.3g}× it" in gamma_lines(result)[0]


def test_the_warning_is_one_line_only_past_the_ratio():
    assert gap_warning("p", 1.2, 1.1, 1.0) is None
    assert gap_warning("p", 1.2, None, None) is None
    only_grid = gap_warning("p", 2.0, 1.0, None)  # an older file or no γ*_LTI: the polytope alone
    assert "p: γ_certified = 2 is 2× " not in only_grid and "the Taylor polytope costs 2×" in only_grid
    only_lti = gap_warning("p", 2.0, None, 1.0, 0.001)  # no exact grid
    assert only_lti.startswith("p: γ_certified = 2 is 2× the best LTI controller at the worst period (1 at "
                               "h = 1 ms): one Lyapunov function for every period and the Taylor polytope "
                               "cost this")
    both = gap_warning("p", 2.0, 1.9, 1.0)  # the polytope is cheap: one Lyapunov function costs it
    assert "the Taylor polytope costs 1.05×" in both and "one Lyapunov function for every period 1.9×" in both
    assert all("\n" not in w and w.endswith("with a design each") for w in (only_grid, only_lti, both))


def test_an_lti_optimum_out_of_time_is_none_and_the_line_says_so(pendulum_design):
    augmented = build_augmented_plant(pendulum_design.spec)
    optimum = lti_optimum(augmented, "CLARABEL", 1e5, time_limit=0.0)
    assert optimum.upper is None and optimum.lower is None and "time cap" in optimum.failure
    unknown = replace(pendulum_design, gamma=replace(pendulum_design.gamma, lti_optimum=None,
                                                     lti_optimum_lower=None, lti_optimum_period=None))
    assert gamma_lines(unknown)[0].endswith("best LTI controller at the worst period: not computed, see the "
                                            "warning")
    assert "lti_optimum" not in unknown.gamma.to_dict()
