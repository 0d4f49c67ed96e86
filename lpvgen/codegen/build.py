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
and a missing cffi or a failing compiler is one :class:`~lpvgen.runtime.errors.LpvgenError` line.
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

from lpvgen.runtime.errors import LpvgenError, SpecError
from lpvgen.synthesis.controller import VertexMatrices

log = logging.getLogger(__name__)

#: Compiler flags of the cffi build (on top of the platform's Python extension flags).
DEFAULT_COMPILE_ARGS: tuple[str, ...] = ("-std=c99", "-O2")

#: The files of an emitted folder that are compiled.
_SOURCES = ("{p}.h", "{p}.c", "lpv_runtime.h", "lpv_runtime.c")

_MODULES: dict[str, ModuleType] = {}


def header_type(header: str, prefix: str, name: str, types: Sequence[str], *, fix: str) -> str:
    """The type, one of ``types``, that a generated header declares as ``{prefix}_{name}``.

    Raises
    ------
    SpecError
        The header declares none of them; the message ends with ``fix``.

    """
    choices = "|".join(re.escape(t) for t in types)
    match = re.search(rf"^typedef ({choices}) {re.escape(prefix)}_{name};", header, re.MULTILINE)
    if match is None:
        raise SpecError(f"{prefix}.h: does not declare {prefix}_{name} as {' or '.join(types)}; {fix}")
    return match.group(1)


def header_precision(header: str, prefix: str) -> str:
    """``"float"`` or ``"double"``: the ``{prefix}_real`` type declared by a generated header."""
    return header_type(header, prefix, "real", ("float", "double"),
                       fix="give a folder written by `lpvgen emit`")


def emitted_prefix(folder: str | Path) -> str:
    """The prefix of an emitted folder: the one ``*.h`` beside ``lpv_runtime.h``."""
    folder = Path(folder)
    headers = sorted(p.stem for p in folder.glob("*.h") if p.name != "lpv_runtime.h")
    if len(headers) != 1 or not (folder / "lpv_runtime.h").is_file():
        raise SpecError(f"{folder}: not a folder written by `lpvgen emit` (expected one <prefix>.h beside "
                        "lpv_runtime.h); emit the controller first or pass prefix=")
    return headers[0]


#: The size macros every generated header defines (after ``{PREFIX}_``).
_SIZE_MACROS = ("NX", "NY", "NU", "NUM_VERTICES", "THETA_ROWS", "THETA_COLS")


def controller_cdef(prefix: str, number: str, number_type: str, *, period_field: str,
                    macros: Sequence[str] = (), functions: Sequence[str] = ()) -> str:
    """The declarations cffi needs of a generated controller header (float or fixed point).

    Both targets share the sizes, the state layout (``x``, ``theta``, the scheduled period, ``flags``)
    and the step API (``init``, ``output``, ``update``, ``step``, ``flags``); sizes are left to the
    compiler (``...``).

    Parameters
    ----------
    prefix : str
        The prefix of the generated names.
    number : str
        The suffix of the number type: ``{prefix}_{number}``.
    number_type : str
        The C type it stands for (``"double"``, ``"int16_t"``...).
    period_field : str
        The state's field that holds the scheduled period (``"h"``, ``"fraction"``).
    macros : sequence of str
        Further integer macros to declare.
    functions : sequence of str
        Further function declarations (the period setters...), ``{p}``, ``{n}`` standing for
        the prefix and the number type.

    Returns
    -------
    str
        The cdef text.

    """
    p, P, n = prefix, prefix.upper(), f"{prefix}_{number}"
    defines = [f"{P}_{size}" for size in _SIZE_MACROS] + list(macros)
    declarations = [
        f"typedef {number_type} {n};",
        *(f"#define {macro} ..." for macro in defines),
        f"typedef struct {{ {n} x[...]; {n} theta[...]; {n} {period_field}; int flags; ...; }} {p}_state_t;",
        f"void {p}_init({p}_state_t *s);",
        f"void {p}_output({p}_state_t *s, const {n} y[], {n} u[]);",
        f"void {p}_update({p}_state_t *s, const {n} y[]);",
        f"void {p}_step({p}_state_t *s, const {n} y[], {n} u[]);",
        f"int {p}_flags(const {p}_state_t *s);",
        *(function.format(p=p, n=n) for function in functions),
    ]
    return "\n".join(declarations) + "\n"


