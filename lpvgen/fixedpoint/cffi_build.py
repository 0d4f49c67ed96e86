"""Compile an emitted fixed-point folder with cffi and drive it like the Python reference.

:func:`build_fixed_controller` compiles ``{prefix}.c`` and ``lpv_fixed.c`` exactly as shipped (with
``-DLPV_FIXED_Q15`` for q15) through :func:`lpvgen.codegen.build.compile_module`, and
:class:`FixedCController` offers the API of :class:`lpvgen.fixedpoint.reference.FixedPointController`
(words in, words out), so the two can be compared bit for bit.
"""

import re
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

import numpy as np

from ..codegen.build import DEFAULT_COMPILE_ARGS, compile_module
from ..errors import SpecError


def fixed_cdef(prefix: str, word: str) -> str:
    """The declarations cffi needs of a generated fixed-point header."""
    p, P = prefix, prefix.upper()
    return f"""
        typedef {word} {p}_q;
        #define {P}_NX ...
        #define {P}_NY ...
        #define {P}_NU ...
        #define {P}_NUM_VERTICES ...
        #define {P}_THETA_ROWS ...
        #define {P}_THETA_COLS ...
        typedef struct {{
            {p}_q x[...];
            {p}_q theta[...];
            {p}_q fraction;
            int flags;
            ...;
        }} {p}_state_t;
        void {p}_init({p}_state_t *s);
        int {p}_set_period_ticks({p}_state_t *s, uint32_t ticks);
        int {p}_set_period({p}_state_t *s, uint32_t h_word);
        void {p}_output({p}_state_t *s, const {p}_q y[], {p}_q u[]);
        void {p}_update({p}_state_t *s, const {p}_q y[]);
        void {p}_step({p}_state_t *s, const {p}_q y[], {p}_q u[]);
        int {p}_flags(const {p}_state_t *s);
    """


def header_word(header: str, prefix: str) -> str:
    """``"int32_t"`` or ``"int16_t"``: the ``{prefix}_q`` type of a generated fixed-point header."""
    match = re.search(rf"^typedef (int32_t|int16_t) {re.escape(prefix)}_q;", header, re.MULTILINE)
    if match is None:
        raise SpecError(f"{prefix}.h: not a fixed-point header (no {prefix}_q); emit with --precision q31 "
                        "or q15")
    return match.group(1)


def build_fixed(folder: str | Path, prefix: str, *, extra_compile_args: Sequence[str] = DEFAULT_COMPILE_ARGS
                ) -> ModuleType:
    """Compile a fixed-point folder (once per content) and import it."""
    folder = Path(folder)
    header = (folder / f"{prefix}.h").read_text(encoding="utf-8")
    word = header_word(header, prefix)
    sources = (f"{prefix}.h", f"{prefix}.c", "lpv_fixed.h", "lpv_fixed.c")
    return compile_module(folder, prefix, sources=sources,
                          compiled=(f"{prefix}.c", "lpv_fixed.c"), cdef=fixed_cdef(prefix, word),
                          define_macros=[("LPV_FIXED_Q15", "1")] if word == "int16_t" else [],
                          extra_compile_args=extra_compile_args)


class FixedCController:
    """A compiled fixed-point C controller with the API of the Python reference (words in and out)."""

    def __init__(self, module: ModuleType, prefix: str) -> None:
        ffi, lib = module.ffi, module.lib
        P = prefix.upper()
        self.nx, self.ny, self.nu = (getattr(lib, f"{P}_{n}") for n in ("NX", "NY", "NU"))
        self.dtype = np.int16 if ffi.sizeof(f"{prefix}_q") == 2 else np.int32
        self._ffi, self._lib, self._prefix = ffi, lib, prefix
        self._s = ffi.new(f"{prefix}_state_t *")
        self._y = np.zeros(self.ny, self.dtype)
        self._u = np.zeros(self.nu, self.dtype)
        pointer = f"{prefix}_q *"
        self._y_c = ffi.cast(pointer, ffi.from_buffer(self._y))
        self._u_c = ffi.cast(pointer, ffi.from_buffer(self._u))
        self._init = getattr(lib, f"{prefix}_init")
        self._ticks = getattr(lib, f"{prefix}_set_period_ticks")
        self._seconds = getattr(lib, f"{prefix}_set_period")
        self._output = getattr(lib, f"{prefix}_output")
        self._update = getattr(lib, f"{prefix}_update")
        self._step = getattr(lib, f"{prefix}_step")
        self._flags = getattr(lib, f"{prefix}_flags")
        self.reset()

    def reset(self) -> None:
        """``{prefix}_init``."""
        self._init(self._s)

    def set_period_ticks(self, ticks: int) -> int:
        """``{prefix}_set_period_ticks``."""
        return int(self._ticks(self._s, int(ticks)))

    def set_period_q(self, h_word: int) -> int:
        """``{prefix}_set_period``."""
        return int(self._seconds(self._s, int(h_word)))

    def _load(self, y: np.ndarray) -> None:
        self._y[:] = np.asarray(y, dtype=np.int64)

    def output(self, y: np.ndarray) -> np.ndarray:
        """``{prefix}_output``."""
        self._load(y)
        self._output(self._s, self._y_c, self._u_c)
        return self._u.astype(np.int64)

    def update(self, y: np.ndarray) -> int:
        """``{prefix}_update``; returns the flags."""
        self._load(y)
        self._update(self._s, self._y_c)
        return self.flags

    def step(self, y: np.ndarray) -> np.ndarray:
        """``{prefix}_step``."""
        self._load(y)
        self._step(self._s, self._y_c, self._u_c)
        return self._u.astype(np.int64)

    @property
    def flags(self) -> int:
        """``{prefix}_flags``."""
        return int(self._flags(self._s))

    @property
    def x(self) -> np.ndarray:
        """The state words."""
        return np.array(self._ffi.unpack(self._s.x, self.nx), dtype=np.int64)

    @property
    def theta(self) -> np.ndarray:
        """The blended table words, shape (nu + nx, nx + ny)."""
        size = (self.nu + self.nx) * (self.nx + self.ny)
        return np.array(self._ffi.unpack(self._s.theta, size), dtype=np.int64).reshape(self.nu + self.nx, -1)


def build_fixed_controller(folder: str | Path, prefix: str) -> FixedCController:
    """Compile (once per content) and return a fresh :class:`FixedCController`."""
    return FixedCController(build_fixed(folder, prefix), prefix)
