import logging
import math
import os

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lpvgen import analysis as sim
from lpvgen.analysis.plants import ExactZoh
from lpvgen.models import t_pendulum
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.signals import Signal, Signals
from lpvgen.synthesis.controller import FLAG_H_ABOVE_RANGE, FLAG_OK, LPVController, VertexMatrices
from lpvgen.synthesis.polytope import Polytope
from lpvgen.synthesis.sampling import zoh

H_DESIGN = 2e-3  # s


def lqg_vertex(h):
    """Discrete LQR + steady-state Kalman predictor on the exact-ZOH pendulum, inputs [r; z; θ].

    u = −K x̂ + N r, x̂⁺ = A x̂ + B u + L (y − C x̂); N makes the DC gain r → θ equal 1. The ZOH
    model comes from python-control (scipy), not from lpvgen.synthesis.sampling.
    """
    A, B, C, D = t_pendulum.linearise()
    plant_d = control.c2d(control.ss(A, B, C, D), h, method="zoh")
    Ad, Bd = plant_d.A, plant_d.B
    K, _, _ = control.dlqr(Ad, Bd, np.diag([10.0, 1.0, 100.0, 1.0]), np.eye(1))
    L_current, _, _ = control.dlqe(Ad, np.eye(4), C, 1e-3 * np.eye(4), 1e-6 * np.eye(2))
    L = Ad @ L_current
    M = np.array([[0.0, 0.0, 1.0, 0.0]])
    N = 1.0 / (M @ np.linalg.solve(np.eye(4) - (Ad - Bd @ K), Bd))
    return VertexMatrices(A=Ad - Bd @ K - L @ C, B=np.hstack([Bd @ N, L]), C=-K,
                          D=np.hstack([N, np.zeros((1, 2))]))


@pytest.fixture(scope="module")
def lqg():
    """The LTI controller wrapped as a single-vertex LPVController at h = 2 ms."""
    return LPVController(Polytope.build("reduced", 1, H_DESIGN, H_DESIGN), (lqg_vertex(H_DESIGN),),
                         ("r_theta", "z", "theta"), ("u",))


class OpenLoop:
    """A duck-typed controller that ignores v and plays u_k = signal(k); it records every call."""

    def __init__(self, signal):
        self.signal = signal
        self.calls = []
        self.k = 0

    def reset(self):
        self.k = 0
        self.calls.append(("reset",))

    def set_period(self, h):
        self.calls.append(("set_period", h))
        return 0

    def output(self, v):
        self.calls.append(("output", np.array(v)))
        return np.array([self.signal(self.k)])

    def update(self, v):
        self.calls.append(("update", np.array(v)))
        self.k += 1


def closed_loop_statespace(controller, h):
    A, B, C, D = t_pendulum.linearise()
    plant_d = control.c2d(control.ss(A, B, C, D, inputs=["u"], outputs=["z", "theta"], name="P"), h)
    Kh = controller.at(h)
    Kd = control.ss(Kh.A, Kh.B, Kh.C, Kh.D, h, inputs=["r", "z", "theta"], outputs=["u"], name="K")
    return control.interconnect([plant_d, Kd], inplist=["r"], outlist=["z", "theta", "u"])


# ------------------------------------------------------------------------------ profiles
def test_constant_profile_gives_its_period():
    t, h = sim.sample_schedule(sim.constant_period(2e-3), 1.0)
    np.testing.assert_array_equal(h, 2e-3)
    assert t[-1] < 1.0 <= t[-1] + h[-1]


def test_schedule_times_are_cumulative_intervals():
    t, h = sim.sample_schedule(sim.jitter_period(2e-3, 5e-4, seed=3), 0.5)
    assert t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), h[:-1], rtol=0, atol=1e-15)


