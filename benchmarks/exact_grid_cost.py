"""What the gap is made of: γ_certified against gamma.exact_grid and gamma.lti_optimum (docs/synthesis.md).

    PYTHONPATH=. python benchmarks/exact_grid_cost.py [PLANT ...]   # default: flex02 flex00 pendulum

Designs each plant of benchmarks/plants/library.py (the library's sampling rule) or the bundled
pendulum with default settings and prints one table row per plant: the polytope's factor
(γ_certified / exact grid), the best LTI controller at the worst period γ*_LTI and its period, one
Lyapunov function's factor (exact grid / γ*_LTI) and the total (γ_certified / γ*_LTI).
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
    print("| plant | γ_certified | exact grid | polytope | γ*_LTI (h) | 1 Lyapunov | total | design (s) | "
          "γ*_LTI (s) |\n|---|---|---|---|---|---|---|---|---|")
    for name in args.plants:
        start = time.perf_counter()
        with item(name):
            result = design(parse_spec(specs[name]))
        g = result.gamma
        grid, lti = g.exact_grid, g.lti_optimum

        def ratio(top, bottom):
            return "-" if top is None or bottom is None else f"{top / bottom:.3g}×"
        grid_text = "none" if grid is None else f"{grid:.5g}"
        lti_text = "none" if lti is None else f"{lti:.5g} ({1e3 * g.lti_optimum_period:.4g} ms)"
        print(f"| {name} | {g.certified:.5g} | {grid_text} | {ratio(g.certified, grid)} | {lti_text} | "
              f"{ratio(grid, lti)} | {ratio(g.certified, lti)} | {time.perf_counter() - start:.1f} | "
              f"{result.timings.get('lti_optimum', float('nan')):.2f} |", flush=True)


if __name__ == "__main__":
    main()
