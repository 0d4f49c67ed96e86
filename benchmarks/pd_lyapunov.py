"""γ with a common Lyapunov matrix against a parameter-dependent one (grid designs), beside γ*_LTI.

    PYTHONPATH=. nice python benchmarks/pd_lyapunov.py --json build/pd.jsonl pendulum flex00 unst02 …
    PYTHONPATH=. nice python benchmarks/pd_lyapunov.py --iterations 0 --json build/pd0.jsonl pendulum …
    PYTHONPATH=. python benchmarks/pd_lyapunov.py --table build/pd.jsonl

Per plant: the default grid design (common P, its time), then the parameter-dependent alternation
from it and its proof on the continuum of pairs (lpvgen.pipeline.parameter_dependent), both proved;
γ*_LTI is the design's ``gamma.lti_optimum``. "pendulum" is examples/t_pendulum/design.toml with
polytope = "grid".
"""

import argparse
import json
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


def spec_text(name: str) -> str:
    if name == "pendulum":
        text = (ROOT / "examples" / "t_pendulum" / "design.toml").read_text()
    else:
        from exact_grid_cost import library_plants
        text = library_plants()[name]
    return text.replace('polytope = "reduced"', 'polytope = "grid"')


def run_plant(name: str, iterations: int = 2) -> dict:
    from lpvgen.certificate.brl import CongruentBrl
    from lpvgen.pipeline.design import design
    from lpvgen.pipeline.parameter_dependent import improve
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant

    spec = parse_spec(spec_text(name))
    start = time.perf_counter()
    result = design(spec)
    common_seconds = time.perf_counter() - start
    periods = result.polytope.num_vertices
    fixed = replace(spec, sampling=replace(spec.sampling, polytope="grid", grid_periods=periods))
    augmented = build_augmented_plant(fixed)
    raw = result.synthesis_controller.vertices
    brl = CongruentBrl.from_lyapunov(result.lyapunov, raw[0].A.shape[0])
    if result.lyapunov.exact is not None:
        brl = brl.with_lyapunov(result.lyapunov.exact)
    pd = improve(augmented, raw, brl, result.gamma.certified, iterations=iterations)
    return {"plant": name, "common": result.gamma.certified, "pd": pd.gamma, "pd_lmi": pd.gamma_lmi,
            "lti": result.gamma.lti_optimum, "periods": periods, "common_seconds": common_seconds,
            "pd_seconds": pd.seconds, "history": list(pd.history), "iterations": iterations}


def table(records: list[dict]) -> str:
    rows = ["| plant | γ common | γ PD (proved) | γ*_LTI | common/LTI − 1 | PD/LTI − 1 | PD/common | "
            "common (s) | PD extra (s) |", "|---|---|---|---|---|---|---|---|---|"]
    gaps_c, gaps_p, ratios = [], [], []
    for r in records:
        lti = r.get("lti")
        best = min(r["common"], r["pd"])
        gc = r["common"] / lti - 1 if lti else None
        gp = best / lti - 1 if lti else None
        if lti:
            gaps_c.append(gc)
            gaps_p.append(gp)
        ratios.append((r["common_seconds"] + r["pd_seconds"]) / r["common_seconds"])
        rows.append(f"| {r['plant']} | {r['common']:.5g} | {r['pd']:.5g} | "
                    f"{lti:.5g} | {gc:.1%} | {gp:.1%} | {r['pd'] / r['common']:.4f} | "
                    f"{r['common_seconds']:.1f} | {r['pd_seconds']:.1f} |" if lti else
                    f"| {r['plant']} | {r['common']:.5g} | {r['pd']:.5g} | – | – | – | "
                    f"{r['pd'] / r['common']:.4f} | {r['common_seconds']:.1f} | {r['pd_seconds']:.1f} |")
    rows.append("")
    if gaps_c:
        rows.append(f"median γ/γ*_LTI − 1: common {statistics.median(gaps_c):.1%}, "
                    f"parameter-dependent (the lower "
                    f"proved) {statistics.median(gaps_p):.1%}; time (common + PD)/common: median "
                    f"{statistics.median(ratios):.1f}, largest {max(ratios):.1f}")
    return "\n".join(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plants", nargs="*")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--table", type=Path)
    parser.add_argument("--iterations", type=int, default=2,
                        help="rounds of the alternation (0: the certificate of the common controllers)")
    args = parser.parse_args(argv)
    if args.table:
        records = [json.loads(line) for line in args.table.read_text().splitlines() if line.strip()]
        print(table(records))
        return 0
    for name in args.plants:
        try:
            record = run_plant(name, args.iterations)
        except Exception as error:  # noqa: BLE001 - one plant's failure is recorded, the others run
            record = {"plant": name, "failed": f"{type(error).__name__}: {error}"[:300]}
        print(json.dumps(record), flush=True)
        if args.json:
            with args.json.open("a") as handle:
                handle.write(json.dumps(record) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