def test_sine_profile_starts_mid_range_and_peaks_at_quarter_period():
    profile = sim.sine_period(1e-3, 3e-3)
    t = np.linspace(0, 80, 4001)
    h = np.array([profile.period(k, tk) for k, tk in enumerate(t)])
    assert h.min() >= 1e-3 and h.max() <= 3e-3
    np.testing.assert_allclose(h, 2e-3 + 1e-3 * np.sin(0.15 * t), rtol=0, atol=1e-15)
    assert profile.period(0, 0.0) == pytest.approx(2e-3)
    assert profile.period(0, math.pi / 2 / 0.15) == pytest.approx(3e-3)   # t ≈ 10.5 s, slowest
    assert profile.period(0, 3 * math.pi / 2 / 0.15) == pytest.approx(1e-3)  # t ≈ 31.4 s, fastest


def test_square_profile_steps_low_high_low():
    profile = sim.square_period(1e-3, 3e-3, 20.0)
    assert [profile.period(0, t) for t in (0.0, 9.99, 10.0, 19.99, 20.0, 30.5)] == \
        [1e-3, 1e-3, 3e-3, 3e-3, 1e-3, 3e-3]
    assert (profile.h_min, profile.h_max) == (1e-3, 3e-3)


def test_random_profile_is_piecewise_constant_in_range_and_seeded():
    profile = sim.random_period(1e-3, 3e-3, seed=7)
    t = np.arange(0, 10, 0.01)
    h = np.array([profile.period(k, tk) for k, tk in enumerate(t)])
    assert h.min() >= 1e-3 and h.max() <= 3e-3
    levels = h.reshape(20, 50)  # 0.5 s blocks of 50 samples
    np.testing.assert_array_equal(levels, levels[:, :1] * np.ones((1, 50)))
    assert len(np.unique(levels[:, 0])) == 20
    again = [sim.random_period(1e-3, 3e-3, seed=7).period(k, tk) for k, tk in enumerate(t)]
    np.testing.assert_array_equal(h, again)
    assert sim.random_period(1e-3, 3e-3, seed=8).period(0, 0.0) != h[0]


def test_jitter_profile_is_iid_per_sample_in_range():
    profile = sim.jitter_period(2e-3, 2e-4, seed=1)
    h = np.array([profile.period(k, 0.0) for k in range(4000)])
    assert h.min() >= 1.8e-3 and h.max() <= 2.2e-3
    assert abs(h.mean() - 2e-3) < 1e-5
    assert abs(np.corrcoef(h[:-1], h[1:])[0, 1]) < 0.05
    assert len(np.unique(h)) == len(h)
    assert sim.jitter_period(2e-3, 2e-4, seed=1).period(17, 3.0) == h[17]


@pytest.mark.parametrize("make", [lambda: sim.constant_period(0.0), lambda: sim.sine_period(3e-3, 1e-3),
                                  lambda: sim.square_period(1e-3, -1.0, 1.0), lambda: sim.random_period(1e-3, 3e-3, -1),
                                  lambda: sim.jitter_period(1e-3, 1e-3)])
def test_invalid_profile_raises_spec_error(make):
    with pytest.raises(SpecError, match="profile"):
        make()


# ------------------------------------------------------------------------------ linear plant
def test_linear_plant_open_loop_equals_forced_response_on_zoh_model():
    A, B, C, D = t_pendulum.linearise()
    h, duration = 2e-3, 1.0
    rng = np.random.default_rng(0)
    u_seq = rng.standard_normal(1000)
    x0 = np.array([0.01, 0.0, -0.02, 0.1])
    result = sim.run_loop(sim.model_plant("t_pendulum", linear=True), OpenLoop(lambda k: u_seq[k]),
                          sim.constant_period(h), duration, None, x0=x0)
    reference = control.forced_response(control.c2d(control.ss(A, B, C, D), h), T=result.t,
                                        U=result.u[:, 0], X0=x0, return_x=True)
    np.testing.assert_allclose(result.y, reference.outputs.T, rtol=0, atol=1e-10)
    np.testing.assert_allclose(result.x, reference.states.T, rtol=0, atol=1e-10)


