"""Processor-in-the-loop under QEMU: the generated controller, bare metal on a Cortex-M4F.

1. Record a closed loop in Python: the nonlinear pendulum
   (``lpvgen.analysis.model_plant("t_pendulum")``) with the design's Python reference controller,
   under the square period profile (h_min ↔ h_max every 0.25 s) and
   a ±0.05 rad square θ reference (period 2 s); keep the first ``steps`` samples (h_k, v_k).
2. Write them, rounded to the controller's precision, to ``pil_input.bin``.
3. Emit the controller, cross-compile it with the harness in this folder (``startup.c``: vector
   table, reset handler, FPU enable; ``semihosting.c``; ``main.c``; ``mps2_an386.ld``) and run it
   on ``qemu-system-arm -M mps2-an386`` with semihosting: the target reads the input file, runs
   set_period, output, update per sample, writes u_k, x_k and the flags to ``pil_output.bin``
   and exits through ``SYS_EXIT_EXTENDED``.
4. Compare with the Python reference on the same (rounded) inputs:

   * **one step**: at every k, the target's u_k and x_{k+1} against the float64 reference step
     taken from the *target's* state x_k, in the kernel's form: ``u = C x + D v`` and
     ``x⁺ = x + ((A − I) x + B v)``, ``z = [x; v]``. This is the accuracy of one sample of target
     arithmetic, whatever the controller's dynamics do with earlier rounding. Tolerance
     ``|e| <= rtol·|ref| + atol·s`` with ``s = Σ_j |Θ_ij z_j|`` (plus ``|x_i|`` on state rows):
     the float error bound of a dot product (and of the final add), scaled by its terms.
   * **trajectory**: the target's u_k against the float64 reference controller replayed over
     the whole sequence from x_0 = 0 (open loop, the recorded v_k as input). Tolerance
     ``|Δu_k| <= rtol·|u_ref,k| + atol·max_j |u_ref,j|``: the absolute floor is relative to the
     signal's range, as rounding accumulated over the run is (single: both 1e-4; see
     :data:`TRAJECTORY_TOLERANCE`).
   * **host**: the same emitted C compiled for x86-64 (``lpvgen.codegen.build``) on the same inputs.

Run (prints a table for both precisions)::

    PYTHONPATH=. python benchmarks/pil/run_pil.py [--steps 2000] [--design design.json]
"""

import argparse
import math
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HARNESS = Path(__file__).resolve().parent
ROOT = HARNESS.parents[1]

#: Compiler flags of the target build (the size benchmark uses the same): a release build, so
#: -DNDEBUG removes the generated code's null-pointer asserts (and -nostdlib needs no assert handler).
ARM_FLAGS = ("-std=c99", "-DNDEBUG", "-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16",
             "-Os")
HARNESS_SOURCES = ("startup.c", "semihosting.c", "main.c")
LINKER_SCRIPT = HARNESS / "mps2_an386.ld"
QEMU = ("qemu-system-arm", "-M", "mps2-an386", "-nographic", "-monitor", "none", "-serial", "none",
        "-semihosting-config", "enable=on,target=native")
TOOLS = ("arm-none-eabi-gcc", "qemu-system-arm")
STEPS = 2000
#: Profile and reference of the recorded closed loop.
PERIOD_SWITCH_S = 0.5
REFERENCE_AMPLITUDE_RAD = 0.05
REFERENCE_PERIOD_S = 2.0

#: One-step tolerance per precision: (rtol, atol factor on Σ_j |Θ_ij z_j|).
ONE_STEP_TOLERANCE = {"single": (1e-4, 1e-6), "double": (1e-10, 1e-13)}
#: Trajectory tolerance per precision: (rtol, atol factor on max_k |u_ref,k|). Single: float32
#: coefficients and state carry a relative rounding of 6e-8 that the slow controller poles
#: (1 − 1.3e-5 for the pendulum) integrate over the 2000 samples to ~1e-4 of the signal's range,
#: so the absolute floor is 1e-4·max|u_ref| (2.7e-5 N for the pendulum).
TRAJECTORY_TOLERANCE = {"single": (1e-4, 1e-4), "double": (1e-9, 1e-9)}

_DTYPE = {"single": np.dtype("<f4"), "double": np.dtype("<f8")}


def missing_tools() -> list[str]:
    """The tools of :data:`TOOLS` that are not on PATH."""
    return [tool for tool in TOOLS if shutil.which(tool) is None]


