"""``lpvgen cosim``: the design's generated C controller in a feedback-scheduled real-time loop.

:func:`cosim` (also ``lpvgen.cosim.cosim``) runs each controller of a scenario on the same load
trace and seed:

* ``lpv``: the design's LPV controller, scheduled with the actual period h_k;
* ``lpv_quantised``: the same, with the feedback scheduler restricted to ``scheduler.quantise``;
* ``fixed_hmin``: an LTI controller designed by lpvgen at h_min alone (a single vertex, the same
  weights), run at whatever period the scheduler gives: the practice that ignores period changes;
* ``fixed_hmax``: an LTI controller designed at h_max, with a scheduler that always uses h_max.

Every controller is emitted as C and compiled with :mod:`lpvgen.codegen.build`; the control task
calls the compiled ``*_set_period`` and ``*_step``. The timing model is in
:mod:`lpvgen.cosim.loop`, the CPU in :mod:`lpvgen.cosim.kernel`.
"""

import logging
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from lpvgen.analysis.plants import default_plant_kind, model_module, nonlinear_plant
from lpvgen.analysis.references import SquareReference
from lpvgen.codegen.build import CController, build
from lpvgen.cosim.kernel import rate_monotonic
from lpvgen.cosim.loop import CONTROL, LoopRun, LoopSetup, PeriodPolicy, off_schedule_steps, run_cosim_loop
from lpvgen.cosim.plant import LossTest, OdePlant, PlantClock, ZohPlant
from lpvgen.cosim.scenario import Scenario, check_event_budget, event_periods, load_scenario
from lpvgen.pipeline.design import Design
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import GeneralProblem, SamplingSpec, Spec, TrackingProblem

log = logging.getLogger(__name__)

#: Metrics of each controller, in the order of metrics.json.
METRIC_KEYS = ("ise", "iu2", "max_abs_error", "bounded", "lost_at", "lost_reason", "ise_common",
               "common_horizon", "deadline_misses", "jobs", "mean_period", "min_period", "max_period",
               "utilisation", "c_flags", "controller_code", "off_schedule_steps", "background_misses",
               "switching_class", "switching_violations")

_SINGLE_PERIOD_DESIGNS: dict[tuple[str, float], Design] = {}


@dataclass(frozen=True, eq=False)
class CosimResult:
    """The runs of one scenario and their metrics.

    Attributes
    ----------
    scenario : Scenario
        The scenario these runs come from.
    design : Design
        The LPV design.
    runs : dict of str to LoopRun
        One run per controller, in the scenario's order.
    metrics : dict
        The content of metrics.json.
    design_seconds : dict of str to float
        Wall time (s) of designing each single-period controller (0 if cached).
    run_seconds : dict of str to float
        Wall time (s) of each run.
    """

    scenario: Scenario
    design: Design
    runs: dict
    metrics: dict
    design_seconds: dict
    run_seconds: dict


def single_period_spec(spec: Spec, h: float) -> Spec:
    """The spec of an LTI design at the one period ``h`` with the same weights as the LPV design at ``h``.

    Frequencies of a spec are in rad/s at h_min and scale with 1/h, so the discrete weights are the
    same at every period. With ``h_min = h_max = h`` they would be read at ``h``; scaling them by
    ``h_min/h`` keeps the discrete weights, hence the design problem at ``h``, unchanged.
    """
    scale = spec.sampling.h_min / h
    problem = spec.problem
    if isinstance(problem, TrackingProblem):
        problem = replace(problem, filter_bandwidth=problem.filter_bandwidth * scale,
                          error_weights=tuple(replace(w, w_S_max=w.w_S_max * scale)
                                              for w in problem.error_weights))
    elif isinstance(problem, GeneralProblem):
        def scaled(weights):
            return tuple(replace(w, zeros=tuple(z * scale for z in w.zeros),
                                 poles=tuple(p * scale for p in w.poles)) for w in weights)
        problem = replace(problem, filter_bandwidth=problem.filter_bandwidth * scale,
                          input_weights=scaled(problem.input_weights),
                          output_weights=scaled(problem.output_weights))
    sampling = SamplingSpec(h, h, spec.sampling.taylor_order, spec.sampling.polytope, None)
    return replace(spec, sampling=sampling, problem=problem)


def single_period_design(spec: Spec, h: float) -> tuple[Design, float]:
    """An LTI design at ``h`` (cached per process); returns it and the wall time it took (s)."""
    from lpvgen.pipeline.design import design

    key = (spec.sha256 + repr(spec.sampling), float(h))
    if key in _SINGLE_PERIOD_DESIGNS:
        return _SINGLE_PERIOD_DESIGNS[key], 0.0
    started = time.perf_counter()
    log.info("designing the LTI controller at h = %g s", h)
    result = design(single_period_spec(spec, h))
    _SINGLE_PERIOD_DESIGNS[key] = result
    return result, time.perf_counter() - started


