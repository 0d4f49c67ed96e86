"""One closed-loop run against time as a figure (Figs. 7-8, ``lpvgen simulate --plot``), and PNG output.

matplotlib is imported inside :func:`new_figure` only: importing this module is cheap.
"""

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lpvgen.runtime.outputs import atomic_output


def new_figure(width: float, height: float):
    """A matplotlib Figure on its own Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def response_figure(result, title: str, outputs: Sequence[int] | None = None):
    """Figs. 7-8: each tracked signal with its reference, the other outputs, u and h against time.

    Parameters
    ----------
    result : lpvgen.analysis.result.SimulationResult
        The run.
    title : str
        Figure title.
    outputs : sequence of int, optional
        The outputs to draw in their own panels; default every output not labelled like a tracked
        signal (:func:`~lpvgen.analysis.closed_loop.tracked_outputs` gives the ones that are).

    Period switches (a change of h between two samples larger than 10 % of the range) are marked
    by thin vertical lines.
    """
    n_tracked = result.tracked.shape[1]
    paired = n_tracked if n_tracked == result.r.shape[1] else 0
    if outputs is None:
        outputs = [i for i, label in enumerate(result.output_labels) if label not in result.tracked_labels]
    unmatched = [] if paired else list(range(result.r.shape[1]))
    panels = paired + len(outputs) + (1 if unmatched else 0) + 2
    figure = new_figure(8.0, 1.9 * panels + 0.6)
    axes = figure.subplots(panels, 1, sharex=True)
    row = 0
    for j in range(paired):
        label = result.tracked_labels[j]
        axes[row].step(result.t, result.r[:, j], where="post", color="tab:orange", linestyle="--",
                       linewidth=1.0, label="reference")
        axes[row].plot(result.t, result.tracked[:, j], color="tab:blue", label=label.split(" ")[0])
        axes[row].set_ylabel(label)
        axes[row].legend(loc="best", fontsize="small")
        row += 1
    if unmatched:
        for j in unmatched:
            axes[row].step(result.t, result.r[:, j], where="post", label=result.reference_labels[j])
        axes[row].set_ylabel("references")
        axes[row].legend(loc="upper right", fontsize="small")
        row += 1
    for i in outputs:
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
        axes[-1].set_xlim(0.0, result.end_time)
    figure.suptitle(title + ("  [diverged: run stopped early]" if result.diverged else ""), fontsize="medium")
    return figure


def write_png(figure, path: str | os.PathLike, dpi: int = 100) -> Path:
    """Save a figure as PNG atomically (:func:`lpvgen.runtime.outputs.atomic_output`)."""
    with atomic_output(path) as temporary:
        figure.savefig(temporary, format="png", dpi=dpi)
    return Path(path)