# ------------------------------------------------------------------------------ the recording
@dataclass(frozen=True)
class Recording:
    """A recorded sequence of controller inputs.

    Attributes
    ----------
    h : ndarray, shape (K,)
        Periods (s).
    v : ndarray, shape (K, ny)
        Controller inputs ``[r; y]``.
    u_closed_loop : ndarray, shape (K, nu)
        u of the recorded closed loop (Python reference controller).
    """

    h: np.ndarray
    v: np.ndarray
    u_closed_loop: np.ndarray

    def rounded(self, precision: str) -> "Recording":
        """The inputs as the target sees them: rounded to its precision, read back as float64."""
        dtype = _DTYPE[precision]
        return Recording(self.h.astype(dtype).astype(float), self.v.astype(dtype).astype(float),
                         self.u_closed_loop)


def record_closed_loop(design, steps: int = STEPS) -> Recording:
    """Run the Python closed loop of the module docstring and keep its first ``steps`` samples."""
    from lpvgen import analysis as sim

    poly = design.polytope
    profile = sim.square_period(poly.h_min, poly.h_max, PERIOD_SWITCH_S)
    duration = 1.05 * steps * poly.h_max  # enough for `steps` samples at any period of the profile
    run = sim.run_loop(sim.model_plant("t_pendulum"), design.controller, profile, duration,
                       sim.square_reference(REFERENCE_AMPLITUDE_RAD, REFERENCE_PERIOD_S))
    if run.diverged or len(run.t) < steps:
        raise RuntimeError(f"the recorded closed loop gave {len(run.t)} samples (diverged: {run.diverged})")
    return Recording(run.h[:steps].copy(), np.hstack([run.r, run.y])[:steps], run.u[:steps].copy())


def write_input(path: Path, recording: Recording, precision: str) -> None:
    """``pil_input.bin`` (format in main.c)."""
    dtype = _DTYPE[precision]
    steps, ny = recording.v.shape
    header = b"LPVPILIN" + np.array([dtype.itemsize, steps, ny], "<u4").tobytes()
    records = np.column_stack([recording.h, recording.v]).astype(dtype)
    path.write_bytes(header + records.tobytes())


