"""The output folder of ``lpvgen cosim``: metrics.json, trace.csv, schedule.png, response.png, summary.md.

The files go through :func:`lpvgen.runtime.outputs.write_folder` (temporary files, then renames, with a
manifest), so a failed run leaves nothing half-written, and only files lpvgen wrote are ever
replaced; the folder is checked before the run (:func:`check_output_folder`).
``metrics.json`` holds no wall times, so the same scenario and seed give the same bytes.
"""

import csv
import io
import json
import logging
import os
from pathlib import Path

import numpy as np

from lpvgen.analysis.figures import new_figure
from lpvgen.cosim.loop import CONTROL, SCHEDULER, LoopRun
from lpvgen.cosim.run import CosimResult
from lpvgen.runtime import outputs
from lpvgen.runtime.outputs import write_folder
from lpvgen.spec.signals import Signals

log = logging.getLogger(__name__)

COSIM_FILES = ("metrics.json", "trace.csv", "schedule.png", "response.png", "summary.md")
#: Width of the default Gantt window (s).
GANTT_WIDTH = 0.05


def check_output_folder(outdir: str | os.PathLike, force: bool = False) -> Path:
    """Raise SpecError unless a cosim run can be written into ``outdir`` (checked before the run).

    See :func:`lpvgen.runtime.outputs.check_output_folder`.
    """
    return outputs.check_output_folder(outdir, COSIM_FILES, force=force)


def signals_of(result: CosimResult) -> Signals:
    """The design's named signals (defaults if the spec carries none)."""
    spec = result.design.spec
    if spec.signals is not None:
        return spec.signals
    return Signals.defaults(spec.plant.B.shape[1], spec.plant.C.shape[0], spec.problem.tracked.shape[0])


def metrics_json(result: CosimResult) -> str:
    """metrics.json: deterministic text (insertion order, shortest round-trip floats)."""
    return json.dumps(result.metrics, indent=1) + "\n"


def trace_csv(result: CosimResult) -> str:
    """One row per control job of every controller."""
    signals = signals_of(result)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["controller", "job", "release_s", "start_s", "finish_s", "h_s", "latency_s"]
                    + [f"r_{s.name}" for s in signals.tracked] + [s.name for s in signals.outputs]
                    + [s.name for s in signals.inputs] + ["flags"])
    for name, run in result.runs.items():
        for job in run.jobs:
            times = (job.record.release, job.record.start, job.record.finish, job.h, job.latency)
            values = (*times, *job.reference, *job.y, *job.u)
            writer.writerow([name, job.record.index, *map(repr, values), job.flags])
    return buffer.getvalue()


def gantt_window(result: CosimResult) -> tuple[float, float]:
    """The scenario's window, else ``GANTT_WIDTH`` from the first load step (or from 0)."""
    scenario = result.scenario
    if scenario.gantt is not None:
        return scenario.gantt
    steps = [step.t for task in scenario.tasks for step in task.load if step.t < scenario.duration]
    start = min(steps) if steps else 0.0
    return start, min(scenario.duration, start + GANTT_WIDTH)


def _colour(result: CosimResult, name: str) -> str:
    """One colour per controller, by its place in the scenario (tab10 from C4: C0-C3 are the tasks)."""
    return f"C{4 + list(result.runs).index(name)}"


