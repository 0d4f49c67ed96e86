import dataclasses

import numpy as np
import pytest
from conftest import pendulum_closed_form
from scipy.integrate import solve_ivp

from lpvgen.models import t_pendulum
from lpvgen.models.t_pendulum import TPendulumParameters, dynamics, linearise, outputs, poles
from lpvgen.runtime.errors import SpecError


def finite_difference_jacobian(params, step=1e-6):
    """Central differences of dynamics at x = 0, u = 0, columns [x (4), u (1)]."""
    def f(w):
        return dynamics(w[:4], w[4], params)

    jacobian = np.empty((4, 5))
    for i in range(5):
        e = np.zeros(5)
        e[i] = step
        jacobian[:, i] = (f(e) - f(-e)) / (2 * step)
    return jacobian[:, :4], jacobian[:, 4:]


def accelerations_from_mass_matrix(x, u, p):
    """Eq. 41 with +f_vz·ż and J0(z) = J̄ + m1·z², solved numerically with np.linalg.solve."""
    z, z_dot, theta, theta_dot = x
    mass = np.array([[p.m1, p.m1 * p.l0], [p.m1 * p.l0, p.J_bar + p.m1 * z**2]])
    coriolis = np.array([[p.f_vz, -p.m1 * z * theta_dot], [2 * p.m1 * z * theta_dot, 0.0]])
    gravity = p.g * np.array([-p.m1 * np.sin(theta),
                              -(p.m1 * p.l0 + p.m2 * p.lc) * np.sin(theta) - p.m1 * z * np.cos(theta)])
    rhs = np.array([u, 0.0]) - coriolis @ np.array([z_dot, theta_dot]) - gravity
    return np.linalg.solve(mass, rhs)


def test_default_parameters_are_the_numerics_set():
    p = TPendulumParameters()
    assert (p.m1, p.m2, p.l0, p.lc, p.f_vz, p.g) == (0.2, 1.0, 0.33, 0.05, 1.0, 9.81)
    assert p.J_bar == pytest.approx(0.046780, abs=1e-15)
    assert p.delta == pytest.approx(0.025, abs=1e-15)


def test_parameters_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        TPendulumParameters().m1 = 1.0


