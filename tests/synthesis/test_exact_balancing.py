"""The exact diagonal balancing (lpvgen.linear.balancing.two_norm_scaling) of the plant and of the δ-plant.

LAPACK's balancing stops at a power-of-2 step that no longer helps by 5 %, so the coordinates it gives
depend on the user's state units; the exact one minimises a strictly convex function of log d whose
minimiser moves by −log S under x' = Sx, so the balanced plant does not depend on the units. The
augmented plant is built from the unit-free continuous plant (lpvgen.synthesis.augment.unit_free), and
the γ minimisation also runs in the exactly balanced δ-plant's coordinates. The design-level property is
tests/pipeline/test_unit_invariance.py.
"""

import control
import numpy as np
import pytest

import lpvgen
from lpvgen.linear.balancing import diagonally_balanced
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


def test_the_unit_free_plant_does_not_depend_on_the_state_units():
    """The continuous plant the synthesis sees, and its exactly balanced δ-form, are the same (to
    rounding) for states in units 10^k, k in [-6, 6]; LAPACK's balancing of the user's plant is not."""
    rng = np.random.default_rng(7)
    units = UNITS + [tuple(10.0 ** rng.uniform(-6, 6, 3)) for _ in range(3)]
    augmented = [build_augmented_plant(maglev(u)) for u in units]
    for other in augmented[1:]:
        for name in ("A", "Bw", "Bu", "Cz", "Cy"):
            ref, got = getattr(augmented[0].continuous, name), getattr(other.continuous, name)
            assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref)), name
    balanced = []
    for a in augmented:
        dp = lmi.delta_form(a)
        balanced.append(dp.transformed(lmi.exact_balancing_transform(dp)))
    for other in balanced[1:]:
        for name in ("A", "B1", "B2", "C1", "C2"):
            ref, got = getattr(balanced[0], name), getattr(other, name)
            assert np.max(np.abs(got - ref)) <= 1e-9 * max(1.0, np.max(np.abs(ref))), name
    # the scaling d itself carries the units: x_user = diag(d) x
    ratio = augmented[1].state_scaling / augmented[0].state_scaling
    assert ratio == pytest.approx(np.array(units[1]), rel=1e-9)
    # LAPACK's balancing of the user's plant does depend on them (the reason for the unit-free states)
    gebal = [diagonally_balanced(S @ MAGLEV_A @ np.linalg.inv(S), S @ MAGLEV_B, MAGLEV_C @ np.linalg.inv(S))[0]
             for S in (np.diag(units[0]), np.diag(units[1]))]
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
