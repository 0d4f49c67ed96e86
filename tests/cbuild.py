"""Compile an emitted C controller with cffi (API mode) and drive it like the Python reference.

The test harness for generated C code, reusable by any test (closed-loop simulations, say)::

    from cbuild import build_c_controller

    emit_c(controller, outdir, prefix="t_pendulum")
    c_controller = build_c_controller(outdir, "t_pendulum")   # compiles once, imports
    c_controller.reset()
    u = c_controller.step(y, h)          # as LPVController.step: set_period(h), then output+update

:class:`CController` has the reference API of :class:`lpvgen.controller.LPVController`
(``reset``, ``set_period``, ``output``, ``update``, ``step``, ``state``, ``period``), so a
simulator can take either. It also exposes what only C has: ``flags``, ``coordinates(h)`` (the
generated α(h)), ``theta`` (the blended matrix in the C layout [C D; A - I B]) and ``matrices``.

The module is compiled from the emitted folder exactly as shipped (``{prefix}.c`` and
``lpv_runtime.c`` as separate translation units, ``-DLPV_USE_FLOAT`` for single precision).
Builds are cached per process by content, so building the same folder twice imports once.
"""

import hashlib
import importlib.util
import re
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

import cffi
import numpy as np

from lpvgen.controller import VertexMatrices

#: Compiler flags of the cffi build (on top of the platform's Python extension flags).
DEFAULT_COMPILE_ARGS: tuple[str, ...] = ("-std=c99", "-O2")

_MODULES: dict[str, ModuleType] = {}


def _precision(header: str, prefix: str) -> str:
    match = re.search(rf"^typedef (float|double) {re.escape(prefix)}_real;", header, re.MULTILINE)
    if match is None:
        raise ValueError(f"{prefix}.h does not declare {prefix}_real as float or double")
    return match.group(1)


def _cdef(prefix: str, real: str) -> str:
    """The declarations cffi needs; sizes are left to the compiler (``...``)."""
    p, P = prefix, prefix.upper()
    return f"""
        typedef {real} {p}_real;
        #define {P}_NX ...
        #define {P}_NY ...
        #define {P}_NU ...
        #define {P}_NUM_VERTICES ...
        #define {P}_TAYLOR_ORDER ...
        #define {P}_HAS_FEEDTHROUGH ...
        #define {P}_THETA_ROWS ...
        #define {P}_THETA_COLS ...
        #define LPV_FLAG_H_BELOW_RANGE ...
        #define LPV_FLAG_H_ABOVE_RANGE ...
        #define LPV_FLAG_H_NOT_A_NUMBER ...
        #define LPV_FLAG_Y_NOT_FINITE ...
        typedef struct {{
            {p}_real x[...];
            {p}_real theta[...];
            {p}_real h;
            int flags;
            ...;
        }} {p}_state_t;
        void {p}_init({p}_state_t *s);
        int {p}_set_period({p}_state_t *s, {p}_real h);
        void {p}_output(const {p}_state_t *s, const {p}_real y[], {p}_real u[]);
        void {p}_update({p}_state_t *s, const {p}_real y[]);
        void {p}_step({p}_state_t *s, const {p}_real y[], {p}_real u[]);
        int {p}_flags(const {p}_state_t *s);
        void {p}_coordinates({p}_real h, {p}_real alpha[]);
    """


def compile_c_module(emitted_dir: str | Path, prefix: str, *, build_dir: str | Path | None = None,
                     extra_compile_args: Sequence[str] = DEFAULT_COMPILE_ARGS) -> ModuleType:
    """Compile the emitted folder into a cffi extension module and import it.

    Parameters
    ----------
    emitted_dir : str or Path
        A folder written by :func:`lpvgen.codegen.emit_c`.
    prefix : str
        The prefix it was emitted with.
    build_dir : str or Path, optional
        Where to build; a new temporary folder by default.
    extra_compile_args : sequence of str
        Compiler flags.

    Returns
    -------
    module
        The imported extension, with ``ffi`` and ``lib``.

    """
    emitted_dir = Path(emitted_dir)
    header = (emitted_dir / f"{prefix}.h").read_text(encoding="utf-8")
    real = _precision(header, prefix)
    names = (f"{prefix}.h", f"{prefix}.c", "lpv_runtime.h", "lpv_runtime.c")
    digest = hashlib.sha256()
    for name in names:
        digest.update((emitted_dir / name).read_bytes())
    digest.update(repr(tuple(extra_compile_args)).encode())
    module_name = f"_lpvc_{prefix}_{digest.hexdigest()[:16]}"
    if module_name in _MODULES:
        return _MODULES[module_name]

    build = Path(tempfile.mkdtemp(prefix="lpvc-") if build_dir is None else build_dir) / module_name
    source = build / "src"
    source.mkdir(parents=True, exist_ok=True)
    for name in names:
        shutil.copyfile(emitted_dir / name, source / name)
    ffi = cffi.FFI()
    ffi.cdef(_cdef(prefix, real))
    ffi.set_source(
        module_name,
        f'#include "{prefix}.h"\n',
        sources=[str(source / f"{prefix}.c"), str(source / "lpv_runtime.c")],
        include_dirs=[str(source)],
        define_macros=[("LPV_USE_FLOAT", "1")] if real == "float" else [],
        extra_compile_args=list(extra_compile_args),
    )
    library = ffi.compile(tmpdir=str(build), verbose=False)
    spec = importlib.util.spec_from_file_location(module_name, library)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    _MODULES[module_name] = module
    return module


