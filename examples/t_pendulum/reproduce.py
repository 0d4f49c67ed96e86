"""Reproduce the T-pendulum results of the paper's Section V: the γ table (§V.D) and Figs. 5-8.

Run from the repository root after ``pip install .``::

    python examples/t_pendulum/reproduce.py

It writes four spec variants of ``design.toml`` (Taylor order N = 2, 4 × full, reduced polytope)
and their designs into ``examples/t_pendulum/build/`` (git-ignored), prints the γ table, writes the
report of the chosen design (the one ``design.toml`` describes: N = 2, reduced, as in the paper)
into ``examples/t_pendulum/figures/`` and prints the measured claims. A few minutes at most.

The plant parameters are the representative set of docs/numerics.md §1, not the paper's (unpublished)
ones, so the γ level differs; the pattern (reduced <= full, N = 2 ≈ N = 4) is what is compared.
"""

import argparse
import logging
import math
import re
import sys
import time
from pathlib import Path

from lpvgen import analysis
from lpvgen.analysis.report import check_output_folder as check_report_folder
from lpvgen.pipeline.design import design
from lpvgen.runtime.errors import LpvgenError
from lpvgen.runtime.outputs import check_output_folder, write_folder
from lpvgen.spec.document import load_spec, parse_spec

HERE = Path(__file__).resolve().parent
BASE_SPEC = HERE / "design.toml"
BUILD = HERE / "build"
FIGURES = HERE / "figures"

#: (Taylor order, polytope) of each row, and the paper's γ_opt for it (§V.D table).
VARIANTS = ((2, "full", 1.1304), (2, "reduced", 1.1299), (4, "full", 1.1313), (4, "reduced", 1.1303))


def variant_text(base: str, order: int, kind: str) -> str:
    """``design.toml`` with ``taylor_order`` and ``polytope`` of ``[sampling]`` replaced."""
    text, n_order = re.subn(r"(?m)^(\s*taylor_order\s*=\s*)\d+", rf"\g<1>{order}", base)
    text, n_kind = re.subn(r'(?m)^(\s*polytope\s*=\s*)"\w+"', rf'\g<1>"{kind}"', text)
    if n_order != 1 or n_kind != 1:
        raise SystemExit(f"{BASE_SPEC}: expected one taylor_order and one polytope line in [sampling]")
    return text


def variant_designs() -> tuple[list[dict], dict]:
    """Design every variant, writing nothing: the table rows and ``{file name: bytes}`` to write."""
    base = BASE_SPEC.read_text(encoding="utf-8")
    rows, files = [], {}
    for order, kind, paper in VARIANTS:
        path = BUILD / f"design_N{order}_{kind}.toml"
        text = variant_text(base, order, kind)
        spec = parse_spec(text, str(path))
        start = time.perf_counter()
        result = design(spec)
        elapsed = time.perf_counter() - start
        print(f"reproduce: {kind} N = {order} designed in {elapsed:.1f} s", file=sys.stderr)
        files[path.name] = text.encode("utf-8")
        files[path.with_suffix(".json").name] = result.dumps().encode("utf-8")
        rows.append({"polytope": kind, "N": order, "vertices": result.polytope.num_vertices,
                     "gamma_opt": result.gamma.optimal, "gamma_taylor": result.gamma.taylor_vertices,
                     "gamma_certified": result.gamma.certified, "paper": paper, "time_s": elapsed,
                     "design": result})
    return rows, files


def design_variants() -> tuple[list[dict], object]:
    """Design every variant; return the table rows and the design that matches design.toml.

    The variant specs and their designs are written together into ``build/`` under lpvgen's
    output-folder rule (:func:`lpvgen.runtime.outputs.write_folder`: only files it wrote are replaced).
    """
    base_spec = load_spec(BASE_SPEC)
    rows, files = variant_designs()
    wanted = (base_spec.sampling.taylor_order, base_spec.sampling.polytope)
    chosen = next((r["design"] for r in rows if (r["N"], r["polytope"]) == wanted), None)
    if chosen is None:
        raise SystemExit(f"{BASE_SPEC}: its (taylor_order, polytope) is not one of the table's rows")
    write_folder(files, BUILD)
    return rows, chosen


def markdown_table(rows: list[dict]) -> str:
    """The γ table as README.md prints it (one line per row, the header first)."""
    lines = ["| polytope | N | vertices | γ_opt | Taylor vertices | γ_certified | paper γ_opt | solve (s) |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['polytope']} | {r['N']} | {r['vertices']} | {r['gamma_opt']:.5f} | "
              f"{r['gamma_taylor']:.5f} | {r['gamma_certified']:.5f} | {r['paper']:.4f} | {r['time_s']:.2f} |"
              for r in rows]
    return "\n".join(lines)