def _plant(design: Design, kind: str | None) -> ZohPlant | OdePlant:
    """The exact-ZOH linear plant, or the model's nonlinear form by ``solve_ivp`` with its ``lost`` test."""
    kind = kind or default_plant_kind(design)
    if kind == "linear":
        plant = design.spec.plant
        return ZohPlant(plant.A, plant.B, plant.C, plant.D)
    try:
        model = nonlinear_plant(design, fast=False)
    except SpecError:
        raise SpecError("plant = \"nonlinear\": the design's plant is given by matrices; use plant = "
                        "\"linear\" or a spec whose plant.model has a nonlinear form") from None
    return OdePlant(model, getattr(model_module(design.spec), "lost", None))


#: A plant counts as lost when a tracked signal is this many reference amplitudes from its reference
#: (half its range's widths without a reference), or a measured output with a range leaves its range
#: widened this many times about its centre (docs/cosim.md, "lost").
LOST_MULTIPLE = 100.0
#: Without any such scale (no reference, no ranges) and no ``state_limit``: max|x| in plant units.
FALLBACK_STATE_LIMIT = 1e6


def _label(signal) -> str:
    return f"{signal.name} ({signal.unit})" if signal.unit else signal.name


def loss_test(design: Design, scenario: Scenario) -> LossTest:
    """When a run's plant is lost, from the spec's signal ranges and the scenario's reference.

    Parameters
    ----------
    design : Design
        Its spec's signals (names, units, output ranges).
    scenario : Scenario
        Its reference amplitude, and its ``state_limit`` if given (then also applied, in plant units).

    Returns
    -------
    LossTest
    """
    signals = design.spec.signals
    tracked = signals.tracked if signals is not None else ()
    amplitude = scenario.reference.amplitude if scenario.reference.kind == "square" else 0.0
    bounds, names = [], []
    for i in range(design.spec.problem.tracked.shape[0]):
        signal = tracked[i] if i < len(tracked) else None
        names.append(_label(signal) if signal is not None else f"e{i}")
        if amplitude > 0.0:
            bounds.append(LOST_MULTIPLE * amplitude)
        elif signal is not None and signal.limited:
            bounds.append(LOST_MULTIPLE * 0.5 * (signal.max - signal.min))
        else:
            bounds.append(np.inf)
    ranges, range_names = [], []
    for i, signal in enumerate(signals.outputs if signals is not None else ()):
        if signal.limited:
            centre, half = 0.5 * (signal.max + signal.min), 0.5 * (signal.max - signal.min)
            ranges.append((i, centre - LOST_MULTIPLE * half, centre + LOST_MULTIPLE * half))
            range_names.append(_label(signal))
    state_limit = scenario.state_limit
    if state_limit is None and not ranges and not np.isfinite(bounds).any():
        state_limit = FALLBACK_STATE_LIMIT
    why = (f"{LOST_MULTIPLE:g} x the reference amplitude {amplitude:g}" if amplitude > 0.0
           else f"{LOST_MULTIPLE:g} x its range")
    return LossTest(tuple(names), np.array(bounds, dtype=float), tuple(range_names), tuple(ranges),
                    state_limit, why)


def _reference(scenario: Scenario, channels: int):
    if scenario.reference.kind == "none":
        return lambda t: np.zeros(channels)
    return SquareReference(scenario.reference.amplitude, scenario.reference.period, (1.0,) * channels)


def _setup(scenario: Scenario, h_min: float, schedule: str = "ahead") -> LoopSetup:
    priorities = [scenario.control.priority, scenario.scheduler.priority]
    priorities += [t.priority for t in scenario.tasks]
    tasks = scenario.tasks
    if scenario.policy == "fp" and all(p is None for p in priorities):
        priorities = rate_monotonic([h_min, scenario.scheduler.period] + [t.period for t in tasks])
        tasks = tuple(replace(t, priority=p) for t, p in zip(tasks, priorities[2:], strict=True))
    return LoopSetup(scenario.policy, scenario.duration, scenario.seed, scenario.control.execution,
                     priorities[0], scenario.control.latency == "zero", scenario.scheduler.period,
                     scenario.scheduler.wcet, priorities[1], tasks, schedule)


def _compiled(design: Design, precision: str, folder: Path) -> tuple[object, str]:
    from lpvgen.codegen.emit import emit

    emit(design, folder, precision=precision)
    return build(folder, design.name), design.name