def cdef(prefix: str, real: str, behind: bool = False) -> str:
    """The declarations cffi needs of a generated floating-point header (see :func:`controller_cdef`).

    ``behind``: the header declares ``{prefix}_step_behind`` (``sampling.schedule = "behind"``).
    """
    P = prefix.upper()
    step_behind = "int {p}_step_behind({p}_state_t *s, {n} h_last, const {n} y[], {n} u[]);"
    step_behind = (step_behind,) if behind else ()
    return controller_cdef(
        prefix, "real", real, period_field="h",
        macros=(f"{P}_TAYLOR_ORDER", f"{P}_HAS_FEEDTHROUGH", "LPV_FLAG_H_BELOW_RANGE",
                "LPV_FLAG_H_ABOVE_RANGE", "LPV_FLAG_H_NOT_A_NUMBER", "LPV_FLAG_Y_NOT_FINITE"),
        functions=("int {p}_set_period({p}_state_t *s, {n} h);", "void {p}_coordinates({n} h, {n} alpha[]);",
                   *step_behind))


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
                          cdef=cdef(prefix, real, f"{prefix}_step_behind(" in header),
                          define_macros=[("LPV_USE_FLOAT", "1")] if real == "float" else [],
                          extra_compile_args=extra_compile_args, build_dir=build_dir, what=real,
                          compiler=compiler)


