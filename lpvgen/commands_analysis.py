"""CLI subcommands for analysis: ``lpvgen simulate`` and ``lpvgen report``."""

import argparse
import logging
import math
from pathlib import Path

from .cli_registry import command
from .errors import SpecError

log = logging.getLogger("lpvgen")


def _number(value: str | None, option: str, unit: str) -> float | None:
    """A finite float from an option's text, or a SpecError that names the option."""
    if value is None:
        return None
    try:
        number = float(value)
    except ValueError:
        raise SpecError(f"{option} {value!r}: not a number; give a value in {unit}") from None
    if not math.isfinite(number):
        raise SpecError(f"{option} {value!r}: must be finite ({unit})")
    return number


def _integer(value: str | None, option: str) -> int | None:
    if value is None:
        return None
    try:
        return int(value)
    except ValueError:
        raise SpecError(f"{option} {value!r}: not an integer") from None


def _output_path(value: str | None, option: str, suffix: str) -> Path | None:
    """The output file of an option, checked before the run: its folder must exist."""
    if value is None:
        return None
    path = Path(value)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise SpecError(f"{option} {value}: the folder {folder} does not exist; create it or choose "
                        "another path")
    if path.is_dir():
        raise SpecError(f"{option} {value}: is a folder; give a file name such as run{suffix}")
    return path


def _simulate_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("design", help="design.json to simulate")
    parser.add_argument("--profile", default="sine",
                        help="sampling-period profile: constant, sine (Fig. 7), square (Fig. 8), random or "
                             "jitter (default: sine)")
    parser.add_argument("--duration", default="60", help="length of the run in s (default: 60)")
    parser.add_argument("--plant", default=None,
                        help="linear or nonlinear (default: nonlinear if the spec has that model)")
    parser.add_argument("--period", default=None,
                        help="constant: the period in s (default h_min); jitter: the nominal period "
                             "(default mid-range)")
    parser.add_argument("--amplitude", default="0.05",
                        help="level of the square reference in rad (default: 0.05)")
    parser.add_argument("--reference-period", default="20",
                        help="period of the square reference in s (default: 20)")
    parser.add_argument("--seed", default=None, help="seed of the random and jitter profiles (default: 0)")
    parser.add_argument("-o", "--output", help="CSV file of the run (one row per sample)")
    parser.add_argument("--plot", help="PNG of the run (reference and outputs, u, h against time)")


@command("simulate", "simulate one closed loop of a design under a sampling-period profile", _simulate_args)
def run_simulate(args: argparse.Namespace) -> int:
    """``lpvgen simulate DESIGN [--profile P] [--duration S] [--plant K] [-o run.csv] [--plot run.png]``."""
    import numpy as np

    from . import report
    from .design import Design

    csv_path = _output_path(args.output, "-o", ".csv")
    png_path = _output_path(args.plot, "--plot", ".png")
    if csv_path is None and png_path is None:
        raise SpecError("nothing to write; give -o run.csv and/or --plot run.png")
    duration = _number(args.duration, "--duration", "s")
    amplitude = _number(args.amplitude, "--amplitude", "rad")
    reference_period = _number(args.reference_period, "--reference-period", "s")
    period = _number(args.period, "--period", "s")
    seed = _integer(args.seed, "--seed")
    loaded = Design.load(args.design)
    plant_kind = args.plant or report.default_plant_kind(loaded)
    if period is not None and args.profile not in ("constant", "jitter"):
        raise SpecError(f"--period: only used with --profile constant or jitter, not {args.profile!r}")
    profile = report.period_profile(args.profile, loaded, period=period, seed=seed)
    report.simulation_plant(loaded, plant_kind)  # reject a bad --plant before the run
    result = report.run_closed_loop(loaded, profile, duration, plant_kind, amplitude, reference_period)
    written = []
    if csv_path is not None:
        result.to_csv(csv_path)
        written.append(str(csv_path))
    if png_path is not None:
        title = (f"{loaded.name}: {plant_kind} plant, {args.profile} period, ±{amplitude:g} rad "
                 "square reference")
        report.write_png(report.response_figure(result, title), png_path)
        written.append(str(png_path))
    tracked = result.x @ loaded.spec.problem.tracked.T
    state = "DIVERGED (stopped early)" if result.diverged else "bounded"
    print(f"{loaded.name}: {args.profile} profile, {plant_kind} plant, {result.t.size} samples over "
          f"{result.t[-1] + result.h[-1]:.4g} s, h in [{1e3 * result.h.min():.4g}, "
          f"{1e3 * result.h.max():.4g}] ms; "
          f"max|tracked| = {np.max(np.abs(tracked)):.4g}, max|u| = {np.max(np.abs(result.u)):.4g}; {state}; "
          f"wrote {', '.join(written)}")
    return 0


def _report_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("design", help="design.json to report on")
    parser.add_argument("-o", "--output", default="report",
                        help="report folder, written atomically (default: report)")
    parser.add_argument("--workers", default=None,
                        help="processes for the closed-loop runs (default: one per CPU)")
    parser.add_argument("--dpi", default="100", help="resolution of the PNG figures (default: 100)")


@command("report", "write the paper's figures (Figs. 5-8), the measured claims and summary.md", _report_args)
def run_report(args: argparse.Namespace) -> int:
    """``lpvgen report DESIGN -o DIR``: figures, ``summary.md`` and ``claims.json``."""
    from . import report
    from .design import Design

    workers = _integer(args.workers, "--workers")
    if workers is not None and workers < 1:
        raise SpecError(f"--workers {workers}: must be >= 1")
    dpi = _integer(args.dpi, "--dpi")
    if dpi is None or not 20 <= dpi <= 600:
        raise SpecError(f"--dpi {args.dpi}: must be an integer in [20, 600]")
    loaded = Design.load(args.design)
    report.require_tracking(loaded, "the report")
    report.check_output_folder(Path(args.output))
    claims = report.write_report(loaded, args.output, dpi=dpi, workers=workers)
    verdict = report.claims_hold(claims)
    st, bw, sw = claims["settling"], claims["bandwidth"], claims["switching"]
    print(f"{loaded.name}: wrote {args.output} (γ_certified = {loaded.gamma['certified']:.6g})")
    print(f"  settling {st['at_h_min_s']:.4g} s at h_min, {st['at_h_max_s']:.4g} s at h_max "
          f"(ratio {st['ratio']:.3g}); S_e bandwidth ratio {bw['ratio']:.3g}; "
          f"|Δu| at switch {sw['max_du_at_switch_N']:.3g} vs {sw['max_du_elsewhere_N']:.3g} elsewhere")
    print("  claims: " + ", ".join(f"{name} {'holds' if ok else 'FAILS'}" for name, ok in verdict.items()))
    return 0
