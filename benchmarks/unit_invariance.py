"""γ_certified with the states in other units, and against each configured solver alone (docs/synthesis.md).

    PYTHONPATH=. python benchmarks/unit_invariance.py [PLANT ...] [--scalings 5] [--seed 26]

PLANT is ``maglev`` (the magnetic-levitation plant of tests/unit_scaling.py) or a
plant of benchmarks/plants/library.py; ``all`` is maglev and the whole library; default: maglev.
Only the state coordinates change (x' = diag(10^k) x, k uniform in [-6, 6], seeded; y, u, w, z and
the weights are the same), so the problem and its optimum are the same and every γ_certified should be
the same. Each plant is also designed with each interior-point solver of the default chain alone
(``synthesis.solver = X``, no fallbacks). One row per plant: γ_certified in its own units, the spread
of the scaled designs (max |γ/γ_own − 1|), each solver alone, and the default's excess over the best
of them.
"""

import argparse
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "benchmarks")]

from item_progress import item  # noqa: E402
from plants.library import library  # noqa: E402
from unit_scaling import in_units, maglev_text, with_solver  # noqa: E402

#: The interior-point solvers of the default chain, each run alone.
SOLVERS = ("CLARABEL", "CVXOPT")


def plant_texts(names: list[str]) -> dict[str, str]:
    """Spec text by plant name."""
    plants = {p.name: p.spec for p in library()}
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


def row(name: str, text: str, scalings: int, rng: np.random.Generator) -> str:
    """One table row for one plant."""
    start = time.perf_counter()
    n = len(tomllib.loads(text)["plant"]["A"])
    own = certified(text)
    scaled = [certified(in_units(text, rng.uniform(-6.0, 6.0, n))) for _ in range(scalings)]
    alone = [certified(with_solver(text, solver)) for solver in SOLVERS]
    if own is None:
        return f"| {name} | not certified | - | - | - | {time.perf_counter() - start:.0f} |"
    spread = max((abs(g / own - 1.0) if g is not None else float("inf")) for g in scaled)
    best = min([g for g in alone if g is not None] + [own])
    alone_text = " / ".join("-" if g is None else f"{g:.5g}" for g in alone)
    return (f"| {name} | {own:.5g} | {100 * spread:.2f} % | {alone_text} | {100 * (own / best - 1):.2f} % | "
            f"{time.perf_counter() - start:.0f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plants", nargs="*", default=["maglev"])
    parser.add_argument("--scalings", type=int, default=5)
    parser.add_argument("--seed", type=int, default=26)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    print(f"| plant | γ_certified | spread over {args.scalings} unit sets | "
          f"{' / '.join(SOLVERS)} alone | above the best | time (s) |")
    print("|---|---|---|---|---|---|")
    for name, text in plant_texts(args.plants).items():
        with item(name):
            print(row(name, text, args.scalings, rng), flush=True)


if __name__ == "__main__":
    main()