def test_linearise_equals_conftest_closed_form():
    A, B, C, D = linearise()
    A_ref, B_ref, C_ref = pendulum_closed_form()
    np.testing.assert_allclose(A, A_ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(B, B_ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(C, C_ref)
    np.testing.assert_array_equal(D, np.zeros((2, 1)))


@pytest.mark.parametrize("overrides", [{}, {"m1": 0.35, "lc": -0.02, "f_vz": 2.5},
                                       {"m2": 1.7, "l0": 0.2, "J_bar": 0.08, "g": 9.0}])
def test_linearise_equals_finite_difference_jacobian_of_dynamics(overrides):
    params = TPendulumParameters.from_overrides(overrides)
    A, B, _, _ = linearise(params)
    A_fd, B_fd = finite_difference_jacobian(params)
    np.testing.assert_allclose(A_fd, A, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(B_fd, B, rtol=1e-9, atol=1e-9)


def test_dynamics_equals_numerical_solve_of_corrected_eq41():
    rng = np.random.default_rng(1)
    for params in (TPendulumParameters(), TPendulumParameters(m1=0.5, lc=0.1, f_vz=3.0, J_bar=0.1)):
        for _ in range(50):
            x = rng.uniform([-0.2, -1, -0.6, -2], [0.2, 1, 0.6, 2])
            u = rng.uniform(-5, 5)
            xdot = dynamics(x, u, params)
            z_ddot, theta_ddot = accelerations_from_mass_matrix(x, u, params)
            np.testing.assert_allclose(xdot, [x[1], z_ddot, x[3], theta_ddot], rtol=1e-12, atol=1e-12)


def test_theta_ddot_keeps_the_friction_coupling_term_that_eq42_drops():
    p = TPendulumParameters()
    xdot = dynamics(np.array([0.0, 1.0, 0.0, 0.0]), 0.0, p)  # only ż = 1 m/s
    assert xdot[3] == pytest.approx(p.l0 * p.f_vz / p.delta, rel=1e-14)
    assert xdot[1] == pytest.approx(-p.f_vz / p.m1 - p.l0**2 * p.f_vz / p.delta, rel=1e-14)


def test_energy_rate_is_power_in_minus_friction_loss():
    """dE/dt = u·ż − f_vz·ż²: the friction dissipates (the printed −f_vz·ż would not)."""
    p = TPendulumParameters()
    rng = np.random.default_rng(2)
    eps = 1e-6
    for _ in range(30):
        x = rng.uniform([-0.2, -1, -0.6, -2], [0.2, 1, 0.6, 2])
        u = rng.uniform(-3, 3)
        xdot = dynamics(x, u, p)
        rate = (t_pendulum.mechanical_energy(x + eps * xdot, p)
                - t_pendulum.mechanical_energy(x - eps * xdot, p)) / (2 * eps)
        assert rate == pytest.approx(u * x[1] - p.f_vz * x[1] ** 2, rel=1e-7, abs=1e-9)


def test_energy_is_conserved_without_friction_and_force():
    p = TPendulumParameters(f_vz=0.0)
    x0 = np.array([0.05, 0.0, 0.1, 0.0])
    solution = solve_ivp(lambda _t, x: dynamics(x, 0.0, p), (0, 0.6), x0, method="DOP853",
                         rtol=1e-11, atol=1e-13)
    energies = [t_pendulum.mechanical_energy(x, p) for x in solution.y.T]
    assert np.abs(solution.y[2]).max() > 0.3  # it really fell
    assert np.ptp(energies) <= 1e-9


def test_unstable_pole_is_4_96_rad_per_s():
    eigenvalues = poles()
    unstable = eigenvalues[eigenvalues.real > 0]
    assert unstable.shape == (1,)
    assert unstable[0].real == pytest.approx(4.957, abs=1e-3)
    assert abs(unstable[0].imag) == 0.0
    assert unstable[0].real / (2 * np.pi) == pytest.approx(0.789, abs=1e-3)
    np.testing.assert_allclose(np.sort_complex(eigenvalues),
                               np.sort_complex(np.linalg.eigvals(pendulum_closed_form()[0])), rtol=1e-12)


def test_all_pole_magnitudes_lie_in_the_ecp_band():
    frequencies_hz = np.abs(poles()) / (2 * np.pi)
    assert np.all((0.4 <= frequencies_hz) & (frequencies_hz <= 1.2))


def test_outputs_select_z_and_theta():
    np.testing.assert_array_equal(outputs(np.array([1.0, 2.0, 3.0, 4.0])), [1.0, 3.0])


def test_from_overrides_replaces_only_the_given_fields():
    p = TPendulumParameters.from_overrides({"m2": 2, "lc": 0.04})
    assert p == dataclasses.replace(TPendulumParameters(), m2=2.0, lc=0.04)
    assert TPendulumParameters.from_overrides(None) == TPendulumParameters()


def test_from_overrides_rejects_unknown_key_by_name():
    with pytest.raises(SpecError, match=r"plant\.params\.mass.*unknown.*m1"):
        TPendulumParameters.from_overrides({"mass": 1.0})


def test_from_overrides_rejects_non_numbers():
    with pytest.raises(SpecError, match=r"plant\.params\.l0"):
        TPendulumParameters.from_overrides({"l0": "0.3"})
    with pytest.raises(SpecError, match=r"plant\.params\.g"):
        TPendulumParameters.from_overrides({"g": True})


@pytest.mark.parametrize("name", ["m1", "m2"])
def test_non_positive_mass_is_rejected_with_field_path(name):
    with pytest.raises(SpecError, match=rf"plant\.params\.{name} = -0\.1.*positive.*kg"):
        TPendulumParameters(**{name: -0.1})


def test_non_positive_delta_is_rejected_with_the_fix():
    with pytest.raises(SpecError, match=r"plant\.params\.J_bar.*Δ.*set plant\.params\.J_bar > m1·l0²"):
        TPendulumParameters(J_bar=0.02)


def test_non_finite_parameter_is_rejected():
    with pytest.raises(SpecError, match=r"plant\.params\.f_vz"):
        TPendulumParameters(f_vz=float("nan"))
