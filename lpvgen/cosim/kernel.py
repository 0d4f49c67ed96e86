"""The simulated CPU of ``lpvgen cosim``: one preemptive core on SimPy, fixed priority or EDF.

A job asks the core with a priority key and holds it for its execution demand; a job with a
smaller key preempts the running one (SimPy's :class:`simpy.PreemptiveResource`), which resumes
later with its remaining demand. Keys (smaller runs first):

* fixed priority (``"fp"``): ``(priority, release, task order)`` with 1 the highest priority;
* EDF (``"edf"``): ``(absolute deadline, release, task order)``.

So ties go to the earlier release, then to the task listed first. Jobs are never aborted: a
late job runs to completion and is counted as a deadline miss. Periodic tasks release a job every
period whether or not the previous one has finished.
"""

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
import simpy

from lpvgen.runtime.errors import SpecError

POLICIES = ("fp", "edf")
EXECUTION_MODELS = ("constant", "uniform", "lognormal")


@dataclass(frozen=True)
class Segment:
    """One stretch of time (s) during which a job ran on the core."""

    task: str
    job: int
    start: float
    end: float


@dataclass(frozen=True)
class JobRecord:
    """A finished job: its release, absolute deadline, first start and finish (s), demand (s)."""

    task: str
    index: int
    release: float
    deadline: float
    start: float
    finish: float
    demand: float
    preemptions: int

    @property
    def response_time(self) -> float:
        """finish − release (s)."""
        return self.finish - self.release

    @property
    def missed(self) -> bool:
        """Whether the job finished after its deadline."""
        return self.finish > self.deadline


@dataclass(frozen=True)
class ExecutionTime:
    """The execution-time model of a task (s).

    ``constant``: always ``wcet``; ``uniform``: uniform in [``bcet``, ``wcet``]; ``lognormal``:
    ``median·exp(sigma·N(0, 1))`` clipped to ``wcet``. ``bcet`` and ``median`` default to wcet/2,
    ``sigma`` to 0.25.
    """

    kind: str
    wcet: float
    bcet: float | None = None
    median: float | None = None
    sigma: float = 0.25

    def __post_init__(self) -> None:
        if self.kind not in EXECUTION_MODELS:
            raise SpecError(f"exec = {self.kind!r}: use one of {', '.join(map(repr, EXECUTION_MODELS))}")
        if not (math.isfinite(self.wcet) and self.wcet >= 0.0):
            raise SpecError(f"wcet = {self.wcet!r}: must be a finite time >= 0 (s)")

    def sample(self, rng: np.random.Generator) -> float:
        """One execution time (s); draws exactly one normal or uniform number (none if constant)."""
        if self.kind == "constant":
            return self.wcet
        if self.kind == "uniform":
            low = 0.5 * self.wcet if self.bcet is None else self.bcet
            return float(rng.uniform(low, self.wcet))
        median = 0.5 * self.wcet if self.median is None else self.median
        exponent = self.sigma * rng.standard_normal()
        if exponent >= math.log(self.wcet / median):  # clipped at wcet before exp: never an OverflowError
            return self.wcet
        return float(min(self.wcet, median * math.exp(exponent)))


@dataclass(frozen=True)
class LoadStep:
    """From time ``t`` (s) on: execution times ``scale``×, and the period ``period`` if given."""

    t: float
    scale: float = 1.0
    period: float | None = None


@dataclass(frozen=True)
class PeriodicTask:
    """A periodic task with implicit deadlines (deadline = period at release).

    Attributes
    ----------
    name : str
        Unique among the tasks.
    period : float
        Period (s) before any load step.
    execution : ExecutionTime
        Execution-time model.
    priority : int or None
        Fixed priority (1 the highest); unused under EDF.
    load : tuple of LoadStep
        Changes over time, sorted by ``t``.
    offset : float
        First release (s).
    """

    name: str
    period: float
    execution: ExecutionTime
    priority: int | None = None
    load: tuple[LoadStep, ...] = ()
    offset: float = 0.0

    def at(self, t: float) -> tuple[float, float]:
        """``(period, scale)`` in force at time ``t`` (s)."""
        period, scale = self.period, 1.0
        for step in self.load:
            if step.t <= t:
                scale = step.scale
                period = step.period if step.period is not None else period
        return period, scale


def rate_monotonic(periods: Sequence[float]) -> list[int]:
    """Rate-monotonic priorities (1 = highest = shortest period; ties keep the given order)."""
    order = sorted(range(len(periods)), key=lambda i: (periods[i], i))
    priorities = [0] * len(periods)
    for rank, i in enumerate(order, start=1):
        priorities[i] = rank
    return priorities


