"""The library table of docs/exact_plant.md: the reduced simplex, the grid and the default against an
independent exact-grid γ.

    PYTHONPATH=. python benchmarks/grid_library.py [PLANT ...] [--json FILE]   # default: every plant

For each plant of benchmarks/plants/library.py (the library's sampling rule: h_max = 2·h_min, N = 2) it
designs the spec with ``polytope = "auto"`` (which designs both the reduced simplex and the grid and keeps
the lower certified γ: ``gamma.certified_reduced``, ``gamma.certified_grid``, their times in
``timings.design_reduced``/``design_grid``; the grid's is the default's, ``polytope = "grid"``), and
computes the common-Lyapunov γ on the exact ZOH plant at
9 periods with the benchmark's own LMIs (:mod:`exact_grid_reference`, not lpvgen's synthesis code). One
row per plant: the default's (the grid's) and the reduced simplex's certified γ, the independent γ, the
ratios the done-when of the exact-plant synthesis asks for (default / independent <= 1.25, default /
reduced <= 1.25), against γ*_LTI, and the two design times. ``--table FILE`` prints the table of a
``--json`` file (``--merge`` adds ``--independent`` runs: the independent γ alone, no design).
"""

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np
from common import append_json_line
from exact_grid_cost import library_plants
from exact_grid_reference import independent_exact_grid_gamma
from item_progress import item


def _auto(text: str) -> str:
    return text.replace('polytope = "reduced"', 'polytope = "auto"')


def run_plant(name: str, text: str, kind: str = "auto", independent: bool = True) -> dict:
    """Design one plant with polytope = ``kind`` ("auto" or "grid"), and with ``independent`` its
    independent γ."""
    from lpvgen.pipeline.design import design
    from lpvgen.runtime.errors import InfeasibleError, NotCertifiedError
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant

    grid_text = text.replace('polytope = "reduced"', 'polytope = "grid"')
    spec = parse_spec(_auto(text) if kind == "auto" else grid_text)
    record = {"plant": name}
    start = time.perf_counter()
    try:
        result = design(spec)
    except (InfeasibleError, NotCertifiedError) as error:
        record.update(failed=str(error)[:200], seconds=time.perf_counter() - start)
    else:
        g, t = result.gamma, result.timings
        seconds = time.perf_counter() - start
        grid = g.certified_grid if kind == "auto" else g.certified
        record.update(default=g.certified, kind=result.polytope.kind, reduced=g.certified_reduced,
                      grid=grid, seconds=seconds, reduced_seconds=t.get("design_reduced"),
                      grid_seconds=t.get("design_grid", seconds if kind == "grid" else None),
                      periods=result.polytope.num_vertices if result.polytope.kind == "grid" else None,
                      lti_optimum=g.lti_optimum, exact_grid=g.exact_grid)
    if not independent:
        return record
    reduced_spec = parse_spec(text)
    start = time.perf_counter()
    record["independent"] = independent_exact_grid_gamma(build_augmented_plant(reduced_spec))
    record["independent_seconds"] = time.perf_counter() - start
    return record


