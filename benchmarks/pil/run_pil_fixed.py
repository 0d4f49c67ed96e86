"""Processor-in-the-loop of the fixed-point (q31) pendulum controller on QEMU's Cortex-M3 (mps2-an385).

1. Record a closed loop in Python: the nonlinear pendulum with the q31 Python reference controller
   (behind the real-valued adapter: h to timer ticks, y to words), the square period profile and a
   ±0.05 rad square θ reference, as ``run_pil.py`` does for the floating-point targets; keep the
   (ticks_k, y words_k) of ``steps`` samples.
2. Emit the q31 C, cross-compile it with the same harness (``main.c`` with ``-DPIL_FIXED``,
   ``startup.c`` without the FPU enable, ``mps2_an385.ld``) for ``-mcpu=cortex-m3 -mthumb
   -mfloat-abi=soft -Os`` and run it on ``qemu-system-arm -M mps2-an385`` with semihosting.
3. Compare the target's u, x and flags with the Python reference and with the same C built for
   the host (cffi): they must be bit-identical.
4. Measure, side by side with the single-precision Cortex-M4F build of the same design: flash
   (text + data) and RAM (data + bss + sizeof state) of ``{prefix}.o`` + runtime object, and
   instructions per sample (set_period_ticks/set_period + output + update), counted by QEMU
   (``-singlestep -d exec``: one log line per executed instruction) as the difference between the
   harness with and without the controller calls (``-DPIL_BASELINE``), divided by the samples.

Run::

    PYTHONPATH=. python benchmarks/pil/run_pil_fixed.py [--steps 2000]
"""

import argparse
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HARNESS = Path(__file__).resolve().parent
ROOT = HARNESS.parents[1]
sys.path.insert(0, str(HARNESS))
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "codegen")]
import run_pil  # noqa: E402

M3_FLAGS = ("-std=c99", "-DNDEBUG", "-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft", "-Os")
M3_QEMU = tuple("mps2-an385" if a == "mps2-an386" else a for a in run_pil.QEMU)
INSTRUCTION_SAMPLES = 200


@dataclass(frozen=True)
class Build:
    """A cross-compiled harness: the image, its objects' sizes and the controller's state size."""

    elf: Path
    flash: int
    ram: int


def record(plan, design, steps: int):
    """(ticks (K,), y words (K, ny)) of the closed loop of the module docstring."""
    from lpvgen import analysis as sim
    from lpvgen.analysis.plants import model_plant
    from lpvgen.codegen.fixedpoint.adapter import RealValuedController
    from lpvgen.codegen.fixedpoint.reference import FixedPointController

    adapter = RealValuedController(FixedPointController(plan), plan)
    words = []

    class Recording(RealValuedController):
        def output(self, y):
            words.append(self.to_words(y))
            return super().output(y)

    recorder = Recording(adapter.words, plan)
    poly = design.polytope
    profile = sim.square_period(poly.h_min, poly.h_max, run_pil.PERIOD_SWITCH_S)
    run = sim.run_loop(model_plant("t_pendulum"), recorder, profile, 1.05 * steps * poly.h_max,
                       sim.square_reference(run_pil.REFERENCE_AMPLITUDE_RAD, run_pil.REFERENCE_PERIOD_S))
    if run.diverged or len(run.t) < steps:
        raise RuntimeError(f"the recorded loop gave {len(run.t)} samples (diverged: {run.diverged})")
    return np.array(recorder.ticks[:steps], dtype=np.uint32), np.array(words[:steps])


def write_input(path: Path, ticks: np.ndarray, y: np.ndarray, word: np.dtype) -> None:
    """``pil_input.bin`` with ``-DPIL_FIXED`` records: uint32 ticks, then the y words."""
    steps, ny = y.shape
    record = np.dtype([("t", "<u4"), ("y", word, (ny,))])
    rows = np.zeros(steps, record)
    rows["t"], rows["y"] = ticks, y
    path.write_bytes(b"LPVPILIN" + np.array([word.itemsize, steps, ny], "<u4").tobytes() + rows.tobytes())


def read_output(path: Path, word: np.dtype):
    """``(u (K, nu), x (K, nx), flags (K,))`` words of ``pil_output.bin``."""
    data = path.read_bytes()
    size, steps, nu, nx = (int(v) for v in np.frombuffer(data[8:24], "<u4"))
    if data[:8] != b"LPVPILOU" or size != word.itemsize:
        raise RuntimeError(f"{path}: not a fixed-point PIL output")
    rows = np.frombuffer(data[24:], np.dtype([("u", word, (nu,)), ("x", word, (nx,)), ("f", "<i4")]))
    if rows.shape != (steps,):
        raise RuntimeError(f"{path}: {rows.shape[0]} records, header says {steps}")
    return rows["u"].astype(np.int64), rows["x"].astype(np.int64), rows["f"].astype(int)


