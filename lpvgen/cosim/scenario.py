"""The scenario of ``lpvgen cosim``: TOML → a frozen :class:`Scenario`, every key checked.

Unknown keys are errors, and every error is one :class:`~lpvgen.runtime.errors.SpecError` line that starts
with the field (``control.wcet``, ``task[1].load[0].scale``, ...). The reference is in
``docs/cosim.md``.
"""

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lpvgen.artifact.design_file import read_capped
from lpvgen.cosim.kernel import EXECUTION_MODELS, POLICIES, ExecutionTime, LoadStep, PeriodicTask
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import load_toml
from lpvgen.spec.tables import Table

#: Controllers a scenario can compare, in the order they are run and reported.
CONTROLLERS = ("lpv", "fixed_hmin", "fixed_hmax", "lpv_quantised")
LATENCIES = ("schedule", "zero")
REFERENCES = ("square", "none")
PLANT_KINDS = ("nonlinear", "linear")
PRECISIONS = ("double", "single")


@dataclass(frozen=True)
class ControlTaskSpec:
    """The control task: execution-time model, fixed priority, and whether actuation waits for completion."""

    execution: ExecutionTime
    priority: int | None
    latency: str


@dataclass(frozen=True)
class SchedulerSpec:
    """The feedback scheduler: period T_fs (s), utilisation set point, own cost, allowed periods."""

    period: float
    u_ref: float
    wcet: float
    priority: int | None
    quantise: tuple[float, ...]


@dataclass(frozen=True)
class ReferenceSpec:
    """A square reference of ``amplitude`` (units of the tracked signal) and ``period`` (s), or none.

    Attributes
    ----------
    kind : str
        ``"square"``, or ``"none"`` for a regulation run.
    amplitude : float
        Half the peak-to-peak step, in the tracked signal's unit.
    period : float
        The square wave's period (s).
    """

    kind: str
    amplitude: float
    period: float


