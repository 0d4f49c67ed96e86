"""CLI subcommands for analysis: ``lpvgen simulate`` and ``lpvgen report``."""

import argparse
import math
from pathlib import Path

from lpvgen.cli.registry import command
from lpvgen.runtime.errors import SpecError
from lpvgen.runtime.outputs import require_output_folder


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
    path = require_output_folder(value, option)
    if path.is_dir():
        raise SpecError(f"{option} {value}: is a folder; give a file name such as run{suffix}")
    return path


def _positive(value: str | None, option: str, unit: str) -> float | None:
    """A finite float > 0 from an option's text (None stays None)."""
    number = _number(value, option, unit)
    if number is not None and not number > 0.0:
        raise SpecError(f"{option} {value}: must be > 0 ({unit})")
    return number


#: Most samples one ``lpvgen simulate`` run may take (duration / h_min): about 80 µs each on the
#: example design's nonlinear plant (60 s at h_min = 1 ms: 31 000 samples in 2.5 s), so about 80 s.
MAX_SIMULATE_SAMPLES = 1_000_000


def _simulate_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("design", help="design.json to simulate")
    parser.add_argument("--profile", default="sine",
                        help="sampling-period profile: constant, sine (Fig. 7), square (Fig. 8), random or "
                             "jitter (default: sine)")
    parser.add_argument("--duration", default="60", help="length of the run in s (default: 60)")
    parser.add_argument("--plant", default=None,
                        help="linear or nonlinear (default: nonlinear if the spec's model has that form)")
    parser.add_argument("--period", default=None,
                        help="constant: the period in s (default h_min); jitter: the nominal period "
                             "(default mid-range)")
    parser.add_argument("--square-period", default=None,
                        help="square: the period of the switching h_min -> h_max -> h_min, in s "
                             "(default: the report's, 24)")
    parser.add_argument("--amplitude", default=None,
                        help="level of the square reference, in the tracked signal's unit (default: the "
                             "report's, 1 unless the spec's model gives its own)")
    parser.add_argument("--reference-period", default="20",
                        help="period of the square reference in s (default: 20)")
    parser.add_argument("--seed", default=None, help="seed of the random and jitter profiles (default: 0)")
    parser.add_argument("-o", "--output", help="CSV file of the run (one row per sample; default: none, "
                                               "give -o and/or --plot)")
    parser.add_argument("--plot", help="PNG of the run (reference and outputs, u, h against time)")


@command("simulate", "simulate one closed loop of a design under a sampling-period profile", _simulate_args)
def run_simulate(args: argparse.Namespace) -> int:
    """``lpvgen simulate DESIGN [--profile P] [--duration S] [--plant K] [-o run.csv] [--plot run.png]``."""
    import numpy as np

    from lpvgen.analysis import closed_loop, plants, settings
    from lpvgen.analysis.profiles import PROFILES
    from lpvgen.artifact.design_record import Design

    if args.profile not in PROFILES:  # before "nothing to write": the misspelled profile is the news
        raise SpecError(f"--profile {args.profile!r}: use one of {', '.join(PROFILES)}")
    csv_path = _output_path(args.output, "-o", ".csv")
    png_path = _output_path(args.plot, "--plot", ".png")
    if csv_path is None and png_path is None:
        raise SpecError("nothing to write; give -o run.csv and/or --plot run.png")
    duration = _positive(args.duration, "--duration", "s")
    amplitude = _positive(args.amplitude, "--amplitude", "the tracked signal's unit")
    reference_period = _positive(args.reference_period, "--reference-period", "s")
    period = _number(args.period, "--period", "s")
    seed = _integer(args.seed, "--seed")
    if period is not None and args.profile not in ("constant", "jitter"):
        raise SpecError(f"--period: only used with --profile constant or jitter, not {args.profile!r}")
    square_period = _positive(args.square_period, "--square-period", "s")
    if square_period is not None and args.profile != "square":
        raise SpecError(f"--square-period: only used with --profile square, not {args.profile!r}")
    loaded = Design.load(args.design)
    closed_loop.require_tracking(loaded, "lpvgen simulate")
    samples = duration / loaded.polytope.h_min  # every profile keeps h >= h_min
    if samples > MAX_SIMULATE_SAMPLES:
        raise SpecError(f"--duration {args.duration}: {samples:.3g} samples at h_min = "
                        f"{loaded.polytope.h_min:g} s, at most {MAX_SIMULATE_SAMPLES:.0e} (about 80 s); "
                        "shorten the run")
    plant = plants.plant_for(loaded, args.plant)  # rejects a bad --plant before the run
    plant_kind = args.plant or plants.default_plant_kind(loaded)
    amplitude = settings.ScenarioSettings.for_design(loaded).amplitude if amplitude is None else amplitude
    profile = args.profile
    if square_period is not None:
        from lpvgen.analysis.profiles import square_period as square

        profile = square(loaded.polytope.h_min, loaded.polytope.h_max, square_period)
    result = closed_loop.simulate(loaded, profile, duration, plant, amplitude=amplitude,
                                  reference_period_s=reference_period, period=period, seed=seed)
    written = []
    if csv_path is not None:
        result.to_csv(csv_path)
        written.append(str(csv_path))
    if png_path is not None:
        from lpvgen.analysis import figures  # lazy: its frequency module imports scipy.optimize (~0.14 s)

        title = (f"{loaded.name}: {plant_kind} plant, {args.profile} period, "
                 f"{figures.reference_text(loaded, amplitude)}")
        figures.write_png(figures.response_figure(result, title, closed_loop.untracked_outputs(loaded)),
                          png_path)
        written.append(str(png_path))
    state = "DIVERGED (stopped early)" if result.diverged else "bounded"
    peaks = ", ".join(f"max|{name}| = {np.max(np.abs(values)):.4g}{unit}" for name, unit, values in (
        *((s.name, f" {s.unit}" if s.unit else "", result.tracked[:, j])
          for j, s in enumerate(loaded.spec.signals.tracked)),
        *((s.name, f" {s.unit}" if s.unit else "", result.u[:, i])
          for i, s in enumerate(loaded.spec.signals.inputs))))
    print(f"{loaded.name}: {args.profile} profile, {plant_kind} plant, {result.t.size} samples over "
          f"{result.end_time:.4g} s, h in [{1e3 * result.h.min():.4g}, {1e3 * result.h.max():.4g}] ms; "
          f"{peaks}; {state}; wrote {', '.join(written)}")
    return 0