def read_output(path: Path, precision: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``pil_output.bin`` as ``(u (K, nu), x (K, nx), flags (K,))``; x is the state after step k."""
    data = path.read_bytes()
    if data[:8] != b"LPVPILOU":
        raise RuntimeError(f"{path}: not a PIL output file")
    real_size, steps, nu, nx = (int(v) for v in np.frombuffer(data[8:24], "<u4"))
    dtype = _DTYPE[precision]
    if real_size != dtype.itemsize:
        raise RuntimeError(f"{path}: reals of {real_size} bytes, expected {dtype.itemsize}")
    record = np.dtype([("u", dtype, (nu,)), ("x", dtype, (nx,)), ("flags", "<i4")])
    rows = np.frombuffer(data[24:], record)
    if rows.shape != (steps,):
        raise RuntimeError(f"{path}: {rows.shape[0]} records, header says {steps}")
    return rows["u"].astype(float), rows["x"].astype(float), rows["flags"].astype(int)


# ---------------------------------------------------------------------------- build and run
def build(emitted: Path, prefix: str, precision: str, folder: Path) -> Path:
    """Cross-compile the emitted controller and the harness into ``folder/pil.elf``.

    Every file gets :data:`ARM_FLAGS`, ``-Wall -Wextra -Werror`` and ``-ffunction-sections
    -fdata-sections`` (the link drops what is unused); the harness also ``-ffreestanding``: it
    needs no C library (startup.c supplies memcpy and memset, libgcc the rest).
    """
    folder.mkdir(parents=True, exist_ok=True)
    defines = ["-DLPV_USE_FLOAT"] if precision == "single" else []
    harness_defines = [f'-DPIL_HEADER="{prefix}.h"', f"-DPIL_PREFIX={prefix}",
                       f"-DPIL_PREFIX_UPPER={prefix.upper()}"]
    warnings = ["-Wall", "-Wextra", "-Werror"]
    objects = []
    for source in (emitted / f"{prefix}.c", emitted / "lpv_runtime.c"):
        objects.append(compile_object(source, folder, [*ARM_FLAGS, *warnings, *defines, f"-I{emitted}"]))
    for name in HARNESS_SOURCES:
        objects.append(compile_object(HARNESS / name, folder,
                                      [*ARM_FLAGS, *warnings, "-ffreestanding", *defines, *harness_defines,
                                       f"-I{emitted}", f"-I{HARNESS}"]))
    elf = folder / "pil.elf"
    _run(["arm-none-eabi-gcc", *ARM_FLAGS, "-nostdlib", "-T", str(LINKER_SCRIPT), "-Wl,--gc-sections",
          f"-Wl,-Map={folder / 'pil.map'}", *objects, "-lgcc", "-o", str(elf)])
    return elf


def compile_object(source: Path, folder: Path, flags: list[str]) -> str:
    """``arm-none-eabi-gcc flags -ffunction-sections -fdata-sections -c source`` into ``folder``."""
    obj = folder / f"{source.stem}.o"
    _run(["arm-none-eabi-gcc", *flags, "-ffunction-sections", "-fdata-sections", "-c", str(source),
          "-o", str(obj)])
    return str(obj)


def _run(command: list[str]) -> None:
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0 or done.stderr.strip():
        raise RuntimeError(f"{' '.join(command)}\nexit {done.returncode}\n{done.stdout}{done.stderr}")


def run_qemu(elf: Path, folder: Path, timeout: float = 60.0) -> float:
    """Run ``elf`` on QEMU in ``folder`` (where pil_input.bin is); returns the wall time (s).

    Raises
    ------
    RuntimeError
        If the target exits with a non-zero status (see main.c) or QEMU fails.
    """
    start = time.perf_counter()
    done = subprocess.run([*QEMU, "-kernel", str(elf)], cwd=folder, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL, check=False)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"qemu exit status {done.returncode} (10-14: I/O or format error, 99: fault; "
                           f"see benchmarks/pil/main.c)\n{done.stdout}{done.stderr}")
    return wall


# ------------------------------------------------------------------------------- references
def replay_reference(controller, recording: Recording) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The float64 reference controller over the whole sequence: ``(u (K, nu), x after step k, flags)``."""
    controller.reset()
    steps = len(recording.h)
    u = np.empty((steps, controller.nu))
    x = np.empty((steps, controller.nx))
    flags = np.empty(steps, dtype=int)
    for k in range(steps):
        controller.set_period(recording.h[k])
        u[k] = controller.output(recording.v[k])
        flags[k] = controller.update(recording.v[k])
        x[k] = controller.state
    return u, x, flags


def one_step_ratio(controller, recording: Recording, u: np.ndarray, x: np.ndarray, precision: str) -> float:
    """max over k and rows of ``|target − reference| / (rtol·|reference| + atol·Σ_j|Θ_ij z_j|)``.

    The reference step starts from the target's own state (x_{k-1} of the target, 0 at k = 0),
    in the kernel's increment form ``[u; x⁺] = [0; x] + [[C, D], [A − I, B]] [x; v]``.
    Below 1 means every sample is within :data:`ONE_STEP_TOLERANCE`.
    """
    rtol, atol = ONE_STEP_TOLERANCE[precision]
    poly = controller.polytope
    nx, nu = controller.nx, controller.nu
    worst = 0.0
    previous = np.zeros(nx)
    for k in range(len(recording.h)):
        m = controller.matrices_at(min(max(recording.h[k], poly.h_min), poly.h_max))
        theta = np.block([[m.C, m.D], [m.A - np.eye(nx), m.B]])
        z = np.concatenate([previous, recording.v[k]])
        base = np.concatenate([np.zeros(nu), previous])
        reference = base + theta @ z
        bound = rtol * np.abs(reference) + atol * (np.abs(base) + np.abs(theta) @ np.abs(z))
        error = np.abs(np.concatenate([u[k], x[k]]) - reference)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(error == 0.0, 0.0, error / bound)
        worst = max(worst, float(np.max(ratio)))
        previous = x[k]
    return worst


def trajectory_ratio(u: np.ndarray, u_reference: np.ndarray, precision: str) -> float:
    """max_k ``|u − u_ref| / (rtol·|u_ref| + atol·max|u_ref|)`` (below 1: within tolerance)."""
    rtol, atol = TRAJECTORY_TOLERANCE[precision]
    error = np.abs(u - u_reference)
    bound = rtol * np.abs(u_reference) + atol * np.max(np.abs(u_reference))
    return float(np.max(error / bound))


def host_replay(emitted: Path, prefix: str, recording: Recording,
                folder: Path) -> tuple[np.ndarray, np.ndarray]:
    """The same emitted C built for the host (cffi, ``lpvgen.codegen.build``): ``(u, x after step k)``."""
    from lpvgen.codegen.build import build_controller

    c = build_controller(emitted, prefix, build_dir=folder)
    steps = len(recording.h)
    u = np.empty((steps, c.nu))
    x = np.empty((steps, c.nx))
    for k in range(steps):
        c.set_period(recording.h[k])
        u[k] = c.output(recording.v[k])
        c.update(recording.v[k])
        x[k] = c.state
    return u, x


# --------------------------------------------------------------------------------- one run
@dataclass
class PilRun:
    """Everything one PIL run measured (errors in the units of u, N for the pendulum)."""

    precision: str
    steps: int
    qemu_seconds: float
    text: int
    data: int
    bss: int
    u: np.ndarray
    x: np.ndarray
    flags: np.ndarray
    u_reference: np.ndarray
    flags_reference: np.ndarray
    one_step: float
    trajectory: float
    trajectory_max_error: float
    trajectory_error_at: dict
    host_identical: bool
    host_max_difference: float
    elf: Path


def elf_size(elf: Path) -> tuple[int, int, int]:
    """text, data, bss of the whole image (arm-none-eabi-size)."""
    done = subprocess.run(["arm-none-eabi-size", str(elf)], capture_output=True, text=True, check=True)
    text, data, bss = (int(v) for v in done.stdout.splitlines()[1].split()[:3])
    return text, data, bss


def run_pil(design, folder: Path, precision: str = "single", recording: Recording | None = None,
            with_host: bool = True) -> PilRun:
    """Steps 1-4 of the module docstring in ``folder``; returns the measurements.

    ``recording`` (unrounded, from :func:`record_closed_loop`) is recorded now if not given.
    """
    from lpvgen.codegen.emit import emit

    folder.mkdir(parents=True, exist_ok=True)
    prefix = design.name
    recording = (recording or record_closed_loop(design)).rounded(precision)
    emitted = emit(design, folder / f"emit-{precision}", precision=precision)
    elf = build(emitted, prefix, precision, folder / f"build-{precision}")
    work = folder / f"run-{precision}"
    work.mkdir(exist_ok=True)
    write_input(work / "pil_input.bin", recording, precision)
    seconds = run_qemu(elf, work)
    u, x, flags = read_output(work / "pil_output.bin", precision)
    u_ref, _, flags_ref = replay_reference(design.controller, recording)
    error = np.abs(u - u_ref)[:, 0]
    at = {k: float(np.max(error[:k])) for k in (100, 500, 1000, 2000) if k <= len(error)}
    identical, difference = False, math.nan
    if with_host:
        u_host, x_host = host_replay(emitted, prefix, recording, folder / f"host-{precision}")
        identical = bool(np.array_equal(u, u_host) and np.array_equal(x, x_host))
        difference = float(np.max(np.abs(np.concatenate([u - u_host, x - x_host], axis=1))))
    text, data, bss = elf_size(elf)
    return PilRun(precision, len(recording.h), seconds, text, data, bss, u, x, flags, u_ref, flags_ref,
                  one_step_ratio(design.controller, recording, u, x, precision),
                  trajectory_ratio(u, u_ref, precision), float(np.max(error)), at, identical, difference,
                  elf)


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(HARNESS.parent))
    from common import machine_summary, pendulum_spec_text, scratch_folder, table, tool_version

    from lpvgen.pipeline.design import Design, design
    from lpvgen.spec.document import parse_spec

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=STEPS)
    parser.add_argument("--design", help="design.json (default: design the pendulum now)")
    args = parser.parse_args(argv)
    missing = missing_tools()
    if missing:
        print(f"run_pil: {', '.join(missing)} not installed", file=sys.stderr)
        return 2
    made = Design.load(args.design) if args.design else design(parse_spec(pendulum_spec_text(), "pendulum"))
    folder = scratch_folder("pil")
    recording = record_closed_loop(made, args.steps)
    runs = [run_pil(made, folder, precision, recording) for precision in ("single", "double")]
    print(machine_summary())
    print(f"{tool_version(['arm-none-eabi-gcc', '--version'])}; "
          f"{tool_version(['qemu-system-arm', '--version'])}")
    print(f"flags {' '.join(ARM_FLAGS)}; {args.steps} samples of the recorded closed loop\n")
    u_scale = float(np.max(np.abs(runs[0].u_reference)))
    rows = [[r.precision, r.steps, f"{r.qemu_seconds:.2f}", r.text, r.data + r.bss, r.host_identical,
             f"{r.one_step:.3g}", f"{r.trajectory_max_error:.3g}", f"{r.trajectory_max_error / u_scale:.3g}",
             f"{r.trajectory:.3g}", " ".join(f"{k}:{v:.1e}" for k, v in r.trajectory_error_at.items())]
            for r in runs]
    print(table(["precision", "steps", "qemu s", "image text B", "image data+bss B", "= host x86-64",
                 "one-step ratio (<1 ok)", "trajectory max abs du (N)", "/ max abs u",
                 "trajectory ratio (<1 ok)", "max abs du over the first k samples"], rows,
                f"PIL on qemu mps2-an386 (max abs u_ref = {u_scale:.3g} N)"))
    print(f"scratch: {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
