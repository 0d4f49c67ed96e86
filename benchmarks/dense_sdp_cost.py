"""The SDPs ``lpvgen design`` gives lpvgen.solvers.dense_sdp, each solved again by it and by Clarabel, side
by side.

For each configuration it runs the design once, captures every problem that goes to
:func:`lpvgen.solvers.dense_sdp.solve_or_clarabel` (the per-vertex reconstruction SDPs and the certificate's
fresh-Lyapunov SDP), then solves each problem ``--repeat`` times with the dense method and with
Clarabel (lpvgen's settings of that stage), problem by problem, and prints the fastest wall time of each,
the iterations, the objectives and the relative difference of the solutions. A faster solver for a
problem whose optimum is a face returns another point of it (docs/benchmarks.md), so the
solutions are compared, not only the objectives. Run::

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/dense_sdp_cost.py [--repeat 5] [--only NAME ...]
"""

import argparse
import time

import numpy as np
from common import captured_calls, machine_summary, pendulum_spec_text, random_plant_spec_text, table

CONFIGS = {
    "pendulum N=2 reduced": lambda: pendulum_spec_text(2, "reduced"),
    "pendulum N=4 full": lambda: pendulum_spec_text(4, "full"),
    "random n=4": lambda: random_plant_spec_text(4),
    "random n=8": lambda: random_plant_spec_text(8),
}


def captured_problems(text: str) -> list:
    """(problem, Clarabel settings) of every call of solve_or_clarabel in one design of ``text``."""
    from lpvgen.pipeline.design import design
    from lpvgen.solvers import dense_sdp
    from lpvgen.spec.document import parse_spec

    calls = captured_calls(dense_sdp, "solve_or_clarabel", lambda: design(parse_spec(text)))
    return [(args[0], args[1]) for args in calls]


def fastest(solve, repeat: int):
    """The result of the fastest of ``repeat`` calls, and that wall time (s)."""
    best, best_wall = None, np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        result = solve()
        wall = time.perf_counter() - start
        if wall < best_wall:
            best, best_wall = result, wall
    return best, best_wall


def main(argv: list[str] | None = None) -> int:
    from lpvgen.solvers import dense_sdp
    from lpvgen.solvers.conic import solve as clarabel_solve

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="solves of each problem by each solver")
    parser.add_argument("--only", nargs="+", choices=sorted(CONFIGS), help="configurations to run")
    args = parser.parse_args(argv)
    print(machine_summary())
    rows, totals = [], []
    for name in args.only or CONFIGS:
        problems = captured_problems(CONFIGS[name]())
        sums = [0.0, 0.0]
        for index, (problem, settings) in enumerate(problems):
            dense, dense_wall = fastest(lambda p=problem: dense_sdp.solve(p), args.repeat)
            reference, clarabel_wall = fastest(lambda p=problem, s=settings: clarabel_solve(p, s),
                                               args.repeat)
            sums[0] += dense_wall
            sums[1] += clarabel_wall
            difference = (np.linalg.norm(dense.x - reference.x) / max(np.linalg.norm(reference.x), 1e-300)
                          if dense.x is not None and reference.x is not None else float("nan"))
            psd = [dim for kind, dim in problem.cones if kind == "psd"]
            rows.append([name, index, len(problem.q), f"{len(psd)} × ≤{max(psd)}", dense.status,
                         dense.iterations, f"{dense_wall:.4f}", reference.status, reference.iterations,
                         f"{clarabel_wall:.4f}",
                         f"{clarabel_wall / dense_wall:.1f}",
                         f"{dense.objective:.10g}" if dense.objective is not None else "-",
                         f"{reference.objective:.10g}" if reference.objective is not None else "-",
                         f"{difference:.2e}"])
        totals.append([name, len(problems), f"{sums[0]:.3f}", f"{sums[1]:.3f}", f"{sums[1] / sums[0]:.1f}"])
    print(table(["config", "SDP", "unknowns", "PSD cones", "dense status", "it", "dense (s)",
                 "Clarabel status", "it", "Clarabel (s)", "Clarabel / dense", "dense objective",
                 "Clarabel objective",
                 "‖x_dense − x_Clarabel‖/‖x_Clarabel‖"], rows,
                f"Each SDP, the fastest of {args.repeat} solves by each solver"))
    print()
    print(table(["config", "SDPs", "dense (s)", "Clarabel (s)", "Clarabel / dense"], totals,
                "Per design, the sums"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
