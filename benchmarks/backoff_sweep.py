"""What the back-off β buys and costs, side by side: library plants designed at several β in one run.

For each plant and β (``synthesis.backoff`` set in the plant's spec text, nothing else changed) it prints
γ_opt, the back-off level γ_b, γ_certified, what the numerics cost (γ_certified/γ_opt − 1), the coupling
margin t of the back-off solve (λ_min(R̂Ŝ) = t², coordinate-free), the design time and the solver::

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/backoff_sweep.py --betas 0.01,0.001 \\
        --only flex00,flex01,unst00,units04,nonsq02,prop4

A design that fails prints its error class and first line instead (docs/synthesis.md, "β (back-off)").
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from plant_library import load_library  # noqa: E402


def with_backoff(spec_text: str, beta: float) -> str:
    """The spec text with ``synthesis.backoff = beta`` (the library specs all have a [synthesis] table)."""
    if "[synthesis]\n" not in spec_text:
        raise ValueError("the spec has no [synthesis] table")
    return spec_text.replace("[synthesis]\n", f"[synthesis]\nbackoff = {beta!r}\n", 1)


def run(name: str, spec_text: str, beta: float) -> str:
    """One design; the printed line."""
    from lpvgen.pipeline.design import design
    from lpvgen.runtime.errors import LpvgenError
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant

    spec = parse_spec(with_backoff(spec_text, beta), f"{name}.toml")
    start = time.perf_counter()
    try:
        result = design(spec, build_augmented_plant(spec))
    except LpvgenError as error:
        reason = f"{type(error).__name__}: {str(error).splitlines()[0][:90]}"
        return f"| {name} | {beta:g} | {reason} | | | | | | |"
    g = result.gamma
    return (f"| {name} | {beta:g} | {g.optimal:.6g} | {g.backoff:.6g} | {g.certified:.6g} | "
            f"{g.certified / g.optimal - 1:.3%} | {result.solver.coupling_margin:.4f} | "
            f"{time.perf_counter() - start:.1f} | {result.solver.name} |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--betas", default="0.01,0.001", help="comma-separated β values")
    parser.add_argument("--only", required=True, help="comma-separated library plant names")
    args = parser.parse_args(argv)
    plants = {p.name: p for p in load_library().library()}
    names = args.only.split(",")
    unknown = sorted(set(names) - set(plants))
    if unknown:
        parser.error(f"--only: unknown plants {', '.join(unknown)}")
    betas = [float(b) for b in args.betas.split(",")]
    print("| plant | β | γ_opt | γ_b | γ_certified | γ_certified/γ_opt − 1 | t | time (s) | solver |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in names:
        for beta in betas:
            print(run(name, plants[name].spec, beta), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
