"""The closed-loop runs behind the measured claims and Figs. 7-8, run in parallel processes.

All runs use the square reference of :class:`ScenarioSettings` on every tracked signal and the
design's plant (the nonlinear model when the spec names one, by :class:`RungeKuttaPlant`), with the
controller wrapped in :class:`ScheduleOnChange`; both are checked against the plain simulator in
``tests/analysis/test_report.py``.
"""

import logging
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

from lpvgen.analysis.closed_loop import require_tracking, simulate
from lpvgen.analysis.plants import default_plant_kind
from lpvgen.analysis.result import SimulationResult
from lpvgen.analysis.settings import ScenarioSettings

log = logging.getLogger(__name__)

#: Largest |x| entry a run may reach before it stops as not bounded.
STATE_LIMIT = 1e6


@dataclass(frozen=True)
class Job:
    """One run: its name, profile name, constant period (or None), duration (s) and amplitude."""

    name: str
    profile: str
    period: float | None
    duration: float
    amplitude: float
    informational: bool = False

    def describe(self, unit: str) -> str:
        """``"informational ±2 V run"`` / ``"sine ±1 V run"``: what the run is, for a log line."""
        level = f"±{self.amplitude:g}{' ' + unit if unit else ''}"
        return f"informational {level} run" if self.informational else f"{self.name} {level} run"


@dataclass(frozen=True, eq=False)
class Scenarios:
    """The runs behind the measured claims and Figs. 7-8.

    Attributes
    ----------
    settings : ScenarioSettings
        What was run.
    plant_kind : str
        ``"nonlinear"`` or ``"linear"``.
    runs : dict of str to SimulationResult
        ``constant_h_min``, ``constant_h_max`` (one reference period each), ``sine``, ``square``,
        ``random`` (``settings.stability_duration_s`` each) and ``large_amplitude`` (constant
        h_max, one reference period at ``settings.large_amplitude``).
    """

    settings: ScenarioSettings
    plant_kind: str
    runs: dict = field(default_factory=dict)


def scenario_jobs(design, settings: ScenarioSettings) -> list[Job]:
    """The runs of :class:`Scenarios`, longest first."""
    p = design.polytope
    long, ref, a = settings.stability_duration_s, settings.reference_period_s, settings.amplitude
    return [Job("sine", "sine", None, long, a), Job("square", "square", None, long, a),
            Job("random", "random", None, long, a), Job("constant_h_min", "constant", p.h_min, ref, a),
            Job("constant_h_max", "constant", p.h_max, ref, a),
            Job("large_amplitude", "constant", p.h_max, ref, settings.large_amplitude, informational=True)]


def _run_job(design, settings: ScenarioSettings, plant_kind: str, job: Job) -> SimulationResult:
    log.info("simulating %s (%s plant, %g s)", job.name, plant_kind, job.duration)
    return simulate(design, job.profile, job.duration, plant_kind, amplitude=job.amplitude,
                    reference_period_s=settings.reference_period_s, period=job.period,
                    state_limit=STATE_LIMIT, warn_on_divergence=False)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate a pool's worker processes and drop its queued runs.

    ``shutdown(wait=True)`` (what the ``with`` block does) waits for every running simulation: a
    signal then ended ``lpvgen report`` 6-8 s late, and a SIGTERM sent to the CLI alone (its workers
    do not get it) not at all until they finished.
    """
    for process in list(getattr(pool, "_processes", {}).values()):  # no public API kills a worker
        if process.is_alive():
            process.kill()  # not terminate(): a forked worker has the CLI's SIGTERM handler, runs on
    pool.shutdown(wait=False, cancel_futures=True)


def run_scenarios(design, settings: ScenarioSettings | None = None, plant_kind: str | None = None,
                  workers: int | None = None) -> Scenarios:
    """Run every scenario of :class:`Scenarios`, in parallel processes.

    A run that leaves the bound ``|x| <= STATE_LIMIT`` is kept (as not bounded) and logged as one
    warning that says which run it was.

    Parameters
    ----------
    design : Design
        A tracking design.
    settings : ScenarioSettings, optional
        Reference, profiles and durations; default :meth:`ScenarioSettings.for_design`.
    plant_kind : {"nonlinear", "linear"}, optional
        Default: nonlinear if the spec has a nonlinear model.
    workers : int, optional
        Number of processes; default ``os.cpu_count()`` (at most one per run). 1 runs in-process.
    """
    require_tracking(design, "the closed-loop scenarios")
    settings = settings or ScenarioSettings.for_design(design)
    plant_kind = plant_kind or default_plant_kind(design)
    jobs = scenario_jobs(design, settings)
    workers = min(len(jobs), workers or os.cpu_count() or 1)
    if workers <= 1:
        results = [_run_job(design, settings, plant_kind, job) for job in jobs]
    else:
        pool = ProcessPoolExecutor(max_workers=workers)
        try:
            futures = [pool.submit(_run_job, design, settings, plant_kind, job) for job in jobs]
            results = [future.result() for future in futures]
        except BaseException:  # SIGINT/SIGTERM (or a failed run): stop the workers now, not after their runs
            _stop_workers(pool)
            raise
        pool.shutdown()
    tracked = design.spec.signals.tracked
    unit = tracked[0].unit if len({s.unit for s in tracked}) == 1 else ""
    for job, result in zip(jobs, results, strict=True):
        if result.diverged:
            limit = f"{STATE_LIMIT:g}".replace("e+0", "e").replace("e+", "e")  # 1e+06 -> 1e6
            log.warning("%s left the bound |x| ≤ %s at t = %.4g s: kept as NOT bounded",
                        job.describe(unit), limit, result.end_time)
    runs = {job.name: result for job, result in zip(jobs, results, strict=True)}
    return Scenarios(settings, plant_kind, runs)
