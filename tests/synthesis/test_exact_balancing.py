"""The exact diagonal balancing before the synthesis LMIs (lpvgen.synthesis.lmi.exact_balancing_transform).

LAPACK's balancing stops at a power-of-2 step that no longer helps by 5 %, so the coordinates the
Lyapunov bound ρ is imposed in depend on the user's state units; the exact one minimises a strictly
convex function of log d whose minimiser moves by −log S under x' = Sx, so the balanced plant does not
depend on the units. The synthesis solves in both and keeps the lower verified γ_opt.
"""

import control
import numpy as np
import pytest

import lpvgen
from lpvgen.synthesis import lmi
from lpvgen.synthesis.augment import build_augmented_plant

MAGLEV_A = np.array([[0.0, 1.0, 0.0], [1962.0, 0.0, -19.6], [0.0, 0.0, -50.0]])
MAGLEV_B = np.array([[0.0], [0.0], [25.0]])
MAGLEV_C = np.array([[1.0, 0.0, 0.0]])


def maglev(units: tuple[float, float, float], **synthesis) -> lpvgen.Spec:
    """The magnetic-levitation spec with its states in other units, x' = diag(units) x (y, u unchanged)."""
    S = np.diag(units)
    S_inv = np.linalg.inv(S)
    plant = control.ss(S @ MAGLEV_A @ S_inv, S @ MAGLEV_B, MAGLEV_C @ S_inv, [[0.0]])
    return lpvgen.Spec.tracking(
        plant, h=(0.0005, 0.002), tracked=["position"], name="maglev",
        inputs=[lpvgen.Signal("voltage", "V", min=-12.0, max=12.0)], outputs=[lpvgen.Signal("position", "m")],
        weights={"M_S": 2.0, "eps_S": 0.01, "w_S_max": 20.0, "M_U": 2e4}, filter_bandwidth=500.0,
        synthesis=synthesis or None)


UNITS = [(1.0, 1.0, 1.0), (1e3, 1e3, 1.0), (1e6, 1e6, 1.0), (1e-2, 1e2, 1e3), (1.0, 1.0, 1e3)]


def test_the_exactly_balanced_plant_does_not_depend_on_the_state_units():
    rng = np.random.default_rng(7)
    # random units 10^k, k in [-3, 3] (wider ones put plant entries outside the spec's range of 1e12)
    units = UNITS + [tuple(10.0 ** rng.uniform(-3, 3, 3)) for _ in range(3)]
    balanced = []
    for u in units:
        dp = lmi.delta_form(build_augmented_plant(maglev(u)))
        balanced.append(dp.transformed(lmi.exact_balancing_transform(dp)))
    for other in balanced[1:]:
        for name in ("A", "B1", "B2", "C1", "C2"):
            ref, got = getattr(balanced[0], name), getattr(other, name)
            assert np.max(np.abs(got - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref))), name
    # LAPACK's balancing does depend on them (the reason for the exact one)
    gebal = []
    for u in units[:2]:
        dp = lmi.delta_form(build_augmented_plant(maglev(u)))
        gebal.append(dp.transformed(lmi.balancing_transform(dp)).A)
    assert np.max(np.abs(gebal[1] - gebal[0])) > 1e-3 * np.max(np.abs(gebal[0]))


def test_the_balancing_is_the_minimiser_it_claims():
    """Each state's balanced row and column 2-norms (inputs and outputs included) are equal."""
    dp = lmi.delta_form(build_augmented_plant(maglev((1e3, 1e3, 1.0))))
    d = np.diag(lmi.exact_balancing_transform(dp))
    n = d.size
    A = np.abs(dp.A[0]) * d[None, :] / d[:, None]
    np.fill_diagonal(A, 0.0)
    B = np.abs(np.hstack([dp.B1[0], dp.B2])) / d[:, None]
    C = np.abs(np.vstack([dp.C1[0], dp.C2])) * d[None, :]
    rows = np.sqrt(np.sum(A ** 2, axis=1) + np.sum(B ** 2, axis=1))
    columns = np.sqrt(np.sum(A ** 2, axis=0) + np.sum(C ** 2, axis=0))
    assert n == 5 and rows == pytest.approx(columns, rel=1e-9)


def test_the_design_keeps_the_better_balancing(monkeypatch):
    """With position and velocity in mm, LAPACK's coordinates alone certified 21.53 (the report's number);
    with both balancings the design can only be better, and here it is by an order of magnitude."""
    spec = maglev((1e3, 1e3, 1.0), fallback_solvers=[])
    both = lpvgen.design(spec)
    monkeypatch.setattr(lmi, "exact_balancing_transform", lambda dp: np.diag(np.diag(lmi.balancing_transform(dp))))
    alone = lpvgen.design(spec)
    assert both.gamma.optimal <= alone.gamma.optimal
    assert both.gamma.certified < alone.gamma.certified / 10, (both.gamma.certified, alone.gamma.certified)


def test_the_pendulum_keeps_lapacks_coordinates():
    """On a tie or a loss the first (LAPACK) coordinates are kept: the pendulum's γ_opt is the γ stage's
    in them (the exact coordinates give a higher verified γ_opt there), so its published design stands."""
    from conftest import cached_design, pendulum_spec_text

    design = cached_design(pendulum_spec_text())
    stages = {r["stage"]: r for r in design.solver.reports}
    assert design.solver.name == "CLARABEL" and "gamma (exact balancing)" in stages
    assert design.gamma.optimal == stages["gamma"]["objective"]


def test_a_controller_of_the_exact_coordinates_that_fails_the_certificate_falls_back_to_lapacks(monkeypatch):
    """The maglev of tests/data/maglev_mm.toml at N = 2: the exactly balanced coordinates give the lower
    γ_opt, but their controller has no exact-plant certificate; the design then solves again in LAPACK's
    coordinates alone and certifies that controller (before, it stopped with "Taylor order N = 2 is too
    low", which was not the reason)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "data" / "maglev_mm.toml").read_text().replace(
        "taylor_order = 3", "taylor_order = 2")
    from lpvgen.spec.document import parse_spec

    spec = parse_spec(text)
    result = lpvgen.design(spec)
    reports = [r["stage"] for r in result.solver.reports]
    assert "gamma (exact balancing)" not in reports  # the certified attempt ran in LAPACK's coordinates
    monkeypatch.setattr(lmi, "exact_balancing_transform", lmi.balancing_transform)
    alone = lpvgen.design(spec)
    assert result.gamma.certified == pytest.approx(alone.gamma.certified, rel=1e-9)
    assert result.gamma.frozen_loop_norm <= result.gamma.certified