def print_table(rows: list[dict]) -> None:
    print("γ table (paper §V.D; our plant parameters differ, compare the pattern):")
    print("  (Taylor vertices: the LMI at the Taylor-model vertices; γ_certified: the exact sampled plant")
    print("  under arbitrary switching of h, the guarantee)")
    print(f"  {'polytope':<9} {'N':>2} {'vertices':>8} {'γ_opt':>9} {'Taylor vert.':>12} {'γ_certified':>12} "
          f"{'paper γ_opt':>11} {'solve (s)':>9}")
    for r in rows:
        print(f"  {r['polytope']:<9} {r['N']:>2} {r['vertices']:>8} {r['gamma_opt']:>9.5f} "
              f"{r['gamma_taylor']:>12.5f} {r['gamma_certified']:>12.5f} {r['paper']:>11.4f} "
              f"{r['time_s']:>9.2f}")
    ours = {(r["N"], r["polytope"]): r["gamma_opt"] for r in rows}
    paper = {(order, kind): gamma for order, kind, gamma in VARIANTS}
    for order in (2, 4):
        change = 100 * (ours[(order, "reduced")] / ours[(order, "full")] - 1)
        published = 100 * (paper[(order, "reduced")] / paper[(order, "full")] - 1)
        print(f"  N = {order}: γ_opt reduced/full − 1 = {change:+.3f} % (paper {published:+.3f} %)")


def _s(value: float) -> str:
    return "not settled" if math.isinf(value) else f"{value:.3f} s"


def print_claims(claims: dict) -> None:
    s, st, bw, sw = claims["settings"], claims["settling"], claims["bandwidth"], claims["switching"]
    ok = analysis.claims_hold(claims)
    print(f"Measured claims ({claims['plant']} plant, square θ reference ±{s['amplitude']:g} rad, "
          f"period {s['reference_period_s']:g} s):")
    verdict = {name: "holds" if value else "FAILS" for name, value in ok.items()}
    print(f"  settling time grows with h [{verdict['settling']}]: {_s(st['at_h_min_s'])} at "
          f"{1e3 * st['h_min_s']:g} ms, {_s(st['at_h_max_s'])} at {1e3 * st['h_max_s']:g} ms, ratio "
          f"{st['ratio']:.2f} (specified {st['specified_ratio']:g}; linear plant: ratio "
          f"{st['linear_ratio']:.2f})")
    print(f"  S_e bandwidth falls with h [{verdict['bandwidth']}]: {bw['at_h_min_rad_s']:.3f} → "
          f"{bw['at_h_max_rad_s']:.3f} rad/s, ratio {bw['ratio']:.2f} (specified {bw['specified_ratio']:g})")
    print(f"  no abrupt transient at h switches [{verdict['switching']}]: max |Δu| at a switch "
          f"{sw['max_du_at_switch']:.3g} N, elsewhere {sw['max_du_elsewhere']:.3g} N, in the second "
          f"before a switch {sw['max_du_second_before_switch']:.3g} N")
    for name, entry in claims["stability"].items():
        print(f"  stable under the {name} profile for {entry['duration_s']:.0f} s "
              f"[{'holds' if entry['holds'] else 'FAILS'}]: max|θ| {entry['max_abs_tracked']:.4f} rad, "
              f"max|u| {entry['max_abs_u']:.3f} N, worst end-of-step error "
              f"{100 * entry['worst_end_of_step_error_relative']:.2f} % of the step")
    large = claims["large_amplitude"]
    print(f"  (informational) ±{large['amplitude']:g} rad at constant {1e3 * large['h_s']:g} ms: "
          f"{'bounded' if large['bounded'] else 'NOT bounded'}, max|θ| {large['max_abs_tracked']:.3g} rad")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dpi", type=int, default=100, help="resolution of the figures (default 100)")
    parser.add_argument("--workers", type=int, default=None, help="processes for the simulations")
    parser.add_argument("-v", "--verbose", action="store_true", help="show progress")
    parser.add_argument("--table", action="store_true",
                        help="only design the variants and print README.md's γ table (nothing written)")
    parser.add_argument("--figures", type=Path, default=FIGURES,
                        help=f"report folder (default {FIGURES.relative_to(HERE.parents[1])})")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(name)s: %(message)s")
    if args.table:
        print(markdown_table(variant_designs()[0]))
        return 0
    names = [f"design_N{order}_{kind}.{ext}" for order, kind, _ in VARIANTS for ext in ("toml", "json")]
    check_output_folder(BUILD, names)  # both folders checked before minutes of work
    check_report_folder(args.figures)
    start = time.perf_counter()
    rows, chosen = design_variants()
    print_table(rows)
    print(f"Report of {chosen.polytope.kind} N = {chosen.polytope.order} "
          f"(γ_certified = {chosen.gamma.certified:.6g}) → {args.figures}")
    stage = time.perf_counter()
    scenarios = analysis.run_scenarios(chosen, workers=args.workers)
    claims = analysis.measure_claims(chosen, scenarios)
    print(f"reproduce: simulations and claims in {time.perf_counter() - stage:.1f} s", file=sys.stderr)
    stage = time.perf_counter()
    analysis.write_report(chosen, args.figures, scenarios, claims, dpi=args.dpi)
    print(f"reproduce: figures in {time.perf_counter() - stage:.1f} s", file=sys.stderr)
    print_claims(claims)
    print(f"done in {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except LpvgenError as error:  # one line, as the CLI prints it
        print(f"reproduce: error: {error}", file=sys.stderr)
        sys.exit(error.exit_code)
