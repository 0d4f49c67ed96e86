"""Compile an emitted C folder with cffi (API mode) and drive it like the Python reference.

The compile step of the package (as CVXPYgen has one): the tests, the benchmarks and
``lpvgen cosim`` run the generated C through it::

    from lpvgen.codegen.build import build, CController

    module = build("build/t_pendulum")            # compiles once per content, imports
    controller = CController(module, "t_pendulum")
    u = controller.step(y, h)                      # set_period(h), then output + update

The folder is compiled exactly as shipped (``{prefix}.c`` and ``lpv_runtime.c`` as separate
translation units, ``-DLPV_USE_FLOAT`` for single precision). Builds are cached per process by
content. ``cffi`` and a C compiler are needed only here: cffi is imported when a build is asked for,
and a missing cffi or a failing compiler is one :class:`~lpvgen.errors.LpvgenError` line.
"""

import contextlib
import hashlib
import importlib.util
import logging
import os
import re
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from ..controller import VertexMatrices
from ..errors import LpvgenError, SpecError

log = logging.getLogger(__name__)

#: Compiler flags of the cffi build (on top of the platform's Python extension flags).
DEFAULT_COMPILE_ARGS: tuple[str, ...] = ("-std=c99", "-O2")

#: The files of an emitted folder that are compiled.
_SOURCES = ("{p}.h", "{p}.c", "lpv_runtime.h", "lpv_runtime.c")

_MODULES: dict[str, ModuleType] = {}


def header_precision(header: str, prefix: str) -> str:
    """``"float"`` or ``"double"``: the ``{prefix}_real`` type declared by a generated header."""
    match = re.search(rf"^typedef (float|double) {re.escape(prefix)}_real;", header, re.MULTILINE)
    if match is None:
        raise SpecError(f"{prefix}.h: does not declare {prefix}_real as float or double; give a folder "
                        "written by `lpvgen emit`")
    return match.group(1)


def emitted_prefix(folder: str | Path) -> str:
    """The prefix of an emitted folder: the one ``*.h`` beside ``lpv_runtime.h``."""
    folder = Path(folder)
    headers = sorted(p.stem for p in folder.glob("*.h") if p.name != "lpv_runtime.h")
    if len(headers) != 1 or not (folder / "lpv_runtime.h").is_file():
        raise SpecError(f"{folder}: not a folder written by `lpvgen emit` (expected one <prefix>.h beside "
                        "lpv_runtime.h); emit the controller first or pass prefix=")
    return headers[0]