def compile_module(folder: Path, prefix: str, *, sources: Sequence[str], compiled: Sequence[str], cdef: str,
                   define_macros: Sequence[tuple[str, str]], extra_compile_args: Sequence[str],
                   build_dir: str | Path | None = None, what: str = "",
                   compiler: str | None = None) -> ModuleType:
    """Compile ``compiled`` (of the ``sources`` copied from ``folder``) with cffi and import the module.

    Cached per process by the content of ``sources``, the flags, the macros and the compiler; used by
    :func:`build` and by the fixed-point target (:mod:`lpvgen.codegen.fixedpoint.cffi_build`).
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


class CompiledController:
    """What the compiled float and fixed-point controllers share: sizes, state, buffers, step API.

    Binds ``{prefix}_init``, ``_output``, ``_update``, ``_step`` and ``_flags`` of a cffi module,
    one state and the y/u buffers the C reads and writes in place. Subclasses say how a y is
    loaded (:meth:`_load`) and what a u is returned as (``result_type``).

    Parameters
    ----------
    module : module
        A cffi module made by :func:`compile_module`.
    prefix : str
        The prefix of the generated names.
    number : str
        The suffix of the generated number type ``{prefix}_{number}`` (``"real"``, ``"q"``).
    dtype : numpy dtype
        The NumPy type of that number type (the buffers' type).

    """

    #: The type output, update and the state are returned as.
    result_type: type = float

    def __init__(self, module: ModuleType, prefix: str, number: str, dtype: type) -> None:
        ffi, lib = module.ffi, module.lib
        P = prefix.upper()
        self.prefix = prefix
        self.nx, self.ny, self.nu, self.num_vertices = (
            int(getattr(lib, f"{P}_{size}")) for size in ("NX", "NY", "NU", "NUM_VERTICES"))
        self.dtype = dtype
        self._ffi, self._lib, self._number = ffi, lib, number
        self._c_init, self._c_output, self._c_update, self._c_step, self._c_flags = (
            self._function(name) for name in ("init", "output", "update", "step", "flags"))
        self._s = ffi.new(f"{prefix}_state_t *")
        self._y = np.zeros(self.ny, dtype)
        self._u = np.zeros(self.nu, dtype)
        self._y_c, self._u_c = self._pointer(self._y), self._pointer(self._u)
        self.reset()

    def _function(self, name: str) -> Any:
        """The generated function ``{prefix}_{name}``."""
        return getattr(self._lib, f"{self.prefix}_{name}")

    def _pointer(self, array: np.ndarray) -> Any:
        """A ``{prefix}_{number} *`` onto ``array``'s memory (no copy)."""
        return self._ffi.cast(f"{self.prefix}_{self._number} *", self._ffi.from_buffer(array))

    def _load(self, y: np.ndarray) -> None:
        """Write y into the input buffer (in the C number type)."""
        raise NotImplementedError

    def reset(self) -> None:
        """``{prefix}_init``: zero state, scheduled at h_min."""
        self._c_init(self._s)

    def output(self, y: np.ndarray) -> np.ndarray:
        """``{prefix}_output``: u = C x + D y."""
        self._load(y)
        self._c_output(self._s, self._y_c, self._u_c)
        return self._u.astype(self.result_type)

    def update(self, y: np.ndarray) -> int:
        """``{prefix}_update``: x = A x + B y; returns the flags."""
        self._load(y)
        self._c_update(self._s, self._y_c)
        return self.flags

    def _step(self, y: np.ndarray) -> np.ndarray:
        """``{prefix}_step`` (output and update) at the scheduled period; returns u."""
        self._load(y)
        self._c_step(self._s, self._y_c, self._u_c)
        return self._u.astype(self.result_type)

    @property
    def flags(self) -> int:
        """``{prefix}_flags``."""
        return int(self._c_flags(self._s))

    def _state_values(self) -> np.ndarray:
        """The state x_K as stored (a copy, as ``result_type``)."""
        return np.array(self._ffi.unpack(self._s.x, self.nx), dtype=self.result_type)

    @property
    def theta(self) -> np.ndarray:
        """The blended matrix in the C layout [C D; A - I B], shape (nu + nx, nx + ny)."""
        size = (self.nu + self.nx) * (self.nx + self.ny)
        values = np.array(self._ffi.unpack(self._s.theta, size), dtype=self.result_type)
        return values.reshape(self.nu + self.nx, self.nx + self.ny)


class CController(CompiledController):
    """A compiled C controller with the reference API of :class:`lpvgen.synthesis.controller.LPVController`.

    ``reset``, ``set_period``, ``output``, ``update``, ``step``, ``state`` and ``period`` as the
    reference; and what only C has: ``flags``, ``coordinates(h)`` (the generated α(h)), ``theta``
    (the blended matrix in the C layout [C D; A − I B]) and ``matrices``. Made from a cffi module of
    :func:`build` and the prefix (as :class:`CompiledController`).
    """

    def __init__(self, module: ModuleType, prefix: str) -> None:
        single = module.ffi.sizeof(f"{prefix}_real") == 4
        self.precision = "single" if single else "double"
        super().__init__(module, prefix, "real", np.float32 if single else np.float64)
        self._c_set_period = self._function("set_period")
        self._c_coordinates = self._function("coordinates")
        self._c_step_behind = getattr(module.lib, f"{prefix}_step_behind", None)
        self._alpha = np.zeros(self.num_vertices, self.dtype)
        self._alpha_c = self._pointer(self._alpha)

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
    def set_period(self, h: float) -> int:
        """``{prefix}_set_period``; returns the flags."""
        return int(self._c_set_period(self._s, float(h)))

    def step(self, y: np.ndarray, h: float) -> np.ndarray:
        """``{prefix}_set_period(h)`` then ``{prefix}_step`` (output and update); returns u."""
        self.set_period(h)
        return self._step(y)

    def step_behind(self, y: np.ndarray, h_last: float) -> np.ndarray:
        """``{prefix}_step_behind(h_last, y)``: the previous update over h_last, then u = C x; returns u.

        Only in a folder emitted with ``sampling.schedule = "behind"``.
        """
        if self._c_step_behind is None:
            raise AttributeError(f"{self.prefix}_step_behind: emitted with sampling.schedule = \"ahead\"")
        self._load(y)
        self._c_step_behind(self._s, float(h_last), self._y_c, self._u_c)
        return self._u.astype(self.result_type)

    @property
    def state(self) -> np.ndarray:
        """The controller state x_K (a copy, as float64)."""
        return self._state_values()

    @property
    def period(self) -> float:
        """The period (s) the controller is scheduled at."""
        return float(self._s.h)

    # ------------------------------------------------------------ C-only views
    def coordinates(self, h: float) -> np.ndarray:
        """``{prefix}_coordinates(h)``: the generated α(h) (float64 copy)."""
        self._c_coordinates(float(h), self._alpha_c)
        return self._alpha.astype(float)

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
