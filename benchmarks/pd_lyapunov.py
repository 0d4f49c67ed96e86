"""γ with a common Lyapunov matrix against a parameter-dependent one (grid designs), beside γ*_LTI.

    PYTHONPATH=. nice python benchmarks/pd_lyapunov.py --json build/pd.jsonl pendulum flex00 unst02 …
    PYTHONPATH=. nice python benchmarks/pd_lyapunov.py --iterations 0 --json build/pd0.jsonl pendulum …
    PYTHONPATH=. python benchmarks/pd_lyapunov.py --table build/pd0.jsonl --merge build/pd.jsonl
    PYTHONPATH=. nice python benchmarks/pd_lyapunov.py --rates 1e-3 2.5e-4 5e-5 1e-5 --json build/nu.jsonl \
        pendulum
    PYTHONPATH=. python benchmarks/pd_lyapunov.py --rate-table build/nu.jsonl [--rate-figure F.png]

Per plant: the default grid design (common P, its time), then the parameter-dependent alternation
from it and its proof on the continuum of pairs (lpvgen.pipeline.parameter_dependent), both proved;
γ*_LTI is the design's ``gamma.lti_optimum``. "pendulum" is examples/t_pendulum/design.toml with
polytope = "grid".

``--rates``: the ν curve. The common grid design once, then the same controllers proved with P(h)
under ``|h_(k+1) − h_k| <= ν`` for each ν (lpvgen.certificate.pd_lyapunov, ``max_rate``): the SDP on
the pairs within ν, and the arbitrary-rate SDP's matrices (solved once), each proved on the bands of
ν; the lower is what ``lyapunov = "parameter_dependent"`` with ``sampling.max_rate = ν`` keeps.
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

from common import append_json_line  # noqa: E402 - after the path it is found on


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


def run_rates(name: str, rates: list[float], json_path: Path | None = None) -> list[dict]:
    """The ν curve of one plant: one record per ν (the first, ν = None, arbitrary switching), each
    appended to ``json_path`` as it is measured."""
    from lpvgen.certificate.brl import CongruentBrl
    from lpvgen.certificate.pd_lyapunov import current_periods, pd_lyapunov, prove_parameter_dependent
    from lpvgen.pipeline.design import design
    from lpvgen.pipeline.parameter_dependent import CERTIFICATE_POINTS
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant

    spec = parse_spec(spec_text(name))
    start = time.perf_counter()
    result = design(spec)
    common_seconds = time.perf_counter() - start
    fixed = replace(spec, sampling=replace(spec.sampling, polytope="grid",
                                           grid_periods=result.polytope.num_vertices))
    augmented = build_augmented_plant(fixed)
    raw = result.synthesis_controller.vertices
    brl = CongruentBrl.from_lyapunov(result.lyapunov, raw[0].A.shape[0])
    if result.lyapunov.exact is not None:
        brl = brl.with_lyapunov(result.lyapunov.exact)
    gamma = result.gamma.certified
    periods = current_periods(augmented, CERTIFICATE_POINTS)
    start = time.perf_counter()
    arbitrary = pd_lyapunov(augmented, raw, brl, periods, gamma)
    arbitrary_sdp_seconds = time.perf_counter() - start
    base = {"plant": name, "common": gamma, "lti": result.gamma.lti_optimum,
            "frozen": result.gamma.frozen_loop_norm, "periods": result.polytope.num_vertices,
            "h_min": result.polytope.h_min, "h_max": result.polytope.h_max, "common_seconds": common_seconds}
    records = []
    for rate in [None, *rates]:
        start = time.perf_counter()
        candidates = {}
        if arbitrary.matrices is not None:
            candidates["arbitrary_sdp"] = prove_parameter_dependent(augmented, raw, brl, arbitrary.matrices,
                                                                    gamma, rate).gamma
        if rate is not None:
            own = pd_lyapunov(augmented, raw, brl, periods, gamma, max_rate=rate)
            candidates["rate_sdp"] = (prove_parameter_dependent(augmented, raw, brl, own.matrices, gamma,
                                                                rate).gamma
                                      if own.matrices is not None else float("inf"))
        seconds = time.perf_counter() - start + (arbitrary_sdp_seconds if rate is None else 0.0)
        best = min(candidates.values(), default=float("inf"))
        records.append({**base, "max_rate": rate, **candidates, "pd": best, "pd_seconds": seconds})
        print(json.dumps(records[-1]), flush=True)
        append_json_line(json_path, records[-1])
    return records


def rate_table(records: list[dict]) -> str:
    """The ν curve's table (one plant's records, ν = None first)."""
    rows = ["| ν (s per sample) | ν/(h_max − h_min) | γ P(h), SDP within ν | γ P(h), arbitrary-rate SDP "
            "| γ P(h) kept | γ common | frozen-period norm | γ*_LTI | kept/LTI − 1 | P(h) (s) |",
            "|---" * 10 + "|"]
    for r in records:
        span = r["h_max"] - r["h_min"]
        nu = "arbitrary" if r["max_rate"] is None else f"{r['max_rate']:g}"
        share = "–" if r["max_rate"] is None else f"{r['max_rate'] / span:.3g}"
        own = f"{r['rate_sdp']:.6g}" if "rate_sdp" in r else "–"
        other = f"{r['arbitrary_sdp']:.6g}" if "arbitrary_sdp" in r else "–"
        rows.append(f"| {nu} | {share} | {own} | {other} | {r['pd']:.6g} | {r['common']:.6g} | "
                    f"{r['frozen']:.6g} | {r['lti']:.6g} | {_gap(min(r['pd'], r['common']), r['lti'])} | "
                    f"{r['pd_seconds']:.1f} |")
    return "\n".join(rows)


def rate_figure(records: list[dict], path: Path) -> None:
    """The ν curve as a figure: γ of P(h) against ν (log scale), beside the common γ, the frozen-period
    norm of the same controllers and γ*_LTI (horizontal lines)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rated = [r for r in records if r["max_rate"] is not None]
    arbitrary = next(r for r in records if r["max_rate"] is None)
    span = arbitrary["h_max"] - arbitrary["h_min"]
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    ax.semilogx([r["max_rate"] / span for r in rated], [r["pd"] for r in rated], "o-",
                label="P(h), rate-bounded (same controllers)")
    for value, color, style, label in ((arbitrary["common"], "k", "--", "common P (γ_certified)"),
                                       (arbitrary["pd"], "C0", ":", "P(h), arbitrary rate"),
                                       (arbitrary["frozen"], "C2", "-.", "frozen-period norm (h held)"),
                                       (arbitrary["lti"], "C3", "-", "γ*_LTI (best LTI at the worst h)")):
        ax.axhline(value, linestyle=style, color=color, label=label)
    ax.set_xlabel("ν / (h_max − h_min)  (largest change of h per sample)")
    ax.set_ylabel("proved γ")
    ax.set_title(f"{arbitrary['plant']}: γ against the rate bound ν")
    ax.legend(fontsize=7, loc="center right")
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)


