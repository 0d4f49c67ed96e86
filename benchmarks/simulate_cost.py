"""Cost of a closed-loop simulation: the 60 s sine-profile run of ``lpvgen simulate``, before and after.

Issue 14 measured ``lpvgen simulate``, 60 s sine, linear plant at 41 s on a loaded machine: one
``scipy.linalg.expm`` per sample, since every period of a sine profile is distinct. The linear plant
now uses :class:`lpvgen.analysis.plants.ExactZoh` (one ``expm`` per grid point of width ~0.2 ms, a
degree-6 Taylor factor per sample). This script measures, in one run and side by side:

* ``before``: the same loop with the plant's ZOH computed by ``lpvgen.sampling.zoh`` (``expm``) at
  every distinct h, as the former ``LinearPlant`` did;
* ``after``: the loop as ``lpvgen simulate`` runs it now;
* the nonlinear pendulum (RK4) for comparison;
* ``lpvgen simulate DESIGN --plant linear --profile sine -o run.csv`` end to end (a subprocess:
  import, design load, run, CSV), the number the target (≤ 3 s) is about.

Each in-process time is the best of ``--repeat`` runs (CPU time of this process, so the load of
other processes inflates it less than wall time); the largest difference between the two linear
runs' states is printed too (rounding only). Run::

    PYTHONPATH=. python benchmarks/simulate_cost.py [--repeat 2] [DESIGN.json]

Without a design it designs the pendulum (``examples/t_pendulum/design.toml``) first.
"""

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from common import PENDULUM_SPEC, machine_summary, scratch_folder, table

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
    from lpvgen.design import Design, design
    from lpvgen.sampling import zoh
    from lpvgen.spec import load_spec

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("design", nargs="?", help="design.json (default: design the pendulum)")
    parser.add_argument("--repeat", type=int, default=2, help="runs of each in-process case (default 2)")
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

    command = [sys.executable, "-m", "lpvgen", "simulate", str(path), "--plant", "linear",
               "--profile", "sine", "-o", str(folder / "run.csv")]
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, env=dict(os.environ))
    cli = time.perf_counter() - start
    print(f"`lpvgen simulate {path.name} --plant linear --profile sine -o run.csv`: {cli:.2f} s wall "
          f"end to end (target ≤ 3 s; load average {os.getloadavg()[0]:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
