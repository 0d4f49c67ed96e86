"""CLI subcommand ``lpvgen cosim``: the generated C controller in a feedback-scheduled real-time loop."""

import argparse
from pathlib import Path

from lpvgen.cli.registry import command
from lpvgen.runtime.errors import SpecError


def _cosim_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario TOML (see docs/cosim.md)")
    parser.add_argument("-o", "--output", default="cosim",
                        help="output folder, written atomically (default: cosim/ in the current folder)")
    parser.add_argument("--dpi", default="100", help="resolution of the PNG figures (default: 100)")
    parser.add_argument("--force", action="store_true",
                        help="write into a folder that holds other files and no lpvgen-manifest.json "
                             "(they are left alone; lpvgen never replaces a file it did not write)")


@command("cosim", "co-simulate the generated C controller with a scheduled CPU and a feedback scheduler",
         _cosim_args)
def run_cosim(args: argparse.Namespace) -> int:
    """``lpvgen cosim SCENARIO.toml -o DIR``: metrics.json, trace.csv, two figures and summary.md."""
    from lpvgen.cosim.output import check_output_folder, write_outputs
    from lpvgen.cosim.run import cosim
    from lpvgen.cosim.scenario import load_scenario

    try:
        dpi = int(args.dpi)
    except ValueError:
        dpi = -1
    if not 20 <= dpi <= 600:
        raise SpecError(f"--dpi {args.dpi}: must be an integer in [20, 600]")
    scenario = load_scenario(args.scenario)
    outdir = Path(args.output)
    check_output_folder(outdir, args.force)
    result = cosim(scenario)
    write_outputs(result, outdir, dpi=dpi, force=args.force)
    wall = sum(result.run_seconds.values())
    simulated = scenario.duration * len(result.runs)
    print(f"{result.design.name}: {scenario.duration:g} s co-simulated for {', '.join(result.runs)}; "
          f"wrote {outdir} ({wall / simulated:.3g} s of wall time per simulated second)")
    for name, m in result.metrics["controllers"].items():
        state = "bounded" if m["bounded"] else f"LOST at t = {m['lost_at']:.4g} s ({m['lost_reason']})"
        mean_ms = 1e3 * (m["mean_period"] or 0.0)
        print(f"  {name}: ISE {m['ise']:.4g}, ∫u² {m['iu2']:.4g}, max|e| {m['max_abs_error']:.4g}, {state}, "
              f"{m['jobs']} jobs, mean h {mean_ms:.4g} ms, CPU {m['utilisation']:.3g}, "
              f"{m['deadline_misses']} misses, {m['c_flags']} flagged")
    return 0