def _report_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("design", help="design.json to report on")
    parser.add_argument("-o", "--output", default="report",
                        help="report folder, written atomically (default: report/ in the current folder)")
    parser.add_argument("--workers", default=None,
                        help="processes for the closed-loop runs (default: one per CPU)")
    parser.add_argument("--dpi", default="100", help="resolution of the PNG figures (default: 100)")
    parser.add_argument("--check", action="store_true",
                        help="exit 3 when a measured claim fails (the report is written all the same)")
    parser.add_argument("--force", action="store_true",
                        help="write into a folder that holds other files and no lpvgen-manifest.json "
                             "(they are left alone; lpvgen never replaces a file it did not write)")


@command("report", "write the paper's figures (Figs. 5-8), the measured claims and summary.md", _report_args)
def run_report(args: argparse.Namespace) -> int:
    """``lpvgen report DESIGN -o DIR [--check]``: figures, ``summary.md`` and ``claims.json``.

    Each failing claim is one line on stderr; with ``--check`` any failure makes the exit code 3.
    """
    import sys

    from lpvgen.analysis import claims as claim_checks
    from lpvgen.analysis import closed_loop, report
    from lpvgen.artifact.design_record import Design

    workers = _integer(args.workers, "--workers")
    if workers is not None and workers < 1:
        raise SpecError(f"--workers {workers}: must be >= 1")
    dpi = _integer(args.dpi, "--dpi")
    if dpi is None or not 20 <= dpi <= 600:
        raise SpecError(f"--dpi {args.dpi}: must be an integer in [20, 600]")
    loaded = Design.load(args.design)
    closed_loop.require_tracking(loaded, "the report")
    report.check_output_folder(args.output, args.force)
    claims = report.write_report(loaded, args.output, dpi=dpi, workers=workers, force=args.force)
    verdict = claim_checks.claims_hold(claims)
    st, bw, sw = claims["settling"], claims["bandwidth"], claims["switching"]
    u_unit = f" {claims['units']['input']}" if claims["units"]["input"] else ""
    print(f"{loaded.name}: wrote {args.output} (γ_certified = {loaded.gamma.certified:.6g})")
    print(f"  settling {st['at_h_min_s']:.4g} s at h_min, {st['at_h_max_s']:.4g} s at h_max "
          f"(ratio {st['ratio']:.3g}); S_e bandwidth ratio {bw['ratio']:.3g}; "
          f"|Δu| at switch {sw['max_du_at_switch']:.3g}{u_unit} vs {sw['max_du_elsewhere']:.3g}{u_unit} "
          "elsewhere")
    print("  claims: " + ", ".join(f"{name} {'holds' if ok else 'FAILS'}" for name, ok in verdict.items()))
    failures = claim_checks.failed_claims(claims)
    for line in failures:
        print(f"lpvgen report: claim fails: {line}", file=sys.stderr)
    return 3 if failures and args.check else 0