@dataclass
class Cpu:
    """One preemptive core running jobs under ``policy`` (``"fp"`` or ``"edf"``) in a SimPy environment.

    ``segments`` and ``jobs`` collect what ran; :meth:`busy_time` is the measurement a feedback
    scheduler reads.
    """

    env: simpy.Environment
    policy: str
    segments: list[Segment] = field(default_factory=list)
    jobs: list[JobRecord] = field(default_factory=list)
    _busy: dict[str, float] = field(default_factory=dict)
    _running: tuple[str, int, float] | None = None

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise SpecError(f"cpu.policy = {self.policy!r}: use one of {', '.join(map(repr, POLICIES))}")
        self._core = simpy.PreemptiveResource(self.env, capacity=1)

    def key(self, priority: int | None, release: float, deadline: float, order: int) -> tuple:
        """The preemption key of a job (smaller runs first)."""
        if self.policy == "edf":
            return (deadline, release, order)
        return (priority, release, order)

    def busy_time(self, tasks: Sequence[str] | None = None) -> float:
        """Time (s) the core has spent on ``tasks`` (all if None) so far, the running job included."""
        total = sum(t for name, t in self._busy.items() if tasks is None or name in tasks)
        if self._running is not None and (tasks is None or self._running[0] in tasks):
            total += self.env.now - self._running[2]
        return total

    def segments_so_far(self) -> tuple[Segment, ...]:
        """Every execution segment up to now, the running job's current stretch included."""
        if self._running is None or self._running[2] >= self.env.now:
            return tuple(self.segments)
        task, index, began = self._running
        return (*self.segments, Segment(task, index, began, self.env.now))

    def execute(self, task: str, index: int, release: float, deadline: float, demand: float,
                priority: int | None, order: int) -> simpy.Process:
        """Start a job now; the returned process ends at the job's completion with its :class:`JobRecord`."""
        return self.env.process(self._job(task, index, release, deadline, demand, priority, order))

    def _ran(self, task: str, index: int, began: float) -> float:
        ran = self.env.now - began
        self._running = None
        if ran > 0.0:
            self.segments.append(Segment(task, index, began, self.env.now))
            self._busy[task] = self._busy.get(task, 0.0) + ran
        return ran

    def _job(self, task: str, index: int, release: float, deadline: float, demand: float,
             priority: int | None, order: int) -> Iterator[simpy.Event]:
        key = self.key(priority, release, deadline, order)
        remaining, start, preemptions = demand, None, 0
        while remaining > 0.0:
            with self._core.request(priority=key, preempt=True) as request:
                began = None
                try:
                    yield request
                    began = self.env.now
                    self._running = (task, index, began)
                    yield self.env.timeout(remaining)
                except simpy.Interrupt:  # preempted, possibly before it could start
                    ran = 0.0 if began is None else self._ran(task, index, began)
                    if ran > 0.0:
                        start = began if start is None else start
                        preemptions += 1
                        remaining -= ran
                    continue
                self._ran(task, index, began)
                start = began if start is None else start
                remaining = 0.0
        finish = float(self.env.now)
        record = JobRecord(task, index, release, deadline, finish if start is None else float(start), finish,
                           demand, preemptions)
        self.jobs.append(record)
        return record


def periodic(env: simpy.Environment, cpu: Cpu, task: PeriodicTask, order: int, rng: np.random.Generator,
             horizon: float) -> Iterator[simpy.Event]:
    """The process releasing ``task``'s jobs at ``offset``, then every period, before ``horizon`` (s)."""
    release, index = task.offset, 0
    while release < horizon:
        yield env.timeout(release - env.now)
        period, scale = task.at(release)
        demand = scale * task.execution.sample(rng)
        cpu.execute(task.name, index, release, release + period, demand, task.priority, order)
        release += period
        index += 1


@dataclass(frozen=True)
class Schedule:
    """What ran: every finished job and every execution segment, in time order."""

    jobs: tuple[JobRecord, ...]
    segments: tuple[Segment, ...]

    def of(self, task: str) -> list[JobRecord]:
        """The jobs of one task, by index."""
        return sorted((j for j in self.jobs if j.task == task), key=lambda j: j.index)


def task_rng(seed: int, order: int) -> np.random.Generator:
    """The random stream of the task listed ``order``-th: the same whatever else runs."""
    return np.random.default_rng([seed, order])


def run_tasks(tasks: Sequence[PeriodicTask], policy: str, horizon: float, seed: int = 0,
              until: float | None = None) -> Schedule:
    """Run periodic tasks alone on one core.

    Parameters
    ----------
    tasks : sequence of PeriodicTask
        Under ``"fp"`` every task needs a priority.
    policy : {"fp", "edf"}
        Scheduling policy.
    horizon : float
        Jobs are released before this time (s).
    seed : int
        Seed of the execution-time draws.
    until : float, optional
        Stop the simulation here (s); by default run until every released job has finished.

    Returns
    -------
    Schedule
    """
    env = simpy.Environment()
    cpu = Cpu(env, policy)
    for order, task in enumerate(tasks):
        if policy == "fp" and task.priority is None:
            raise SpecError(f"task {task.name!r}: priority missing; fixed priority needs one per task")
        env.process(periodic(env, cpu, task, order, task_rng(seed, order), horizon))
    env.run(until=until)
    return Schedule(tuple(cpu.jobs), tuple(cpu.segments))