def metrics_of(run: LoopRun, step: float, design: Design | None = None, lost_reason: str | None = None,
               horizon: float | None = None) -> dict:
    """The metrics.json entry of one run (see docs/cosim.md); ``design`` the controller's design.

    ``horizon`` is the time every compared run reached (the earliest loss, else the duration):
    ``ise_common`` integrates over it, so that runs cut short at different times are compared over
    the same interval.
    """
    error = run.grid_error.reshape(len(run.grid_t), -1)
    periods = np.array([job.interval for job in run.jobs[:-1]])  # release to release
    busy = sum(min(s.end, run.duration) - s.start for s in run.schedule.segments if s.start < run.duration)

    def number(values: np.ndarray, reduce) -> float | None:
        return float(reduce(values)) if values.size else None

    grid_t = np.asarray(run.grid_t, dtype=float)
    common = run.duration if horizon is None else horizon
    switching = None if design is None else design.spec.sampling.switching
    return {
        "ise": float(np.sum(error**2) * step),
        "iu2": float(run.iu2),
        "max_abs_error": number(np.abs(error), np.max),
        "bounded": run.lost_at is None,
        "lost_at": run.lost_at,
        "lost_reason": lost_reason,
        "ise_common": float(np.sum(error[grid_t < common] ** 2) * step),
        "common_horizon": float(common),
        "deadline_misses": sum(1 for job in run.jobs if job.record.missed),
        "jobs": len(run.jobs),
        "mean_period": number(periods, np.mean),
        "min_period": number(periods, np.min),
        "max_period": number(periods, np.max),
        "utilisation": float(busy / run.duration),
        "c_flags": sum(1 for job in run.jobs if job.flags != 0),
        "controller_code": "c",
        "off_schedule_steps": None if design is None else off_schedule_steps(
            run.jobs, design.spec.sampling.schedule, design.polytope.h_min, design.polytope.h_max),
        "background_misses": sum(1 for job in run.schedule.jobs if job.task != CONTROL and job.missed),
        "switching_class": None if switching is None else switching.kind,
        # changes of the real interval outside the class the controller's design claims
        "switching_violations": None if switching is None else switching.violations(periods),
    }


def cosim(scenario: Scenario | str | Path, design: Design | None = None) -> CosimResult:
    """Co-simulate every controller of a scenario on the same load trace.

    Parameters
    ----------
    scenario : Scenario or path
        A parsed scenario or its TOML file.
    design : Design, optional
        The LPV design; default: the scenario's ``design`` file, or a design of its ``spec``.

    Returns
    -------
    CosimResult
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if design is None:
        if scenario.design is not None:
            design = Design.load(scenario.design)
        else:
            from lpvgen.pipeline.design import design as make_design
            from lpvgen.spec.document import load_spec

            design = make_design(load_spec(scenario.spec))
    if design.spec.kind != "tracking":
        raise SpecError("design: cosim needs a tracking design (a tracked signal and its reference); "
                        f"{design.name} is of the general kind")
    h_min, h_max = design.polytope.h_min, design.polytope.h_max
    if scenario.scheduler.quantise and not all(h_min <= q <= h_max for q in scenario.scheduler.quantise):
        raise SpecError(f"scheduler.quantise: every period must lie in the design's [h_min, h_max] = "
                        f"[{h_min!r}, {h_max!r}] s")
    plant = _plant(design, scenario.plant)
    tracked = design.spec.problem.tracked
    reference = _reference(scenario, tracked.shape[0])
    check_event_budget(scenario.duration, event_periods(scenario.tasks, scenario.scheduler.period,
                                                        scenario.metrics_step, h_min))
    setup = _setup(scenario, h_min, design.spec.sampling.schedule)
    step = scenario.metrics_step or h_min
    wcet = scenario.control.execution.wcet
    feedback = PeriodPolicy(wcet, scenario.scheduler.u_ref, h_min, h_max)
    rules = {"lpv": feedback, "fixed_hmin": feedback,
             "lpv_quantised": replace(feedback, quantise=scenario.scheduler.quantise),
             "fixed_hmax": replace(feedback, fixed=h_max)}
    design_seconds: dict[str, float] = {}
    designs: dict[str, Design] = {}
    for name in scenario.controllers:
        if name in ("fixed_hmin", "fixed_hmax"):
            designs[name], design_seconds[name] = single_period_design(
                design.spec, h_min if name == "fixed_hmin" else h_max)
        else:
            designs[name] = design
    runs, run_seconds = {}, {}
    loss = loss_test(design, scenario)
    reasons: dict[str, str | None] = {}
    with tempfile.TemporaryDirectory(prefix="lpvgen-cosim-") as folder:
        for name in scenario.controllers:
            module, prefix = _compiled(designs[name], scenario.precision, Path(folder) / name)
            controller = CController(module, prefix)
            clock = PlantClock(plant, tracked, reference, step, loss, design.spec.plant.B.shape[1])
            started = time.perf_counter()
            runs[name] = run_cosim_loop(name, setup, rules[name], controller, clock, reference)
            reasons[name] = clock.lost_reason
            run_seconds[name] = time.perf_counter() - started
            log.info("%s: %d control jobs in %.3g s of wall time", name, len(runs[name].jobs),
                     run_seconds[name])
    horizon = min((run.lost_at for run in runs.values() if run.lost_at is not None),
                  default=scenario.duration)
    metrics = {"format": 1, "scenario": scenario.as_dict(),
               "controllers": {name: metrics_of(run, step, designs[name], reasons[name], horizon)
                               for name, run in runs.items()}}
    return CosimResult(scenario, design, runs, metrics, design_seconds, run_seconds)


__all__ = ["CONTROL", "METRIC_KEYS", "CosimResult", "cosim", "metrics_of", "single_period_design",
           "single_period_spec"]
