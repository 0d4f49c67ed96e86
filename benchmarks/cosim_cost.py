"""Cost of `lpvgen cosim`: wall and CPU time per simulated second, linear (exact ZOH) vs nonlinear plant.

The scenario is examples/t_pendulum/cosim.toml cut to ``--duration`` seconds, run for the ``lpv``
controller only (the compile is done once before the timing). Both plants run side by side in one
process, each ``--repeats`` times (the minimum is kept). CPU time (``time.process_time``) is printed
beside the wall time because the machine is shared: the wall time grows with other jobs' load, the
CPU time much less. OpenBLAS is limited to one thread (``OPENBLAS_NUM_THREADS=1``; the script
re-executes itself with it set): on a busy 2-core machine its threads make each small ``expm`` ~100×
slower.

Run::

    PYTHONPATH=. python benchmarks/cosim_cost.py [--duration 3] [--repeats 1]
"""

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    if os.environ.get("OPENBLAS_NUM_THREADS") != "1":
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
        os.execv(sys.executable, [sys.executable, *sys.argv])

    from lpvgen.cosim.run import cosim
    from lpvgen.cosim.scenario import load_scenario
    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import load_spec

    print(f"load average {os.getloadavg()[0]:.2f}; {os.cpu_count()} CPUs")
    path = ROOT / "examples" / "t_pendulum" / "cosim.toml"
    base = replace(load_scenario(path), duration=args.duration, controllers=("lpv",))
    lpv = design(load_spec(ROOT / "examples" / "t_pendulum" / "design.toml"))
    cosim(replace(base, duration=0.01), lpv)  # compile once
    rows = []
    for plant in ("linear", "nonlinear"):
        best_wall, best_cpu, jobs = float("inf"), float("inf"), 0
        for _ in range(args.repeats):
            wall, cpu = time.perf_counter(), time.process_time()
            result = cosim(replace(base, plant=plant), lpv)
            best_wall = min(best_wall, time.perf_counter() - wall)
            best_cpu = min(best_cpu, time.process_time() - cpu)
            jobs = result.metrics["controllers"]["lpv"]["jobs"]
        rows.append((plant, best_wall / args.duration, best_cpu / args.duration, jobs))
    print(f"\n| plant | wall s per simulated s | CPU s per simulated s | jobs in {args.duration:g} s |")
    print("|---|---|---|---|")
    for plant, wall, cpu, jobs in rows:
        print(f"| {plant} | {wall:.3g} | {cpu:.3g} | {jobs} |")
    print(f"\nnonlinear / linear CPU time: {rows[1][2] / rows[0][2]:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
