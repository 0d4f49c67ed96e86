"""The exact certificate's fresh-Lyapunov SDP alone, with each of Clarabel's KKT factorisations (issue 14).

For one design configuration of ``design_cost.py`` it runs the synthesis and the reconstruction,
then solves the fresh SDP of :mod:`lpvgen.exact_lyapunov` on the certificate's period grid once per
KKT method (faer, the default of the SDP, and qdldl, Clarabel's default), side by side in one run,
and prints Clarabel's iterations, its own solve time, the process CPU time of the solve and the γ
proved on the continuum of h with the X found (:func:`lpvgen.exact_certificate.prove_exact`).

    PYTHONPATH=. python benchmarks/fresh_sdp_cost.py --config "pendulum N=2 reduced"
    PYTHONPATH=. python benchmarks/fresh_sdp_cost.py --config "random n=16" --max-iter 2

``--max-iter k`` stops each solve after k interior-point iterations (the cost of an iteration, for
sizes where a full qdldl solve takes many minutes); no γ is proved then.
"""

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from common import machine_summary, table, timed_synthesis  # noqa: E402
from design_cost import config_text  # noqa: E402

from lpvgen import conic, exact_lyapunov  # noqa: E402
from lpvgen.exact_certificate import FRESH_TRIGGER, prove_exact  # noqa: E402
from lpvgen.reconstruct import implemented_controller, reconstruct  # noqa: E402
from lpvgen.verify import certify  # noqa: E402


class _RecordedError(Exception):
    """Raised by the stand-in of the fresh SDP once its inputs are recorded."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="pendulum N=2 reduced", help='e.g. "random n=16"')
    parser.add_argument("--max-iter", type=int, default=None, help="interior-point iterations per solve")
    parser.add_argument("--methods", nargs="+", default=["faer", "qdldl"])
    args = parser.parse_args(argv)
    run = timed_synthesis(config_text(args.config), args.config)
    augmented, spec = run.augmented, run.spec
    recon = reconstruct(run.solution, time_limit=spec.synthesis.time_limit)
    raw = recon.vertex_controllers
    arguments = []  # the fresh SDP's inputs as the certificate builds them (its first solve is timed below)
    fresh_lyapunov = exact_lyapunov.fresh_lyapunov

    def recorded_arguments(*given):
        arguments.append(given)
        raise _RecordedError

    exact_lyapunov.fresh_lyapunov = recorded_arguments
    try:
        certify(augmented, raw, implemented_controller(raw, augmented), run.lyapunov(),
                max(recon.vertex_gammas), spec.synthesis.certificate_periods)
    except _RecordedError:
        pass
    exact_lyapunov.fresh_lyapunov = fresh_lyapunov
    if not arguments:
        print(f"{args.config}: the synthesis's P̂ proves the exact plant; no fresh SDP")
        return 0
    _, _, brl, periods, scale, gamma_target, _ = arguments[0]
    gamma_scale = gamma_target / (1 + FRESH_TRIGGER)
    synthesis_gamma = prove_exact(augmented, raw, brl, gamma_scale).gamma
    base_options, solves = exact_lyapunov._options, []
    solve = conic.solve

    def recorded(problem, settings, time_limit=None):
        result = solve(problem, settings, time_limit)
        solves.append((problem, result))
        return result

    conic.solve = recorded
    rows = []
    for method in args.methods:
        exact_lyapunov.KKT_METHOD = method
        if args.max_iter is not None:
            exact_lyapunov._options = lambda solver: {**base_options(solver), "max_iter": args.max_iter}
        solves.clear()
        cpu = time.process_time()
        found = fresh_lyapunov(*arguments[0])
        cpu = time.process_time() - cpu
        proved = prove_exact(augmented, raw, found[0], gamma_scale).gamma if found and args.max_iter is None \
            else float("nan")
        problem = solves[0][0]
        rows.append([method, len(solves), "+".join(str(r.iterations) for _, r in solves),
                     f"{sum(r.solve_time for _, r in solves):.2f}", f"{cpu:.2f}",
                     f"{problem.A.shape[0]}×{problem.A.shape[1]}, {problem.A.nnz}",
                     "none" if found is None else f"{proved:.9g}"])
    exact_lyapunov._options = base_options
    print(machine_summary())
    print(f"{args.config}: closed-loop order {raw[0].A.shape[0] + augmented.order}, {len(periods)} periods, "
          f"γ proved with the synthesis's P̂ {synthesis_gamma:.9g}")
    print(table(["KKT method", "solves", "iterations", "Clarabel s", "CPU s", "A (rows×cols, nnz)",
                 "γ proved"], rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
