"""The co-simulation tables of README.md and docs/cosim.md, from the bundled scenario at seeds 1, 2, 3.

    python examples/t_pendulum/cosim_table.py --run   # the three runs (≈ 70 s of CPU each); writes
                                                      # cosim_run/metrics.json + figures (seed 1) and
                                                      # cosim_run/metrics_seed2.json, metrics_seed3.json
    python examples/t_pendulum/cosim_table.py         # prints both tables from those files

Each run is ``lpvgen cosim examples/t_pendulum/cosim.toml`` with its seed replaced; the metrics files
are its metrics.json byte for byte. tests/test_doc_tables.py checks that the README's and
docs/cosim.md's tables are what this prints from the committed files.
"""

import argparse
import dataclasses
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI runs it (lpvgen/cli/main.py)

HERE = Path(__file__).resolve().parent
RUN = HERE / "cosim_run"
SEEDS = (1, 2, 3)
#: The README's first column: what each controller is.
README_NAMES = {"lpv": "`lpv`", "fixed_hmin": "`fixed_hmin` (LTI at 1 ms, scheduled period)",
                "fixed_hmax": "`fixed_hmax` (LTI at 3 ms, always 3 ms)"}


def metrics_path(seed: int) -> Path:
    """The committed metrics.json of one seed (seed 1's folder also holds the figures)."""
    return RUN / ("metrics.json" if seed == 1 else f"metrics_seed{seed}.json")


def run(seeds=SEEDS) -> None:
    """Co-simulate the bundled scenario at each seed and write its metrics (and seed 1's figures)."""
    from lpvgen.cosim.output import write_outputs
    from lpvgen.cosim.run import cosim
    from lpvgen.cosim.scenario import load_scenario

    scenario = load_scenario(HERE / "cosim.toml")
    for seed in seeds:
        result = cosim(dataclasses.replace(scenario, seed=seed))
        with tempfile.TemporaryDirectory() as folder:
            out = Path(folder) / "out"
            write_outputs(result, out)
            names = ("metrics.json", "schedule.png", "response.png") if seed == 1 else ("metrics.json",)
            for name in names:
                target = RUN / name if name != "metrics.json" else metrics_path(seed)
                shutil.copyfile(out / name, target.with_suffix(".tmp"))
                target.with_suffix(".tmp").replace(target)
        print(f"seed {seed}: wrote {metrics_path(seed).relative_to(HERE)}", file=sys.stderr)


def controllers(seed: int) -> dict:
    """The per-controller metrics of one committed run."""
    return json.loads(metrics_path(seed).read_text(encoding="utf-8"))["controllers"]


def _three(value: float) -> str:
    """Three significant digits, as the tables print them."""
    return f"{value:#.3g}"


def readme_table() -> list[str]:
    """README.md's table (seed 1)."""
    lines = ["| seed 1 | ISE (rad²·s) | ∫u² (N²·s) | max\\|e\\| (rad) | pendulum | control jobs "
             "| mean h (ms) | CPU | C flags |", "|---|---|---|---|---|---|---|---|---|"]
    for name, m in controllers(1).items():
        state = "kept" if m["bounded"] else f"**lost at {m['lost_at']:.3g} s**"
        lines.append(f"| {README_NAMES.get(name, f'`{name}`')} | {_three(m['ise'])} | {_three(m['iu2'])} | "
                     f"{_three(m['max_abs_error'])} | {state} | {m['jobs']} | {1e3 * m['mean_period']:.2f} | "
                     f"{m['utilisation']:.3f} | {m['c_flags']} |")
    return lines


def docs_table() -> list[str]:
    """docs/cosim.md's table (seeds 1, 2, 3)."""
    lines = ["| seed | controller | ISE (rad²·s) | ∫u² (N²·s) | max\\|e\\| (rad) | bounded | jobs "
             "| mean h (ms) | CPU | C flags | vision misses |", "|" + "---|" * 11]
    for seed in SEEDS:
        for name, m in controllers(seed).items():
            state = "yes" if m["bounded"] else f"lost at {m['lost_at']:.3g} s"
            lines.append(f"| {seed} | `{name}` | {_three(m['ise'])} | {_three(m['iu2'])} | "
                         f"{_three(m['max_abs_error'])} | {state} | {m['jobs']} | "
                         f"{1e3 * m['mean_period']:.3f} | {m['utilisation']:.3f} | {m['c_flags']} | "
                         f"{m['background_misses']} |")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", action="store_true", help="co-simulate the three seeds first")
    args = parser.parse_args(argv)
    if args.run:
        run()
    print("README.md:\n" + "\n".join(readme_table()) + "\n\ndocs/cosim.md:\n" + "\n".join(docs_table()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
