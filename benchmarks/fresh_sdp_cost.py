"""The exact certificate's fresh-Lyapunov SDP alone, by each solver path, side by side.

For one design configuration of ``design_cost.py`` it runs the synthesis and the reconstruction,
then solves the fresh SDP of :mod:`lpvgen.certificate.exact_lyapunov` on the certificate's period grid once
per
method: ``congruence`` (CVXOPT on the structured normal equations, :mod:`lpvgen.solvers.congruence_sdp`),
``clarabel-faer`` / ``clarabel-qdldl`` (Clarabel with that KKT factorisation) or ``cvxpy``. It
prints the solves, their iterations, the solver's own time, the wall and process CPU time of the
whole fresh SDP and the γ proved on the continuum of h with the X found
(:func:`lpvgen.certificate.exact_certificate.prove_exact`).

    PYTHONPATH=. python benchmarks/fresh_sdp_cost.py --config "pendulum N=2 reduced"
    PYTHONPATH=. python benchmarks/fresh_sdp_cost.py --config "random n=16" --methods congruence

``--max-iter k`` stops each Clarabel solve after k interior-point iterations (the cost of an
iteration, for sizes where a full solve takes many minutes); no γ is proved then.
"""

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from common import machine_summary, table, timed_synthesis  # noqa: E402
from design_cost import config_text  # noqa: E402

from lpvgen.certificate import exact_lyapunov  # noqa: E402
from lpvgen.certificate.exact_certificate import FRESH_TRIGGER, prove_exact  # noqa: E402
from lpvgen.certificate.verify import certify  # noqa: E402
from lpvgen.synthesis.realisation import implemented_controller  # noqa: E402
from lpvgen.synthesis.reconstruct import reconstruct  # noqa: E402


class _RecordedError(Exception):
    """Raised by the stand-in of the fresh SDP once its inputs are recorded."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="pendulum N=2 reduced", help='e.g. "random n=16"')
    parser.add_argument("--max-iter", type=int, default=None, help="interior-point iterations per solve")
    parser.add_argument("--methods", nargs="+", default=["congruence", "clarabel-faer"],
                        help="congruence (CVXOPT, structured normal equations), clarabel-faer, "
                             "clarabel-qdldl, cvxpy")
    args = parser.parse_args(argv)
    run = timed_synthesis(config_text(args.config), args.config)
    augmented, spec = run.augmented, run.spec
    recon = reconstruct(run.solution, time_limit=spec.synthesis.time_limit)
    raw = recon.vertex_controllers
    arguments = []  # the fresh SDP's inputs as the certificate builds them (its first solve is timed below)
    fresh_lyapunov = exact_lyapunov.fresh_lyapunov

    def recorded_arguments(*given, **options):
        arguments.append((given, options))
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
    given, options = arguments[0]  # the first solve (X ⪯ BOUND·I); a retry with a tighter bound is not timed
    _, _, brl, periods, scale, gamma_target, _ = given
    gamma_scale = gamma_target / (1 + FRESH_TRIGGER)
    synthesis_gamma = prove_exact(augmented, raw, brl, gamma_scale).gamma
    base_options = exact_lyapunov._options
    rows = []
    for name in args.methods:
        method, _, kkt = name.partition("-")
        exact_lyapunov.KKT_METHOD = kkt or "faer"
        if args.max_iter is not None:
            exact_lyapunov._options = lambda solver: {**base_options(solver), "max_iter": args.max_iter}
        cpu, wall = time.process_time(), time.perf_counter()
        found = fresh_lyapunov(*given, **options, method=method)
        cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
        proved = prove_exact(augmented, raw, found.coordinates, gamma_scale).gamma \
            if found.coordinates is not None and args.max_iter is None else float("nan")
        rows.append([name, len(found.iterations), "+".join(map(str, found.iterations)),
                     f"{found.solver_seconds:.2f}", f"{wall:.2f}", f"{cpu:.2f}",
                     "none" if found.coordinates is None else f"{proved:.9g}"])
    exact_lyapunov._options = base_options
    print(machine_summary())
    print(f"{args.config}: closed-loop order {raw[0].A.shape[0] + augmented.order}, {len(periods)} periods, "
          f"γ proved with the synthesis's P̂ {synthesis_gamma:.9g}")
    print(table(["method", "solves", "iterations", "solver s", "wall s", "CPU s", "γ proved"], rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
