"""One co-simulated run: the CPU, its background tasks, the feedback scheduler and the control loop.

The control task (task order 0) at its release ``r_k``:

1. the plant is sampled, ``y_k``, and the controller input is ``v_k = [r(r_k); y_k]``;
2. the controller computes ``u_k`` as its design's ``sampling.schedule`` says: with ``"ahead"``,
   ``set_period(h)`` with the interval ahead, ``h`` commanded at ``r_k`` (the next release is
   ``r_k + h`` unless job k is late), then ``step`` (output, then update); with ``"behind"``,
   ``step_behind(v_k, r_k − r_(k−1))``: the previous job's update over the interval measured now,
   then the output (an on-time period is passed as the commanded number itself, not as a
   difference of rounded times). A step outside the loop the design certifies
   (:func:`off_schedule_steps`) is counted; out-of-range periods passed show up in the flags;
3. a job of its execution time runs on the core; ``u_k`` is applied at the job's completion (or at
   ``r_k`` with ``latency = "zero"``);
4. the next release is ``r_k + h`` with ``h`` the period commanded at ``r_k``, or the completion of
   job k if that is later (a late job delays the next sample: no two control jobs at once).

The feedback scheduler (order 1) is released every ``T_fs``; at its completion it measures the
utilisation ``U_other`` of every task but the control task since its previous completion (a window
of about ``T_fs``: busy time over the window's length) and commands
``h = C_ctrl / (U_ref − U_other)`` (``C_ctrl`` the control task's WCET), clamped to [h_min, h_max]
(h_max when ``U_ref <= U_other``), then rounded up to the next allowed period if a quantisation
list is given. The background tasks are orders 2, 3, ...; every task draws its execution times from
its own seeded stream, so every controller sees the same load trace.
"""

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import simpy

from lpvgen.cosim.kernel import Cpu, ExecutionTime, JobRecord, PeriodicTask, Schedule, periodic, task_rng
from lpvgen.cosim.plant import PlantClock

CONTROL = "control"
SCHEDULER = "scheduler"


@dataclass(frozen=True)
class ControlJob:
    """One job of the control task: the kernel's record of it, the period passed, v, y, u and flags.

    One is recorded per release of the control task; its instants are those of the CPU kernel's
    record of that job.

    Attributes
    ----------
    record : JobRecord
        The kernel's record: release, deadline, start, finish and demand (s), preemptions.
    h : float
        The period passed to the controller at this step (s).
    reference, y, u : tuple of float
        The reference v, the measured outputs and the applied inputs, in the spec's units.
    flags : int
        The controller's status flags of this step.
    interval : float
        The real interval from this release to the next (s): the commanded period, or longer when
        this job was late.
    """

    record: JobRecord
    h: float
    reference: tuple[float, ...]
    y: tuple[float, ...]
    u: tuple[float, ...]
    flags: int
    interval: float = float("nan")

    @property
    def latency(self) -> float:
        """Sampling-to-completion delay (s)."""
        return self.record.response_time


@dataclass(frozen=True)
class SchedulerSample:
    """What the feedback scheduler measured at time ``t`` (s) and the period it commanded."""

    t: float
    u_other: float
    u_total: float
    period: float


@dataclass(frozen=True, eq=False)
class LoopRun:
    """Everything one controller's run produced."""

    name: str
    jobs: tuple[ControlJob, ...]
    schedule: Schedule
    scheduler: tuple[SchedulerSample, ...]
    grid_t: np.ndarray
    grid_tracked: np.ndarray
    grid_error: np.ndarray
    iu2: float
    lost_at: float | None
    duration: float


@dataclass(frozen=True)
class PeriodPolicy:
    """How the feedback scheduler turns a measurement into a period.

    ``fixed`` set: always that period. Otherwise ``C_ctrl/(u_ref − u_other)`` clamped to
    [h_min, h_max], then rounded up to ``quantise`` if given.
    """

    wcet: float
    u_ref: float
    h_min: float
    h_max: float
    quantise: tuple[float, ...] = ()
    fixed: float | None = None

    def initial(self) -> float:
        """The period before the first measurement: the fixed one, else h_min (rounded up if quantised)."""
        return self.fixed if self.fixed is not None else self._round(self.h_min)

    def _round(self, h: float) -> float:
        if not self.quantise:
            return h
        return next((q for q in self.quantise if q >= h), self.quantise[-1])

    def period(self, u_other: float) -> float:
        """The commanded period (s) for a measured utilisation of the other tasks."""
        if self.fixed is not None:
            return self.fixed
        room = self.u_ref - u_other
        h = self.h_max if room <= 0.0 else min(self.h_max, max(self.h_min, self.wcet / room))
        return self._round(h)


@dataclass(frozen=True)
class LoopSetup:
    """The parts of a run that do not depend on the controller."""

    policy: str
    duration: float
    seed: int
    control_execution: ExecutionTime
    control_priority: int | None
    zero_latency: bool
    scheduler_period: float
    scheduler_wcet: float
    scheduler_priority: int | None
    tasks: tuple[PeriodicTask, ...]
    #: ``sampling.schedule`` of the design: the period passed is the interval ahead or behind.
    schedule: str = "ahead"


