"""What compiling lpvgen from source costs a CLI run: with and without bytecode, interleaved.

A source tree on ``PYTHONPATH`` with ``PYTHONDONTWRITEBYTECODE=1`` (set on the benchmark machine)
compiles every lpvgen module in every process. An installed lpvgen does not: pip byte-compiles it at
install time. The CLI rows of ``design_cost.py`` and ``simulate_cost.py`` run the second way
(``common.child_environment``); this script measures the difference, the two ways interleaved, the
fastest of ``--runs`` each (after one warm-up run that fills the bytecode cache). Run::

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/bytecode_effect.py [--runs 8]
"""

import argparse
import os
import statistics
import subprocess
import sys
import time

from common import PENDULUM_SPEC, ROOT, child_environment, machine_summary, scratch_folder, table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=8, help="runs of each command and way (fastest shown)")
    args = parser.parse_args(argv)
    folder = scratch_folder("bytecode-effect")
    design_json = folder / "design.json"
    with_bytecode = child_environment(ROOT, OPENBLAS_NUM_THREADS="1")
    without = {**with_bytecode, "PYTHONDONTWRITEBYTECODE": "1"}
    without.pop("PYTHONPYCACHEPREFIX")
    lpvgen = [sys.executable, "-m", "lpvgen"]
    commands = {
        "`lpvgen design` pendulum": [*lpvgen, "design", str(PENDULUM_SPEC), "-o", str(design_json)],
        "`lpvgen emit design.json`": [*lpvgen, "emit", str(design_json), "-o", str(folder / "c")],
        "`lpvgen --version`": [*lpvgen, "--version"],
    }
    for command in commands.values():  # the design.json the emit needs, and a warm bytecode cache
        subprocess.run(command, env=with_bytecode, cwd=folder, check=True, capture_output=True)
    rows = []
    for name, command in commands.items():
        times = {"without": [], "with": []}
        for _ in range(args.runs):
            for way, env in (("without", without), ("with", with_bytecode)):
                start = time.perf_counter()
                subprocess.run(command, env=env, cwd=folder, check=True, capture_output=True)
                times[way].append(time.perf_counter() - start)
        rows.append([name, f"{min(times['without']):.3f}", f"{statistics.median(times['without']):.3f}",
                     f"{min(times['with']):.3f}", f"{statistics.median(times['with']):.3f}",
                     f"{min(times['without']) - min(times['with']):.3f}", f"{os.getloadavg()[0]:.1f}"])
    print(machine_summary())
    print(table(["command", "no bytecode: fastest (s)", "median", "bytecode: fastest (s)", "median",
                 "difference of the fastest (s)", "load"], rows,
                f"Compiling lpvgen in every run, {args.runs} interleaved runs each"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
