"""A TOML table being read: known keys taken one by one, the rest refused with a "did you mean"."""

import difflib
from typing import Any

import numpy as np

from lpvgen.runtime.errors import SpecError
from lpvgen.spec import limits
from lpvgen.spec.limits import Range

_MISSING = object()


class Table:
    """A TOML table being read: takes known keys and complains about the rest.

    Parameters
    ----------
    data : dict
        The table as ``tomllib`` read it.
    path : str
        Its dotted place in the spec (``"plant"``, ``"weights.error"``), for the messages.
    """

    def __init__(self, data: Any, path: str):
        if not isinstance(data, dict):
            raise SpecError(f"{path or 'spec'}: expected a table, got {type(data).__name__}")
        self.data = dict(data)
        self.path = path
        self.asked: set[str] = set()  # every key read, present or not: the candidates of "did you mean"

    def field(self, key: str) -> str:
        """The dotted name of ``key`` in the spec, for messages."""
        return f"{self.path}.{key}" if self.path else key

    def take(self, key: str, default: Any = _MISSING) -> Any:
        """Remove and return ``key``; ``default`` when absent, or a SpecError if there is none."""
        self.asked.add(key)
        if key in self.data:
            return self.data.pop(key)
        if default is _MISSING:
            raise SpecError(f"{self.field(key)}: missing; add it to the spec (see docs/spec.md)")
        return default

    def table(self, key: str, required: bool = False) -> "Table":
        """The sub-table ``key`` as a :class:`Table` (empty if absent and not required)."""
        value = self.take(key, _MISSING if required else {})
        return Table(value, self.field(key))

    def number(self, key: str, default: Any = _MISSING, positive: bool = False,
               allowed: Range | None = None) -> float:
        """A finite float (``positive``: > 0; in ``allowed``), or a SpecError naming the field."""
        raw = self.take(key, default)
        if allowed is not None and isinstance(raw, int) and not isinstance(raw, bool) \
                and not allowed.low <= raw <= allowed.high:
            raise SpecError(f"{self.field(key)} = {limits.short_int(raw)}: outside the supported range "
                            f"{allowed.describe()}; see docs/spec.md (Ranges)")
        value = limits.finite_number(raw, self.field(key))
        if positive and value <= 0.0:
            raise SpecError(f"{self.field(key)} = {value!r}: must be > 0")
        return value if allowed is None else limits.in_range(value, self.field(key), allowed)

    def integer(self, key: str, default: Any = _MISSING, high: int | None = None) -> int:
        """An integer (not a bool), at most ``high`` if given."""
        value = self.take(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise SpecError(f"{self.field(key)} = {value!r}: expected an integer")
        if high is not None and value > high:
            raise SpecError(f"{self.field(key)} = {limits.short_int(value)}: at most {high}")
        return value

    def string(self, key: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None) -> str:
        """A string, one of ``choices`` if given."""
        value = self.take(key, default)
        if not isinstance(value, str):
            raise SpecError(f"{self.field(key)} = {value!r}: expected a string")
        if choices is not None and value not in choices:
            raise SpecError(f"{self.field(key)} = {value!r}: use one of {', '.join(map(repr, choices))}")
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        """``true`` or ``false``."""
        value = self.take(key, default)
        if not isinstance(value, bool):
            raise SpecError(f"{self.field(key)} = {value!r}: expected true or false")
        return value

    def matrix(self, key: str, default: Any = _MISSING, rows: int | None = None,
               cols: int | None = None) -> np.ndarray:
        """A finite 2-D float matrix (:func:`to_matrix`), with optional shape checks."""
        value = self.take(key, default)
        return to_matrix(value, self.field(key), rows, cols)

    def square_matrix(self, key: str) -> np.ndarray:
        """The square matrix ``key`` (a state matrix)."""
        matrix = self.matrix(key)
        if matrix.shape[0] != matrix.shape[1]:
            raise SpecError(f"{self.field(key)}: is {matrix.shape[0]}x{matrix.shape[1]}, must be square")
        return matrix

    def matrix_or_zeros(self, key: str, rows: int, cols: int) -> np.ndarray:
        """The rows x cols matrix ``key``, zero if it is not given (a feedthrough)."""
        return self.matrix(key, np.zeros((rows, cols)).tolist(), rows=rows, cols=cols)

    def finish(self) -> None:
        """Refuse the keys nobody took: one SpecError naming the first, with a "did you mean"."""
        if self.data:
            unknown = ", ".join(sorted(self.data))
            where = self.path or "the top level"
            first = sorted(self.data)[0]
            close = difflib.get_close_matches(first, sorted(self.asked - set(self.data)), n=1, cutoff=0.6)
            fix = f"did you mean {close[0]} (docs/spec.md)?" if close else \
                "check the spelling against docs/spec.md"
            raise SpecError(f"{self.field(first)}: unknown key ({unknown} in {where}); {fix}")


def to_matrix(value: Any, field_path: str, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    """A finite 2-D float matrix from nested lists, with an optional shape check."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = [[value]]
    if not isinstance(value, list) or not value or not all(isinstance(r, list) for r in value):
        raise SpecError(f"{field_path}: expected a matrix as a list of rows, e.g. [[1.0, 0.0]]")
    lengths = {len(r) for r in value}
    if len(lengths) != 1 or 0 in lengths:
        raise SpecError(f"{field_path}: rows have different lengths {sorted(lengths)}")
    for i, row in enumerate(value):
        for j, x in enumerate(row):
            if isinstance(x, list):
                raise SpecError(f"{field_path}: entry [{i}][{j}] is a list; a matrix is a list of rows "
                                "of numbers, e.g. [[1.0, 0.0]] (nested one level, not deeper)")
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise SpecError(f"{field_path}: every entry must be a number ([{i}][{j}] is {x!r})")
            if isinstance(x, int) and abs(x) > limits.MAX_MATRIX_ENTRY:  # before float() overflows
                raise SpecError(f"{field_path}[{i}][{j}] = {limits.short_int(x)}: outside the supported "
                                f"range (|entry| <= {limits.MAX_MATRIX_ENTRY:g}); see docs/spec.md (Ranges)")
    matrix = np.array(value, dtype=float)
    if not np.all(np.isfinite(matrix)):
        raise SpecError(f"{field_path}: contains NaN or inf; give finite numbers")
    if np.max(np.abs(matrix)) > limits.MAX_MATRIX_ENTRY:
        i, j = np.unravel_index(np.argmax(np.abs(matrix)), matrix.shape)
        raise SpecError(f"{field_path}[{i}][{j}] = {float(matrix[i, j])!r}: outside the supported range "
                        f"(|entry| <= {limits.MAX_MATRIX_ENTRY:g}); see docs/spec.md (Ranges)")
    if rows is not None and matrix.shape[0] != rows:
        raise SpecError(f"{field_path}: has {matrix.shape[0]} rows, expected {rows}")
    if cols is not None and matrix.shape[1] != cols:
        raise SpecError(f"{field_path}: has {matrix.shape[1]} columns, expected {cols}")
    return matrix
