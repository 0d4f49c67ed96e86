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
   controller is driven with the same ``(h_k, v_k)`` sequence. Every step of the C must lie within
   :data:`SAFETY_FACTOR` times the rounding bound of the reference's step from the C's own state
   (its u and its new state; :mod:`lpvgen.codegen.rounding_bound`: a forward error analysis of α(h),
   the blend and the matrix-vector products), with the same flags but for a saturation decided
   within that band of a limit; and ``|u_C − u_Py|`` along the run must lie within that factor of
   the local bounds carried through the controller's own state recursion. The replay is compared
   until the loop diverges (:func:`compared_steps`: periods outside the range may destabilise it),
   and along the run while its bound stays below u's size. A failure therefore means the C computes
   another controller than the reference, not that rounding was larger than a fixed tolerance.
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

from lpvgen.codegen.build import build_controller, emitted_prefix, header_precision
from lpvgen.codegen.rounding_bound import local_bounds, one_step_run, reference_run, rounding_bound
from lpvgen.runtime.errors import NotCertifiedError, SpecError
from lpvgen.synthesis.controller import FLAG_STATE_OVERFLOW, FLAG_U_SATURATED

log = logging.getLogger(__name__)

#: The flags every generated file must compile warning-free with (the project's C standard).
STRICT_FLAGS: tuple[str, ...] = ("-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion",
                                 "-Wdouble-promotion", "-Wshadow", "-Werror", "-O2")
#: The saturated replay (designs with anti-windup) scales the reference so that the unclamped u
#: would reach this many times its limits.
SATURATION_REACH = 3.0
#: Steps of the closed-loop replay.
REPLAY_STEPS = 2000
#: |u_C − u_Py| may be this many times its first-order rounding bound (lpvgen.codegen.rounding_bound):
#: the margin covers the second-order terms the bound leaves out (products of two rounding errors,
#: the error of the bound's own double arithmetic), each a relative 1e-6 or less of the bound.
SAFETY_FACTOR = 2.0

_MISSING_TOOLS = "--check needs a C compiler (gcc/clang) and cffi; install them or drop --check"