def _gap(value: float, lti: float | None) -> str:
    return f"{value / lti - 1:.1%}" if lti else "–"


def table(records: list[dict], alternation: dict[str, dict] | None = None) -> str:
    """The certificate run's table; with ``alternation`` (plant → an --iterations 2 record) its γ too."""
    alternation = alternation or {}
    rows = ["| plant | γ common | γ P(h), same K | γ alternation | γ*_LTI | common/LTI − 1 | P(h)/LTI − 1 | "
            "alternation/LTI − 1 | common (s) | P(h) (s) | alternation (s) |", "|---" * 11 + "|"]
    gaps = {"common": [], "pd": [], "alt": []}
    ratios = []
    for r in records:
        if "failed" in r:
            rows.append(f"| {r['plant']} | failed: {r['failed'][:60]} |" + " |" * 10)
            continue
        lti, alt = r.get("lti"), alternation.get(r["plant"])
        pd = min(r["common"], r["pd"])
        best_alt = min(r["common"], alt["pd"]) if alt and "failed" not in alt else None
        if lti:
            gaps["common"].append(r["common"] / lti - 1)
            gaps["pd"].append(pd / lti - 1)
            if best_alt is not None:
                gaps["alt"].append(best_alt / lti - 1)
        ratios.append((r["common_seconds"] + r["pd_seconds"]) / r["common_seconds"])
        alt_text = f"{alt['pd']:.5g}" if best_alt is not None else "–"
        alt_gap = _gap(best_alt, lti) if best_alt is not None else "–"
        alt_time = f"{alt['pd_seconds']:.1f}" if best_alt is not None else "–"
        rows.append(f"| {r['plant']} | {r['common']:.5g} | {r['pd']:.5g} | {alt_text} | "
                    f"{lti:.5g} | {_gap(r['common'], lti)} | {_gap(pd, lti)} | {alt_gap} | "
                    f"{r['common_seconds']:.1f} | {r['pd_seconds']:.1f} | {alt_time} |" if lti else
                    f"| {r['plant']} | {r['common']:.5g} | {r['pd']:.5g} | {alt_text} | – | – | – | – | "
                    f"{r['common_seconds']:.1f} | {r['pd_seconds']:.1f} | {alt_time} |")
    rows.append("")
    summary = [f"{name} {statistics.median(values):.1%}" for name, values in
               (("common", gaps["common"]), ("P(h) same K", gaps["pd"]), ("alternation", gaps["alt"]))
               if values]
    rows.append("median γ/γ*_LTI − 1 (the lower proved of each and the common): " + ", ".join(summary)
                + f"; time (common + P(h))/common: median {statistics.median(ratios):.1f}, largest "
                f"{max(ratios):.1f}")
    return "\n".join(rows)


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plants", nargs="*")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--table", type=Path)
    parser.add_argument("--merge", type=Path, help="an --iterations 2 run's JSON lines, for --table")
    parser.add_argument("--iterations", type=int, default=2,
                        help="rounds of the alternation (0: the certificate of the common controllers)")
    parser.add_argument("--rates", type=float, nargs="+",
                        help="the ν curve: the common controllers proved with P(h) at each max_rate ν (s)")
    parser.add_argument("--rate-table", type=Path, help="print the ν curve's table of a --rates run")
    parser.add_argument("--rate-figure", type=Path, help="with --rate-table: draw the ν curve here (PNG)")
    args = parser.parse_args(argv)
    if args.rate_table:
        print(rate_table(_records(args.rate_table)))
        if args.rate_figure:
            rate_figure(_records(args.rate_table), args.rate_figure)
        return 0
    if args.rates:
        for name in args.plants:
            run_rates(name, args.rates, args.json)
        return 0
    if args.table:
        merged = {r["plant"]: r for r in _records(args.merge)} if args.merge else None
        print(table(_records(args.table), merged))
        return 0
    for name in args.plants:
        try:
            record = run_plant(name, args.iterations)
        except Exception as error:  # noqa: BLE001 - one plant's failure is recorded, the others run
            record = {"plant": name, "failed": f"{type(error).__name__}: {error}"[:300]}
        print(json.dumps(record), flush=True)
        append_json_line(args.json, record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
