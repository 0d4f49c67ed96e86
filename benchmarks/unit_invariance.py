"""γ_certified with the states in other units, and against each configured solver alone (docs/synthesis.md).

    PYTHONPATH=. python benchmarks/unit_invariance.py [PLANT ...] [--scalings 5] [--seed 26] [--grid] \
        [--json F]
    PYTHONPATH=. python benchmarks/unit_invariance.py --table F     # the table of the recorded rows

PLANT is ``maglev`` (the magnetic-levitation plant of tests/unit_scaling.py) or a
plant of benchmarks/plants/library.py; ``all`` is maglev and the whole library; default: maglev.
Only the state coordinates change (x' = diag(10^k) x, k uniform in [-6, 6], seeded; y, u, w, z and
the weights are the same), so the problem and its optimum are the same and every γ_certified should be
the same. Each plant is also designed with each interior-point solver of the default chain alone
(``synthesis.solver = X``, no fallbacks). One row per plant: γ_certified in its own units, the spread
of the scaled designs (max |γ/γ_own − 1|), each solver alone, and the default's excess over the best
of them. The library's specs name ``polytope = "reduced"`` (the paper's simplex); ``--grid`` designs
them with ``polytope = "grid"``, the default of a spec that names none (as the maglev spec). ``--json
F`` appends each plant's record (every γ, the exponents, the seconds) to F as one JSON line; ``--table
F`` prints the table of docs/synthesis.md from such a file without designing anything
(tests/test_doc_tables.py checks the docs' tables against benchmarks/records/unit_invariance*.jsonl).
"""

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "benchmarks")]

from common import append_json_line  # noqa: E402
from item_progress import item  # noqa: E402
from plants.library import library  # noqa: E402
from unit_scaling import in_units, maglev_text, with_solver  # noqa: E402

#: The interior-point solvers of the default chain, each run alone.
SOLVERS = ("CLARABEL", "CVXOPT")


def plant_texts(names: list[str], grid: bool = False) -> dict[str, str]:
    """Spec text by plant name (with ``grid``, the library's on the exact-plant grid)."""
    plants = {p.name: p.spec.replace('polytope = "reduced"', 'polytope = "grid"') if grid else p.spec
              for p in library()}
    if names == ["all"]:
        names = ["maglev", *plants]
    texts = {}
    for name in names:
        texts[name] = maglev_text() if name == "maglev" else plants[name]
    return texts


def certified(text: str) -> float | None:
    """γ_certified of the design of ``text``, or None if it is not certified."""
    import lpvgen
    from lpvgen.runtime.errors import InfeasibleError, NotCertifiedError, SpecError

    try:
        return float(lpvgen.design(lpvgen.parse_spec(text)).gamma.certified)
    except (InfeasibleError, NotCertifiedError, SpecError) as error:
        print(f"  ({type(error).__name__}: {str(error)[:120]})", file=sys.stderr)
        return None


def record(name: str, text: str, scalings: int, rng: np.random.Generator) -> dict:
    """One plant's record: γ_certified in its own units, in ``scalings`` random ones, each solver alone."""
    start = time.perf_counter()
    n = len(tomllib.loads(text)["plant"]["A"])
    own = certified(text)
    exponents = [rng.uniform(-6.0, 6.0, n) for _ in range(scalings)]
    scaled = [certified(in_units(text, k)) for k in exponents]
    alone = {solver: certified(with_solver(text, solver)) for solver in SOLVERS}
    return {"plant": name, "own": own, "scaled": scaled,
            "exponents": [list(map(float, k)) for k in exponents], "alone": alone,
            "seconds": round(time.perf_counter() - start, 1)}


def row(entry: dict) -> str:
    """One table row of a plant's record."""
    own, scaled, alone = entry["own"], entry["scaled"], [entry["alone"][s] for s in SOLVERS]
    if own is None:
        return f"| {entry['plant']} | not certified | - | - | - | {entry['seconds']:.0f} |"
    spread = max((abs(g / own - 1.0) if g is not None else float("inf")) for g in scaled)
    best = min([g for g in alone if g is not None] + [own])
    alone_text = " / ".join("-" if g is None else f"{g:.5g}" for g in alone)
    return (f"| {entry['plant']} | {own:.5g} | {100 * spread:.2f} % | {alone_text} | "
            f"{100 * (own / best - 1):.2f} % | {entry['seconds']:.0f} |")


def header(scalings: int) -> str:
    """The table's two header lines."""
    return (f"| plant | γ_certified | spread over {scalings} unit sets | {' / '.join(SOLVERS)} alone | "
            "above the best | time (s) |\n|---|---|---|---|---|---|")


def table(path: Path) -> str:
    """The markdown table of the records in ``path`` (the last record of a plant wins), and its summary."""
    entries = {}
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        entry = json.loads(line)
        entries[entry["plant"]] = entry
    scalings = max(len(e["scaled"]) for e in entries.values())
    lines = [header(scalings), *(row(e) for e in entries.values())]
    certified_entries = [e for e in entries.values() if e["own"] is not None]
    spreads = [max(abs(g / e["own"] - 1.0) if g is not None else float("inf") for g in e["scaled"])
               for e in certified_entries]
    above = [e["own"] / min([g for g in e["alone"].values() if g is not None] + [e["own"]]) - 1.0
             for e in certified_entries]
    lines += ["", f"{len(entries)} plants, {len(certified_entries)} certified; spread within 1 %: "
              f"{sum(s <= 0.01 for s in spreads)}, largest {100 * max(spreads):.2f} %; within 2 % of the "
              f"best solver alone: {sum(a <= 0.02 for a in above)}, largest {100 * max(above):.2f} %."]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plants", nargs="*", default=["maglev"])
    parser.add_argument("--scalings", type=int, default=5)
    parser.add_argument("--seed", type=int, default=26)
    parser.add_argument("--json", type=Path, default=None, help="append each plant's record to this file")
    parser.add_argument("--grid", action="store_true", help='the library\'s specs with polytope = "grid"')
    parser.add_argument("--table", type=Path, default=None, help="print the table of these records and stop")
    args = parser.parse_args()
    if args.table is not None:
        print(table(args.table))
        return
    rng = np.random.default_rng(args.seed)
    print(header(args.scalings))
    for name, text in plant_texts(args.plants, args.grid).items():
        with item(name):
            entry = record(name, text, args.scalings, rng)
        append_json_line(args.json, entry)
        print(row(entry), flush=True)


if __name__ == "__main__":
    main()
