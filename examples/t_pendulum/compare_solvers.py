"""Measure each installed SDP solver on the pendulum design (the table in docs/synthesis.md).

Run: ``python examples/t_pendulum/compare_solvers.py`` (after ``pip install .``; CVXOPT and SDPA are
optional: ``pip install cvxopt sdpa-python``).
"""

import time
from pathlib import Path

import cvxpy as cp

from lpvgen.pipeline.design import design
from lpvgen.runtime.errors import LpvgenError
from lpvgen.spec.document import parse_spec

SPEC = (Path(__file__).parent / "design.toml").read_text()


def main() -> None:
    print(f"{'solver':9s} {'presolve':19s} {'γ stage':19s} {'back-off':19s} {'γ_opt':>9s} "
          f"{'γ_certified':>11s} {'certified':9s} {'time [s]':>8s}")
    for solver in ("CLARABEL", "SCS", "CVXOPT", "SDPA", "MOSEK"):
        if solver not in cp.installed_solvers():
            print(f"{solver:9s} not installed")
            continue
        text = SPEC.replace('solver = "CLARABEL"', f'solver = "{solver}"\nfallback_solvers = []\n'
                                                   "time_limit = 120.0")
        start = time.perf_counter()
        try:
            result = design(parse_spec(text))
        except LpvgenError as error:
            print(f"{solver:9s} failed: {error}  ({time.perf_counter() - start:.1f} s)")
            continue
        elapsed = time.perf_counter() - start
        status = {}
        for report in result.solver.reports:
            status.setdefault(report["stage"], report["status"])
        print(f"{solver:9s} {status.get('presolve', '-')[:19]:19s} {status.get('gamma', '-')[:19]:19s} "
              f"{status.get('backoff', '-')[:19]:19s} {result.gamma.optimal:9.6f} "
              f"{result.gamma.certified:11.6f} {str(result.certificate.passed):9s} {elapsed:8.2f}")


if __name__ == "__main__":
    main()
