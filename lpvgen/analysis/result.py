"""The record of one closed-loop run and its CSV form."""

import csv
import io
import os
from dataclasses import dataclass

import numpy as np

from lpvgen.analysis.plotting import response_figure, write_png
from lpvgen.runtime.outputs import write_text_atomic

#: Column groups of the CSV, in order: prefix and attribute.
_GROUPS = (("r", "r", "reference_labels"), ("y", "y", "output_labels"), ("u", "u", "input_labels"),
           ("x", "x", "state_labels"), ("tracked", "tracked", "tracked_labels"))


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A closed-loop run, one row per sampling instant ``t_k``.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sampling instants (s).
    h : ndarray, shape (K,)
        Interval from ``t_k`` to ``t_{k+1}`` given to the controller and to the plant (s).
    r : ndarray, shape (K, n_r)
        References at ``t_k`` (reference ``j`` is the set point of tracked signal ``j``).
    y : ndarray, shape (K, ny)
        Measurements at ``t_k`` as the controller saw them (after quantisation).
    u : ndarray, shape (K, nu)
        Controller output after the actuator saturation, held over ``[t_k, t_{k+1})``.
    x : ndarray, shape (K, nx)
        Plant state at ``t_k``.
    flags : ndarray of int, shape (K,)
        Controller status flags (``set_period`` or-ed with ``update``).
    reference_labels, output_labels, input_labels, state_labels : tuple of str
        ``"name (unit)"`` of each column.
    tracked : ndarray, shape (K, n_tracked)
        The tracked signals ``M x`` at ``t_k`` (no columns when the run had no tracked matrix).
    tracked_labels : tuple of str
        Their labels.
    diverged : bool
        True if the run stopped early because the state left the limit.
    """

    t: np.ndarray
    h: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    x: np.ndarray
    flags: np.ndarray
    reference_labels: tuple[str, ...]
    output_labels: tuple[str, ...]
    input_labels: tuple[str, ...]
    state_labels: tuple[str, ...]
    tracked: np.ndarray | None = None
    tracked_labels: tuple[str, ...] = ()
    diverged: bool = False

    def __post_init__(self) -> None:
        if self.tracked is None:
            object.__setattr__(self, "tracked", np.zeros((len(self.t), 0)))

    @property
    def end_time(self) -> float:
        """The end of the last interval (s): where the run stopped (0 for an empty run)."""
        return float(self.t[-1] + self.h[-1]) if self.t.size else 0.0

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write the run as CSV, one header row of labels, atomically (:mod:`lpvgen.runtime.outputs`).

        Columns: ``t (s)``, ``h (s)``, then ``r:``, ``y:``, ``u:``, ``x:`` and ``tracked:`` columns with
        their labels, then ``flags``. Floats are written with ``repr`` (shortest round-trip form), so
        :meth:`from_csv` gives the arrays back exactly.
        """
        header = ["t (s)", "h (s)"]
        blocks = [self.t[:, None], self.h[:, None]]
        for prefix, attribute, labels in _GROUPS:
            header += [f"{prefix}:{label}" for label in getattr(self, labels)]
            blocks.append(getattr(self, attribute))
        header.append("flags")
        data = np.hstack(blocks) if len(self.t) else np.empty((0, len(header) - 1))

        text = io.StringIO()
        csv.writer(text, lineterminator="\n").writerow(header)  # labels may need quoting
        # the rows are numbers only (a float's repr has no comma, quote or newline): joined directly,
        # as csv.writer would write them, at a third less cost
        text.write("".join([",".join(map(repr, row)) + f",{int(flag)}\n"
                            for row, flag in zip(data.tolist(), self.flags.tolist(), strict=True)]))
        write_text_atomic(path, text.getvalue())

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> "SimulationResult":
        """Read a file written by :meth:`to_csv` (``diverged`` is not stored and reads False)."""
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
        header, body = rows[0], rows[1:]
        data = np.array([[float(v) for v in row] for row in body]).reshape(len(body), len(header))
        columns: dict[str, list[int]] = {prefix: [] for prefix, _, _ in _GROUPS}
        labels: dict[str, list[str]] = {prefix: [] for prefix, _, _ in _GROUPS}
        for j, name in enumerate(header[2:-1], start=2):
            prefix, label = name.split(":", 1)
            columns[prefix].append(j)
            labels[prefix].append(label)
        values = {attribute: data[:, columns[prefix]] for prefix, attribute, _ in _GROUPS}
        names = {attribute: tuple(labels[prefix]) for prefix, _, attribute in _GROUPS}
        return cls(t=data[:, 0], h=data[:, 1], flags=data[:, -1].astype(int), **values, **names)

    def plot(self, path: str | os.PathLike, title: str = "") -> None:
        """Draw the run (:func:`lpvgen.analysis.plotting.response_figure`) to a PNG, atomically."""
        write_png(response_figure(self, title), path)
