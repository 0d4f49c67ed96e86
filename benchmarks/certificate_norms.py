"""The certificate's frozen-period H∞ norms: ab13dd at every period against ``largest_linf_norm``.

``lpvgen.certificate.verify.certify`` keeps only the largest frozen-period norm of its grid (and of the Taylor
spot checks and each channel). It used to run ``linf_norm_discrete`` (balanced ab13dd plus a
sampled cross-check) at every period; ``lpvgen.linear.norms.largest_linf_norm`` runs it only where a
symplectic-pencil level test cannot put a period below the running maximum (docs/benchmarks.md
§1.0e). This script synthesises one design, builds the exact-plant closed loops of its certificate
grid, and times both on the same loops in one run (CPU time, best of ``--repeat``), with the
number of ab13dd runs and of level tests, and checks that both give the same maximum and period::

    PYTHONPATH=. python benchmarks/certificate_norms.py [--config "random n=16"] [--repeat 2]

``--config`` is a name of ``benchmarks/design_cost.py`` (``random n=<n>`` or ``pendulum N=<N>
<reduced|full>``).
"""

import argparse
import sys
import time

import numpy as np
from common import machine_summary, table, timed_synthesis
from design_cost import config_text


def _best(run, repeat: int):
    """(best CPU time, last result) of ``repeat`` calls."""
    times, result = [], None
    for _ in range(repeat):
        start = time.process_time()
        result = run()
        times.append(time.process_time() - start)
    return min(times), result


def main(argv: list[str] | None = None) -> int:
    from lpvgen.certificate.verify import _grid_loops, _spectral_radius, certificate_periods
    from lpvgen.linear import norms
    from lpvgen.synthesis.realisation import implemented_controller
    from lpvgen.synthesis.reconstruct import reconstruct

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="random n=16", help='design, e.g. "random n=16" (default)')
    parser.add_argument("--repeat", type=int, default=2, help="runs of each method (default 2)")
    args = parser.parse_args(argv)
    print(machine_summary())
    run = timed_synthesis(config_text(args.config), args.config)
    spec, augmented = run.spec, run.augmented
    raw = reconstruct(run.solution, time_limit=spec.synthesis.time_limit).vertex_controllers
    periods = certificate_periods(augmented, spec.synthesis.certificate_periods)
    loops = _grid_loops(augmented, raw, implemented_controller(raw, augmented), periods)
    stable = [k for k, (_, loop, _) in enumerate(loops) if _spectral_radius(loop[0]) < 1.0]
    systems, grid = [loops[k][1] for k in stable], periods[stable]
    print(f"{args.config}: {len(systems)} stable closed loops of {systems[0][0].shape[0]} states\n")

    def every_period():
        values = [norms.linf_norm_discrete(*system, h) for system, h in zip(systems, grid, strict=True)]
        return max(values), int(np.argmax(values))

    counts = {"ab13dd": 0, "level": 0}
    norm, level = norms._BalancedSystem.norm, norms._BalancedSystem.may_reach_level

    def counted(name, method):
        def wrapper(*a, **k):
            counts[name] += 1
            return method(*a, **k)
        return wrapper

    old_cpu, old = _best(every_period, args.repeat)
    norms._BalancedSystem.norm = counted("ab13dd", norm)
    norms._BalancedSystem.may_reach_level = counted("level", level)
    new_cpu, new = _best(lambda: norms.largest_linf_norm(systems, grid), args.repeat)
    norms._BalancedSystem.norm, norms._BalancedSystem.may_reach_level = norm, level
    rows = [["ab13dd at every period", f"{old_cpu:.3f}", len(systems), 0, repr(old[0]),
             f"{grid[old[1]]:.6g}"],
            ["largest_linf_norm", f"{new_cpu:.3f}", counts["ab13dd"] // args.repeat,
             counts["level"] // args.repeat, repr(new[0]), f"{grid[new[1]]:.6g}"]]
    print(table(["method", "CPU (s)", "ab13dd runs", "level tests", "largest norm", "at h (s)"], rows,
                title=f"frozen-period norms of the certificate grid, best of {args.repeat}"))
    same = old[0] == new[0] and old[1] == new[1]
    print(f"ratio {old_cpu / new_cpu:.1f}x; same maximum and period: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
