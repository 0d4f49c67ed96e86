"""``lpvgen emit --check``: strict-flag compile of an emitted folder and a closed-loop replay against Python.

Two checks of a folder written by :func:`lpvgen.codegen.emit_c`, after the (atomic) emit, with **every**
C compiler found (:func:`find_compilers`: ``$CC`` if set, gcc and clang; each reported on its own line):

1. every ``*.c`` of the folder is compiled on its own with :data:`STRICT_FLAGS` (``-Werror``) into a
   temporary folder: the emitted folder and its manifest are never touched. A warning fails the check
   with the compiler's first diagnostic line;
2. the folder is built by the same compiler with :func:`lpvgen.codegen.build.build_controller` and run
   for :data:`REPLAY_STEPS` steps in closed loop with the design's linear plant (exact ZOH) and a square
   reference, under a period sequence that holds h_min and h_max, switches between them, sweeps and
   draws random periods in the range and leaves it on both sides (flagged). The Python reference
   controller is driven with the same ``(h_k, v_k)`` sequence; u is compared at every step with the
   tolerance of the equivalence tests (``max |u_C − u_Py| / (1 + |u_Py|)``: 1e-12 double, 1e-4 single),
   and the flags must be equal.

The replay compares two implementations of the controller on one input sequence; the plant only
makes that sequence a closed-loop one. A nonlinear plant (the pendulum's model) would change the
inputs, not what is compared, so the linear plant is used for every design.
"""

import logging
import os
import shlex
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import NotCertifiedError, SpecError
from .build import build_controller, emitted_prefix, header_precision

log = logging.getLogger(__name__)

#: The flags every generated file must compile warning-free with (the project's C standard).
STRICT_FLAGS: tuple[str, ...] = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion",
                                 "-Wdouble-promotion", "-Wshadow", "-Werror", "-O2")
#: Steps of the closed-loop replay.
REPLAY_STEPS = 2000
#: max |u_C − u_Py| / (1 + |u_Py|) per precision, as in the closed-loop equivalence tests.
U_TOLERANCE = {"double": 1e-12, "single": 1e-4}

_MISSING_TOOLS = "--check needs a C compiler (gcc/clang) and cffi; install them or drop --check"


@dataclass(frozen=True)
class CheckResult:
    """What :func:`check_folder` measured with one compiler.

    Attributes
    ----------
    compiler : str
        The compiler that compiled the folder warning-free and built the replayed controller.
    version : str
        The first line of its ``--version``.
    flags : tuple of str
        Its flags.
    steps : int
        Steps of the closed-loop replay.
    max_error : float
        ``max |u_C − u_Py| / (1 + |u_Py|)`` over the replay.
    tolerance : float
        The bound it was checked against.
    precision : str
        ``"double"`` or ``"single"``.
    """

    compiler: str
    version: str
    flags: tuple[str, ...]
    steps: int
    max_error: float
    tolerance: float
    precision: str

    def summary(self) -> str:
        """The line ``lpvgen emit --check`` prints for this compiler on success."""
        name = compiler_name(self.compiler)
        return (f"check: {self.version}: compiled warning-free ({name} {' '.join(self.flags)}); closed loop "
                f"{self.steps} steps ({self.precision}), max |u_C - u_Python| / (1 + |u_Python|) "
                f"= {self.max_error:.3g} (tolerance {self.tolerance:g})")


def find_compilers() -> tuple[str, ...]:
    """The C compilers of the check: ``$CC`` if set, then gcc and clang on PATH (cc if neither).

    Each compiler is listed once, by its resolved path (``cc`` is often gcc). ``$CC`` may be a command
    with arguments, as make and setuptools take it (``ccache gcc``, ``gcc -m32``): its first word must
    be a program on PATH, and the command is kept whole, with that word resolved.

    Raises
    ------
    SpecError
        ``$CC`` names no program on PATH, or no compiler is found.
    """
    found: dict[str, str] = {}
    requested = os.environ.get("CC", "").strip()
    if requested:
        try:
            words = shlex.split(requested)
        except ValueError:
            words = []
        path = shutil.which(words[0]) if words else None
        if path is None:
            raise SpecError(f"--check: CC = {requested!r} is not a program on PATH; set CC to an installed C "
                            "compiler, or unset it to use gcc and clang")
        command = shlex.join([path, *words[1:]])
        found[os.path.realpath(path) if len(words) == 1 else command] = command
    for name in ("gcc", "clang"):
        path = shutil.which(name)
        if path is not None:
            found.setdefault(os.path.realpath(path), path)
    if not found and shutil.which("cc") is not None:
        found["cc"] = str(shutil.which("cc"))
    if not found:
        raise SpecError(_MISSING_TOOLS)
    return tuple(found.values())