def schedule_figure(result: CosimResult):
    """Gantt chart of a window of the first controller's run; utilisation and period over the whole run."""
    run = next(iter(result.runs.values()))
    t0, t1 = gantt_window(result)
    tasks = [CONTROL, SCHEDULER] + [t.name for t in result.scenario.tasks]
    figure = new_figure(10.0, 7.5)
    gantt, load, period = figure.subplots(3, 1, height_ratios=[2.2, 1.0, 1.0])
    colours = [f"C{i}" for i in range(len(tasks))]
    for row, task in enumerate(tasks):
        bars = [(s.start, s.end - s.start) for s in run.schedule.segments
                if s.task == task and s.end > t0 and s.start < t1]
        gantt.broken_barh(bars, (row - 0.35, 0.7), facecolors=colours[row], edgecolor="black", linewidth=0.3)
        jobs = [j for j in run.schedule.jobs if j.task == task and t0 <= j.release <= t1]
        gantt.plot([j.release for j in jobs], [row + 0.42] * len(jobs), "|", color="black", markersize=5)
        late = [j.deadline for j in jobs if j.missed and t0 <= j.deadline <= t1]
        gantt.plot(late, [row] * len(late), "x", color="red", markersize=7,
                   label="deadline miss" if row == 0 else None)
    gantt.set_yticks(range(len(tasks)), tasks)
    gantt.set_ylim(len(tasks) - 0.4, -0.6)
    gantt.set_xlim(t0, t1)
    gantt.set_xlabel("t (s)")
    gantt.set_title(f"{run.name}: schedule over [{t0:g}, {t1:g}] s ({result.scenario.policy.upper()}; "
                    "| releases, x deadline misses; preempted jobs show as split bars)")
    for name, other in reversed(result.runs.items()):  # the first controller drawn last, on top
        t = [s.t for s in other.scheduler]
        colour = _colour(result, name)
        load.step(t, [s.u_total for s in other.scheduler], where="post", label=name, color=colour)
        period.plot([j.record.release for j in other.jobs[1:]], [1e3 * j.h for j in other.jobs[1:]], ".",
                    markersize=1.5, label=name, color=colour)
    load.axhline(result.scenario.scheduler.u_ref, color="black", linestyle=":", label="U_ref")
    load.set_ylabel("CPU utilisation")
    load.legend(fontsize="small", ncols=4)
    h_min, h_max = result.design.polytope.h_min, result.design.polytope.h_max
    for h in (h_min, h_max):
        period.axhline(1e3 * h, color="black", linestyle=":")
    period.set_ylabel("control period h_k (ms)")
    period.set_xlabel("t (s)")
    period.legend(fontsize="small", ncols=4, markerscale=6)
    for axes in (load, period):
        axes.set_xlim(0.0, result.scenario.duration)
    return figure


def _limits(values: list[np.ndarray], fallback: tuple[float, float]) -> tuple[float, float]:
    """y-limits holding ``values`` (the kept runs' curves) with a 10 % margin; ``fallback`` if none."""
    finite = [v[np.isfinite(v)] for v in values]
    finite = [v for v in finite if v.size]
    low, high = (min(float(v.min()) for v in finite), max(float(v.max()) for v in finite)) if finite \
        else fallback
    low, high = min(low, fallback[0]), max(high, fallback[1])
    margin = 0.1 * (high - low) or 1.0
    return low - margin, high + margin


def response_figure(result: CosimResult):
    """Tracked signals with their reference, and the plant inputs, for each controller.

    The axes hold the reference and the runs that kept the plant (and the actuator limits): a lost
    run, marked by a dotted line at the time it was lost and "LOST" in its label, leaves the axes
    instead of stretching them (a diverged run used to hide the others at 20 000 mm).
    """
    signals = signals_of(result)
    k, m = len(signals.tracked), len(signals.inputs)
    figure = new_figure(10.0, 2.4 * (k + m))
    axes = np.atleast_1d(figure.subplots(k + m, 1, sharex=True))
    kept_tracked, kept_u = [[] for _ in range(k)], [[] for _ in range(m)]
    for name, run in reversed(result.runs.items()):  # the first controller drawn last, on top
        colour = _colour(result, name)
        label = name if run.lost_at is None else f"{name} (LOST at {run.lost_at:.3g} s)"
        times = [j.record.finish for j in run.jobs]
        for i in range(k):
            axes[i].plot(run.grid_t, run.grid_tracked[:, i], linewidth=0.9, label=label, color=colour)
            if run.lost_at is None:
                kept_tracked[i].append(run.grid_tracked[:, i])
            else:
                axes[i].axvline(run.lost_at, color=colour, linestyle=":", linewidth=1.0)
        for j in range(m):
            u = np.array([job.u[j] for job in run.jobs])
            axes[k + j].step(times, u, where="post", linewidth=0.7, label=label, color=colour)
            if run.lost_at is None:
                kept_u[j].append(u)
    first = next(iter(result.runs.values()))
    reference = first.grid_tracked + first.grid_error
    for i, signal in enumerate(signals.tracked):
        axes[i].plot(first.grid_t, reference[:, i], color="black", linestyle="--", linewidth=0.8,
                     label="reference")
        ref = reference[:, i][np.isfinite(reference[:, i])]
        around = (float(ref.min()), float(ref.max())) if ref.size else (-1.0, 1.0)
        axes[i].set_ylim(*_limits(kept_tracked[i], around))
        axes[i].set_ylabel(signal.label())
        axes[i].legend(fontsize="small", ncols=5)
    for j, signal in enumerate(signals.inputs):
        limits = (signal.min, signal.max) if signal.limited else (0.0, 0.0)
        axes[k + j].set_ylim(*_limits(kept_u[j], limits))
        axes[k + j].set_ylabel(signal.label())
        axes[k + j].legend(fontsize="small", ncols=4)
    axes[-1].set_xlabel("t (s)")
    axes[-1].set_xlim(0.0, result.scenario.duration)
    figure.suptitle(f"{result.design.name}: {result.scenario.duration:g} s under CPU load "
                    f"(seed {result.scenario.seed}); u acts at each job's completion")
    return figure