def _not_a_compiler(compiler: str, what: str) -> str:
    """The one-line error for a compiler command that ran but did not compile (``CC=true``)."""
    return (f"--check: {compiler_name(compiler)} {what}: it is not a working C compiler; set CC to one "
            "(gcc, clang), or unset it")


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
    measure : ReplayMeasure
        The replay's worst error and its rounding bound.
    """

    compiler: str
    version: str
    flags: tuple[str, ...]
    steps: int
    measure: "ReplayMeasure"
    saturated: "ReplayMeasure | None" = None

    @property
    def precision(self) -> str:
        """``"double"`` or ``"single"``."""
        return self.measure.precision

    @property
    def max_error(self) -> float:
        """``max |u_C − u_Py|`` over the replay (u's units)."""
        return self.measure.max_error

    def summary(self) -> str:
        """The line ``lpvgen emit --check`` prints for this compiler on success."""
        name = compiler_name(self.compiler)
        m = self.measure
        horizon = "" if m.compared == self.steps else (
            f", compared over the first {m.compared} (then the loop diverged, periods outside the range)")
        if m.trajectory_steps < m.compared:
            horizon += (f", along the run over the first {m.trajectory_steps} (then the reference, run open "
                        "loop, drifted past its bound)")
        return (f"check: {self.version}: compiled warning-free ({name} {' '.join(self.flags)}); closed loop "
                f"{self.steps} steps ({self.precision}){horizon}, max |u_C - u_Python| = {m.max_error:.3g} "
                f"(rounding bound there {m.bound:.3g}), at most {m.ratio:.3g} x the bound over the run, "
                f"{m.one_step_ratio:.3g} x per step (allowed {SAFETY_FACTOR:g} x)" + self._saturated_words())

    def _saturated_words(self) -> str:
        s = self.saturated
        if s is None:
            return ""
        return (f"; saturated replay (anti-windup, reference scaled to drive u to {SATURATION_REACH:g} x its "
                f"limits): {s.clamped} of {s.compared} steps clamped, max |u_C - u_Python| = "
                f"{s.max_error:.3g}, at most {s.ratio:.3g} x the bound, {s.one_step_ratio:.3g} x per step")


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
            if not (Path(work) / f"{source.stem}.o").is_file():
                raise SpecError(_not_a_compiler(compiler, f"wrote no object file for {source.name}"))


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


@dataclass(frozen=True)
class ReplayMeasure:
    """What :func:`replay` measured: the worst error against its rounding bound.

    Attributes
    ----------
    max_error : float
        ``max |u_C − u_Py|`` over the steps and outputs (u's units).
    bound : float
        The rounding bound (:func:`~lpvgen.codegen.rounding_bound.rounding_bound`) at that step and output.
    ratio : float
        ``max |u_C − u_Py| / bound`` over the steps and outputs; the check requires it
        ``≤`` :data:`SAFETY_FACTOR`.
    one_step_ratio : float
        The same for each single step of the C against the reference's step from the C's own state
        (u and the new state, against their one-step bounds); also required ``≤`` :data:`SAFETY_FACTOR`.
    precision : str
        The folder's precision.
    compared : int
        Steps compared (all but those after the loop diverged, :func:`compared_steps`).
    trajectory_steps : int
        Steps of the comparison along the run (fewer if the reference's own state overflowed).
    clamped : int
        Compared steps where the reference clamped a u to its limits.
    """

    max_error: float
    bound: float
    ratio: float
    one_step_ratio: float
    precision: str
    compared: int
    trajectory_steps: int
    clamped: int = 0


def _ratio(error: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """error / bound, 0 where both are 0, inf where only the bound is."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(error == 0.0, 0.0, error / bound)
    return np.where(np.isnan(ratio), np.inf, ratio)


def _check_flags(folder, run, reference, bound, limits, steps: int | None = None) -> None:
    """The C's flags equal the reference's, but for a saturation decided within the bound of a limit."""
    n = len(run.flags) if steps is None else steps
    differ = np.flatnonzero(run.flags[:n] != reference.flags[:n])
    for k in differ:
        k = int(k)
        c_flags, python_flags = int(run.flags[k]), int(reference.flags[k])
        near_limit = [
            i for i, pair in enumerate(limits) if pair is not None
            and min(abs(reference.u_raw[k, i] - pair[0]), abs(reference.u_raw[k, i] - pair[1]))
            <= SAFETY_FACTOR * bound[k, i]
        ]
        if (c_flags ^ python_flags) == FLAG_U_SATURATED and near_limit:
            continue
        where = f"at step {k} (h = {float(run.h[k])!r} s: C {c_flags}, Python {python_flags})"
        if (c_flags ^ python_flags) == FLAG_U_SATURATED:
            i = int(np.argmin([np.inf if pair is None else min(abs(reference.u_raw[k, j] - pair[0]),
                                                                abs(reference.u_raw[k, j] - pair[1]))
                               for j, pair in enumerate(limits)]))
            where += (f": u[{i}] before the clamp is {float(reference.u_raw[k, i]):.6g}, farther from its "
                      f"limits {limits[i]} than {SAFETY_FACTOR:g} x its rounding bound "
                      f"{float(bound[k, i]):.3g}")
        raise NotCertifiedError(f"{folder}: the C and the Python reference flag differently {where}")


@dataclass(frozen=True)
class ReplayRecord:
    """One replay: the C's closed-loop run, the reference's record on its inputs, the rounding bound.

    Attributes
    ----------
    run : LoopRun
        The closed loop with the C (``h``, ``r``, ``y``, ``u``, ``flags`` per step).
    reference : ReferenceRun
        The Python reference driven by the same ``(h_k, v_k)``.
    bound : ndarray, shape (steps, n_u)
        The rounding bound of ``|u_C − u_Py|`` per step and output.
    precision : str
        The folder's precision.
    c_states : ndarray, shape (steps + 1, n_x)
        The C's state before each step, and after the last.
    one_step : ReferenceRun
        The reference's step k taken from the C's state before step k.
    one_step_bound : LocalBounds
        The rounding bounds of those single steps (u: ``output``, new state: ``update``).
    """

    run: object
    reference: object
    bound: np.ndarray
    precision: str
    c_states: np.ndarray
    one_step: object
    one_step_bound: object


class _StateRecorder:
    """A controller that delegates to the compiled C and records its state before every step."""

    def __init__(self, controller) -> None:
        self.controller = controller
        self.states: list[np.ndarray] = []

    def reset(self) -> None:
        self.controller.reset()
        self.states = []

    def set_period(self, h: float) -> int:
        return self.controller.set_period(h)

    def output(self, v: np.ndarray) -> np.ndarray:
        self.states.append(self.controller.state)
        return self.controller.output(v)

    def update(self, v: np.ndarray) -> int:
        return self.controller.update(v)


def saturating_scale(design, steps: int = REPLAY_STEPS) -> float:
    """The factor on the replay's reference that drives u to :data:`SATURATION_REACH` times its limits.

    From a run of the Python reference without limits on the replay's periods; 1 if u has no limits.
    """
    from lpvgen.analysis import linear_plant, run_loop, square_reference
    from lpvgen.analysis.settings import ScenarioSettings

    limits = [min(-pair[0], pair[1]) for pair in design.controller.output_limits if pair is not None]
    if not limits or design.spec.plant is None:
        return 1.0
    poly = design.polytope
    schedule = _PeriodSequence(poly.h_min, poly.h_max, steps)
    duration = float(np.sum(schedule.values[:steps])) - 0.5 * float(schedule.values[steps - 1])
    settings = ScenarioSettings.for_design(design)
    reference = square_reference(settings.amplitude, settings.reference_period_s,
                                 design.spec.problem.tracked.shape[0])
    free = design.controller.with_output_limits(())
    run = run_loop(linear_plant(design), free, schedule, duration, reference, state_limit=None)
    peak = float(np.max(np.abs(run.u[np.all(np.isfinite(run.u), axis=1)]), initial=0.0))
    return SATURATION_REACH * min(limits) / peak if peak > 0.0 else 1.0


def replay_record(design, folder: str | Path, steps: int = REPLAY_STEPS,
                  compiler: str | None = None, reference_scale: float = 1.0) -> ReplayRecord:
    """The closed-loop replay of :func:`replay`, recorded, without its verdict (same parameters).

    ``reference_scale`` multiplies the square reference (:func:`saturating_scale`: a replay with u
    clamped).
    """
    from lpvgen.analysis import linear_plant, run_loop, square_reference
    from lpvgen.analysis.settings import ScenarioSettings

    try:
        c_controller = build_controller(folder, compiler=compiler)
    except (ImportError, OSError) as error:  # it compiled each file, yet the module does not load
        raise SpecError(_not_a_compiler(compiler or "the default compiler",
                                        f"built no loadable controller ({type(error).__name__})")) from None
    poly = design.polytope
    schedule = _PeriodSequence(poly.h_min, poly.h_max, steps)
    duration = float(np.sum(schedule.values[:steps])) - 0.5 * float(schedule.values[steps - 1])
    if design.spec.plant is not None:
        plant, x0 = linear_plant(design), None
        settings = ScenarioSettings.for_design(design)
        reference = square_reference(settings.amplitude * reference_scale, settings.reference_period_s,
                                     design.spec.problem.tracked.shape[0])
    else:  # general kind: the generalised plant's (A, Bu, Cy, Dyu), excited by its initial state
        from lpvgen.analysis import LinearPlant

        general = design.spec.problem.plant
        plant = LinearPlant(general.A, general.Bu, general.Cy, general.Dyu)
        x0, reference = np.full(plant.nx, 0.1), None
    recorder = _StateRecorder(c_controller)
    run = run_loop(plant, recorder, schedule, duration, reference, x0=x0, state_limit=None)
    c_states = np.array([*recorder.states, c_controller.state]).reshape(len(run.h) + 1, c_controller.nx)
    precision = c_controller.precision
    python = design.controller.for_precision(precision)
    inputs = np.concatenate((run.r, run.y), axis=1)
    record = reference_run(python, run.h, inputs)
    one_step = one_step_run(python, run.h, inputs, c_states[:-1])
    return ReplayRecord(run, record, rounding_bound(python, record, precision), precision, c_states,
                        one_step, local_bounds(python, one_step, precision))


def replay(design, folder: str | Path, steps: int = REPLAY_STEPS,
           compiler: str | None = None, reference_scale: float = 1.0) -> ReplayMeasure:
    """Run the C of ``folder`` in closed loop and the Python reference on the same ``(h_k, v_k)``.

    At every step ``|u_C − u_Py|`` must be at most :data:`SAFETY_FACTOR` times the rounding bound
    of :func:`~lpvgen.codegen.rounding_bound.rounding_bound` (per output, in u's units), and the
    flags equal, except :data:`~lpvgen.synthesis.controller.FLAG_U_SATURATED` where the reference's u before
    the clamp is within that band of a limit (either side may then clamp).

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
    reference_scale : float
        Factor on the square reference (:func:`saturating_scale` for a replay with u clamped).

    Returns
    -------
    ReplayMeasure

    Raises
    ------
    NotCertifiedError
        u departs from the reference by more than the band, or the flags differ, at some step.
    """
    replayed = replay_record(design, folder, steps, compiler, reference_scale)
    run, record, bound, precision = replayed.run, replayed.reference, replayed.bound, replayed.precision
    compared = compared_steps(replayed, steps)
    if compared == 0:
        return ReplayMeasure(0.0, 0.0, 0.0, 0.0, precision, 0, 0)
    names = design.controller.output_names
    one_step = _one_step_ratio(folder, replayed, names, compared)
    _check_flags(folder, run, replayed.one_step, replayed.one_step_bound.output,
                 design.controller.output_limits, compared)
    along = _trajectory_steps(run, record, bound, compared, min(compared, 4 * max(steps // 5, 1)))
    error = np.abs(run.u[:along] - record.u[:along])
    error = np.where(np.isnan(error), np.inf, error)
    ratio = _ratio(error, bound[:along])
    worst = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    largest = np.unravel_index(int(np.argmax(error)), error.shape)
    if not ratio[worst] <= SAFETY_FACTOR:
        k, i = int(worst[0]), int(worst[1])
        raise NotCertifiedError(
            f"{folder}: the C departs from the Python reference in closed loop: at step {k} "
            f"(h = {float(run.h[k])!r} s) |u_C - u_Python| = {float(error[k, i]):.3g} for {names[i]}, "
            f"{float(ratio[k, i]):.3g} x its rounding bound {float(bound[k, i]):.3g} ({precision}; "
            f"allowed {SAFETY_FACTOR:g} x)")
    clamped = int(np.sum(np.any(record.u[:compared] != record.u_raw[:compared], axis=1)))
    return ReplayMeasure(float(error[largest]), float(bound[largest]), float(ratio[worst]), one_step,
                         precision, compared, along, clamped)


def _trajectory_steps(run, record, bound: np.ndarray, compared: int, in_range: int) -> int:
    """Steps over which u along the run is compared with the reference's own run.

    An unstable controller run open loop by the C's inputs (the reference is not in the loop)
    drifts from the C at its own rate: the bound grows with it, and once it exceeds the size of u
    (or the reference's state overflows and its update is skipped, so that the recursion no longer
    holds) the comparison says nothing more. The one-step comparison covers every step regardless.
    """
    scale = float(np.max(np.abs(run.u[:in_range]), initial=0.0))  # u's size with periods in range
    loose = np.flatnonzero(np.any(~(bound[:compared] <= max(scale, 1e-300)), axis=1)
                           | (record.flags[:compared] & FLAG_STATE_OVERFLOW != 0))
    return int(loose[0]) if loose.size else compared


#: The comparison stops where the loop has grown this many times beyond its size over the in-range
#: part of the replay (periods outside the range may destabilise it: the design is certified inside).
DIVERGENCE_FACTOR = 1e6


def compared_steps(replayed: "ReplayRecord", steps: int) -> int:
    """How many steps of the replay are compared: all, or those before the loop diverges.

    The loop (the plant's state, the C's state and u) may grow without bound once the periods
    leave [h_min, h_max] (the replay's last fifth). The comparison stops at the first step where it
    exceeds :data:`DIVERGENCE_FACTOR` times its largest size over the in-range steps, or comes
    within 1e12 of the precision's overflow, where a rounding bound no longer holds.
    """
    run = replayed.run
    count = len(run.h)
    size = np.max(np.abs(np.concatenate((run.x, replayed.c_states[:count], run.u), axis=1)), axis=1,
                  initial=0.0)
    in_range = min(count, 4 * max(steps // 5, 1))
    scale = float(np.nanmax(size[:in_range], initial=0.0)) if in_range else 0.0
    real = np.float32 if replayed.precision == "single" else np.float64
    limit = min(DIVERGENCE_FACTOR * scale if scale > 0.0 else np.inf, float(np.finfo(real).max) * 1e-12)
    beyond = np.flatnonzero(~(size <= limit))
    return int(beyond[0]) if beyond.size else count


def _one_step_ratio(folder, replayed: ReplayRecord, names, compared: int) -> float:
    """The largest |C's step − reference's step from the C's state| / its one-step bound (u and x).

    Raises
    ------
    NotCertifiedError
        A step's u or new state is more than :data:`SAFETY_FACTOR` times its bound away.
    """
    run, one, local = replayed.run, replayed.one_step, replayed.one_step_bound
    n = compared
    u_error = np.abs(run.u[:n] - one.u[:n])
    x_error = np.where(one.updated[:n, None], np.abs(replayed.c_states[1:n + 1] - one.x_next[:n]), 0.0)
    worst = 0.0
    for what, error, bound in (("u", u_error, local.output[:n]), ("x", x_error, local.update[:n])):
        ratio = _ratio(np.where(np.isnan(error), np.inf, error), bound)
        if not ratio.size:
            continue
        k, i = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        if not ratio[k, i] <= SAFETY_FACTOR:
            label = names[i] if what == "u" else f"the state x[{i}]"
            raise NotCertifiedError(
                f"{folder}: the C departs from the Python reference in closed loop: its step {k} "
                f"(h = {float(run.h[k])!r} s) differs from the reference's step from the same state by "
                f"{float(error[k, i]):.3g} in {label}, {float(ratio[k, i]):.3g} x its one-step rounding "
                f"bound {float(bound[k, i]):.3g} ({replayed.precision}; allowed {SAFETY_FACTOR:g} x)")
        worst = max(worst, float(ratio[k, i]))
    return worst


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
            measure = replay(design, folder, steps, compiler)
        except NotCertifiedError as error:
            raise NotCertifiedError(f"built with {compiler_name(compiler)}: {error}") from None
        saturated = None
        if design.controller.anti_windup is not None:  # a second replay with u clamped
            try:
                saturated = replay(design, folder, steps, compiler, saturating_scale(design, steps))
            except NotCertifiedError as error:
                raise NotCertifiedError(f"built with {compiler_name(compiler)}, saturated replay: "
                                        f"{error}") from None
        results.append(CheckResult(compiler, compiler_version(compiler), STRICT_FLAGS, steps, measure,
                                   saturated))
    return tuple(results)
