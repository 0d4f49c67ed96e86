import numpy as np
import pytest
from conftest import random_plant
from scipy.signal import cont2discrete

from lpvgen.linear.norms import gain_db
from lpvgen.synthesis.sampling import TaylorModel, approximation_error, taylor_parameters, zoh


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("h", [1e-3, 3e-3, 0.05, 0.7])
def test_zoh_matches_scipy_cont2discrete(seed, h):
    rng = np.random.default_rng(seed)
    A, B, C = random_plant(rng, 4, 2, 3)
    A_d, B_d = zoh(A, B, h)
    A_ref, B_ref, *_ = cont2discrete((A, B, C, np.zeros((3, 2))), h, method="zoh")
    np.testing.assert_allclose(A_d, A_ref, rtol=0, atol=1e-12 * max(1, np.abs(A_ref).max()))
    np.testing.assert_allclose(B_d, B_ref, rtol=0, atol=1e-12 * max(1, np.abs(B_ref).max()))


def test_zoh_of_pendulum_matches_scipy(pendulum):
    A, B, C = pendulum
    for h in (1e-3, 2e-3, 3e-3):
        A_d, B_d = zoh(A, B, h)
        A_ref, B_ref, *_ = cont2discrete((A, B, C, np.zeros((2, 1))), h, method="zoh")
        np.testing.assert_allclose(A_d, A_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(B_d, B_ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_taylor_order_12_equals_exact_zoh(seed, pendulum):
    rng = np.random.default_rng(seed)
    plants = [pendulum[:2], random_plant(rng, 5, 2, 1)[:2]]
    for A, B in plants:
        model = TaylorModel.build(A, B, h0=1e-3, order=12)
        for h in np.linspace(1e-3, 3e-3, 25):
            A_exact, B_exact = zoh(A, B, h)
            A_t, B_t = model.at_period(h)
            assert np.abs(A_t - A_exact).max() <= 1e-12
            assert np.abs(B_t - B_exact).max() <= 1e-12


def test_taylor_model_is_affine_in_H(pendulum):
    A, B, _ = pendulum
    model = TaylorModel.build(A, B, h0=1e-3, order=3)
    rng = np.random.default_rng(0)
    H1, H2 = rng.standard_normal(3) * 1e-3, rng.standard_normal(3) * 1e-3
    t = 0.3
    A_mix, B_mix = model.at_parameters(t * H1 + (1 - t) * H2)
    A1, B1 = model.at_parameters(H1)
    A2, B2 = model.at_parameters(H2)
    np.testing.assert_allclose(A_mix, t * A1 + (1 - t) * A2, atol=1e-15)
    np.testing.assert_allclose(B_mix, t * B1 + (1 - t) * B2, atol=1e-15)


def test_taylor_model_off_curve_uses_each_power_term(pendulum):
    """At H = e_i the model adds exactly the i-th term of eqs. 9-10 (independent power series)."""
    A, B, _ = pendulum
    model = TaylorModel.build(A, B, h0=1e-3, order=3)
    A_h0, B_h0 = zoh(A, B, 1e-3)
    A_d, B_d = model.at_parameters(np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(A_d, A_h0 + A_h0 @ A @ A / 2, atol=1e-12)
    np.testing.assert_allclose(B_d, B_h0 + A_h0 @ A @ B / 2, atol=1e-12)


def test_taylor_parameters_are_powers_of_delta():
    H = taylor_parameters(np.array([1e-3, 2e-3]), 1e-3, 3)
    np.testing.assert_allclose(H, [[0, 0, 0], [1e-3, 1e-6, 1e-9]], atol=1e-24)


def test_pendulum_taylor_error_falls_monotonically_with_order(pendulum):
    A, B, C = pendulum
    errors = []
    for order in range(1, 6):
        _, err = approximation_error(A, B, C, np.zeros((2, 1)), 1e-3, 3e-3, order)
        errors.append(err.max())
    db = gain_db(np.array(errors))
    assert all(np.diff(db) < -20.0), db
    # The paper (Fig. 5): below -40 dB from N = 2 and below -140 dB at N = 4.
    assert db[1] < -40.0 and db[3] < -140.0, db


@pytest.mark.parametrize("order, h", [(2, 3e-3), (2, 1.5e-3), (3, 2.2e-3), (4, 2e-3), (4, 3e-3)])
def test_taylor_error_matches_a_dense_frequency_sweep(pendulum, order, h):
    """ab13dd's L∞ norm agrees with a brute-force sweep of |G_exact - G_taylor| on the circle.

    The sweep evaluates the difference without cancellation:
    G_e − G_t = C (zI − A_t)⁻¹ [(A_e − A_t)(zI − A_e)⁻¹ B_e + (B_e − B_t)], with the gaps from the
    series tail (and, for N = 2, from the plain subtraction, which is accurate enough there).
    """
    from lpvgen.synthesis.sampling import taylor_remainder

    A, B, C = pendulum
    _, err = approximation_error(A, B, C, np.zeros((2, 1)), 1e-3, h, order, num_periods=2)
    model = TaylorModel.build(A, B, 1e-3, order)
    A_e, B_e = zoh(A, B, h)
    A_gap, B_gap = taylor_remainder(A, B, model, h)
    if order == 2:
        A_t, B_t = model.at_period(h)
        np.testing.assert_allclose(A_gap, A_e - A_t, rtol=1e-6, atol=1e-16)
    A_t = A_e - A_gap
    peak = 0.0
    for w in np.concatenate([np.logspace(-7, np.log10(np.pi), 6000), [0.0]]):
        z = np.exp(1j * w)
        x_e = np.linalg.solve(z * np.eye(4) - A_e, B_e)
        peak = max(peak, np.linalg.norm(C @ np.linalg.solve(z * np.eye(4) - A_t, A_gap @ x_e + B_gap), 2))
    assert peak <= err[-1] * (1 + 1e-6)
    assert peak >= err[-1] * (1 - 1e-3)
