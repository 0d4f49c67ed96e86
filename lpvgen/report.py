"""Figures, measured claims and the summary of a design (paper §V, Figs. 5-8).

* :func:`sensitivities` — the frozen-h loop of the exact ZOH plant with the implemented controller
  ``design.controller.at(h)``: ``S_e = e/r``, ``S_u·K1 = u/r`` and ``M·S_y·G = θ/d_u`` (eqs. 43-44).
* :func:`run_scenarios` — the closed-loop runs of §V.E (square θ reference, constant, sinusoidal,
  square and random period profiles), on the nonlinear pendulum when the spec has that model. The
  runs use :class:`RungeKuttaPlant` (fixed-step RK4 instead of one ``solve_ivp`` call per sample)
  and :class:`ScheduleOnChange` (no re-blend while h repeats); both are checked against the plain
  simulator in ``tests/test_report.py``. They run in parallel processes.
* :func:`measure_claims` — the paper's qualitative claims, measured on those runs (a JSON-ready dict
  shared by the tests, ``examples/t_pendulum/reproduce.py`` and ``summary.md``).
* :func:`write_report` — ``fig5_taylor_error.png``, ``fig6_sensitivities.png``,
  ``fig7_sine_period.png``, ``fig8_square_period.png`` and ``summary.md``, into a folder written
  atomically (a temporary folder, then a rename).

Reference choice (documented, see :class:`ScenarioSettings`): a square θ reference of ±0.05 rad with
a 20 s period. Each half period (10 s) is about twice the slowest settling time measured (≈4.5 s at
3 ms), so every step settles before the next. ±0.1 rad is too large for the nonlinear pendulum at
the slow end of the range: with ``examples/t_pendulum/design.toml`` θ overshoots to 0.6 rad at 2 ms
and the pendulum falls at 2.5 and 3 ms (±0.07 rad stays bounded at every h). The loop linearised
about the tilted equilibrium θ0 = 0.15 rad is already unstable at 2-3 ms (measured), plausibly
because θ/u has a RHP zero (5.45 rad/s) close to the RHP pole (4.96 rad/s), which leaves the slow
loop little margin. The claims report a ±0.1 rad run at h_max too (``large_amplitude``) instead of hiding it.
"""

import json
import logging
import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from . import simulate as sim
from .errors import SpecError
from .models import t_pendulum
from .norms import gain_db
from .sampling import approximation_error, zoh

log = logging.getLogger(__name__)

#: The files :func:`write_report` writes; an existing output folder may hold nothing else.
REPORT_FILES = ("fig5_taylor_error.png", "fig6_sensitivities.png", "fig7_sine_period.png",
                "fig8_square_period.png", "summary.md", "claims.json")

#: Taylor orders drawn in Fig. 5.
TAYLOR_ORDERS = (1, 2, 3, 4, 5)

#: Half-power level of the sensitivity bandwidth: ``|S_e| = 1/√2`` (−3 dB).
HALF_POWER = 1.0 / math.sqrt(2.0)

PROFILES = ("constant", "sine", "square", "random", "jitter")
PLANTS = ("linear", "nonlinear")


@dataclass(frozen=True)
class ScenarioSettings:
    """The reference, the period profiles and the criteria of the measured claims.

    Attributes
    ----------
    amplitude_rad : float
        Level of the square θ reference (rad): 0.05 (see the module docstring for why not 0.1).
    reference_period_s : float
        Period of the reference (s). The settling time is measured on the step at half of it,
        from +A to −A, after the first step (0 → +A) has settled.
    sine_omega : float
        Frequency of the sinusoidal period profile (rad/s), 0.15 as in Fig. 7.
    square_period_s : float
        Period of the square period profile (s): h_min for 12 s, then h_max for 12 s. 24 s keeps
        the period switches (12, 24, 36, 48 s) at least 2 s away from the reference steps (every
        10 s), so a switch transient is not hidden under a reference step.
    random_hold_s, random_seed : float, int
        Random period profile: a new uniform level every ``random_hold_s`` seconds.
    stability_duration_s : float
        Length of the sinusoidal, square and random runs (s).
    settling_band : float
        Relative half-width of the settling band (5 % of the step).
    bound_factor : float
        The loop counts as bounded if ``max|θ| <= bound_factor·amplitude`` over the whole run.
    large_amplitude_rad : float
        Amplitude of the extra run at constant h_max that probes the region of attraction
        (informational: not one of the paper's claims).
    """

    amplitude_rad: float = 0.05
    reference_period_s: float = 20.0
    sine_omega: float = 0.15
    square_period_s: float = 24.0
    random_hold_s: float = 0.5
    random_seed: int = 0
    stability_duration_s: float = 60.0
    settling_band: float = 0.05
    bound_factor: float = 2.0
    large_amplitude_rad: float = 0.1


DEFAULT_SETTINGS = ScenarioSettings()


def require_tracking(design, what: str) -> None:
    """Raise SpecError unless the design is of the tracking kind (Fig. 4), which the report needs."""
    if design.spec.kind != "tracking" or design.spec.plant is None:
        raise SpecError(f"problem.kind = {design.spec.kind!r}: {what} needs a tracking problem (Fig. 4); "
                        "use problem.kind = \"tracking\"")


# --------------------------------------------------------------------------- frequency domain
@dataclass(frozen=True, eq=False)
class Sensitivities:
    """Frozen-h closed-loop responses on the unit circle (eqs. 43-44).

    Attributes
    ----------
    h : float
        Sampling period (s).
    frequencies : ndarray, shape (F,)
        ω (rad/s), up to the Nyquist frequency π/h.
    S_e : ndarray, shape (F,)
        Largest singular value of ``e/r`` (absolute; e = r − Mx).
    S_u_K1 : ndarray, shape (F,)
        Largest singular value of ``u/r`` (N/rad for the pendulum).
    M_S_y_G : ndarray, shape (F,)
        Largest singular value of ``M x/d_u`` (rad/N for the pendulum).
    error_template : ndarray, shape (F,)
        ``γ_certified/|W_e(e^{jωh})|``: the bound that γ puts on ``S_e`` and ``M·S_y·G``.
    control_template : float
        ``γ_certified·M_U``: the bound that γ puts on ``S_u·K1``.
    """

    h: float
    frequencies: np.ndarray
    S_e: np.ndarray
    S_u_K1: np.ndarray
    M_S_y_G: np.ndarray
    error_template: np.ndarray
    control_template: float