def cross_build(emitted: Path, prefix: str, runtime: str, flags: tuple[str, ...], defines: list[str],
                folder: Path, linker_script: Path, baseline: bool = False) -> Build:
    """The harness and the controller for the target, and the controller objects' flash and RAM."""
    folder.mkdir(parents=True, exist_ok=True)
    warnings = ["-Wall", "-Wextra", "-Werror"]
    harness = [f'-DPIL_HEADER="{prefix}.h"', f"-DPIL_PREFIX={prefix}", f"-DPIL_PREFIX_UPPER={prefix.upper()}"]
    harness += ["-DPIL_BASELINE"] if baseline else []
    objects = [run_pil.compile_object(emitted / name, folder, [*flags, *warnings, *defines, f"-I{emitted}"])
               for name in (f"{prefix}.c", runtime)]
    size = subprocess.run(["arm-none-eabi-size", *objects], capture_output=True, text=True, check=True)
    rows = [[int(v) for v in line.split()[:3]] for line in size.stdout.splitlines()[1:]]
    totals = np.array(rows).sum(axis=0)
    for name in run_pil.HARNESS_SOURCES:
        objects.append(run_pil.compile_object(HARNESS / name, folder, [*flags, *warnings, "-ffreestanding",
                                                                       *defines, *harness, f"-I{emitted}",
                                                                       f"-I{HARNESS}"]))
    elf = folder / "pil.elf"
    run_pil._run(["arm-none-eabi-gcc", *flags, "-nostdlib", f"-L{HARNESS}", "-T", str(linker_script),
                  "-Wl,--gc-sections", *objects, "-lgcc", "-o", str(elf)])
    state = _state_size(emitted, prefix, flags, defines, folder)
    text, data, bss = (int(v) for v in totals)
    return Build(elf, text + data, data + bss + state)


def _state_size(emitted: Path, prefix: str, flags, defines, folder: Path) -> int:
    """sizeof({prefix}_state_t) on the target (a compile-time array of that size, read by nm)."""
    probe = folder / "state_size.c"
    probe.write_text(f'#include "{prefix}.h"\nchar lpv_state_size[sizeof({prefix}_state_t)];\n')
    obj = folder / "state_size.o"
    run_pil._run(["arm-none-eabi-gcc", *flags, *defines, f"-I{emitted}", "-c", str(probe), "-o", str(obj)])
    nm = subprocess.run(["arm-none-eabi-nm", "-S", str(obj)], capture_output=True, text=True, check=True)
    return int(next(line.split()[1] for line in nm.stdout.splitlines() if "lpv_state_size" in line), 16)


def count_instructions(elf: Path, work: Path, qemu: tuple[str, ...]) -> int:
    """Instructions the target executes (QEMU -singlestep -d exec: one line per instruction)."""
    log = work / "exec.log"
    subprocess.run([*qemu, "-singlestep", "-d", "exec,nochain", "-D", str(log), "-kernel", str(elf)],
                   cwd=work, capture_output=True, timeout=600, stdin=subprocess.DEVNULL, check=True)
    with log.open("rb") as handle:
        count = sum(1 for line in handle if line.startswith(b"Trace"))
    log.unlink()
    return count


def replay_matches(plan, emitted: Path, prefix: str, ticks, y, u, x, flags) -> tuple[bool, bool]:
    """Whether the target's words equal the Python reference's and the host C build's, bit for bit."""
    from lpvgen.codegen.fixedpoint.cffi_build import build_fixed_controller
    from lpvgen.codegen.fixedpoint.reference import FixedPointController

    reference = FixedPointController(plan)
    host = build_fixed_controller(emitted, prefix)
    same_reference = same_host = True
    for k in range(len(ticks)):
        for words in (reference, host):
            words.set_period_ticks(int(ticks[k]))
        u_ref, u_host = reference.output(y[k]), host.output(y[k])
        reference.update(y[k])
        host.update(y[k])
        same_reference &= bool(np.array_equal(u_ref, u[k]) and np.array_equal(reference.x, x[k])
                               and reference.flags == flags[k])
        same_host &= bool(np.array_equal(u_host, u[k]) and np.array_equal(host.x, x[k]))
    return same_reference, same_host


