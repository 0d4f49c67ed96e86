"""The SDP size estimate of lpvgen/solvers/sdp_size.py against the measured peak memory, side by side.

Each case runs in its own subprocess: build the augmented plant, then one γ-minimisation SDP of
the synthesis (cvxpy compile, Clarabel setup and ``--iterations`` iterations); the child reports
its peak RSS (``ru_maxrss``), which includes the imported libraries like the estimate does.
Cases: the pendulum full box at N = 2..8 (3..256 vertices) and random plants (``common.random_plant``)
of order 10, 20, 24 (reduced N = 2, 3 vertices).

Run::

    PYTHONPATH=. python benchmarks/sdp_memory.py [--iterations 1] [--max-full-order 8] \
        [--plant-orders 10,20,24]
"""

import argparse
import json
import subprocess
import sys

from common import machine_summary, pendulum_spec_text, random_plant_spec_text, table

CHILD = r"""
import json, resource, sys, time
import cvxpy as cp
from lpvgen.synthesis import lmi
from lpvgen.solvers import sdp_size
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.spec.document import parse_spec
augmented = build_augmented_plant(parse_spec(sys.stdin.read()))
size = sdp_size.estimate_for(augmented)
dp = lmi.delta_form(augmented)
dp = dp.transformed(lmi.balancing_transform(dp))
problem, _, _, _ = lmi.gamma_problem(dp, 1e5, 1e-8)
start = time.perf_counter()
problem.solve(solver=cp.CLARABEL, max_iter=int(sys.argv[1]))
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1e3
print(json.dumps({"estimate": size.memory_bytes, "peak": peak,
                  "seconds": time.perf_counter() - start, "vertices": size.vertices, "states": size.states}))
"""


def measure(text: str, iterations: int) -> dict:
    """Run one case in a subprocess and return its report."""
    out = subprocess.run([sys.executable, "-c", CHILD, str(iterations)], input=text, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--iterations", type=int, default=1)
    parser.add_argument("--max-full-order", type=int, default=8)
    parser.add_argument("--plant-orders", default="10,20,24")
    args = parser.parse_args()
    print(machine_summary())
    cases = [(f"pendulum full N={order}", pendulum_spec_text(order, "full"))
             for order in range(2, args.max_full_order + 1)]
    cases += [(f"random plant n={n}", random_plant_spec_text(int(n))) for n in args.plant_orders.split(",")]
    rows = []
    for name, text in cases:
        r = measure(text, args.iterations)
        rows.append([name, r["vertices"], r["states"], f"{r['estimate'] / 1e6:.0f}", f"{r['peak'] / 1e6:.0f}",
                     f"{r['estimate'] / r['peak']:.2f}", f"{r['seconds']:.1f}"])
    print(table(["case", "vertices", "states", "estimate MB", "measured peak MB", "estimate/measured",
                 f"solve s ({args.iterations} it.)"], rows,
                title="Peak memory of one γ SDP: estimate (lpvgen.solvers.sdp_size) vs measured (ru_maxrss)"))


if __name__ == "__main__":
    main()