def compiler_name(compiler: str) -> str:
    """A compiler command as a short name: its words with the program's folder left out."""
    words = shlex.split(compiler)
    return shlex.join([Path(words[0]).name, *words[1:]])


def require_tools() -> tuple[str, ...]:
    """The compilers of the check (:func:`find_compilers`), after making sure cffi can be imported.

    Raises
    ------
    SpecError
        No C compiler or no cffi: ``--check needs a C compiler (gcc/clang) and cffi; …``.
    """
    try:
        import cffi  # noqa: F401
    except ImportError:
        raise SpecError(_MISSING_TOOLS) from None
    return find_compilers()


def compiler_version(compiler: str) -> str:
    """The first line of ``compiler --version`` (the compiler's name if it gives none)."""
    try:
        done = subprocess.run([*shlex.split(compiler), "--version"], capture_output=True, text=True,
                              check=False, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return compiler_name(compiler)
    lines = [line.strip() for line in done.stdout.splitlines() if line.strip()]
    return lines[0] if done.returncode == 0 and lines else compiler_name(compiler)


def compile_strict(folder: str | Path, compiler: str) -> None:
    """Compile each ``*.c`` of ``folder`` with :data:`STRICT_FLAGS` into a temporary folder.

    Parameters
    ----------
    folder : str or Path
        An emitted folder (never written to).
    compiler : str
        The compiler (one of :func:`find_compilers`).

    Raises
    ------
    NotCertifiedError
        A file does not compile warning-free; the message holds the compiler's first diagnostic line.
    """
    folder = Path(folder)
    prefix = emitted_prefix(folder)
    header = (folder / f"{prefix}.h").read_text(encoding="utf-8")
    defines = ["-DLPV_USE_FLOAT=1"] if header_precision(header, prefix) == "float" else []
    sources = sorted(folder.glob("*.c"))
    with tempfile.TemporaryDirectory(prefix="lpvcheck-") as work:
        for source in sources:
            command = [*shlex.split(compiler), *STRICT_FLAGS, *defines, "-I", str(folder), "-c", str(source),
                       "-o", str(Path(work) / f"{source.stem}.o")]
            log.info("%s", " ".join(command))
            try:
                done = subprocess.run(command, capture_output=True, text=True, check=False)
            except OSError as error:
                raise SpecError(f"{_MISSING_TOOLS} ({compiler}: {error.strerror})") from None
            if done.returncode != 0 or done.stderr.strip():
                lines = [line for line in (done.stderr or done.stdout).splitlines() if line.strip()]
                diagnostics = [line for line in lines if "error:" in line or "warning:" in line] or lines
                first = diagnostics[0] if diagnostics else f"exit status {done.returncode}"
                raise NotCertifiedError(f"{source.name}: does not compile warning-free with "
                                        f"{compiler_name(compiler)} {' '.join(STRICT_FLAGS)}: {first}")


class _PeriodSequence:
    """Periods for the replay: h_min, h_max, switches, a sweep, random levels, then both sides outside."""

    def __init__(self, h_min: float, h_max: float, steps: int, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        segment = max(steps // 5, 1)
        k = np.arange(steps + 1)
        part = np.minimum(k // segment, 4)
        mid, half = 0.5 * (h_min + h_max), 0.5 * (h_max - h_min)
        switches = np.where((k // 50) % 2 == 0, h_min, h_max)
        sweep = mid + half * np.sin(2.0 * np.pi * k / 300.0)
        random = rng.uniform(h_min, h_max, k.size)
        outside = np.where((k // 37) % 2 == 0, 0.5 * h_min, 1.5 * h_max)
        choices = [np.where(k < segment // 2, h_min, h_max), switches, sweep, random, outside]
        self.values = np.choose(part, choices)
        self.h_min, self.h_max = 0.5 * h_min, 1.5 * h_max

    def period(self, k: int, t: float) -> float:
        return float(self.values[k])


def replay(design, folder: str | Path, steps: int = REPLAY_STEPS,
           compiler: str | None = None) -> tuple[float, str]:
    """Run the C of ``folder`` in closed loop and the Python reference on the same ``(h_k, v_k)``.

    Parameters
    ----------
    design : Design
        The design the folder was emitted from.
    folder : str or Path
        The emitted folder.
    steps : int
        Replay length.
    compiler : str, optional
        The compiler that builds the C (default the platform's).

    Returns
    -------
    (float, str)
        ``max |u_C − u_Py| / (1 + |u_Py|)`` and the folder's precision.

    Raises
    ------
    NotCertifiedError
        u or the flags differ beyond the precision's tolerance at some step.
    """
    from ..analysis import linear_plant, run_loop, square_reference
    from ..analysis.settings import ScenarioSettings

    c_controller = build_controller(folder, compiler=compiler)
    poly = design.polytope
    schedule = _PeriodSequence(poly.h_min, poly.h_max, steps)
    duration = float(np.sum(schedule.values[:steps])) - 0.5 * float(schedule.values[steps - 1])
    if design.spec.plant is not None:
        plant, x0 = linear_plant(design), None
        settings = ScenarioSettings.for_design(design)
        reference = square_reference(settings.amplitude, settings.reference_period_s,
                                     design.spec.problem.tracked.shape[0])
    else:  # general kind: the generalised plant's (A, Bu, Cy, Dyu), excited by its initial state
        from ..analysis import LinearPlant

        general = design.spec.problem.plant
        plant = LinearPlant(general.A, general.Bu, general.Cy, general.Dyu)
        x0, reference = np.full(plant.nx, 0.1), None
    run = run_loop(plant, c_controller, schedule, duration, reference, x0=x0, state_limit=None)
    python = design.controller.for_precision(c_controller.precision)
    u_python = np.empty_like(run.u)
    flags_python = np.empty_like(run.flags)
    for k, v in enumerate(np.concatenate((run.r, run.y), axis=1)):
        flags = int(python.set_period(float(run.h[k])) or 0)
        u_python[k] = python.output(v)
        flags_python[k] = flags | int(python.update(v) or 0)
    precision = c_controller.precision
    tolerance = U_TOLERANCE[precision]
    error = np.abs(run.u - u_python) / (1.0 + np.abs(u_python))
    worst = int(np.argmax(np.where(np.isnan(error), np.inf, error))) if error.size else 0
    max_error = float(error.max()) if error.size else 0.0
    mismatch = np.flatnonzero(run.flags != flags_python)
    if mismatch.size:
        k = int(mismatch[0])
        raise NotCertifiedError(
            f"{folder}: the C and the Python reference flag differently at step {k} "
            f"(h = {float(run.h[k])!r} s: C {int(run.flags[k])}, Python {int(flags_python[k])})")
    if not max_error <= tolerance:
        raise NotCertifiedError(
            f"{folder}: the C departs from the Python reference in closed loop: at step {worst} "
            f"(h = {float(run.h[worst])!r} s) |u_C - u_Python| / (1 + |u_Python|) = {max_error:.3g} > "
            f"{tolerance:g} ({precision})")
    return max_error, precision


def check_folder(design, folder: str | Path, steps: int = REPLAY_STEPS,
                 compilers: tuple[str, ...] | None = None) -> tuple[CheckResult, ...]:
    """With each compiler: compile ``folder`` with :data:`STRICT_FLAGS`, then :func:`replay` its build.

    Parameters
    ----------
    design : Design
        The design the folder was emitted from.
    folder : str or Path
        A folder written by :func:`lpvgen.emit`.
    steps : int
        Replay length.
    compilers : tuple of str, optional
        Default :func:`require_tools` (``$CC``, gcc, clang).

    Returns
    -------
    tuple of CheckResult
        One per compiler, in the order of ``compilers``.

    Raises
    ------
    SpecError
        No C compiler or no cffi (exit 2).
    NotCertifiedError
        A warning, an error, or a closed-loop mismatch with any compiler (exit 3); the message
        names the compiler.
    """
    compilers = require_tools() if compilers is None else compilers
    results = []
    for compiler in compilers:
        compile_strict(folder, compiler)
        try:
            max_error, precision = replay(design, folder, steps, compiler)
        except NotCertifiedError as error:
            raise NotCertifiedError(f"built with {compiler_name(compiler)}: {error}") from None
        results.append(CheckResult(compiler, compiler_version(compiler), STRICT_FLAGS, steps, max_error,
                                   U_TOLERANCE[precision], precision))
    return tuple(results)