def documented_reduced() -> dict[str, float]:
    """γ_certified of the reduced simplex per plant from the library table of docs/synthesis.md."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "synthesis.md").read_text()
    found = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 11 and cells[1] and cells[0] not in ("plant", "---"):
            value = cells[7].replace("†", "").replace("≈", "").strip()
            try:
                found[cells[0]] = float(value)
            except ValueError:
                continue
    return found


def _number(value) -> str:
    return "–" if value is None else f"{value:.4g}"


def _ratio(top, bottom) -> str:
    return "–" if top is None or bottom is None else f"{top / bottom:.3g}"


def row(record: dict) -> str:
    """One markdown row: the default (the grid) against the independent γ and the reduced simplex."""
    if "failed" in record:
        independent = _number(record.get("independent"))
        return (f"| {record['plant']} | not certified | – | {independent} | – | – | – | – | "
                f"{record['seconds']:.0f} |")
    periods = record["periods"] if record["kind"] == "grid" and record["periods"] else "–"
    grid = record["grid"]
    mark = " ‡" if record.get("reduced_documented") else ""
    before = " §" if record.get("previous") else ""
    reduced = _number(record.get("reduced"))
    return (f"| {record['plant']} | {_number(grid)} ({periods}){before} | {reduced}{mark} | "
            f"{_number(record.get('independent'))} | {_ratio(grid, record.get('independent'))} | "
            f"{_ratio(grid, record.get('reduced'))} | {_ratio(grid, record.get('lti_optimum'))} | "
            f"{_number(record['grid_seconds'])} | {_number(record.get('reduced_seconds'))} |")


HEADER = ("| plant | γ default = grid (periods) | γ reduced | independent exact grid | default / "
          "independent | default / reduced | default / γ*_LTI | grid (s) | reduced (s) |\n"
          "|---|---|---|---|---|---|---|---|---|")


#: The done-when of the exact-plant synthesis: the default within this factor of both references.
DONE_WHEN_RATIO = 1.25


def summary(records: list[dict]) -> str:
    """The done-when numbers over the records: certified count and the largest ratios."""
    done = [r for r in records if "failed" not in r and r.get("grid") is not None]
    nan = float("nan")
    independent = [r["grid"] / r["independent"] for r in done if r.get("independent")]
    reduced = [r["grid"] / r["reduced"] for r in done if r.get("reduced")]
    lti = [r["grid"] / r["lti_optimum"] for r in done if r.get("lti_optimum")]
    times = [r["grid_seconds"] / r["reduced_seconds"] for r in done if r.get("reduced_seconds")]
    above = [f"{r['plant']} ({r['grid'] / r[key]:.3g}× {key})" for r in done
             for key in ("independent", "reduced") if r.get(key) and r["grid"] > DONE_WHEN_RATIO * r[key]]
    return (f"{len(done)}/{len(records)} certified by the default; default / independent exact grid: largest "
            f"{max(independent, default=nan):.3g}, smallest {min(independent, default=nan):.3g}, over the "
            f"{len(independent)} plants with an independent γ; "
            f"default / reduced: largest {max(reduced, default=nan):.3g}; default / γ*_LTI: median "
            f"{np.median(lti) if lti else nan:.3g}, largest {max(lti, default=nan):.3g}; design time "
            f"grid / reduced: median {np.median(times) if times else nan:.2g}; above {DONE_WHEN_RATIO}×: "
            f"{', '.join(above) or 'none'}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plants", nargs="*")
    parser.add_argument("--json", type=Path, help="append one JSON line per plant to this file")
    parser.add_argument("--table", type=Path, help="print the table of a --json file and stop")
    parser.add_argument("--independent", action="store_true",
                        help="only the independent exact-grid γ (JSON lines merged into --table's by plant)")
    parser.add_argument("--merge", type=Path, action="append", default=[],
                        help="with --table: JSON lines whose keys replace the records' (--independent's)")
    parser.add_argument("--previous", type=Path,
                        help="with --table: records for the plants the --table file lacks (marked §)")
    parser.add_argument("--kind", choices=("auto", "grid"), default="auto",
                        help="grid: the grid design only (the reduced γ from docs/synthesis.md's table)")
    parser.add_argument("--no-independent", action="store_true",
                        help="the designs only (the independent γ by a separate --independent run)")
    parser.add_argument("--stages", action="store_true",
                        help="log lpvgen's stages and their seconds on stderr")
    args = parser.parse_args(argv)
    if args.stages:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s", stream=sys.stderr)
    specs = library_plants()
    if args.table:
        records = {r["plant"]: r for r in map(json.loads, args.table.read_text().splitlines())}
        if args.previous:
            for earlier in map(json.loads, args.previous.read_text().splitlines()):
                records.setdefault(earlier["plant"], earlier)
        for extra in args.merge:
            for update in map(json.loads, extra.read_text().splitlines()):
                if update["plant"] in records:
                    records[update["plant"]].update(update)
        documented = documented_reduced()
        for record in records.values():
            if record.get("reduced") is None and record["plant"] in documented and "failed" not in record:
                record["reduced"], record["reduced_documented"] = documented[record["plant"]], True
        ordered = [records[name] for name in specs if name in records]
        print(HEADER)
        for record in ordered:
            print(row(record))
        print("\n" + summary(ordered))
        return 0
    if args.independent:
        from lpvgen.spec.document import parse_spec
        from lpvgen.synthesis.augment import build_augmented_plant

        for name in args.plants or list(specs):
            with item(name):
                start = time.perf_counter()
                gamma = independent_exact_grid_gamma(build_augmented_plant(parse_spec(specs[name])))
                seconds = time.perf_counter() - start
                record = {"plant": name, "independent": gamma, "independent_seconds": seconds}
            print(json.dumps(record), flush=True)
            append_json_line(args.json, record)
        return 0
    print(HEADER, flush=True)
    for name in args.plants or list(specs):
        with item(name):
            record = run_plant(name, specs[name], args.kind, not args.no_independent)
        print(row(record), flush=True)
        append_json_line(args.json, record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
