"""The paper's qualitative claims (§V.D-E), measured on a design: a JSON-ready dict, and its verdicts.

Every claim is generic (any plant): the settling time grows with h (constant h_min against h_max),
the −3 dB bandwidth of ``S_e`` falls with h, a period switch gives no larger control increment than
the run elsewhere, and the loop stays bounded and tracking under each varying-period profile.
:func:`failed_claims` says in one line each what failed; ``lpvgen report --check`` exits 3 on any.
"""

import math
from dataclasses import asdict

import numpy as np

from lpvgen.analysis.frequency import frozen_loop, sensitivity_bandwidth
from lpvgen.analysis.metrics import settling_time
from lpvgen.analysis.result import SimulationResult
from lpvgen.analysis.scenarios import Scenarios, run_scenarios
from lpvgen.analysis.settings import ScenarioSettings


def claim_units(design) -> dict[str, str]:
    """The units the claims are measured in: ``tracked`` (the reference's) and ``input`` (u's).

    Several tracked signals or inputs with different units give "".
    """
    signals = design.spec.signals

    def common(group) -> str:
        units = {s.unit for s in group}
        return units.pop() if len(units) == 1 else ""

    return {"tracked": common(signals.tracked), "input": common(signals.inputs)}


def _step_settling(design, result: SimulationResult, settings: ScenarioSettings) -> float:
    """Settling time (s) of the first tracked signal after the step at half the reference period."""
    t_step = 0.5 * settings.reference_period_s
    segment = (result.t >= t_step) & (result.t < settings.reference_period_s)
    target = float(result.r[segment][0, 0])
    return settling_time(result.t[segment], result.tracked[segment, 0], target,
                             settings.settling_band)


def _linear_settling(design, h: float, settings: ScenarioSettings) -> float:
    """The same settling time for the frozen linear loop (exact ZOH plant), for comparison."""
    A, B, C, _ = frozen_loop(design, h)
    k = design.spec.problem.tracked.shape[0]
    m = design.spec.plant.B.shape[1]
    steps = int(math.ceil(settings.reference_period_s / h))
    t = np.arange(steps) * h
    r = np.where(np.fmod(t, settings.reference_period_s) < 0.5 * settings.reference_period_s,
                 settings.amplitude, -settings.amplitude)
    x = np.zeros(A.shape[0])
    y = np.empty(steps)
    B_r = B[:, :k].sum(axis=1)
    C_y = C[k + m]
    for i in range(steps):
        y[i] = C_y @ x
        x = A @ x + B_r * r[i]
    segment = t >= 0.5 * settings.reference_period_s
    return settling_time(t[segment], y[segment], float(r[segment][0]), settings.settling_band)


def _switch_increments(result: SimulationResult) -> dict:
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
        "max_du_at_switch": float(np.max(du[at_switch], initial=0.0)),
        "max_du_elsewhere": float(np.max(du[~at_switch], initial=0.0)),
        "max_du_second_before_switch": float(max(local, default=0.0)),
        "holds": bool(np.max(du[at_switch], initial=0.0) <= np.max(du[~at_switch], initial=0.0)),
    }


def _stability(design, result: SimulationResult, settings: ScenarioSettings, amplitude: float) -> dict:
    """Bounded and tracking: ``max|tracked| <= bound_factor·A``, every step settled in its half period."""
    tracked = result.tracked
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
        "max_abs_u": float(np.max(np.abs(result.u))),
        "worst_end_of_step_error_relative": worst_error,
        "bounded": bool(bounded),
        "holds": bool(bounded and worst_error <= settings.settling_band),
    }


def measure_claims(design, scenarios: Scenarios | None = None, settings: ScenarioSettings | None = None,
                   workers: int | None = None) -> dict:
    """Measure the paper's qualitative claims of §V.D-E on the design (a JSON-ready dict).

    * ``settling``: the settling time grows with h (constant h_min vs h_max); its ratio is reported
      next to the specified bandwidth ratio h_max/h_min (the weight's ω_S scales with f = 1/h);
    * ``bandwidth``: the −3 dB bandwidth of ``S_e`` at h_min and h_max and their ratio;
    * ``switching``: under the square period profile, the largest ``|Δu|`` at a switch does not
      exceed the largest anywhere else (no abrupt transient);
    * ``stability``: bounded state (``max|tracked| <= bound_factor·A``) and every reference step settled
      within its half period, under the sinusoidal, square and random profiles;
    * ``large_amplitude``: the constant-h_max run at ``settings.large_amplitude`` (informational).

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
        "units": claim_units(design),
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
        "stability": {name: _stability(design, runs[name], settings, settings.amplitude)
                      for name in ("sine", "square", "random")},
        "large_amplitude": {"amplitude": settings.large_amplitude, "h_s": p.h_max,
                            **_stability(design, runs["large_amplitude"], settings,
                                         settings.large_amplitude),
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


def _seconds(value: float) -> str:
    return "not settled" if math.isinf(value) else f"{value:.4g} s"


def failed_claims(claims: dict) -> list[str]:
    """One line per claim that does not hold, saying what was measured (empty when all hold)."""
    units = claims.get("units", {})
    u_unit = f" {units['input']}" if units.get("input") else ""
    e_unit = f" {units['tracked']}" if units.get("tracked") else ""
    st, bw, sw = claims["settling"], claims["bandwidth"], claims["switching"]
    lines = []
    if not st["holds"]:
        lines.append(f"settling: the settling time does not grow with h: {_seconds(st['at_h_min_s'])} at "
                     f"h_min, {_seconds(st['at_h_max_s'])} at h_max")
    if not bw["holds"]:
        lines.append(f"bandwidth: the S_e bandwidth does not fall with h: {bw['at_h_min_rad_s']:.4g} "
                     f"rad/s at h_min, {bw['at_h_max_rad_s']:.4g} rad/s at h_max")
    if not sw["holds"]:
        lines.append(f"switching: |Δu| at a period switch {sw['max_du_at_switch']:.3g}{u_unit} exceeds "
                     f"{sw['max_du_elsewhere']:.3g}{u_unit} elsewhere")
    for name, entry in claims["stability"].items():
        if entry["holds"]:
            continue
        error = 100 * entry["worst_end_of_step_error_relative"]
        why = "diverged" if entry["diverged"] else (
            f"max|tracked| = {entry['max_abs_tracked']:.4g}{e_unit}" if not entry["bounded"] else
            f"a step ended {error:.3g} % of the step off its reference")
        lines.append(f"stability_{name}: not bounded and tracking under the {name} profile ({why})")
    return lines