def cdef(prefix: str, real: str) -> str:
    """The declarations cffi needs of a generated header; sizes are left to the compiler (``...``)."""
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
        void {p}_output({p}_state_t *s, const {p}_real y[], {p}_real u[]);
        void {p}_update({p}_state_t *s, const {p}_real y[]);
        void {p}_step({p}_state_t *s, const {p}_real y[], {p}_real u[]);
        int {p}_flags(const {p}_state_t *s);
        void {p}_coordinates({p}_real h, {p}_real alpha[]);
    """


def _import_cffi():
    try:
        import cffi
    except ImportError:
        raise LpvgenError("cffi is not installed: compiling the generated C needs it; "
                          "pip install cffi (and a C compiler)") from None
    return cffi


def build(folder: str | Path, prefix: str | None = None, precision: str | None = None, *,
          build_dir: str | Path | None = None, extra_compile_args: Sequence[str] = DEFAULT_COMPILE_ARGS,
          compiler: str | None = None) -> ModuleType:
    """Compile an emitted folder into a cffi extension module and import it.

    Parameters
    ----------
    folder : str or Path
        A folder written by :func:`lpvgen.codegen.emit_c`.
    prefix : str, optional
        The prefix it was emitted with; default: found from the folder's header.
    precision : {"double", "single"}, optional
        If given, the header must declare this precision (a check, not a choice: the precision
        is fixed when the folder is emitted).
    build_dir : str or Path, optional
        Where to build; a new temporary folder (removed after the import) by default.
    extra_compile_args : sequence of str
        Compiler flags.
    compiler : str, optional
        The C compiler that compiles and links the extension; default the platform's (``$CC``).

    Returns
    -------
    module
        The imported extension, with ``ffi`` and ``lib``.

    Raises
    ------
    SpecError
        The folder is not an emitted folder, or its precision is not ``precision``.
    LpvgenError
        cffi is missing or the compiler failed.

    """
    folder = Path(folder)
    prefix = emitted_prefix(folder) if prefix is None else prefix
    try:
        header = (folder / f"{prefix}.h").read_text(encoding="utf-8")
    except OSError as error:
        raise SpecError(f"{folder}: cannot read {prefix}.h ({error.strerror}); emit the controller "
                        "first") from None
    real = header_precision(header, prefix)
    if precision is not None and {"double": "double", "single": "float"}.get(precision) != real:
        raise SpecError(f"{folder}: emitted in {real}, not {precision}; emit again with "
                        f"--precision {precision}")
    names = [name.format(p=prefix) for name in _SOURCES]
    return compile_module(folder, prefix, sources=names, compiled=(names[1], names[3]),
                          cdef=cdef(prefix, real),
                          define_macros=[("LPV_USE_FLOAT", "1")] if real == "float" else [],
                          extra_compile_args=extra_compile_args, build_dir=build_dir, what=real,
                          compiler=compiler)


def compile_module(folder: Path, prefix: str, *, sources: Sequence[str], compiled: Sequence[str], cdef: str,
                   define_macros: Sequence[tuple[str, str]], extra_compile_args: Sequence[str],
                   build_dir: str | Path | None = None, what: str = "",
                   compiler: str | None = None) -> ModuleType:
    """Compile ``compiled`` (of the ``sources`` copied from ``folder``) with cffi and import the module.

    Cached per process by the content of ``sources``, the flags, the macros and the compiler; used by
    :func:`build` and by the fixed-point target (:mod:`lpvgen.fixedpoint.cffi_build`).
    """
    folder = Path(folder)
    digest = hashlib.sha256()
    for name in sources:
        digest.update((folder / name).read_bytes())
    digest.update(repr((tuple(extra_compile_args), tuple(define_macros), compiler)).encode())
    module_name = f"_lpvc_{prefix}_{digest.hexdigest()[:16]}"
    if module_name in _MODULES:
        return _MODULES[module_name]

    cffi = _import_cffi()
    temporary = build_dir is None
    root = Path(tempfile.mkdtemp(prefix="lpvc-") if temporary else build_dir)
    work = root / module_name
    source = work / "src"
    source.mkdir(parents=True, exist_ok=True)
    try:
        for name in sources:
            shutil.copyfile(folder / name, source / name)
        ffi = cffi.FFI()
        ffi.cdef(cdef)
        ffi.set_source(
            module_name,
            f'#include "{prefix}.h"\n',
            sources=[str(source / name) for name in compiled],
            include_dirs=[str(source)],
            define_macros=list(define_macros),
            extra_compile_args=list(extra_compile_args),
        )
        log.info("compiling %s (%s) with cffi", folder, what)
        try:
            with _compiler_environment(compiler):
                library = ffi.compile(tmpdir=str(work), verbose=False)
        except (cffi.VerificationError, OSError) as error:
            first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
            raise LpvgenError(f"{folder}: the C compiler failed ({first}); check that gcc or cc is "
                              "installed") from None
        spec = importlib.util.spec_from_file_location(module_name, library)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        if temporary:
            shutil.rmtree(root, ignore_errors=True)
    _MODULES[module_name] = module
    return module


@contextlib.contextmanager
def _compiler_environment(compiler: str | None):
    """``$CC`` set to ``compiler`` for one cffi build (distutils links with it too), then restored."""
    saved = os.environ.get("CC")
    if compiler is not None:
        os.environ["CC"] = compiler
    try:
        yield
    finally:
        if saved is None:
            os.environ.pop("CC", None)
        else:
            os.environ["CC"] = saved


class CController:
    """A compiled C controller with the reference API of :class:`lpvgen.controller.LPVController`.

    ``reset``, ``set_period``, ``output``, ``update``, ``step``, ``state`` and ``period`` as the
    reference; and what only C has: ``flags``, ``coordinates(h)`` (the generated α(h)), ``theta``
    (the blended matrix in the C layout [C D; A − I B]) and ``matrices``.

    Parameters
    ----------
    module : module
        A cffi module made by :func:`build`.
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


def build_controller(folder: str | Path, prefix: str | None = None, **build_options: Any) -> CController:
    """Compile an emitted folder (once per content) and return a fresh :class:`CController`.

    Parameters
    ----------
    folder : str or Path
        A folder written by :func:`lpvgen.codegen.emit_c`.
    prefix : str, optional
        The prefix it was emitted with; default: found from the folder.
    **build_options
        ``build_dir``, ``extra_compile_args`` and ``compiler``, as for :func:`build`.

    Returns
    -------
    CController
        A controller in its initial state; each call gives an independent state.

    """
    prefix = emitted_prefix(folder) if prefix is None else prefix
    return CController(build(folder, prefix, **build_options), prefix)
