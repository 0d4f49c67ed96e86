"""Compile an emitted fixed-point folder with cffi and drive it like the Python reference.

:func:`build_fixed_controller` compiles ``{prefix}.c`` and ``lpv_fixed.c`` exactly as shipped (with
``-DLPV_FIXED_Q15`` for q15) through :func:`lpvgen.codegen.build.compile_module`, and
:class:`FixedCController` offers the API of :class:`lpvgen.codegen.fixedpoint.reference.FixedPointController`
(words in, words out), so the two can be compared bit for bit.
"""

from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

import numpy as np

from lpvgen.codegen.build import (
    DEFAULT_COMPILE_ARGS,
    CompiledController,
    compile_module,
    controller_cdef,
    header_type,
)


def fixed_cdef(prefix: str, word: str, behind: bool = False) -> str:
    """The declarations cffi needs of a generated fixed-point header (see :func:`controller_cdef`).

    ``behind``: the header declares ``{prefix}_step_behind_ticks`` (``sampling.schedule = "behind"``).
    """
    step_behind = "int {p}_step_behind_ticks({p}_state_t *s, uint32_t ticks_last, const {n} y[], {n} u[]);"
    return controller_cdef(
        prefix, "q", word, period_field="fraction",
        functions=("int {p}_set_period_ticks({p}_state_t *s, uint32_t ticks);",
                   "int {p}_set_period({p}_state_t *s, uint32_t h_word);",
                   *((step_behind,) if behind else ())))


def header_word(header: str, prefix: str) -> str:
    """``"int32_t"`` or ``"int16_t"``: the ``{prefix}_q`` type of a generated fixed-point header."""
    return header_type(header, prefix, "q", ("int32_t", "int16_t"), fix="emit with --precision q31 or q15")


def build_fixed(folder: str | Path, prefix: str, *, extra_compile_args: Sequence[str] = DEFAULT_COMPILE_ARGS
                ) -> ModuleType:
    """Compile a fixed-point folder (once per content) and import it."""
    folder = Path(folder)
    header = (folder / f"{prefix}.h").read_text(encoding="utf-8")
    word = header_word(header, prefix)
    sources = (f"{prefix}.h", f"{prefix}.c", "lpv_fixed.h", "lpv_fixed.c")
    behind = f"{prefix}_step_behind_ticks(" in header
    return compile_module(folder, prefix, sources=sources,
                          compiled=(f"{prefix}.c", "lpv_fixed.c"), cdef=fixed_cdef(prefix, word, behind),
                          define_macros=[("LPV_FIXED_Q15", "1")] if word == "int16_t" else [],
                          extra_compile_args=extra_compile_args)


class FixedCController(CompiledController):
    """A compiled fixed-point C controller with the API of the Python reference (words in and out).

    Made from a cffi module of :func:`build_fixed` and the prefix (as :class:`CompiledController`).
    """

    result_type = np.int64

    def __init__(self, module: ModuleType, prefix: str) -> None:
        dtype = np.int16 if module.ffi.sizeof(f"{prefix}_q") == 2 else np.int32
        super().__init__(module, prefix, "q", dtype)
        self._c_set_period_ticks = self._function("set_period_ticks")
        self._c_set_period = self._function("set_period")
        self._c_step_behind_ticks = getattr(module.lib, f"{prefix}_step_behind_ticks", None)

    def step_behind_ticks(self, y: np.ndarray, ticks_last: int) -> np.ndarray:
        """``{prefix}_step_behind_ticks`` (only in a folder emitted with ``sampling.schedule = "behind"``)."""
        if self._c_step_behind_ticks is None:
            raise AttributeError(f"{self.prefix}_step_behind_ticks: emitted with "
                                 "sampling.schedule = \"ahead\"")
        self._load(y)
        self._c_step_behind_ticks(self._s, int(ticks_last), self._y_c, self._u_c)
        return self._u.astype(self.result_type)

    def set_period_ticks(self, ticks: int) -> int:
        """``{prefix}_set_period_ticks``."""
        return int(self._c_set_period_ticks(self._s, int(ticks)))

    def set_period_q(self, h_word: int) -> int:
        """``{prefix}_set_period``."""
        return int(self._c_set_period(self._s, int(h_word)))

    def _load(self, y: np.ndarray) -> None:
        self._y[:] = np.asarray(y, dtype=np.int64)

    def step(self, y: np.ndarray) -> np.ndarray:
        """``{prefix}_step`` at the scheduled period."""
        return self._step(y)

    @property
    def x(self) -> np.ndarray:
        """The state words."""
        return self._state_values()


def build_fixed_controller(folder: str | Path, prefix: str) -> FixedCController:
    """Compile (once per content) and return a fresh :class:`FixedCController`."""
    return FixedCController(build_fixed(folder, prefix), prefix)