@dataclass(frozen=True)
class Scenario:
    """A whole co-simulation scenario (paths resolved against the scenario's folder)."""

    design: Path | None
    spec: Path | None
    duration: float
    seed: int
    controllers: tuple[str, ...]
    policy: str
    control: ControlTaskSpec
    scheduler: SchedulerSpec
    tasks: tuple[PeriodicTask, ...]
    reference: ReferenceSpec
    plant: str | None
    precision: str
    gantt: tuple[float, float] | None
    metrics_step: float | None
    state_limit: float | None
    source: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The scenario as plain JSON data (the ``scenario`` entry of metrics.json)."""
        def execution(e: ExecutionTime) -> dict:
            return {"exec": e.kind, "wcet": e.wcet, "bcet": e.bcet, "median": e.median, "sigma": e.sigma}

        return {
            "design": None if self.design is None else self.design.name,
            "spec": None if self.spec is None else self.spec.name,
            "duration": self.duration, "seed": self.seed, "controllers": list(self.controllers),
            "cpu": {"policy": self.policy},
            "control": {**execution(self.control.execution), "priority": self.control.priority,
                        "latency": self.control.latency},
            "scheduler": {"period": self.scheduler.period, "u_ref": self.scheduler.u_ref,
                          "wcet": self.scheduler.wcet, "priority": self.scheduler.priority,
                          "quantise": list(self.scheduler.quantise)},
            "task": [{"name": t.name, "period": t.period, **execution(t.execution), "priority": t.priority,
                      "offset": t.offset,
                      "load": [{"t": s.t, "scale": s.scale, "period": s.period} for s in t.load]}
                     for t in self.tasks],
            "reference": {"kind": self.reference.kind, "amplitude": self.reference.amplitude,
                          "period": self.reference.period},
            "plant": self.plant, "precision": self.precision,
            "metrics_step": self.metrics_step, "state_limit": self.state_limit,
        }


#: Largest log-normal ``sigma`` of an execution time (docs/cosim.md).
MAX_SIGMA = 10.0
#: Most background tasks a scenario may hold (docs/cosim.md, "Limits").
MAX_TASKS = 64
#: Most events one controller's run may hold: releases of every task and of the feedback scheduler,
#: control samples and points of the metrics grid, ``duration × Σ rates`` (docs/cosim.md, "Limits").
#: The shipped example scenario (docs/cosim.md, "Limits") holds 6.9e4.
MAX_EVENTS = 500_000


def _execution(table: Table, wcet_required: bool = True) -> ExecutionTime:
    wcet = table.number("wcet") if wcet_required else table.number("wcet", 0.0)
    if wcet < 0.0 or (wcet_required and wcet == 0.0):
        raise SpecError(f"{table.field('wcet')} = {wcet!r}: must be > 0 (s)")
    kind = table.string("exec", "constant", EXECUTION_MODELS)
    bcet = table.number("bcet", None) if "bcet" in table.data else None
    median = table.number("median", None) if "median" in table.data else None
    sigma = table.number("sigma", 0.25)
    if bcet is not None and not (kind == "uniform" and 0.0 <= bcet <= wcet):
        raise SpecError(f"{table.field('bcet')} = {bcet!r}: only for exec = \"uniform\", in [0, wcet]")
    if median is not None and not (kind == "lognormal" and 0.0 < median):
        raise SpecError(f"{table.field('median')} = {median!r}: only for exec = \"lognormal\", > 0 (s)")
    if not 0.0 <= sigma <= MAX_SIGMA:
        raise SpecError(f"{table.field('sigma')} = {sigma!r}: must be in [0, {MAX_SIGMA:g}] (a log-normal "
                        f"spread of exp({MAX_SIGMA:g}) is already more than any CPU shows)")
    return ExecutionTime(kind, wcet, bcet, median, sigma)


def _priority(table: Table) -> int | None:
    if "priority" not in table.data:
        return None
    priority = table.integer("priority")
    if priority < 1:
        raise SpecError(f"{table.field('priority')} = {priority}: must be >= 1 (1 is the highest)")
    return priority


def _load_steps(value: Any, path: str) -> tuple[LoadStep, ...]:
    if not isinstance(value, list):
        raise SpecError(f"{path}: expected [[{path.split('[')[0]}.load]] tables")
    steps = []
    for i, item in enumerate(value):
        table = Table(item, f"{path}[{i}]")
        t = table.number("t")
        if t < 0.0:
            raise SpecError(f"{table.field('t')} = {t!r}: must be >= 0 (s)")
        scale = table.number("scale", 1.0)
        if scale < 0.0:
            raise SpecError(f"{table.field('scale')} = {scale!r}: must be >= 0")
        period = table.number("period", positive=True) if "period" in table.data else None
        table.finish()
        if steps and t <= steps[-1].t:
            raise SpecError(f"{table.field('t')} = {t!r}: load steps must be in increasing time")
        steps.append(LoadStep(t, scale, period))
    return tuple(steps)


def _tasks(value: Any) -> list[tuple[PeriodicTask, str]]:
    if not isinstance(value, list):
        raise SpecError("task: expected [[task]] tables")
    if len(value) > MAX_TASKS:
        raise SpecError(f"task: {len(value)} [[task]] tables, at most {MAX_TASKS} (docs/cosim.md, Limits)")
    tasks = []
    for i, item in enumerate(value):
        table = Table(item, f"task[{i}]")
        name = table.string("name")
        if not name or name in ("control", "scheduler") or name in (t.name for t, _ in tasks):
            raise SpecError(f"task[{i}].name = {name!r}: must be non-empty, unique and not "
                            "'control' or 'scheduler'")
        period = table.number("period", positive=True)
        execution = _execution(table)
        priority = _priority(table)
        offset = table.number("offset", 0.0)
        if offset < 0.0:
            raise SpecError(f"task[{i}].offset = {offset!r}: must be >= 0 (s)")
        load = _load_steps(table.take("load", []), f"task[{i}].load")
        table.finish()
        tasks.append((PeriodicTask(name, period, execution, priority, load, offset), table.field("priority")))
    return tasks


def _scheduler(table: Table) -> SchedulerSpec:
    period = table.number("period", positive=True)
    u_ref = table.number("u_ref")
    if not 0.0 < u_ref <= 1.0:
        raise SpecError(f"scheduler.u_ref = {u_ref!r}: must be in (0, 1]")
    wcet = table.number("wcet", 0.0)
    if wcet < 0.0 or wcet >= period:
        raise SpecError(f"scheduler.wcet = {wcet!r}: must be in [0, scheduler.period)")
    priority = _priority(table)
    quantise = table.take("quantise", [])
    if not isinstance(quantise, list) or not all(
            isinstance(h, int | float) and not isinstance(h, bool) and math.isfinite(h) and h > 0
            for h in quantise):
        raise SpecError("scheduler.quantise: expected a list of periods > 0 (s), e.g. [0.001, 0.002, 0.003]")
    table.finish()
    return SchedulerSpec(period, u_ref, wcet, priority, tuple(sorted(float(h) for h in quantise)))


def _reference(table: Table) -> ReferenceSpec:
    kind = table.string("kind", "square", REFERENCES)
    amplitude = table.number("amplitude", 0.05)
    period = table.number("period", 10.0, positive=True)
    table.finish()
    return ReferenceSpec(kind, amplitude, period)


def _file(top: Table, key: str, folder: Path) -> Path | None:
    if key not in top.data:
        return None
    path = Path(top.string(key))
    return path if path.is_absolute() else folder / path


def parse_scenario(text: str, origin: str = "<scenario>", folder: str | Path = ".") -> Scenario:
    """Parse and validate a scenario.

    Parameters
    ----------
    text : str
        The TOML text.
    origin : str
        File name for messages.
    folder : str or Path
        Folder that relative ``design``/``spec`` paths are resolved against.

    Returns
    -------
    Scenario
    """
    try:
        return _parse(text, origin, Path(folder))
    except SpecError as error:  # the shared table reader points at the spec's reference
        message = str(error).replace("docs/spec.md", "docs/cosim.md")
        raise SpecError(message.replace("to the spec", "to the scenario")) from None


def _parse(text: str, origin: str, folder: Path) -> Scenario:
    data = load_toml(text, origin, "scenario", "docs/cosim.md")
    top = Table(data, "")
    design, spec = _file(top, "design", folder), _file(top, "spec", folder)
    if (design is None) == (spec is None):
        raise SpecError("design: give exactly one of design = \"design.json\" or spec = \"design.toml\"")
    duration = top.number("duration", positive=True)
    seed = top.integer("seed", 0)
    if seed < 0:
        raise SpecError(f"seed = {seed}: must be >= 0")
    controllers = top.take("controllers", ["lpv", "fixed_hmin", "fixed_hmax"])
    if (not isinstance(controllers, list) or not controllers
            or not all(isinstance(c, str) and c in CONTROLLERS for c in controllers)
            or len(set(controllers)) != len(controllers)):
        raise SpecError(f"controllers = {controllers!r}: a non-empty list of distinct names from "
                        f"{', '.join(map(repr, CONTROLLERS))}")
    plant = top.string("plant", None, PLANT_KINDS) if "plant" in top.data else None
    precision = top.string("precision", "double", PRECISIONS)
    metrics_step = top.number("metrics_step", positive=True) if "metrics_step" in top.data else None
    state_limit = top.number("state_limit", positive=True) if "state_limit" in top.data else None

    cpu = top.table("cpu")
    policy = cpu.string("policy", "fp", POLICIES)
    cpu.finish()
    control_table = top.table("control", required=True)
    control = ControlTaskSpec(_execution(control_table), _priority(control_table),
                              control_table.string("latency", "schedule", LATENCIES))
    control_table.finish()
    scheduler = _scheduler(top.table("scheduler", required=True))
    if "lpv_quantised" in controllers and not scheduler.quantise:
        raise SpecError("scheduler.quantise: lpv_quantised needs the list of allowed periods")
    tasks = _tasks(top.take("task", []))
    reference = _reference(top.table("reference"))
    output = top.table("output")
    gantt = None
    if "gantt" in output.data:
        window = output.take("gantt")
        if (not isinstance(window, list) or len(window) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in window)
                or not 0.0 <= window[0] < window[1]):
            raise SpecError(f"output.gantt = {window!r}: expected [t_start, t_end] (s), 0 <= t_start < t_end")
        gantt = (float(window[0]), float(window[1]))
    output.finish()
    top.finish()

    priorities = {"control.priority": control.priority, "scheduler.priority": scheduler.priority}
    priorities.update({field: task.priority for task, field in tasks})
    given = [field for field, p in priorities.items() if p is not None]
    if policy == "fp" and given and len(given) != len(priorities):
        missing = next(field for field, p in priorities.items() if p is None)
        raise SpecError(f"{missing}: missing; under cpu.policy = \"fp\" give a priority to every task "
                        "or to none (then rate-monotonic)")
    check_event_budget(duration, event_periods([task for task, _ in tasks], scheduler.period, metrics_step))
    return Scenario(design, spec, duration, seed, tuple(controllers), policy, control, scheduler,
                    tuple(task for task, _ in tasks), reference, plant, precision, gantt, metrics_step,
                    state_limit, text)


def event_periods(tasks, scheduler_period: float, metrics_step: float | None,
                  h_min: float | None = None) -> list[tuple[str, float]]:
    """The periodic sources of a run's events, by the field that sets each period (s).

    Tasks (their shortest period over the load steps), the feedback scheduler, the metrics grid
    (default h_min) and, with ``h_min``, the control task at its fastest.
    """
    periods = [(f"task[{i}].period", min([task.period, *(s.period for s in task.load if s.period)]))
               for i, task in enumerate(tasks)]
    periods.append(("scheduler.period", scheduler_period))
    if metrics_step is not None or h_min is not None:
        periods.append(("metrics_step", metrics_step or h_min))
    if h_min is not None:
        periods.append(("the design's h_min", h_min))
    return periods


def check_event_budget(duration: float, periods: list[tuple[str, float]]) -> None:
    """Refuse a run of more than :data:`MAX_EVENTS` events, ``duration × Σ 1/period``, in one line.

    Parameters
    ----------
    duration : float
        The scenario's duration (s).
    periods : list of (str, float)
        Each periodic source of events, by the field that sets its period (s): tasks (their shortest
        period over the load steps), the feedback scheduler, the metrics grid, the control task.

    Raises
    ------
    SpecError
        Naming the source with the most events and the fix.
    """
    counts = [(duration / period, field, period) for field, period in periods]
    total = sum(count for count, _, _ in counts)
    if total <= MAX_EVENTS:
        return
    count, field, period = max(counts)
    raise SpecError(f"duration = {duration:g} s with {field} = {period:g} s: {total:.3g} events in a run "
                    f"({count:.3g} from {field}), at most {MAX_EVENTS:.0e}; shorten duration or lengthen "
                    "the period (docs/cosim.md, Limits)")


#: A scenario is a short TOML file; anything larger is not one.
MAX_SCENARIO_BYTES = 1 << 20


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate the scenario at ``path`` (relative paths inside are against its folder)."""
    path = Path(path)
    return parse_scenario(read_capped(path, MAX_SCENARIO_BYTES, "scenario"), str(path), path.parent)