def test_closed_loop_equals_forced_response_of_interconnection(lqg):
    h, duration = H_DESIGN, 6.0
    reference = sim.square_reference(0.05, 4.0)
    result = sim.run_loop(sim.model_plant("t_pendulum", linear=True), lqg, sim.constant_period(h), duration, reference)
    loop = closed_loop_statespace(lqg, h)
    response = control.forced_response(loop, T=result.t, U=result.r[:, 0])
    np.testing.assert_allclose(result.y, response.outputs[:2].T, rtol=0, atol=1e-10)
    # u = C_K x_K: the gains (|C_K| ~ 330) amplify the ~1e-13 rounding differences of the state.
    gain = np.abs(lqg.matrices_at(h).C).max()
    np.testing.assert_allclose(result.u[:, 0], response.outputs[2], rtol=0, atol=1e-12 * gain)


def test_zoh_stepping_equals_ode_integration_under_varying_period():
    A, B, C, D = t_pendulum.linearise()
    linear = sim.model_plant("t_pendulum", linear=True)
    ode = sim.NonlinearPlant(lambda x, u: A @ x + B @ u, lambda x: C @ x, nx=4)
    profile = sim.random_period(1e-3, 3e-3, seed=4, hold_s=0.05)
    def signal(k):
        return math.sin(0.01 * k) + 0.3 * (-1) ** (k // 37)
    x0 = np.array([0.0, 0.01, 0.02, 0.0])
    exact = sim.run_loop(linear, OpenLoop(signal), profile, 0.8, None, x0=x0)
    integrated = sim.run_loop(ode, OpenLoop(signal), profile, 0.8, None, x0=x0)
    assert len(np.unique(exact.h)) > 10
    np.testing.assert_array_equal(exact.t, integrated.t)
    scale = np.abs(exact.x).max(axis=0)
    assert np.max(np.abs(exact.x - integrated.x) / scale) < 1e-8


def test_linear_plant_caches_one_discretisation_per_period():
    plant = sim.model_plant("t_pendulum", linear=True)
    first = plant.discrete(2e-3)
    assert plant.discrete(2e-3) is first
    A, B, _, _ = t_pendulum.linearise()
    reference = control.c2d(control.ss(A, B, np.eye(4), 0), 2e-3)
    np.testing.assert_allclose(first[0], reference.A, atol=1e-12)


def test_exact_zoh_equals_the_matrix_exponential_at_random_periods():
    """ExactZoh (grid expm × degree-6 Taylor factor) against lpvgen.synthesis.sampling.zoh (one expm per h)."""
    rng = np.random.default_rng(5)
    cases = [t_pendulum.linearise()[:2], (rng.standard_normal((6, 6)) * 20.0, rng.standard_normal((6, 2)))]
    for A, B in cases:
        exact = ExactZoh(A, B)
        periods = np.concatenate([rng.uniform(1e-5, 5e-3, 200), [0.5 * exact.step, 1.5 * exact.step, 0.2]])
        for h in periods:
            A_d, B_d = exact(h)
            A_ref, B_ref = zoh(A, B, h)
            assert np.abs(A_d - A_ref).max() <= 1e-12 * np.abs(A_ref).max()
            assert np.abs(B_d - B_ref).max() <= 1e-12 * np.abs(B_ref).max()


def test_exact_zoh_of_a_zero_system_is_the_identity():
    A_d, B_d = ExactZoh(np.zeros((2, 2)), np.zeros((2, 1)))(0.1)
    np.testing.assert_array_equal(A_d, np.eye(2))
    np.testing.assert_array_equal(B_d, np.zeros((2, 1)))


# ------------------------------------------------------------------------------ nonlinear plant
def test_nonlinear_matches_linear_with_quadratically_shrinking_error(lqg):
    nonlinear, linear = sim.model_plant("t_pendulum"), sim.model_plant("t_pendulum", linear=True)
    errors = []
    for amplitude in (1e-2, 1e-3):
        reference = sim.square_reference(amplitude, 10.0)
        run_nl = sim.run_loop(nonlinear, lqg, sim.constant_period(H_DESIGN), 1.5, reference)
        run_lin = sim.run_loop(linear, lqg, sim.constant_period(H_DESIGN), 1.5, reference)
        errors.append(np.abs(run_nl.x - run_lin.x).max() / np.abs(run_lin.x).max())
    assert errors[0] < 1e-2
    assert 50 < errors[0] / errors[1] < 200  # quadratic: 100 for a 10x smaller amplitude


def test_nonlinear_plant_integrates_the_pendulum_dynamics():
    plant = sim.model_plant("t_pendulum")
    x0 = np.array([0.02, 0.0, 0.05, 0.0])
    x1 = plant.advance(x0, np.array([0.3]), 0.05)
    params = t_pendulum.TPendulumParameters()
    reference = solve_ivp(lambda _t, x: t_pendulum.dynamics(x, 0.3, params), (0, 0.05), x0,
                          method="Radau", rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(x1, reference.y[:, -1], rtol=1e-8, atol=1e-11)


# ------------------------------------------------------------------------------ closed loop
def test_lqg_loop_is_stable_over_20_s_on_linear_plant(lqg):
    reference = sim.square_reference(0.05, 10.0)
    result = sim.run_loop(sim.model_plant("t_pendulum", linear=True), lqg, sim.constant_period(H_DESIGN), 20.0, reference)
    assert not result.diverged and sim.is_bounded(result.x, 1.0)
    assert np.all(result.flags == FLAG_OK)
    first_half = result.t < 5.0
    assert sim.settling_time(result.t[first_half], result.y[first_half, 1], 0.05) < 2.0
    assert result.y[-1, 1] == pytest.approx(-0.05, abs=1e-4)


def test_lqg_loop_is_stable_over_20_s_on_nonlinear_quantised_plant(lqg):
    reference = sim.square_reference(0.02, 10.0)
    result = sim.run_loop(sim.model_plant("t_pendulum"), lqg, sim.constant_period(H_DESIGN), 20.0, reference,
                          quantisation=sim.Quantisation(t_pendulum.ECP505_RESOLUTION), saturation=5.0)
    assert not result.diverged and sim.is_bounded(result.x, 1.0)
    late = result.t > 18.0  # the reference is −0.02 rad from t = 15 s
    # θ counts are 3.9e-4 rad; this LQG (no integral action) wanders by ~10 counts around −0.02.
    assert np.abs(result.x[late, 2] + 0.02).max() < 0.01
    assert np.abs(result.u).max() <= 5.0


def test_frozen_period_outside_design_diverges_as_eigenvalues_predict(lqg):
    A, B, C, D = t_pendulum.linearise()
    h = 3e-3
    plant_d = control.c2d(control.ss(A, B, C, D), h)
    m = lqg.matrices_at(H_DESIGN)  # the controller clamps h to its range [2, 2] ms
    closed = np.block([[plant_d.A, plant_d.B @ m.C], [m.B[:, 1:] @ C, m.A]])
    assert np.abs(np.linalg.eigvals(closed)).max() > 1.0
    result = sim.run_loop(sim.model_plant("t_pendulum", linear=True), lqg, sim.constant_period(h), 30.0,
                          sim.square_reference(0.05, 10.0), state_limit=10.0)
    assert result.diverged
    assert np.all(result.flags == FLAG_H_ABOVE_RANGE)


def test_controller_sees_references_first_and_the_interval_to_the_next_sample():
    controller = OpenLoop(lambda k: 0.0)
    reference = sim.square_reference(0.1, 0.2, channels=(2.0, 1.0))
    result = sim.run_loop(sim.model_plant("t_pendulum", linear=True), controller, sim.jitter_period(2e-3, 5e-4, 2), 0.3,
                          reference, x0=np.array([0.01, 0.0, 0.02, 0.0]))
    calls = controller.calls
    assert calls[0] == ("reset",)
    steps = [calls[i:i + 3] for i in range(1, len(calls), 3)]
    assert len(steps) == len(result.t)
    for k, (set_call, out_call, upd_call) in enumerate(steps):
        assert [set_call[0], out_call[0], upd_call[0]] == ["set_period", "output", "update"]
        assert set_call[1] == result.h[k]
        np.testing.assert_array_equal(out_call[1], np.concatenate([reference(result.t[k]), result.y[k]]))
        np.testing.assert_array_equal(upd_call[1], out_call[1])
    np.testing.assert_allclose(result.t[1:] - result.t[:-1], result.h[:-1], atol=1e-15)
    assert result.r.shape == (len(result.t), 2)


def test_quantisation_rounds_measurements_to_encoder_counts():
    q = sim.Quantisation(t_pendulum.ECP505_RESOLUTION)
    np.testing.assert_allclose(q.resolution, [1 / 12800, 2 * np.pi / 16000])
    result = sim.run_loop(sim.model_plant("t_pendulum", linear=True), OpenLoop(lambda k: 0.01), sim.constant_period(1e-3),
                          0.3, None, x0=np.array([0.0123, 0.0, 0.0234, 0.0]), quantisation=q)
    counts = result.y / q.resolution
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    exact = result.x[:, [0, 2]]
    assert np.all(np.abs(result.y - exact) <= q.resolution / 2 + 1e-15)


def test_saturation_clips_the_controller_output():
    result = sim.run_loop(sim.model_plant("t_pendulum", linear=True), OpenLoop(lambda k: 3.0 * math.sin(0.1 * k)),
                          sim.constant_period(1e-3), 0.2, None, saturation=(-1.0, 2.0))
    assert result.u.min() == -1.0 and result.u.max() == 2.0


def test_saturation_takes_one_limit_per_input_as_the_spec_signals_give_them():
    limits = Signals((Signal("force", "N", -0.5, 0.25),), (Signal("z", "m"), Signal("theta", "rad"))).input_limits
    result = sim.run_loop(sim.model_plant("t_pendulum", linear=True), OpenLoop(lambda k: math.sin(0.1 * k)),
                          sim.constant_period(1e-3), 0.2, None, saturation=limits)
    assert result.u.min() == -0.5 and result.u.max() == 0.25
    free = sim.run_loop(sim.model_plant("t_pendulum", linear=True), OpenLoop(lambda k: math.sin(0.1 * k)),
                        sim.constant_period(1e-3), 0.2, None, saturation=[None])
    assert free.u.min() < -0.9 and free.u.max() > 0.9


@pytest.mark.parametrize("bad", [(1.0, 1.0), [(0.0, -1.0)], [(-1.0, 1.0), (-1.0, 1.0)], -2.0])
def test_bad_saturation_is_a_spec_error(bad):
    with pytest.raises(SpecError, match="saturation"):
        sim.run_loop(sim.model_plant("t_pendulum", linear=True), OpenLoop(lambda k: 0.0),
                     sim.constant_period(1e-3), 0.01, None, saturation=bad)


def test_held_input_disturbance_adds_to_the_plant_input():
    plant = sim.model_plant("t_pendulum", linear=True)
    with_disturbance = sim.run_loop(plant, OpenLoop(lambda k: 0.5), sim.constant_period(2e-3), 0.5, None,
                                    disturbance=lambda t: np.array([0.25]))
    shifted = sim.run_loop(plant, OpenLoop(lambda k: 0.75), sim.constant_period(2e-3), 0.5, None)
    np.testing.assert_allclose(with_disturbance.x, shifted.x, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(with_disturbance.u, 0.5)


def test_simulation_restarts_the_controller(lqg):
    plant, reference = sim.model_plant("t_pendulum", linear=True), sim.square_reference(0.05, 1.0)
    first = sim.run_loop(plant, lqg, sim.constant_period(H_DESIGN), 1.0, reference)
    second = sim.run_loop(plant, lqg, sim.constant_period(H_DESIGN), 1.0, reference)
    np.testing.assert_array_equal(first.u, second.u)


def test_unbounded_state_stops_the_run_with_a_warning(caplog):
    with caplog.at_level(logging.WARNING, logger="lpvgen.analysis.loop"):
        result = sim.run_loop(sim.model_plant("t_pendulum", linear=True), OpenLoop(lambda k: 0.0),
                              sim.constant_period(2e-3), 10.0, None, x0=np.array([0.0, 0.0, 0.01, 0.0]),
                              state_limit=1.0)
    assert result.diverged and result.t[-1] < 10.0
    assert np.abs(result.x).max() <= 1.0
    assert "stopping" in caplog.text


# ------------------------------------------------------------------------------ result files
def small_result(lqg):
    return sim.run_loop(sim.model_plant("t_pendulum", linear=True), lqg, sim.sine_period(1e-3, 3e-3, omega=10.0), 0.2,
                        sim.square_reference(0.05, 0.1), tracked=[[0.0, 0.0, 1.0, 0.0]],
                        tracked_labels=("theta (rad)",))


def test_csv_round_trips_exactly_with_units_in_header(tmp_path, lqg):
    result = small_result(lqg)
    path = tmp_path / "run.csv"
    result.to_csv(path)
    header = path.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header[:3] == ["t (s)", "h (s)", "r:theta (rad)"]
    assert "y:z (m)" in header and "u:force (N)" in header and "x:theta_dot (rad/s)" in header
    assert header[-2:] == ["tracked:theta (rad)", "flags"]
    loaded = sim.SimulationResult.from_csv(path)
    np.testing.assert_array_equal(result.tracked[:, 0], result.x[:, 2])
    for name in ("t", "h", "r", "y", "u", "x", "tracked", "flags"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(result, name))
    assert loaded.output_labels == result.output_labels
    assert loaded.reference_labels == result.reference_labels
    assert loaded.tracked_labels == result.tracked_labels
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv"]


def test_plot_writes_a_png_atomically(tmp_path, lqg):
    path = tmp_path / "run.png"
    small_result(lqg).plot(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.png"]


@pytest.mark.parametrize("suffix", [".csv", ".png"])
def test_csv_and_png_honour_the_umask(tmp_path, lqg, suffix):
    path = tmp_path / f"run{suffix}"
    old = os.umask(0o027)
    try:
        result = small_result(lqg)
        result.to_csv(path) if suffix == ".csv" else result.plot(path)
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o640


# ------------------------------------------------------------------------------ evaluation helpers
def test_settling_time_of_first_order_step():
    tau = 0.3
    t = np.arange(0, 5, 1e-4)
    signal = 1 - np.exp(-t / tau)
    assert sim.settling_time(t, signal, 1.0) == pytest.approx(tau * math.log(20), abs=2e-4)
    assert sim.settling_time(t[:100], signal[:100], 1.0) == math.inf
    assert sim.settling_time(t, np.ones_like(t), 1.0) == 0.0


def test_max_control_increment():
    assert sim.max_control_increment(np.array([[0.0], [1.0], [-2.0], [-1.5]])) == 3.0
    assert sim.max_control_increment(np.array([1.0])) == 0.0


def test_is_bounded_rejects_non_finite_and_large_states():
    assert sim.is_bounded(np.ones((3, 4)), 1.0)
    assert not sim.is_bounded(np.array([[0.0, np.nan]]), 1.0)
    assert not sim.is_bounded(np.array([[0.0, 2.0]]), 1.0)


def test_csv_rows_are_what_csv_writer_writes(tmp_path):
    """The rows joined directly equal csv.writer's, for nan, ±inf, -0.0, tiny and huge values."""
    import csv
    import io

    special = [float("nan"), float("inf"), -float("inf"), -0.0, 5e-324, 1.7976931348623157e308, 0.1, -2.5e-7]
    t = np.arange(len(special), dtype=float)
    column = np.array(special)[:, None]
    result = sim.SimulationResult(t=t, h=np.full(len(t), 1e-3), r=column, y=column[::-1], u=-column,
                                  x=np.hstack([column, -column]), flags=np.arange(len(t)) * 5,
                                  reference_labels=('r "quoted", (rad)',), output_labels=("y, m",),
                                  input_labels=("u",), state_labels=("a", "b"))
    path = tmp_path / "run.csv"
    result.to_csv(path)
    expected = io.StringIO()
    writer = csv.writer(expected, lineterminator="\n")
    writer.writerow(["t (s)", "h (s)", 'r:r "quoted", (rad)', "y:y, m", "u:u", "x:a", "x:b", "flags"])
    data = np.hstack([t[:, None], result.h[:, None], result.r, result.y, result.u, result.x])
    writer.writerows([*map(repr, row.tolist()), str(int(flag))] for row, flag in zip(data, result.flags, strict=True))
    assert path.read_text(encoding="utf-8") == expected.getvalue()
