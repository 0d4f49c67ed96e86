"""What the Taylor polytope costs: γ_certified against gamma.exact_grid (docs/synthesis.md).

    PYTHONPATH=. python benchmarks/exact_grid_cost.py [PLANT ...]   # default: flex02 flex00 pendulum

Designs each plant of benchmarks/plants/library.py (the library's sampling rule) or the bundled
pendulum with default settings and prints one table row per plant.
"""

import argparse
import importlib.util
import sys
import time
from pathlib import Path

from item_progress import item

ROOT = Path(__file__).resolve().parents[1]


def library_plants() -> dict:
    path = ROOT / "benchmarks" / "plant_library.py"
    spec = importlib.util.spec_from_file_location("plant_library_runner", path)
    runner = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("plant_library_runner", runner)
    spec.loader.exec_module(runner)
    return {p.name: p.spec for p in runner.load_library().library()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plants", nargs="*", default=["flex02", "flex00", "pendulum"])
    args = parser.parse_args()
    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import parse_spec

    specs = library_plants()
    specs["pendulum"] = (ROOT / "examples" / "t_pendulum" / "design.toml").read_text()
    print("| plant | γ_certified | exact grid | cost | design (s) |\n|---|---|---|---|---|")
    for name in args.plants:
        start = time.perf_counter()
        with item(name):
            result = design(parse_spec(specs[name]))
        grid = result.gamma.exact_grid
        cost = f"{result.gamma.certified / grid:.3g}×" if grid else "not verified"
        shown = "none" if grid is None else f"{grid:.5g}"
        print(f"| {name} | {result.gamma.certified:.5g} | {shown} | {cost} | "
              f"{time.perf_counter() - start:.1f} |", flush=True)


if __name__ == "__main__":
    main()
