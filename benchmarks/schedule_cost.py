"""What giving the C the interval behind costs (docs/synthesis.md, "Which period the controller is given").

For the bundled pendulum and the quick subset of the plant library it designs the controller and prints:

* γ_certified, the same for ``schedule = "ahead"`` and ``"behind"`` (one synthesis; the behind C's
  ``step_behind`` runs each update a sample late, over the measured interval: the certified loop);
* ``step_behind`` against the interval ahead: ``max |Δu| / (1 + |u|)`` of the Python reference over a
  400-sample replay of random inputs on the audit's (3, 3, 1, 1, 1) ms pattern scaled to the range
  (rounding: the output's blend of one C at another period);
* the worst ℓ2 gain the falsifier of ``tests/switching_falsifier.py`` finds over the periodic
  patterns ``a^j b^k`` of a 5-point period grid, j, k <= 9, with the controller given the interval
  ahead (must not exceed γ_certified) and lagged one sample (``set_period(h_last)`` then ``step``:
  the misuse step_behind replaces, a lower bound of that loop's gain).

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python benchmarks/schedule_cost.py [--pendulum-only]
"""

import argparse
import sys
from itertools import combinations
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import switching_falsifier as sf  # noqa: E402  (independent of lpvgen's certificate)
from item_progress import item  # noqa: E402
from plants.library import QUICK, library  # noqa: E402

from lpvgen.pipeline.design import design  # noqa: E402
from lpvgen.spec.document import parse_spec  # noqa: E402
from lpvgen.synthesis.augment import build_augmented_plant  # noqa: E402

#: Repetitions j, k of the two-period patterns a^j b^k.
REPEATS = range(1, 10)


def worst_patterns(result, augmented, grid: int = 5) -> dict[str, tuple[float, tuple[float, ...]]]:
    """The largest lifted H∞ norm per information pattern over the patterns a^j b^k of the grid."""
    polytope = result.polytope
    periods = np.linspace(polytope.h_min, polytope.h_max, grid)
    worst = {schedule: (0.0, ()) for schedule in sf.SCHEDULES}
    for a, b in combinations(periods, 2):
        for j in REPEATS:
            for k in REPEATS:
                pattern = (a,) * j + (b,) * k
                for schedule in sf.SCHEDULES:
                    given = sf.controller_periods(pattern, schedule)
                    loops = sf.exact_loops(result, augmented, pattern, given)
                    gain = sf.hinf_sweep(*sf.lifted(loops))
                    if gain > worst[schedule][0]:
                        worst[schedule] = (gain, pattern)
    return worst


def behind_against_ahead(result, steps: int = 400, seed: int = 3) -> float:
    """max |u_behind − u_ahead| / (1 + |u_ahead|) over a replay of random inputs (see the module doc)."""
    low, high = result.polytope.h_min, result.polytope.h_max
    pattern = (high, high, low, low, low)
    periods = [pattern[k % 5] for k in range(steps)]
    inputs = np.random.default_rng(seed).standard_normal((steps, result.controller.ny))
    ahead, behind = result.controller.with_output_limits(()), result.controller.with_output_limits(())
    u_ahead = np.array([ahead.step(v, h) for h, v in zip(periods, inputs, strict=True)])
    last = [periods[0]] + periods[:-1]
    u_behind = np.array([behind.step_behind(v, h) for h, v in zip(last, inputs, strict=True)])
    return float(np.max(np.abs(u_behind - u_ahead) / (1 + np.abs(u_ahead))))


def row(name: str, text: str) -> str:
    result = design(parse_spec(text))
    augmented = build_augmented_plant(result.spec)
    worst = worst_patterns(result, augmented)
    lagged, pattern = worst["lagged"]
    runs = []                                  # the pattern as runs "a ms ×j"
    for h in pattern:
        if runs and runs[-1][0] == h:
            runs[-1][1] += 1
        else:
            runs.append([h, 1])
    shown = ", ".join(f"{1e3 * h:.3g}" + (f" ×{count}" if count > 1 else "") for h, count in runs)
    return (f"| {name} | [{1e3 * result.polytope.h_min:.3g}, {1e3 * result.polytope.h_max:.3g}] ms | "
            f"{result.gamma.certified:.4g} | {behind_against_ahead(result):.1e} | {worst['ahead'][0]:.4g} | "
            f"{lagged:.4g} ({shown}) |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pendulum-only", action="store_true")
    args = parser.parse_args()
    print("| plant | range | γ_certified (ahead and behind) | step_behind vs ahead, max |Δu|/(1+|u|) | "
          "falsifier, ahead | falsifier, lagged (pattern, ms) |")
    print("|---|---|---|---|---|---|")
    with item("t_pendulum"):
        print(row("t_pendulum (bundled)", (ROOT / "examples/t_pendulum/design.toml").read_text()), flush=True)
    if args.pendulum_only:
        return
    for plant in library():
        if plant.name in QUICK:
            with item(plant.name):
                print(row(plant.name, plant.spec), flush=True)


if __name__ == "__main__":
    main()
