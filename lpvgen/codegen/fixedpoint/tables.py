"""Quantisation of the vertex tables: per-row shifts and integer coefficients.

The controller's table Θ_i = [C_i D_i; A_i − I B_i] (output rows, then state rows in increment
form; columns x then y) is stored per vertex as integers. Row r produces a value in the Q format
f_r of its output (u_i or the increment of x_k) from columns in the formats f_j of x and y; its real
coefficient in LSB units is ``c_rj = θ_rj·2^(f_r − f_j)``, stored as ``Θ_rj = round(c_rj·2^s_r)`` with
the row shift s_r chosen as the largest for which ``Σ_j max_i |Θ_i,rj| <= 2^(W−1) − 1``. So every
blended coefficient (a convex combination of the vertices' integers, rounded) is a word, and every
accumulator ``Σ_j Θ_rj Z_j`` with words Z_j is below ``(2^(W−1) − 1)·2^(W−1) < 2^(2W−2)`` in magnitude,
whatever the inputs: the accumulators cannot overflow, by construction.
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lpvgen.codegen.fixedpoint.arithmetic import QFormat, WordSize
from lpvgen.runtime.errors import SpecError
from lpvgen.synthesis.controller import VertexMatrices


class RowGainTooLargeError(SpecError):
    """A row's gain needs a negative shift: its output format must lose ``bits`` fractional bits."""

    def __init__(self, message: str, row: int, bits: int) -> None:
        super().__init__(message)
        self.row = row
        self.bits = bits


@dataclass(frozen=True)
class QuantisedTables:
    """The integer vertex tables of one controller.

    Attributes
    ----------
    shifts : tuple of int
        s_r per row (nu output rows, then nx state rows).
    tables : tuple of tuple of int
        One flattened row-major table per vertex, (nu + nx)·(nx + ny) integers.
    rows, cols : int
        nu + nx and nx + ny.
    """

    shifts: tuple[int, ...]
    tables: tuple[tuple[int, ...], ...]
    rows: int
    cols: int

    def array(self, vertex: int) -> np.ndarray:
        """Vertex ``vertex``'s table as an int64 (rows, cols) array."""
        return np.array(self.tables[vertex], dtype=np.int64).reshape(self.rows, self.cols)


def real_tables(vertices: Sequence[VertexMatrices]) -> list[np.ndarray]:
    """Θ_i = [C_i D_i; A_i − I B_i] (the C layout) of each vertex."""
    return [np.block([[v.C, v.D], [v.A - np.eye(v.A.shape[0]), v.B]]) for v in vertices]


def _row_scales(row_formats: Sequence[QFormat], col_formats: Sequence[QFormat]) -> np.ndarray:
    return np.array([[r.frac - c.frac for c in col_formats] for r in row_formats], dtype=np.int64)


def _rounded(values: np.ndarray, shift: int) -> np.ndarray:
    return np.rint(np.ldexp(values, shift))


def quantise(vertices: Sequence[VertexMatrices], word: WordSize, row_formats: Sequence[QFormat],
             col_formats: Sequence[QFormat]) -> QuantisedTables:
    """Integer tables and row shifts of ``vertices`` (see the module docstring).

    Parameters
    ----------
    vertices : sequence of VertexMatrices
        The implemented controller's vertices.
    word : WordSize
        The word size.
    row_formats : sequence of QFormat
        The formats of u (nu), then of x (nx): the outputs of the rows.
    col_formats : sequence of QFormat
        The formats of x (nx), then of y (ny): the columns.

    Raises
    ------
    SpecError
        If a row's gain is too large for the word even with shift 0.
    """
    thetas = real_tables(vertices)
    exponents = _row_scales(row_formats, col_formats)
    gains = [np.ldexp(theta, exponents) for theta in thetas]  # c_rj per vertex, exact powers of two
    rows, cols = thetas[0].shape
    shifts = []
    for r in range(rows):
        row_gains = np.array([g[r] for g in gains])
        l1 = float(np.abs(row_gains).max(axis=0).sum())
        shift = word.max_shift if l1 == 0.0 else min(word.max_shift,
                                                     math.floor(math.log2(word.word_max / l1)) + 1)
        while np.abs(_rounded(row_gains, shift)).max(axis=0).sum() > word.word_max:
            shift -= 1
        if shift < 0:
            raise RowGainTooLargeError(
                f"controller row {r} ({row_formats[r].name}): gain {l1:.3g} LSB per LSB is too large for "
                f"{word.precision}; narrow the signal ranges or use --precision q31", r, -shift)
        shifts.append(shift)
    tables = []
    for g in gains:
        table = np.array([_rounded(g[r], shifts[r]) for r in range(rows)])
        tables.append(tuple(int(v) for v in table.reshape(-1)))
    return QuantisedTables(tuple(shifts), tuple(tables), rows, cols)


def quantised_vertices(quantised: QuantisedTables, row_formats: Sequence[QFormat],
                       col_formats: Sequence[QFormat], nx: int, nu: int) -> tuple[VertexMatrices, ...]:
    """The real vertex matrices the integer tables represent exactly (float64, exact values).

    ``θ̃_rj = Θ_rj·2^(−s_r)·2^(f_j − f_r)``; A_i = I + (the state block).
    """
    exponents = -_row_scales(row_formats, col_formats) - np.array(quantised.shifts, dtype=np.int64)[:, None]
    result = []
    for i in range(len(quantised.tables)):
        theta = np.ldexp(quantised.array(i).astype(np.float64), exponents)
        result.append(VertexMatrices(A=theta[nu:, :nx] + np.eye(nx), B=theta[nu:, nx:], C=theta[:nu, :nx],
                                     D=theta[:nu, nx:]))
    return tuple(result)