def _cell(value) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _comparison(name: str, run: dict, base: str, reference: dict, duration: float) -> str:
    """One sentence: ``name`` against ``base``; ISE over the time every run reached if one was lost."""
    key, over = "ise", ""
    if run["common_horizon"] < duration:
        key, over = "ise_common", f" over the first {run['common_horizon']:.4g} s (every run reached it)"
    ratio = run[key] / reference[key] if reference[key] else float("nan")
    state = "kept the plant" if run["bounded"] else f"LOST the plant at t = {run['lost_at']:.4g} s"
    return (f"- `{name}` vs `{base}`: ISE{over} {run[key]:.4g} vs {reference[key]:.4g} (ratio {ratio:.3g}), "
            f"∫u² {run['iu2']:.4g} vs {reference['iu2']:.4g}, CPU {run['utilisation']:.3g} vs "
            f"{reference['utilisation']:.3g}, mean period {_cell(run['mean_period'])} vs "
            f"{_cell(reference['mean_period'])} s; `{name}` {state}.")


def _switching_flags(result: CosimResult) -> list[str]:
    """A flagged sentence per run whose period changes leave the class its design claims."""
    lines = []
    for name, run in result.metrics["controllers"].items():
        count = run.get("switching_violations")
        if count:
            switching = result.design.spec.sampling.switching
            lines.append(f"- **`{name}`: {count} period changes outside the design's switching class** "
                         f"({switching.describe()}, sampling.max_rate and dwell): the guarantee claimed "
                         "for that class does not cover this run (γ_certified, proved for arbitrary "
                         "switching, is not affected).")
    return lines


def summary_markdown(result: CosimResult, wall_seconds: float | None = None) -> str:
    """The metrics table and one sentence per comparison with ``lpv``."""
    controllers = result.metrics["controllers"]
    keys = list(next(iter(controllers.values())))
    scenario = result.scenario
    lines = [f"# cosim: {result.design.name}", "",
             f"{scenario.duration:g} s, seed {scenario.seed}, {scenario.policy.upper()}, latency "
             f"{scenario.control.latency}; the same load trace for every controller.", "",
             "| metric | " + " | ".join(controllers) + " |", "|---|" + "---|" * len(controllers)]
    for key in keys:
        if key != "lost_reason":  # a sentence: below the table
            lines.append(f"| {key} | " + " | ".join(_cell(c[key]) for c in controllers.values()) + " |")
    lines.append("")
    for name, run in controllers.items():
        if not run["bounded"]:
            lines.append(f"- `{name}` LOST the plant at t = {run['lost_at']:.4g} s: {run['lost_reason']}.")
    if "lpv" in controllers:
        for name, run in controllers.items():
            if name != "lpv":
                lines.append(_comparison(name, run, "lpv", controllers["lpv"], scenario.duration))
    for name, run in controllers.items():
        lines.append(f"- `{name}` run: {run['background_misses']} background/scheduler deadline misses.")
    lines += _switching_flags(result)
    if wall_seconds is not None:
        simulated = result.scenario.duration * len(result.runs)
        designs = ", ".join(f"{k} {v:.3g} s" for k, v in result.design_seconds.items())
        lines += ["", f"Wall time of the runs: {wall_seconds:.3g} s for {simulated:g} simulated s "
                  f"({wall_seconds / simulated:.3g} s per simulated second)"
                  + (f"; single-period designs: {designs}." if designs else ".")]
    return "\n".join(lines) + "\n"


def _png(figure, dpi: int) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def write_outputs(result: CosimResult, outdir: str | os.PathLike, dpi: int = 100,
                  force: bool = False) -> Path:
    """Write the cosim folder atomically (:func:`lpvgen.runtime.outputs.write_folder`); returns its path.

    ``force`` also writes into a folder that holds other files and no manifest (they stay).
    """
    outdir = Path(outdir)
    check_output_folder(outdir, force)
    files = {
        "metrics.json": metrics_json(result).encode("utf-8"),
        "trace.csv": trace_csv(result).encode("utf-8"),
        "schedule.png": _png(schedule_figure(result), dpi),
        "response.png": _png(response_figure(result), dpi),
        "summary.md": summary_markdown(result, sum(result.run_seconds.values())).encode("utf-8"),
    }
    write_folder(files, outdir, force=force)
    log.info("wrote %s", outdir)
    return outdir


__all__ = ["COSIM_FILES", "LoopRun", "check_output_folder", "write_outputs"]