def run_m3(plan, made, steps: int, root: Path):
    """Record, emit, cross-build for the M3 and run on mps2-an385: ``(ticks, y, u, x, flags, build, s)``."""
    from lpvgen.codegen.fixedpoint.c_source import emit_fixed_c

    ticks, y = record(plan, made, steps)
    emitted = root / "q31"
    emit_fixed_c(plan, made.controller, emitted, prefix="t_pendulum", signals=made.spec.signals)
    build = cross_build(emitted, "t_pendulum", "lpv_fixed.c", M3_FLAGS, ["-DPIL_FIXED"], root / "build-q31",
                        HARNESS / "mps2_an385.ld")
    work = root / "run"
    work.mkdir()
    write_input(work / "pil_input.bin", ticks, y, np.dtype("<i4"))
    start = time.perf_counter()
    subprocess.run([*M3_QEMU, "-kernel", str(build.elf)], cwd=work, check=True, capture_output=True,
                   timeout=120, stdin=subprocess.DEVNULL)
    seconds = time.perf_counter() - start
    u, x, flags = read_output(work / "pil_output.bin", np.dtype("<i4"))
    return ticks, y, u, x, flags, build, seconds


def main(argv: list[str] | None = None) -> int:
    from test_fixed_point import fixed_spec_text

    from lpvgen.codegen import emit_c
    from lpvgen.codegen.fixedpoint.plan import plan_fixed_point
    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import parse_spec

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=run_pil.STEPS)
    args = parser.parse_args(argv)
    if run_pil.missing_tools():
        print(f"run_pil_fixed: {', '.join(run_pil.missing_tools())} not installed", file=sys.stderr)
        return 2
    made = design(parse_spec(fixed_spec_text()))
    plan = plan_fixed_point(made.controller, made.spec.signals, 1e6, "q31")
    word = np.dtype("<i4")
    with tempfile.TemporaryDirectory() as scratch:
        root = Path(scratch)
        ticks, y, u, x, flags, _, seconds = run_m3(plan, made, args.steps, root)
        same_reference, same_host = replay_matches(plan, root / "q31", "t_pendulum", ticks, y, u, x, flags)
        print(f"q31 on mps2-an385 (Cortex-M3), {args.steps} samples of the recorded nonlinear closed loop: "
              f"bit-identical to the Python reference: {same_reference}; to the host C build: {same_host}; "
              f"flags seen {sorted(set(int(f) for f in flags))}; QEMU {seconds:.2f} s")
        emit_c(made.controller, root / "single", prefix="t_pendulum", precision="single",
               signals=made.spec.signals)
        builds = {}
        for name, emitted, runtime, flags_, defines, script, qemu in (
                ("q31 Cortex-M3", root / "q31", "lpv_fixed.c", M3_FLAGS, ["-DPIL_FIXED"],
                 HARNESS / "mps2_an385.ld", M3_QEMU),
                ("single Cortex-M4F", root / "single", "lpv_runtime.c", run_pil.ARM_FLAGS,
                 ["-DLPV_USE_FLOAT"], run_pil.LINKER_SCRIPT, run_pil.QEMU)):
            for baseline in (False, True):
                folder = root / f"build-{name.split()[0]}-{int(baseline)}"
                builds[(name, baseline)] = cross_build(emitted, "t_pendulum", runtime, flags_, defines,
                                                       folder,
                                                       script, baseline)
            builds[name] = qemu
        # instructions per sample, on a shorter input of the single build's own (float) records
        short = root / "short"
        short.mkdir()
        write_input(short / "pil_input.bin", ticks[:INSTRUCTION_SAMPLES], y[:INSTRUCTION_SAMPLES], word)
        float_short = root / "short-float"
        float_short.mkdir()
        h = ticks[:INSTRUCTION_SAMPLES] / 1e6
        v = y[:INSTRUCTION_SAMPLES] * np.array([f.lsb for f in plan.y_formats])
        run_pil.write_input(float_short / "pil_input.bin", run_pil.Recording(h, v, np.zeros((len(h), 1))),
                            "single")
        print(f"{'build':20} {'flash B':>8} {'RAM B':>6} {'instructions/sample':>20}")
        for name, folder in (("q31 Cortex-M3", short), ("single Cortex-M4F", float_short)):
            full = count_instructions(builds[(name, False)].elf, folder, builds[name])
            base = count_instructions(builds[(name, True)].elf, folder, builds[name])
            per = (full - base) / INSTRUCTION_SAMPLES
            print(f"{name:20} {builds[(name, False)].flash:8d} {builds[(name, False)].ram:6d} {per:20.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
