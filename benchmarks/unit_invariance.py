"""γ_certified of the magnetic-levitation plant with its states in other units (docs/synthesis.md).

    PYTHONPATH=. python benchmarks/unit_invariance.py

Only the state coordinates change (x' = diag(units) x; y, u, w, z and the weights are the same), so the
problem and its optimum are the same: every row should print the same γ.
"""

import sys
import time
from pathlib import Path

sys.path[:0] = [str(Path(__file__).resolve().parents[1] / "tests" / folder) for folder in ("", "synthesis")]

from item_progress import item  # noqa: E402
from test_exact_balancing import UNITS, maglev  # noqa: E402

import lpvgen  # noqa: E402


def main() -> None:
    print("| state units (x' = diag(·) x) | γ_opt | γ_certified | solver | design (s) |")
    print("|---|---|---|---|---|")
    for units in UNITS:
        start = time.perf_counter()
        with item(f"units {', '.join(f'{u:g}' for u in units)}"):
            result = lpvgen.design(maglev(units))
        print(f"| {', '.join(f'{u:g}' for u in units)} | {result.gamma.optimal:.5g} | "
              f"{result.gamma.certified:.5g} | {result.solver.name} | {time.perf_counter() - start:.1f} |",
              flush=True)


if __name__ == "__main__":
    main()