def frozen_loop(design, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The closed loop of the exact ZOH plant and ``design.controller.at(h)`` at period ``h``.

    Inputs ``[r; d_u]`` (d_u adds to the plant input), outputs ``[e; u; M x]``, states
    ``(x, x_K)``. The implemented controller is strictly proper (it ends with the input filter),
    so the loop has no algebraic part.

    Returns
    -------
    A, B, C, D : ndarray
        Discrete closed-loop matrices at period ``h``.
    """
    require_tracking(design, "the sensitivity functions")
    plant, M = design.spec.plant, design.spec.problem.tracked
    K = design.controller.at(h)
    if np.any(K.D):
        raise ValueError("the implemented controller must be strictly proper (D_K = 0)")
    A_d, B_d = zoh(plant.A, plant.B, h)
    n, m, k = plant.A.shape[0], plant.B.shape[1], M.shape[0]
    nK = K.A.shape[0]
    B_r, B_y = K.B[:, :k], K.B[:, k:]
    Z = np.zeros
    A = np.block([[A_d, B_d @ K.C], [B_y @ plant.C, K.A + B_y @ plant.D @ K.C]])
    B = np.block([[Z((n, k)), B_d], [B_r, B_y @ plant.D]])
    C = np.block([[-M, Z((k, nK))], [Z((m, n)), K.C], [M, Z((k, nK))]])
    D = np.block([[np.eye(k), Z((k, m))], [Z((m, k)), Z((m, m))], [Z((k, k)), Z((k, m))]])
    return A, B, C, D


def _loop_response(loop, h: float, frequencies: np.ndarray) -> np.ndarray:
    A, B, C, D = loop
    eye = np.eye(A.shape[0])
    return np.array([C @ np.linalg.solve(np.exp(1j * w * h) * eye - A, B) + D for w in frequencies])


def _sigma_max(blocks: np.ndarray) -> np.ndarray:
    return np.linalg.svd(blocks, compute_uv=False)[:, 0]


def sensitivities(design, h: float, frequencies: np.ndarray | None = None,
                  augmented=None) -> Sensitivities:
    """``S_e``, ``S_u·K1`` and ``M·S_y·G`` of the frozen loop at period ``h`` (s).

    Parameters
    ----------
    design : Design
        A tracking design.
    h : float
        Period (s) in [h_min, h_max].
    frequencies : ndarray, optional
        ω (rad/s); default 600 log-spaced points from 1e-3 rad/s to π/h.
    augmented : AugmentedPlant, optional
        The design's augmented plant (for the W_e template); built if not given.
    """
    from .augment import build_augmented_plant

    if frequencies is None:
        frequencies = np.logspace(-3, math.log10(math.pi / h), 600)
    frequencies = np.asarray(frequencies, dtype=float)
    k, m = design.spec.problem.tracked.shape[0], design.spec.plant.B.shape[1]
    G = _loop_response(frozen_loop(design, h), h, frequencies)
    augmented = augmented or build_augmented_plant(design.spec)
    W = augmented.output_weight
    W_e = np.array([W.frequency_response(np.exp(1j * w * h))[:k, :k] for w in frequencies])
    smallest_W_e = np.linalg.svd(W_e, compute_uv=False)[:, -1]
    gamma = design.gamma["certified"]
    return Sensitivities(h=float(h), frequencies=frequencies, S_e=_sigma_max(G[:, :k, :k]),
                         S_u_K1=_sigma_max(G[:, k:k + m, :k]), M_S_y_G=_sigma_max(G[:, k + m:, k:]),
                         error_template=gamma / smallest_W_e,
                         control_template=gamma * design.spec.problem.M_U)


def sensitivity_bandwidth(design, h: float) -> float:
    """The −3 dB bandwidth of ``S_e`` (rad/s): the first ω where ``|S_e|`` rises to 1/√2.

    Found on a 2000-point log grid from 1e-4 rad/s to π/h, then refined by ``brentq``. NaN if
    ``|S_e|`` starts above 1/√2 or never reaches it below the Nyquist frequency.
    """
    loop = frozen_loop(design, h)
    k = design.spec.problem.tracked.shape[0]

    def level(w: float) -> float:
        return float(_sigma_max(_loop_response(loop, h, np.array([w]))[:, :k, :k])[0]) - HALF_POWER

    grid = np.logspace(-4, math.log10(math.pi / h), 2000)
    values = _sigma_max(_loop_response(loop, h, grid)[:, :k, :k]) - HALF_POWER
    above = np.flatnonzero(values >= 0.0)
    if above.size == 0 or above[0] == 0:
        return float("nan")
    i = above[0]
    return float(brentq(level, grid[i - 1], grid[i], xtol=1e-12, rtol=1e-10))


# --------------------------------------------------------------------------- simulation set-up
@dataclass(frozen=True, eq=False)
class RungeKuttaPlant:
    """A nonlinear plant integrated by classical fixed-step RK4, ``ceil(h/max_step)`` steps per sample.

    The same ``measure``/``advance`` interface (and labels) as :class:`lpvgen.simulate.NonlinearPlant`,
    whose ``solve_ivp`` call per sample costs ~0.2 ms; this costs ~0.02 ms, which makes the 60 s runs of
    the claims affordable. With the pendulum's fastest mode near 5 rad/s and ``max_step = 1 ms`` the
    local error is ~(5e-3)^5/120 ≈ 3e-14 relative per step; ``tests/test_report.py`` compares it with
    the ``solve_ivp`` plant.

    Attributes
    ----------
    reference : NonlinearPlant
        The plant whose ``dynamics``, ``outputs`` and labels are used.
    max_step : float
        Largest integration step (s).
    """

    reference: sim.NonlinearPlant
    max_step: float = 1e-3

    @property
    def nx(self) -> int:
        """Number of states."""
        return self.reference.nx

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return self.reference.nu

    def __getattr__(self, name: str):
        if name in ("state_labels", "input_labels", "output_labels", "tracked_output", "ny"):
            return getattr(self.reference, name)
        raise AttributeError(name)

    def measure(self, x: np.ndarray, u_held: np.ndarray) -> np.ndarray:
        """``y = outputs(x)``."""
        return self.reference.measure(x, u_held)

    def advance(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """The state after holding ``u`` for ``h`` seconds (RK4)."""
        f = self.reference.dynamics
        u = np.array(u, dtype=float)
        steps = max(1, int(math.ceil(h / self.max_step - 1e-9)))
        dt = h / steps
        x = np.array(x, dtype=float)
        for _ in range(steps):
            k1 = f(x, u)
            k2 = f(x + 0.5 * dt * k1, u)
            k3 = f(x + 0.5 * dt * k2, u)
            k4 = f(x + dt * k3, u)
            x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x


class ScheduleOnChange:
    """Forwards to an :class:`~lpvgen.controller.LPVController`, calling ``set_period`` only when h changes.

    ``set_period`` is a pure function of h (α(h), then the blend), so skipping a repeat leaves the
    controller bit-for-bit as calling it would. A non-zero flag from either call disables the skip
    for the next sample. This removes the blend from every sample of a constant or piecewise-constant
    profile.
    """

    def __init__(self, controller):
        self.controller = controller
        self._last_h: float | None = None

    def reset(self) -> None:
        """Reset the controller."""
        self.controller.reset()
        self._last_h = None

    def set_period(self, h: float) -> int:
        """Schedule at ``h`` unless the last call had the same ``h`` and no flags."""
        if h == self._last_h:
            return 0
        flags = self.controller.set_period(h)
        self._last_h = h if flags == 0 else None
        return flags

    def output(self, v: np.ndarray) -> np.ndarray:
        """``u = C x + D v``."""
        return self.controller.output(v)

    def update(self, v: np.ndarray) -> int:
        """``x ← A x + B v``."""
        flags = self.controller.update(v)
        if flags:
            self._last_h = None
        return flags


def simulation_plant(design, kind: str = "nonlinear", fast: bool = True):
    """The plant of the closed-loop runs: the nonlinear pendulum, or the spec's linear plant.

    ``fast`` integrates the nonlinear pendulum by :class:`RungeKuttaPlant`; otherwise it is the
    ``solve_ivp`` plant of :func:`lpvgen.simulate.t_pendulum_plant`.

    Raises
    ------
    SpecError
        ``kind`` is unknown, or ``"nonlinear"`` for a spec without a nonlinear model.
    """
    require_tracking(design, "a closed-loop simulation")
    plant = design.spec.plant
    if kind not in PLANTS:
        raise SpecError(f"--plant {kind!r}: use one of {', '.join(PLANTS)}")
    if plant.model == "t_pendulum":
        params = t_pendulum.TPendulumParameters.from_overrides(plant.params)
        if kind == "linear":
            return sim.t_pendulum_plant(params, linear=True)
        return RungeKuttaPlant(sim.t_pendulum_plant(params)) if fast else sim.t_pendulum_plant(params)
    if kind == "nonlinear":
        raise SpecError("--plant nonlinear: the spec's plant is given by matrices, so only the linear "
                        "plant exists; use --plant linear or plant.model = \"t_pendulum\"")
    return sim.LinearPlant(plant.A, plant.B, plant.C, plant.D)


def default_plant_kind(design) -> str:
    """``"nonlinear"`` if the spec has a nonlinear model, else ``"linear"``."""
    return "nonlinear" if design.spec.plant is not None and design.spec.plant.model == "t_pendulum" \
        else "linear"


def period_profile(name: str, design, settings: ScenarioSettings = DEFAULT_SETTINGS,
                   period: float | None = None, seed: int | None = None) -> sim.PeriodProfile:
    """The named period profile over the design's range [h_min, h_max].

    ``constant``: ``period`` (default h_min); ``sine``: the Fig. 7 sinusoid; ``square``: h_min then
    h_max, ``settings.square_period_s``; ``random``: uniform levels held ``settings.random_hold_s``;
    ``jitter``: per-sample uniform in [h_min, h_max] around ``period`` (default the middle).
    """
    h_min, h_max = design.polytope.h_min, design.polytope.h_max
    if name not in PROFILES:
        raise SpecError(f"--profile {name!r}: use one of {', '.join(PROFILES)}")
    if period is not None and not (math.isfinite(period) and h_min <= period <= h_max):
        raise SpecError(f"--period {period!r}: must lie in the design's range [h_min, h_max] = "
                        f"[{h_min!r}, {h_max!r}] s")
    seed = settings.random_seed if seed is None else seed
    if seed < 0:
        raise SpecError(f"--seed {seed!r}: must be >= 0")
    if name == "constant":
        return sim.constant(h_min if period is None else period)
    if name == "sine":
        return sim.sine(h_min, h_max, settings.sine_omega)
    if name == "square":
        return sim.square(h_min, h_max, settings.square_period_s)
    if name == "random":
        return sim.random(h_min, h_max, seed, settings.random_hold_s)
    nominal = 0.5 * (h_min + h_max) if period is None else period
    return sim.jitter(nominal, min(nominal - h_min, h_max - nominal), seed)


def run_closed_loop(design, profile: sim.PeriodProfile, duration: float, plant_kind: str | None = None,
                    amplitude_rad: float = DEFAULT_SETTINGS.amplitude_rad,
                    reference_period_s: float = DEFAULT_SETTINGS.reference_period_s,
                    fast: bool = True) -> sim.SimulationResult:
    """One closed loop of ``design.controller`` with a square reference on every tracked signal.

    Parameters
    ----------
    design : Design
        A tracking design.
    profile : PeriodProfile
        The sampling-period profile.
    duration : float
        Length of the run (s).
    plant_kind : {"nonlinear", "linear"}, optional
        Default: nonlinear if the spec has a nonlinear model.
    amplitude_rad, reference_period_s : float
        The square reference (rad, s).
    fast : bool
        RK4 for the nonlinear plant and :class:`ScheduleOnChange` around the controller (both exact
        to rounding); False uses ``solve_ivp`` and the bare controller.
    """
    if not (math.isfinite(duration) and duration > 0.0):
        raise SpecError(f"--duration {duration!r}: must be a finite time > 0 (s)")
    if not (math.isfinite(amplitude_rad) and amplitude_rad > 0.0):
        raise SpecError(f"--amplitude {amplitude_rad!r}: must be a finite level > 0 (rad)")
    if not (math.isfinite(reference_period_s) and reference_period_s > 0.0):
        raise SpecError(f"--reference-period {reference_period_s!r}: must be a finite time > 0 (s)")
    plant = simulation_plant(design, plant_kind or default_plant_kind(design), fast)
    controller = ScheduleOnChange(design.controller) if fast else design.controller
    channels = design.spec.problem.tracked.shape[0]
    reference = sim.square_reference(amplitude_rad, reference_period_s, channels)
    labels = None if channels == 1 and getattr(plant, "tracked_output", None) is not None else \
        tuple(f"r{i} [-]" for i in range(channels))
    return sim.simulate(plant, controller, profile, duration, reference, reference_labels=labels)


# --------------------------------------------------------------------------- scenarios
@dataclass(frozen=True, eq=False)
class Scenarios:
    """The runs behind the measured claims and Figs. 7-8 (all with the square θ reference).

    Attributes
    ----------
    settings : ScenarioSettings
        What was run.
    plant_kind : str
        ``"nonlinear"`` or ``"linear"``.
    runs : dict of str to SimulationResult
        ``constant_h_min``, ``constant_h_max`` (one reference period each), ``sine``, ``square``,
        ``random`` (``settings.stability_duration_s`` each) and ``large_amplitude`` (constant
        h_max, one reference period at ``settings.large_amplitude_rad``).
    """

    settings: ScenarioSettings
    plant_kind: str
    runs: dict = field(default_factory=dict)


def _scenario_jobs(design, settings: ScenarioSettings) -> list[tuple[str, str, float | None, float, float]]:
    """``(name, profile, period, duration, amplitude)`` of each run, longest first."""
    p = design.polytope
    long, ref = settings.stability_duration_s, settings.reference_period_s
    return [("sine", "sine", None, long, settings.amplitude_rad),
            ("square", "square", None, long, settings.amplitude_rad),
            ("random", "random", None, long, settings.amplitude_rad),
            ("constant_h_min", "constant", p.h_min, ref, settings.amplitude_rad),
            ("constant_h_max", "constant", p.h_max, ref, settings.amplitude_rad),
            ("large_amplitude", "constant", p.h_max, ref, settings.large_amplitude_rad)]


def _run_job(design, settings: ScenarioSettings, plant_kind: str, job) -> sim.SimulationResult:
    name, profile_name, period, duration, amplitude = job
    profile = period_profile(profile_name, design, settings, period=period)
    log.info("simulating %s (%s plant, %g s)", name, plant_kind, duration)
    return run_closed_loop(design, profile, duration, plant_kind, amplitude, settings.reference_period_s)


def run_scenarios(design, settings: ScenarioSettings = DEFAULT_SETTINGS, plant_kind: str | None = None,
                  workers: int | None = None) -> Scenarios:
    """Run every scenario of :class:`Scenarios`, in parallel processes.

    Parameters
    ----------
    design : Design
        A tracking design.
    settings : ScenarioSettings
        Reference, profiles and durations.
    plant_kind : {"nonlinear", "linear"}, optional
        Default: nonlinear if the spec has a nonlinear model.
    workers : int, optional
        Number of processes; default ``os.cpu_count()`` (at most one per run). 1 runs in-process.
    """
    require_tracking(design, "the closed-loop scenarios")
    plant_kind = plant_kind or default_plant_kind(design)
    jobs = _scenario_jobs(design, settings)
    workers = min(len(jobs), workers or os.cpu_count() or 1)
    if workers <= 1:
        results = [_run_job(design, settings, plant_kind, job) for job in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(_run_job, design, settings, plant_kind, job) for job in jobs]
            results = [future.result() for future in futures]
    runs = {job[0]: result for job, result in zip(jobs, results, strict=True)}
    return Scenarios(settings, plant_kind, runs)


# --------------------------------------------------------------------------- measured claims
def _tracked(design, result: sim.SimulationResult) -> np.ndarray:
    """The tracked signal ``M x`` of a run, shape (K, k)."""
    return result.x @ design.spec.problem.tracked.T


def _step_settling(design, result: sim.SimulationResult, settings: ScenarioSettings) -> float:
    """Settling time (s) of the first tracked signal after the step at half the reference period."""
    t_step = 0.5 * settings.reference_period_s
    segment = (result.t >= t_step) & (result.t < settings.reference_period_s)
    target = float(result.r[segment][0, 0])
    return sim.settling_time(result.t[segment], _tracked(design, result)[segment, 0], target,
                             settings.settling_band)


def _linear_settling(design, h: float, settings: ScenarioSettings) -> float:
    """The same settling time for the frozen linear loop (exact ZOH plant), for comparison."""
    A, B, C, _ = frozen_loop(design, h)
    k = design.spec.problem.tracked.shape[0]
    m = design.spec.plant.B.shape[1]
    steps = int(math.ceil(settings.reference_period_s / h))
    t = np.arange(steps) * h
    r = np.where(np.fmod(t, settings.reference_period_s) < 0.5 * settings.reference_period_s,
                 settings.amplitude_rad, -settings.amplitude_rad)
    x = np.zeros(A.shape[0])
    y = np.empty(steps)
    B_r = B[:, :k].sum(axis=1)
    C_y = C[k + m]
    for i in range(steps):
        y[i] = C_y @ x
        x = A @ x + B_r * r[i]
    segment = t >= 0.5 * settings.reference_period_s
    return sim.settling_time(t[segment], y[segment], float(r[segment][0]), settings.settling_band)


def _switch_increments(result: sim.SimulationResult) -> dict:
    """Largest ``|Δu|`` at the period switches of a run against the largest anywhere else.

    At a switch sample ``k`` (``h_k ≠ h_{k−1}``) the output ``u_k`` is the input-filter state, which
    the previous period computed; the new matrices act from ``u_{k+1}``. So the increments "at a
    switch" are ``u_k − u_{k−1}`` and ``u_{k+1} − u_k``.
    """
    du = np.max(np.abs(np.diff(result.u, axis=0)), axis=1)  # du[k-1] = |u_k − u_{k−1}|
    switches = np.flatnonzero(np.diff(result.h) != 0.0) + 1
    at_switch = np.zeros(du.shape, dtype=bool)
    for k in switches:
        at_switch[max(k - 1, 0):min(k + 1, du.size)] = True
    local = []
    for k in switches:  # the quiet second before each switch, at the old period
        window = (result.t >= result.t[k] - 1.0) & (result.t < result.t[k])
        local.append(float(np.max(du[window[1:]], initial=0.0)))
    return {
        "switch_times_s": [float(result.t[k]) for k in switches],
        "max_du_at_switch_N": float(np.max(du[at_switch], initial=0.0)),
        "max_du_elsewhere_N": float(np.max(du[~at_switch], initial=0.0)),
        "max_du_second_before_switch_N": float(max(local, default=0.0)),
        "holds": bool(np.max(du[at_switch], initial=0.0) <= np.max(du[~at_switch], initial=0.0)),
    }


def _stability(design, result: sim.SimulationResult, settings: ScenarioSettings, amplitude: float) -> dict:
    """Bounded and still tracking: ``max|θ| <= bound_factor·A`` and every step settled in its half period."""
    tracked = _tracked(design, result)
    finite = bool(np.all(np.isfinite(result.x)))
    peak = float(np.max(np.abs(tracked), initial=0.0)) if finite else float("inf")
    half = 0.5 * settings.reference_period_s
    worst_error = 0.0
    for j in range(int(math.floor(result.t[-1] / half + 1e-9))):
        segment = (result.t >= j * half) & (result.t < (j + 1) * half)
        if not np.any(segment):
            continue
        step = 2.0 * amplitude if j > 0 else amplitude
        error = float(np.max(np.abs(tracked[segment][-1] - result.r[segment][-1]))) / step
        worst_error = max(worst_error, error)
    bounded = finite and not result.diverged and peak <= settings.bound_factor * amplitude
    return {
        "duration_s": float(result.t[-1] + result.h[-1]), "samples": int(result.t.size),
        "diverged": bool(result.diverged), "max_abs_tracked": peak,
        "max_abs_state": float(np.max(np.abs(result.x))) if finite else float("inf"),
        "max_abs_u_N": float(np.max(np.abs(result.u))),
        "worst_end_of_step_error_relative": worst_error,
        "bounded": bool(bounded),
        "holds": bool(bounded and worst_error <= settings.settling_band),
    }


def measure_claims(design, scenarios: Scenarios | None = None, settings: ScenarioSettings = DEFAULT_SETTINGS,
                   workers: int | None = None) -> dict:
    """Measure the paper's qualitative claims of §V.D-E on the design (a JSON-ready dict).

    * ``settling``: the settling time grows with h (constant h_min vs h_max); its ratio is reported
      next to the specified bandwidth ratio h_max/h_min (the weight's ω_S scales with f = 1/h);
    * ``bandwidth``: the −3 dB bandwidth of ``S_e`` at h_min and h_max and their ratio;
    * ``switching``: under the square period profile, the largest ``|Δu|`` at a switch does not
      exceed the largest anywhere else (no abrupt transient);
    * ``stability``: bounded state (``max|θ| <= bound_factor·A``) and every reference step settled
      within its half period, under the sinusoidal, square and random profiles;
    * ``large_amplitude``: the constant-h_max run at ``settings.large_amplitude_rad`` (informational).

    Every entry with a ``holds`` key states the criterion in the docstring of the helper that made it.

    Parameters
    ----------
    design : Design
        A tracking design.
    scenarios : Scenarios, optional
        Runs from :func:`run_scenarios`; made here if not given.
    settings : ScenarioSettings
        Used when ``scenarios`` is not given.
    workers : int, optional
        Passed to :func:`run_scenarios`.
    """
    scenarios = scenarios or run_scenarios(design, settings, workers=workers)
    settings, runs = scenarios.settings, scenarios.runs
    p = design.polytope
    fast = _step_settling(design, runs["constant_h_min"], settings)
    slow = _step_settling(design, runs["constant_h_max"], settings)
    lin_fast = _linear_settling(design, p.h_min, settings)
    lin_slow = _linear_settling(design, p.h_max, settings)
    w_fast, w_slow = sensitivity_bandwidth(design, p.h_min), sensitivity_bandwidth(design, p.h_max)
    expected = p.h_max / p.h_min
    return {
        "plant": scenarios.plant_kind,
        "settings": asdict(settings),
        "settling": {
            "h_min_s": p.h_min, "h_max_s": p.h_max, "band": settings.settling_band,
            "step_time_s": 0.5 * settings.reference_period_s,
            "at_h_min_s": fast, "at_h_max_s": slow, "ratio": _ratio(slow, fast),
            "linear_at_h_min_s": lin_fast, "linear_at_h_max_s": lin_slow,
            "linear_ratio": _ratio(lin_slow, lin_fast), "specified_ratio": expected,
            "holds": bool(math.isfinite(slow) and math.isfinite(fast) and slow > fast),
        },
        "bandwidth": {
            "at_h_min_rad_s": w_fast, "at_h_max_rad_s": w_slow, "ratio": _ratio(w_fast, w_slow),
            "specified_ratio": expected,
            "holds": bool(math.isfinite(w_fast) and math.isfinite(w_slow) and w_fast > w_slow),
        },
        "switching": _switch_increments(runs["square"]),
        "stability": {name: _stability(design, runs[name], settings, settings.amplitude_rad)
                      for name in ("sine", "square", "random")},
        "large_amplitude": {"amplitude_rad": settings.large_amplitude_rad, "h_s": p.h_max,
                            **_stability(design, runs["large_amplitude"], settings,
                                         settings.large_amplitude_rad),
                            "settling_s": _step_settling(design, runs["large_amplitude"], settings)},
    }


def _ratio(numerator: float, denominator: float) -> float:
    if not (math.isfinite(numerator) and math.isfinite(denominator)) or denominator == 0.0:
        return float("nan")
    return numerator / denominator


def claims_hold(claims: dict) -> dict[str, bool]:
    """The verdict of each claim: ``settling``, ``bandwidth``, ``switching`` and one per profile."""
    verdict = {name: bool(claims[name]["holds"]) for name in ("settling", "bandwidth", "switching")}
    verdict.update({f"stability_{name}": bool(entry["holds"]) for name, entry in claims["stability"].items()})
    return verdict


# --------------------------------------------------------------------------- figures
def _new_figure(width: float, height: float):
    """A matplotlib Figure on its own Agg canvas (no pyplot, no global backend state)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def _ms(h: float) -> str:
    return f"{1e3 * h:.4g} ms"


def figure_periods(design) -> tuple[float, float, float]:
    """The frozen periods of Fig. 6: h_min, the middle of the range and h_max (s)."""
    p = design.polytope
    return p.h_min, 0.5 * (p.h_min + p.h_max), p.h_max


def taylor_error_figure(design, orders: Sequence[int] = TAYLOR_ORDERS, num_periods: int = 41):
    """Fig. 5: J_N (eq. 12) over h for each Taylor order, in dB, for the design's plant and range."""
    require_tracking(design, "Fig. 5")
    plant, p = design.spec.plant, design.polytope
    figure = _new_figure(7.0, 4.2)
    axis = figure.add_subplot()
    for order in orders:
        periods, errors = approximation_error(plant.A, plant.B, plant.C, plant.D, p.h_min, p.h_max, order,
                                              p.h0, num_periods)
        keep = errors > 0.0  # J_N = 0 at h = h0
        style = dict(linewidth=2.4) if order == p.order else dict(linewidth=1.2)
        label = f"N = {order}" + (" (design)" if order == p.order else "")
        axis.plot(1e3 * periods[keep], gain_db(errors[keep]), marker=".", label=label, **style)
    axis.set_xlabel("sampling period h [ms]")
    axis.set_ylabel(r"$\|G_{exact}(h) - G_{Taylor,N}(h)\|_\infty$ [dB]")
    axis.set_title(f"Fig. 5 — Taylor approximation error, h0 = {_ms(p.h0)} (eq. 12)")
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(loc="lower right", fontsize="small")
    axis.set_xlim(1e3 * p.h_min, 1e3 * p.h_max)
    return figure


def sensitivity_figure(design, periods: Sequence[float] | None = None, augmented=None):
    """Fig. 6: ``S_e``, ``S_u·K1`` and ``M·S_y·G`` at frozen h, in dB over rad/s up to π/h.

    Solid: the frozen loop (exact ZOH plant, implemented controller). Dashed: the bounds that the
    certified γ puts on each (γ/|W_e| and γ·M_U). The −3 dB line and the ``S_e`` bandwidths are marked.
    """
    from .augment import build_augmented_plant

    require_tracking(design, "Fig. 6")
    augmented = augmented or build_augmented_plant(design.spec)
    periods = figure_periods(design) if periods is None else tuple(periods)
    figure = _new_figure(8.0, 9.0)
    axes = figure.subplots(3, 1, sharex=True)
    colours = ["tab:blue", "tab:green", "tab:red", "tab:purple", "tab:orange"]
    lowest = -60.0
    for i, h in enumerate(periods):
        colour = colours[i % len(colours)]
        s = sensitivities(design, h, augmented=augmented)
        w = s.frequencies
        axes[0].semilogx(w, gain_db(s.S_e), color=colour, label=f"h = {_ms(h)}")
        axes[0].semilogx(w, gain_db(s.error_template), "--", color=colour, linewidth=0.9)
        bandwidth = sensitivity_bandwidth(design, h)
        if math.isfinite(bandwidth):
            axes[0].plot([bandwidth], [gain_db(HALF_POWER)], "o", color=colour)
            axes[0].annotate(f"{bandwidth:.3g} rad/s", (bandwidth, gain_db(HALF_POWER)),
                             textcoords="offset points", xytext=(4, -12 - 10 * i), color=colour,
                             fontsize="small")
        axes[1].semilogx(w, gain_db(s.S_u_K1), color=colour, label=f"h = {_ms(h)}")
        axes[1].axhline(gain_db(s.control_template), linestyle="--", color=colour, linewidth=0.9)
        axes[2].semilogx(w, gain_db(s.M_S_y_G), color=colour, label=f"h = {_ms(h)}")
        axes[2].semilogx(w, gain_db(s.error_template), "--", color=colour, linewidth=0.9)
        lowest = min(lowest, float(np.min(gain_db(s.M_S_y_G))))
    axes[0].axhline(gain_db(HALF_POWER), color="grey", linewidth=0.8, linestyle=":")
    axes[0].set_ylabel(r"$|S_e|$ = |e/r| [dB]")
    axes[0].set_title("Fig. 6 — sensitivity functions at frozen h (exact ZOH plant, implemented K(h))")
    axes[1].set_ylabel(r"$|S_u K_1|$ = |u/r| [dB N/rad]")
    axes[2].set_ylabel(r"$|M S_y G|$ = |θ/$d_u$| [dB rad/N]")
    axes[2].set_xlabel("ω [rad/s] (each curve up to its Nyquist frequency π/h)")
    axes[2].set_ylim(max(lowest - 5.0, -140.0), None)
    from matplotlib.lines import Line2D

    bound = Line2D([], [], color="black", linestyle="--", linewidth=0.9)
    texts = (r"bound $\gamma/|W_e|$", r"bound $\gamma M_U$", r"bound $\gamma/|W_e|$")
    for axis, text, where in zip(axes, texts, ("lower right", "lower left", "lower left"), strict=True):
        handles, labels = axis.get_legend_handles_labels()
        axis.legend(handles + [bound], labels + [text], loc=where, fontsize="small")
        axis.grid(True, which="both", alpha=0.3)
    return figure


def response_figure(result: sim.SimulationResult, title: str):
    """Figs. 7-8: tracked output and its reference, the other outputs, u and h against time.

    Period switches (a change of h between two samples larger than 10 % of the range) are marked
    by thin vertical lines.
    """
    tracked = [i for i, label in enumerate(result.output_labels) if label in result.reference_labels]
    others = [i for i in range(len(result.output_labels)) if i not in tracked]
    unmatched = [j for j, label in enumerate(result.reference_labels) if label not in result.output_labels]
    panels = len(tracked) + len(others) + (1 if unmatched else 0) + 2
    figure = _new_figure(8.0, 1.9 * panels + 0.6)
    axes = figure.subplots(panels, 1, sharex=True)
    row = 0
    for i in tracked:
        label = result.output_labels[i]
        j = result.reference_labels.index(label)
        axes[row].step(result.t, result.r[:, j], where="post", color="tab:orange", linestyle="--",
                       linewidth=1.0, label="reference")
        axes[row].plot(result.t, result.y[:, i], color="tab:blue", label=label.split(" ")[0])
        axes[row].set_ylabel(label)
        axes[row].legend(loc="best", fontsize="small")
        row += 1
    if unmatched:
        for j in unmatched:
            axes[row].step(result.t, result.r[:, j], where="post", label=result.reference_labels[j])
        axes[row].set_ylabel("references")
        axes[row].legend(loc="upper right", fontsize="small")
        row += 1
    for i in others:
        axes[row].plot(result.t, result.y[:, i], color="tab:green")
        axes[row].set_ylabel(result.output_labels[i])
        row += 1
    for i in range(len(result.input_labels)):
        axes[row].step(result.t, result.u[:, i], where="post", linewidth=0.9, color="tab:red")
    axes[row].set_ylabel(", ".join(result.input_labels))
    row += 1
    axes[row].step(result.t, 1e3 * result.h, where="post", color="black", label="h")
    axes[row].set_ylabel("h [ms]")
    axes[row].set_xlabel("t [s]")
    span = float(np.max(result.h) - np.min(result.h)) if result.h.size else 0.0
    switches = np.flatnonzero(np.abs(np.diff(result.h)) > 0.1 * span) + 1 if span > 0.0 else []
    for n, k in enumerate(switches):
        for axis in axes:
            axis.axvline(result.t[k], color="grey", linewidth=0.7, linestyle=":",
                         label="period switch" if (axis is axes[-1] and n == 0) else None)
    if len(switches):
        axes[-1].legend(loc="upper right", fontsize="small")
    for axis in axes:
        axis.grid(True, alpha=0.3)
    if result.t.size:
        axes[-1].set_xlim(0.0, float(result.t[-1] + result.h[-1]))
    figure.suptitle(title + ("  [diverged: run stopped early]" if result.diverged else ""))
    return figure


def write_png(figure, path: str | os.PathLike, dpi: int = 100) -> Path:
    """Save a figure as PNG atomically (temporary file in the same folder, then a rename)."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise SpecError(f"{path}: the folder {folder} does not exist; create it or choose another path")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as handle:
            figure.savefig(handle, format="png", dpi=dpi)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


# --------------------------------------------------------------------------- summary
def _fmt(value: float, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}g}"


def _seconds(value: float) -> str:
    return "not settled" if math.isinf(value) else f"{_fmt(value)} s"


def frequency_table(design, augmented=None) -> list[dict]:
    """Per frozen h of Fig. 6: S_e bandwidth, |S_e| at 1e-3 rad/s, peaks of S_u·K1 and M·S_y·G (dB)."""
    rows = []
    for h in figure_periods(design):
        s = sensitivities(design, h, augmented=augmented)
        rows.append({"h_s": h, "bandwidth_rad_s": sensitivity_bandwidth(design, h),
                     "S_e_low_frequency_dB": float(gain_db(s.S_e[0])),
                     "S_e_peak_dB": float(gain_db(np.max(s.S_e))),
                     "S_u_K1_peak_dB": float(gain_db(np.max(s.S_u_K1))),
                     "M_S_y_G_peak_dB": float(gain_db(np.max(s.M_S_y_G)))})
    return rows


def summary_markdown(design, claims: dict, frequency_rows: list[dict] | None = None) -> str:
    """``summary.md``: γ, the vertices ω_i, the certificate, Fig. 6 figures of merit and the claims."""
    p, g, c = design.polytope, design.gamma, design.certificate
    s = claims["settings"]
    lines = [
        f"# {design.name}: design report",
        "",
        f"lpvgen {design.lpvgen_version}; spec sha256 `{design.spec.sha256}`; "
        f"solver {design.solver['name']}.",
        "",
        "## γ (H∞ level of eq. 43)",
        "",
        "| γ_opt (solver) | γ_opt (verified) | γ back-off | γ_certified |",
        "|---|---|---|---|",
        f"| {g['optimal']:.6g} | {g.get('optimal_verified', float('nan')):.6g} | {g['backoff']:.6g} "
        f"| {g['certified']:.6g} |",
        "",
        f"## Polytope: {p.kind}, Taylor order N = {p.order}, {p.num_vertices} vertices",
        "",
        f"h ∈ [{_ms(p.h_min)}, {_ms(p.h_max)}], h0 = {_ms(p.h0)}; ω_i = (δ, δ², …, δ^N) with "
        "δ = h − h0 (s^j).",
        "",
        "| i | " + " | ".join(f"ω_i,{j + 1} (s^{j + 1})" for j in range(p.order)) + " |",
        "|---|" + "---|" * p.order,
    ]
    lines += [f"| {i + 1} | " + " | ".join(f"{v:.6g}" for v in vertex) + " |"
              for i, vertex in enumerate(p.vertices)]
    lines += [
        "",
        "## Certificate",
        "",
        f"- passed: {c['passed']}" + (f" (failures: {'; '.join(c['failures'])})" if c["failures"] else ""),
        f"- γ_certified = {c['gamma_certified']:.6g} (common-Lyapunov closed-loop LMI at every vertex; "
        f"synthesis claimed {c['gamma_claimed']:.6g})",
        f"- frozen-h H∞ norm with the exact ZOH plant: max {c['hinf_exact_max']:.6g} at h = "
        f"{_ms(c['hinf_exact_worst_period'])} over {c['num_periods']} periods (excess over γ_certified "
        f"{100 * c['excess']:.3g} %); Taylor model max {c['hinf_taylor_max']:.6g}",
        f"- spectral radius: vertices ≤ {max(c['vertex_spectral_radii']):.9f}, exact-plant grid "
        f"{c['grid_spectral_radius']:.9f}, implemented loop {c['implemented_spectral_radius']:.9f}",
        f"- smallest eigenvalue of the (congruent) Lyapunov matrix: {c['lyapunov_min_eigenvalue']:.3g}",
        "",
    ]
    if frequency_rows:
        lines += [
            "## Frequency domain (Fig. 6, frozen h, exact ZOH plant, implemented controller)",
            "",
            "| h | S_e bandwidth (rad/s) | S_e at 1e-3 rad/s (dB) | S_e peak (dB) | S_u·K1 peak (dB) "
            "| M·S_y·G peak (dB) |",
            "|---|---|---|---|---|---|",
        ]
        lines += [f"| {_ms(r['h_s'])} | {_fmt(r['bandwidth_rad_s'])} | {r['S_e_low_frequency_dB']:.1f} "
                  f"| {r['S_e_peak_dB']:.1f} | {r['S_u_K1_peak_dB']:.1f} | {r['M_S_y_G_peak_dB']:.1f} |"
                  for r in frequency_rows]
        lines += ["", "Paper (§V.D): S_e below −46 dB at low frequency, bandwidth 0.4 → 1.2 rad/s (ratio 3), "
                  "S_u·K1 peak 1.2 → 10.8 dB. Our plant parameters and filter differ "
                  "(docs/numerics.md §1, §6).", ""]
    st, bw, sw = claims["settling"], claims["bandwidth"], claims["switching"]
    lines += [
        f"## Measured claims ({claims['plant']} plant, closed loop)",
        "",
        f"Reference: square θ reference ±{s['amplitude_rad']:g} rad, period {s['reference_period_s']:g} s "
        f"(steps every {0.5 * s['reference_period_s']:g} s). Settling: {100 * st['band']:g} % band around "
        f"the reference, measured on the step at t = {st['step_time_s']:g} s (+A → −A).",
        "",
        f"1. **Settling time grows with h** — {'holds' if st['holds'] else 'DOES NOT HOLD'}: "
        f"{_seconds(st['at_h_min_s'])} at {_ms(st['h_min_s'])}, {_seconds(st['at_h_max_s'])} at "
        f"{_ms(st['h_max_s'])}, ratio {_fmt(st['ratio'], 3)} (specified bandwidth ratio "
        f"{st['specified_ratio']:.3g}). Linear plant, same loop: {_seconds(st['linear_at_h_min_s'])} and "
        f"{_seconds(st['linear_at_h_max_s'])}, ratio {_fmt(st['linear_ratio'], 3)}.",
        f"2. **S_e bandwidth scales with f = 1/h** — {'holds' if bw['holds'] else 'DOES NOT HOLD'} "
        f"(decreases with h): {_fmt(bw['at_h_min_rad_s'])} rad/s at {_ms(st['h_min_s'])}, "
        f"{_fmt(bw['at_h_max_rad_s'])} rad/s at {_ms(st['h_max_s'])}, ratio {_fmt(bw['ratio'], 3)} "
        f"(specified {bw['specified_ratio']:.3g}).",
        f"3. **No abrupt transient at period switches** (square profile, h {_ms(p.h_min)} ↔ {_ms(p.h_max)} "
        f"every {0.5 * s['square_period_s']:g} s) — {'holds' if sw['holds'] else 'DOES NOT HOLD'}: largest "
        f"|Δu| at a switch {sw['max_du_at_switch_N']:.3g} N vs {sw['max_du_elsewhere_N']:.3g} N elsewhere "
        f"(largest in the second before a switch: {sw['max_du_second_before_switch_N']:.3g} N); switches "
        f"at t = {', '.join(f'{t:.4g}' for t in sw['switch_times_s'])} s.",
        f"4. **Stable under varying h** ({s['stability_duration_s']:g} s each; bounded: max|θ| ≤ "
        f"{s['bound_factor']:g}·A and no divergence; tracking: every step within the band at the end of "
        "its half period):",
        "",
        "| profile | holds | max abs θ (rad) | max abs state entry (SI) | max abs u (N) "
        "| worst end-of-step error / step |",
        "|---|---|---|---|---|---|",
    ]
    for name, entry in claims["stability"].items():
        lines.append(f"| {name} | {entry['holds']} | {entry['max_abs_tracked']:.4g} | "
                     f"{entry['max_abs_state']:.4g} | {entry['max_abs_u_N']:.4g} | "
                     f"{entry['worst_end_of_step_error_relative']:.3g} |")
    large = claims["large_amplitude"]
    lines += [
        "",
        f"Region of attraction (informational): at constant {_ms(large['h_s'])} with ±"
        f"{large['amplitude_rad']:g} rad the loop is "
        + ("bounded" if large["bounded"] else "**not** bounded") +
        f" (max|θ| = {large['max_abs_tracked']:.3g} rad, max|u| = {large['max_abs_u_N']:.3g} N, settling: "
        f"{_seconds(large['settling_s'])}).",
        "",
        "## Figures",
        "",
        "- `fig5_taylor_error.png`: J_N (eq. 12) over h for N = 1…5, in dB.",
        "- `fig6_sensitivities.png`: S_e, S_u·K1, M·S_y·G at h_min, mid-range, h_max (solid) with the "
        "bounds from γ (dashed).",
        f"- `fig7_sine_period.png`: the loop under the sinusoidal period ({s['sine_omega']:g} rad/s).",
        f"- `fig8_square_period.png`: the loop under the square period ({s['square_period_s']:g} s).",
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- the report folder
def check_output_folder(outdir: Path) -> None:
    """Raise SpecError unless ``outdir`` can become a report folder (new, empty, or an old report)."""
    outdir = Path(outdir)
    parent = outdir.parent if str(outdir.parent) else Path(".")
    if not parent.is_dir():
        raise SpecError(f"-o {outdir}: the parent folder {parent} does not exist; create it or "
                        "choose another -o")
    if outdir.exists():
        if not outdir.is_dir():
            raise SpecError(f"-o {outdir}: exists and is not a folder; choose another -o")
        foreign = sorted(entry.name for entry in outdir.iterdir() if entry.name not in REPORT_FILES)
        if foreign:
            listed = ", ".join(foreign[:3]) + (", …" if len(foreign) > 3 else "")
            raise SpecError(f"-o {outdir}: holds files that are not part of a report ({listed}); "
                            "choose a new or empty folder")


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _replace_folder(new: Path, outdir: Path) -> None:
    """Move ``new`` to ``outdir``; an existing report folder is swapped out, then removed."""
    if not outdir.exists():
        new.rename(outdir)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.old.", dir=outdir.parent))
    old.rmdir()
    outdir.rename(old)
    try:
        new.rename(outdir)
    except BaseException:
        old.rename(outdir)
        raise
    shutil.rmtree(old, ignore_errors=True)


def write_report(design, outdir: str | os.PathLike, scenarios: Scenarios | None = None,
                 claims: dict | None = None, dpi: int = 100, workers: int | None = None) -> dict:
    """Write the report folder: Figs. 5-8, ``summary.md`` and ``claims.json``, atomically.

    Everything is written into a temporary folder beside ``outdir``, which is then renamed to it.
    An existing ``outdir`` is replaced only if it holds nothing but report files.

    Parameters
    ----------
    design : Design
        A tracking design.
    outdir : path
        The report folder.
    scenarios : Scenarios, optional
        Runs from :func:`run_scenarios` (made here if not given).
    claims : dict, optional
        From :func:`measure_claims` on the same scenarios (made here if not given).
    dpi : int
        Resolution of the PNGs.
    workers : int, optional
        Processes for the simulations.

    Returns
    -------
    dict
        The measured claims.
    """
    from .augment import build_augmented_plant

    require_tracking(design, "the report")
    outdir = Path(outdir)
    check_output_folder(outdir)
    scenarios = scenarios or run_scenarios(design, workers=workers)
    claims = claims or measure_claims(design, scenarios)
    augmented = build_augmented_plant(design.spec)
    settings = scenarios.settings
    parent = outdir.parent if str(outdir.parent) else Path(".")
    temporary = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.", dir=parent))
    temporary.chmod(0o777 & ~_umask())  # mkdtemp makes it 0700; the report is an ordinary folder
    try:
        log.info("drawing the figures into %s", temporary)
        amplitude = f"±{settings.amplitude_rad:g} rad square θ reference"
        figures = {
            "fig5_taylor_error.png": taylor_error_figure(design),
            "fig6_sensitivities.png": sensitivity_figure(design, augmented=augmented),
            "fig7_sine_period.png": response_figure(
                scenarios.runs["sine"], f"Fig. 7 — {scenarios.plant_kind} T pendulum, sinusoidal period "
                f"({settings.sine_omega:g} rad/s), {amplitude}"),
            "fig8_square_period.png": response_figure(
                scenarios.runs["square"], f"Fig. 8 — {scenarios.plant_kind} T pendulum, square period "
                f"({settings.square_period_s:g} s), {amplitude}"),
        }
        for name, figure in figures.items():
            figure.savefig(temporary / name, format="png", dpi=dpi)
        rows = frequency_table(design, augmented)
        (temporary / "summary.md").write_text(summary_markdown(design, claims, rows), encoding="utf-8")
        (temporary / "claims.json").write_text(json.dumps({"claims": claims, "frequency": rows}, indent=1)
                                               + "\n", encoding="utf-8")
        _replace_folder(temporary, outdir)
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise
    return claims
