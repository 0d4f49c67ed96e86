"""The library table of docs/exact_plant.md: the reduced simplex, the grid and the default against an
independent exact-grid γ.

    PYTHONPATH=. python benchmarks/grid_library.py [PLANT ...] [--json FILE]   # default: every plant

For each plant of benchmarks/plants/library.py (the library's sampling rule: h_max = 2·h_min, N = 2) it
designs the spec with ``polytope = "auto"`` (which designs both the reduced simplex and the grid and keeps
the lower certified γ: ``gamma.certified_reduced``, ``gamma.certified_grid``, their times in
``timings.design_reduced``/``design_grid``), and computes the common-Lyapunov γ on the exact ZOH plant at
9 periods with the benchmark's own LMIs (:mod:`exact_grid_reference`, not lpvgen's synthesis code). One
row per plant: the three certified γ, the independent γ, the ratios the done-when of the exact-plant
synthesis asks for (default / independent <= 1.25, default / reduced <= 1.25) and the design times.
"""

import argparse
import json
import sys
import time
from pathlib import Path

from exact_grid_cost import library_plants
from exact_grid_reference import independent_exact_grid_gamma
from item_progress import item


def _auto(text: str) -> str:
    return text.replace('polytope = "reduced"', 'polytope = "auto"')


def run_plant(name: str, text: str) -> dict:
    """Design one plant with polytope = "auto" and compute its independent exact-grid γ."""
    from lpvgen.pipeline.design import design
    from lpvgen.runtime.errors import InfeasibleError, NotCertifiedError
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant

    spec = parse_spec(_auto(text))
    record = {"plant": name}
    start = time.perf_counter()
    try:
        result = design(spec)
    except (InfeasibleError, NotCertifiedError) as error:
        record.update(failed=str(error)[:200], seconds=time.perf_counter() - start)
    else:
        g, t = result.gamma, result.timings
        record.update(default=g.certified, kind=result.polytope.kind, reduced=g.certified_reduced,
                      grid=g.certified_grid, seconds=time.perf_counter() - start,
                      reduced_seconds=t.get("design_reduced"), grid_seconds=t.get("design_grid"),
                      periods=result.polytope.num_vertices if result.polytope.kind == "grid" else None,
                      lti_optimum=g.lti_optimum)
    reduced_spec = parse_spec(text)
    start = time.perf_counter()
    record["independent"] = independent_exact_grid_gamma(build_augmented_plant(reduced_spec))
    record["independent_seconds"] = time.perf_counter() - start
    return record


def _number(value) -> str:
    return "–" if value is None else f"{value:.4g}"


def _ratio(top, bottom) -> str:
    return "–" if top is None or bottom is None else f"{top / bottom:.3g}"


def row(record: dict) -> str:
    """One markdown row."""
    if "failed" in record:
        return (f"| {record['plant']} | not certified | – | – | {_number(record['independent'])} | – | – | "
                f"{record['seconds']:.0f} | – | – |")
    periods = f" ({record['periods']})" if record.get("periods") else ""
    grid = _number(record["grid"]) + (periods if record["kind"] == "grid" else "")
    return (f"| {record['plant']} | {_number(record['default'])} | {_number(record['reduced'])} | {grid} | "
            f"{_number(record['independent'])} | {_ratio(record['default'], record['independent'])} | "
            f"{_ratio(record['default'], record['reduced'])} | {record['seconds']:.0f} | "
            f"{_number(record['reduced_seconds'])} | {_number(record['grid_seconds'])} |")


HEADER = ("| plant | γ default (auto) | γ reduced | γ grid (periods) | independent exact grid | default / "
          "independent | default / reduced | design (s) | reduced (s) | grid (s) |\n"
          "|---|---|---|---|---|---|---|---|---|---|")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plants", nargs="*")
    parser.add_argument("--json", type=Path, help="append one JSON line per plant to this file")
    args = parser.parse_args(argv)
    specs = library_plants()
    print(HEADER, flush=True)
    for name in args.plants or list(specs):
        with item(name):
            record = run_plant(name, specs[name])
        print(row(record), flush=True)
        if args.json:
            with args.json.open("a") as out:
                out.write(json.dumps(record) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
