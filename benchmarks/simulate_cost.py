"""Cost of a closed-loop simulation: the 60 s sine-profile run of ``lpvgen simulate``, before and after.

A first measurement of ``lpvgen simulate``, 60 s sine, linear plant at 41 s on a loaded machine: one
``scipy.linalg.expm`` per sample, since every period of a sine profile is distinct. The linear plant
now uses :class:`lpvgen.analysis.plants.ExactZoh` (one ``expm`` per grid point of width ~0.2 ms, a
degree-6 Taylor factor per sample). This script measures, in one run and side by side:

* ``before``: the same loop with the plant's ZOH computed by ``lpvgen.synthesis.sampling.zoh`` (``expm``) at
  every distinct h, as the former ``LinearPlant`` did;
* ``after``: the loop as ``lpvgen simulate`` runs it now;
* the nonlinear pendulum (RK4) for comparison;
* ``lpvgen simulate DESIGN --plant linear --profile sine -o run.csv`` end to end (a subprocess:
  import, design load, run, CSV), the number the target (≤ 3 s) is about. It runs as an installed
  lpvgen does, with bytecode (``common.child_environment``): its first run fills the cache, so use
  ``--repeat 2`` or more (the best run is shown).

Each in-process time is the best of ``--repeat`` runs (CPU time of this process, so the load of
other processes inflates it less than wall time); the largest difference between the two linear
runs' states is printed too (rounding only). Run::

    PYTHONPATH=. python benchmarks/simulate_cost.py [--repeat 2] [--before TREE] [DESIGN.json]

Without a design it designs the pendulum (``examples/t_pendulum/design.toml``) first.
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from common import PENDULUM_SPEC, child_environment, machine_summary, scratch_folder, table

DURATION = 60.0


def _best(run, repeat: int):
    """(best CPU time, best wall time, last result) of ``repeat`` calls."""
    cpu, wall, result = [], [], None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        result = run()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return min(cpu), min(wall), result


def main(argv: list[str] | None = None) -> int:
    from lpvgen import analysis
    from lpvgen.pipeline.design import Design, design
    from lpvgen.spec.document import load_spec
    from lpvgen.synthesis.sampling import zoh

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("design", nargs="?", help="design.json (default: design the pendulum)")
    parser.add_argument("--repeat", type=int, default=2,
                        help="runs of each in-process case and of each tree's CLI command (default 2)")
    parser.add_argument("--before", type=Path,
                        help="an older lpvgen tree whose CLI runs interleaved with this one")
    args = parser.parse_args(argv)
    folder = scratch_folder("simulate-cost")
    if args.design:
        path = Path(args.design)
    else:
        path = design(load_spec(PENDULUM_SPEC)).save(folder / "design.json")
    loaded = Design.load(path)
    print(machine_summary())
    print(f"design {loaded.name}: h in [{loaded.polytope.h_min:g}, {loaded.polytope.h_max:g}] s, "
          f"{DURATION:g} s sine profile\n")

    def before():
        plant = analysis.linear_plant(loaded)
        A, B = plant.A, plant.B
        object.__setattr__(plant, "_zoh", lambda h: zoh(A, B, h))  # the former per-period expm
        return analysis.simulate(loaded, "sine", DURATION, plant)

    cases = {
        "linear plant, expm per distinct h (before)": before,
        "linear plant, ExactZoh (after)": lambda: analysis.simulate(loaded, "sine", DURATION, "linear"),
        "nonlinear plant, RK4": lambda: analysis.simulate(loaded, "sine", DURATION, "nonlinear"),
    }
    rows, results = [], {}
    for name, run in cases.items():
        cpu, wall, result = _best(run, args.repeat)
        results[name] = result
        rows.append([name, result.t.size, f"{cpu:.2f}", f"{wall:.2f}", f"{1e6 * cpu / result.t.size:.1f}"])
    old, new = (results[name].x for name in list(cases)[:2])
    print(table(["case", "samples", "CPU (s)", "wall (s)", "CPU per sample (µs)"], rows,
                title="in-process closed loop (best of --repeat)"))
    cpu_before, cpu_after = float(rows[0][2]), float(rows[1][2])
    print(f"speed-up of the linear run: {cpu_before / cpu_after:.1f}x; largest state difference "
          f"{np.max(np.abs(old - new)):.2e} (states up to {np.max(np.abs(old)):.3g})\n")

    trees = {"after": Path(__file__).resolve().parents[1]}
    if args.before is not None:
        trees = {"before": args.before.resolve(), **trees}
    command = [sys.executable, "-m", "lpvgen", "simulate", str(path.resolve()), "--plant", "linear",
               "--profile", "sine", "-o", str(folder / "run.csv")]
    best: dict[str, tuple[float, float, float]] = {}
    for _ in range(args.repeat):  # interleaved, so both trees see the same load
        for label, tree in trees.items():
            load = os.getloadavg()[0]
            wall, cpu = _cli_run(command, tree)
            if label not in best or wall < best[label][0]:
                best[label] = (wall, cpu, load)
    rows = [[f"`lpvgen simulate {path.name} --plant linear --profile sine -o run.csv` ({label})",
             f"{wall:.2f}", f"{cpu:.2f}", f"{load:.1f}", "≤ 3", "yes" if wall <= 3.0 else "NO"]
            for label, (wall, cpu, load) in best.items()]
    print(table(["command, end to end (best of --repeat)", "wall (s)", "CPU (s)", "load", "target (s)",
                 "met"], rows, title=f"CLI, trees: {', '.join(f'{k} = {v}' for k, v in trees.items())}"))
    return 0


def _cli_run(command: list[str], tree: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of one run of ``command`` with ``tree`` first on PYTHONPATH."""
    env = child_environment(tree, OPENBLAS_NUM_THREADS="1")
    start = time.perf_counter()
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    wall = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(command)} failed in {tree}: {process.stderr.read().decode()[-500:]}")
    process.stderr.close()
    return wall, usage.ru_utime + usage.ru_stime


if __name__ == "__main__":
    sys.exit(main())