def _control_task(env: simpy.Environment, cpu: Cpu, setup: LoopSetup, controller, clock: PlantClock,
                  reference: Callable[[float], np.ndarray], command: list, jobs: list) -> Iterator:
    rng = task_rng(setup.seed, 0)
    release, interval, index = 0.0, None, 0
    while release < setup.duration and clock.lost_at is None:
        if release > env.now:
            yield env.timeout(release - env.now)
        clock.advance_to(release)
        if clock.lost_at is not None:
            break
        y = clock.measure()
        r = np.atleast_1d(np.asarray(reference(release), dtype=float))
        h_commanded = command[0]
        if setup.schedule == "ahead":
            h = h_commanded
            u = np.atleast_1d(controller.step(np.concatenate([r, y]), h))
        else:  # the measured interval that just ended: the previous sample's update runs over it now
            h = h_commanded if interval is None else interval
            u = np.atleast_1d(controller.step_behind(np.concatenate([r, y]), h))
        flags = int(controller.flags)
        if setup.zero_latency:
            clock.actuate(u)
        deadline = release + h_commanded
        demand = setup.control_execution.sample(rng)
        record: JobRecord = yield cpu.execute(CONTROL, index, release, deadline, demand,
                                              setup.control_priority, 0)
        if not setup.zero_latency:
            clock.advance_to(record.finish)
            clock.actuate(u)
        # The next release: on time, or when this job completes if it is late. The interval is kept
        # as a number (not a difference of times) so an on-time period is passed exactly.
        interval = h_commanded if record.finish <= deadline else record.finish - release
        jobs.append(ControlJob(record, float(h), tuple(map(float, r)), tuple(map(float, y)),
                               tuple(map(float, u)), flags, float(interval)))
        release, index = release + interval, index + 1


@dataclass
class _Measurement:
    """Busy times at the feedback scheduler's previous measurement."""

    other: float = 0.0
    total: float = 0.0
    t: float = 0.0


def _feedback_job(env: simpy.Environment, cpu: Cpu, setup: LoopSetup, rule: PeriodPolicy, index: int,
                  release: float, last: _Measurement, command: list, samples: list,
                  others: Sequence[str]) -> Iterator:
    if setup.scheduler_wcet > 0.0:
        yield cpu.execute(SCHEDULER, index, release, release + setup.scheduler_period, setup.scheduler_wcet,
                          setup.scheduler_priority, 1)
    busy_other, busy_total, window = cpu.busy_time(others), cpu.busy_time(), env.now - last.t
    if window <= 0.0:  # two measurements at the same instant: nothing new to measure
        return
    u_other = (busy_other - last.other) / window
    u_total = (busy_total - last.total) / window
    last.other, last.total, last.t = busy_other, busy_total, env.now
    command[0] = rule.period(u_other)
    samples.append(SchedulerSample(env.now, u_other, u_total, command[0]))


def _feedback_scheduler(env: simpy.Environment, cpu: Cpu, setup: LoopSetup, rule: PeriodPolicy,
                        command: list, samples: list, others: Sequence[str]) -> Iterator:
    """Release a scheduler job every T_fs, whether or not the previous one has completed."""
    period, last, index = setup.scheduler_period, _Measurement(), 0
    while (index + 1) * period < setup.duration:
        release = (index + 1) * period
        yield env.timeout(release - env.now)
        env.process(_feedback_job(env, cpu, setup, rule, index, release, last, command, samples, others))
        index += 1


#: Relative difference between two periods that counts (an on-time interval is the commanded number
#: itself, so it differs by 0).
OFF_SCHEDULE_TOLERANCE = 1e-9


def off_schedule_steps(jobs: Sequence[ControlJob], schedule: str, h_min: float, h_max: float) -> int:
    """Steps outside the loop the design's certificate covers.

    A step leaves it when its real interval (to the next release) or the period passed to the C lies
    outside [h_min, h_max], and, with ``schedule = "ahead"``, when the real interval differs from the
    period passed (the step of a late job: its next sample came later than programmed). With
    ``"behind"`` each update runs over the interval measured when it has ended (``step_behind``), so
    a late job or a change of period stays in the certified loop. The last job has no next release
    and is not counted.
    """
    low, high = h_min * (1 - OFF_SCHEDULE_TOLERANCE), h_max * (1 + OFF_SCHEDULE_TOLERANCE)

    def leaves(job: ControlJob) -> bool:
        if not (low <= job.interval <= high and low <= job.h <= high):
            return True
        return schedule == "ahead" and abs(job.interval - job.h) > OFF_SCHEDULE_TOLERANCE * job.h

    return sum(1 for job in jobs[:-1] if leaves(job))


def run_cosim_loop(name: str, setup: LoopSetup, rule: PeriodPolicy, controller, clock: PlantClock,
             reference: Callable[[float], np.ndarray]) -> LoopRun:
    """Co-simulate one controller over ``setup.duration`` seconds.

    Parameters
    ----------
    name : str
        The controller's name in the results.
    setup : LoopSetup
        CPU, tasks and timing.
    rule : PeriodPolicy
        The feedback scheduler's period rule.
    controller : object
        ``reset()``, ``step(v, h) -> u`` and ``flags`` (a :class:`lpvgen.codegen.build.CController`).
    clock : PlantClock
        The plant at time 0.
    reference : callable
        ``r(t)``.

    Returns
    -------
    LoopRun
    """
    env = simpy.Environment()
    cpu = Cpu(env, setup.policy)
    controller.reset()
    command, jobs, samples = [rule.initial()], [], []
    env.process(_control_task(env, cpu, setup, controller, clock, reference, command, jobs))
    others = [SCHEDULER] + [t.name for t in setup.tasks]
    env.process(_feedback_scheduler(env, cpu, setup, rule, command, samples, others))
    for order, task in enumerate(setup.tasks, start=2):
        env.process(periodic(env, cpu, task, order, task_rng(setup.seed, order), setup.duration))
    env.run(until=setup.duration)
    clock.advance_to(setup.duration)
    return LoopRun(name, tuple(jobs), Schedule(tuple(cpu.jobs), cpu.segments_so_far()), tuple(samples),
                   np.array(clock.grid_t), np.array(clock.grid_tracked), np.array(clock.grid_error),
                   clock.iu2, clock.lost_at, setup.duration)