class CController:
    """A compiled C controller with the reference API of :class:`LPVController`.

    Parameters
    ----------
    module : module
        A cffi module made by :func:`compile_c_module`.
    prefix : str
        The prefix of the generated names.

    """

    def __init__(self, module: ModuleType, prefix: str) -> None:
        ffi, lib = module.ffi, module.lib
        P = prefix.upper()
        self.prefix = prefix
        self.nx: int = getattr(lib, f"{P}_NX")
        self.ny: int = getattr(lib, f"{P}_NY")
        self.nu: int = getattr(lib, f"{P}_NU")
        self.num_vertices: int = getattr(lib, f"{P}_NUM_VERTICES")
        self.precision = "single" if ffi.sizeof(f"{prefix}_real") == 4 else "double"
        self.dtype = np.float32 if self.precision == "single" else np.float64
        self._ffi = ffi
        self._c_init = getattr(lib, f"{prefix}_init")
        self._c_set_period = getattr(lib, f"{prefix}_set_period")
        self._c_output = getattr(lib, f"{prefix}_output")
        self._c_update = getattr(lib, f"{prefix}_update")
        self._c_step = getattr(lib, f"{prefix}_step")
        self._c_flags = getattr(lib, f"{prefix}_flags")
        self._c_coordinates = getattr(lib, f"{prefix}_coordinates")
        self._s = ffi.new(f"{prefix}_state_t *")
        pointer = f"{prefix}_real *"
        self._y = np.zeros(self.ny, self.dtype)
        self._u = np.zeros(self.nu, self.dtype)
        self._alpha = np.zeros(self.num_vertices, self.dtype)
        self._y_c = ffi.cast(pointer, ffi.from_buffer(self._y))
        self._u_c = ffi.cast(pointer, ffi.from_buffer(self._u))
        self._alpha_c = ffi.cast(pointer, ffi.from_buffer(self._alpha))
        self.reset()

    def __repr__(self) -> str:
        return (f"CController({self.prefix!r}, {self.precision}, nx={self.nx}, ny={self.ny}, "
                f"nu={self.nu}, vertices={self.num_vertices})")

    def _load(self, y: np.ndarray) -> None:
        y = np.asarray(y, dtype=float).reshape(-1)
        if y.shape != (self.ny,):
            raise ValueError(f"y has {y.size} entries, the controller {self.ny}")
        with np.errstate(over="ignore"):
            self._y[:] = y

    # ------------------------------------------------------------ the reference API
    def reset(self) -> None:
        """``{prefix}_init``: zero state, scheduled at h_min."""
        self._c_init(self._s)

    def set_period(self, h: float) -> int:
        """``{prefix}_set_period``; returns the flags."""
        return int(self._c_set_period(self._s, float(h)))

    def output(self, y: np.ndarray) -> np.ndarray:
        """``{prefix}_output``: u = C x + D y."""
        self._load(y)
        self._c_output(self._s, self._y_c, self._u_c)
        return self._u.astype(float)

    def update(self, y: np.ndarray) -> int:
        """``{prefix}_update``: x = A x + B y; returns the flags."""
        self._load(y)
        self._c_update(self._s, self._y_c)
        return self.flags

    def step(self, y: np.ndarray, h: float) -> np.ndarray:
        """``{prefix}_set_period(h)`` then ``{prefix}_step`` (output and update); returns u."""
        self.set_period(h)
        self._load(y)
        self._c_step(self._s, self._y_c, self._u_c)
        return self._u.astype(float)

    @property
    def state(self) -> np.ndarray:
        """The controller state x_K (a copy, as float64)."""
        return np.array(self._ffi.unpack(self._s.x, self.nx), dtype=float)

    @property
    def period(self) -> float:
        """The period (s) the controller is scheduled at."""
        return float(self._s.h)

    # ------------------------------------------------------------ C-only views
    @property
    def flags(self) -> int:
        """``{prefix}_flags``."""
        return int(self._c_flags(self._s))

    def coordinates(self, h: float) -> np.ndarray:
        """``{prefix}_coordinates(h)``: the generated α(h) (float64 copy)."""
        self._c_coordinates(float(h), self._alpha_c)
        return self._alpha.astype(float)

    @property
    def theta(self) -> np.ndarray:
        """The blended matrix in the C layout [C D; A - I B], shape (nu + nx, nx + ny)."""
        size = (self.nu + self.nx) * (self.nx + self.ny)
        values = np.array(self._ffi.unpack(self._s.theta, size), dtype=float)
        return values.reshape(self.nu + self.nx, self.nx + self.ny)

    @property
    def matrices(self) -> VertexMatrices:
        """The blended (A, B, C, D) at the scheduled period."""
        theta, nx, nu = self.theta, self.nx, self.nu
        return VertexMatrices(theta[nu:, :nx] + np.eye(nx), theta[nu:, nx:], theta[:nu, :nx], theta[:nu, nx:])


def build_c_controller(emitted_dir: str | Path, prefix: str, *, build_dir: str | Path | None = None,
                       extra_compile_args: Sequence[str] = DEFAULT_COMPILE_ARGS) -> CController:
    """Compile an emitted folder (once per content) and return a fresh :class:`CController`.

    Parameters
    ----------
    emitted_dir : str or Path
        A folder written by :func:`lpvgen.codegen.emit_c`.
    prefix : str
        The prefix it was emitted with.
    build_dir : str or Path, optional
        Where to build; a new temporary folder by default.
    extra_compile_args : sequence of str
        Compiler flags.

    Returns
    -------
    CController
        A controller in its initial state; each call gives an independent state.

    """
    module = compile_c_module(emitted_dir, prefix, build_dir=build_dir,
                              extra_compile_args=extra_compile_args)
    return CController(module, prefix)
