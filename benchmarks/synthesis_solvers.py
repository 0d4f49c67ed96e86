"""The γ-minimisation SDP by Clarabel and by CVXOPT-NE, on the same δ-plant in one run.

Each config (``pendulum`` or ``random n=<order>``, the plants of design_cost.py) is brought to the
coordinates the design uses (gebal, then the Lyapunov balancing of the vertex-0 presolve, solved by
Clarabel once for both), then the γ minimisation at ρ = 1e5 is solved by each method. Printed per
method: γ, the γ its pair verifies by eigenvalues (lpvgen.synthesis.lmi.verified_gamma), the largest
eigenvalue
of R̂ and Ŝ against the bound, the status, iterations and the wall time::

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/synthesis_solvers.py pendulum "random n=8" \\
        "random n=12" "random n=16" "random n=24" "random n=32"

A method that fails prints its status (Clarabel's NumericalError at order 32, docs/synthesis.md).
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import pendulum_spec_text, random_plant_spec_text  # noqa: E402

METHODS = {"clarabel": "CLARABEL", "cvxopt-ne": "CVXOPT-NE"}


def delta_plant(config: str):
    """The δ-plant of a config in the design's coordinates, and its augmented order."""
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis import lmi
    from lpvgen.synthesis.augment import build_augmented_plant
    from lpvgen.synthesis.lyapunov import balancing_similarity

    text = pendulum_spec_text() if config == "pendulum" else random_plant_spec_text(int(config.split("=")[1]))
    options = lmi.LmiOptions()
    dp = lmi.delta_form(build_augmented_plant(parse_spec(text)))
    dp = dp.transformed(lmi.balancing_transform(dp))
    _, R0, S0, _ = lmi.minimise_gamma(dp.vertex_subset([0]), options.presolve_bound, options.margin,
                                        "CLARABEL", "presolve", None)
    return dp.transformed(balancing_similarity(R0, S0)[0])


def main(argv: list[str] | None = None) -> int:
    from lpvgen.synthesis import lmi

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("configs", nargs="+", help='"pendulum" or "random n=<order>"')
    parser.add_argument("--methods", default="clarabel,cvxopt-ne", help="clarabel, cvxopt-ne, or both")
    args = parser.parse_args(argv)
    print("| config | augmented order | method | γ | verified γ | λ_max(R̂), λ_max(Ŝ) | status | iterations "
          "| time (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for config in args.configs:
        dp = delta_plant(config)
        for method in args.methods.split(","):
            start = time.perf_counter()
            gamma, R, S, report = lmi.minimise_gamma(dp, 1e5, 1e-8, METHODS[method], "gamma", None)
            wall = time.perf_counter() - start
            if R is None:
                print(f"| {config} | {dp.n} | {method} | | | | {report.status} | {report.iterations} "
                      f"| {wall:.2f} |")
                continue
            checked = lmi.verified_gamma(dp, R, S, gamma)
            tops = f"{np.linalg.eigvalsh(R).max():.3g}, {np.linalg.eigvalsh(S).max():.3g}"
            print(f"| {config} | {dp.n} | {method} | {gamma:.7g} | {checked:.7g} | {tops} | "
                  f"{report.status} | {report.iterations} | {wall:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
