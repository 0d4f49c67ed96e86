"""The badly scaled plant library (benchmarks/plants/library.py) through `lpvgen design`, plant by plant.

    PYTHONPATH=. python benchmarks/plant_library.py [--only flex00,unst02] [--timeout 300] [--jobs 2]
        [--results build/plant_library.jsonl] [--table build/plant_library.md]

Each plant runs in its own subprocess (``nice -n 10``, killed after ``--timeout`` s), ``--jobs`` at a
time (default 1). Per plant it records the sb10dd LTI anchors at h_min and h_max (lpvgen.lti_bound; the
largest is a lower bound of any LPV γ), the bound-free γ infimum estimate of the synthesis LMIs by a
second solver (lpvgen.lti_bound.lpv_infimum_estimate: the gap split into "one Lyapunov function" and
"numerics"; computed after the design and timed apart, ``infimum_time``), lpvgen's γ_opt and
γ_certified, the wall time of anchors + design, the exit code and the first line of the error.
Results are appended to a JSON-lines file as they come, so a run can be split into small batches
(``--resume`` skips the plants already recorded); the Markdown table for docs/synthesis.md and the
totals are written at the end from everything recorded.

A certified γ below the largest LTI anchor would be a false certificate: it is counted and printed
as ``FALSE CERTIFICATE``.
"""

import argparse
import concurrent.futures
import importlib.util
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ROOT / "benchmarks" / "plants" / "library.py"
#: Relative tolerance of the anchor comparison: each anchor is an achieved γ of a bisection to 1e-6.
ANCHOR_TOLERANCE = 1e-5


def load_library():
    """The module benchmarks/plants/library.py (it is not a package: loaded from its path)."""
    spec = importlib.util.spec_from_file_location("plant_library_data", LIBRARY)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_one(name: str, emit=None) -> dict:
    """Design one plant in this process; everything measured goes into the returned dict.

    ``emit(record)`` is called once the design is done (before the infimum estimate), so that a run
    killed during the estimate keeps the design's result.
    """
    import logging

    from lpvgen.augment import build_augmented_plant
    from lpvgen.design import design
    from lpvgen.errors import LpvgenError
    from lpvgen.lti_bound import gamma_bracket, lpv_infimum_estimate
    from lpvgen.spec import parse_spec

    # every stage on stderr (as `lpvgen -v` logs it): the last line says where a timed-out run was
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(relativeCreated).0f ms %(message)s")
    plant = next(p for p in load_library().library() if p.name == name)
    record = {"name": name, "family": plant.family, "n": plant.n, "m": plant.m, "p": plant.p,
              "note": plant.note}
    start = time.perf_counter()
    try:
        spec = parse_spec(plant.spec, f"{name}.toml")
        augmented = build_augmented_plant(spec)
        record["order"] = augmented.order
        t0 = time.perf_counter()
        bracket = gamma_bracket(augmented)
        record["anchor_time"] = time.perf_counter() - t0
        record["anchors"] = [a.as_dict() for a in bracket.anchors]
        record["lti_lower"] = bracket.lower
        record["regularised"] = bracket.regularised
        t0 = time.perf_counter()
        result = design(spec, augmented)
        record["design_time"] = time.perf_counter() - t0
        record["gamma_opt"] = result.gamma.optimal
        record["gamma_certified"] = result.gamma.certified
        record["solver"] = result.solver.name
        record["frozen_norms"] = frozen_norms(augmented, result)
        record["bisection"] = any(r["stage"].startswith("bisection") for r in result.solver.reports)
        record["lyapunov_bound_used"] = result.solver.options["lyapunov_bound_used"]
        record["fallback_used"] = result.solver.fallback_used
        record["reconstruction"] = list(result.solver.reconstruction or ())
        record["exit"] = 0
        record["reason"] = "certified"
    except LpvgenError as error:
        record["exit"] = error.exit_code
        record["reason"] = f"{type(error).__name__}: {str(error).splitlines()[0]}"
    except Exception as error:  # noqa: BLE001 - an internal error is a result of the benchmark too
        record["exit"] = 1
        record["reason"] = f"internal {type(error).__name__}: {error}"
    record["time"] = time.perf_counter() - start
    record["cpu"] = resource.getrusage(resource.RUSAGE_SELF).ru_utime
    if emit is not None:
        emit(_json_ready(record))
    if "order" in record:  # the plant was built: the bound-free infimum estimate of the gap split
        t0 = time.perf_counter()
        try:
            record["infimum"] = lpv_infimum_estimate(augmented, time_limit=120.0).as_dict()
        except Exception as error:  # noqa: BLE001 - a failed estimate is a result too
            record["infimum"] = {"status": f"internal {type(error).__name__}: {error}"}
        record["infimum_time"] = time.perf_counter() - t0
    return _json_ready(record)


def _json_ready(record: dict) -> dict:
    import numpy as np

    ready = dict(record)
    for key, value in ready.items():
        if isinstance(value, float) and not np.isfinite(value):
            ready[key] = str(value)
        elif isinstance(value, dict):
            ready[key] = _json_ready(value)
    return ready


def frozen_norms(augmented, result) -> dict:
    """H∞ norm of the exact sampled plant with lpvgen's controller frozen at h_min and h_max.

    Each is an achieved LTI γ: below an sb10dd anchor it proves that anchor loose (sb10dd inaccurate),
    above γ_certified it would contradict the certificate.
    """
    from lpvgen.norms import linf_norm_discrete
    from lpvgen.verify import closed_loop

    norms = {}
    for label, h in (("h_min", augmented.polytope.h_min), ("h_max", augmented.polytope.h_max)):
        loop = closed_loop(augmented.exact_at_period(h), result.synthesis_controller.matrices_at(h))
        norms[label] = linf_norm_discrete(*loop, h)
    return norms


def reanchor(record: dict) -> dict:
    """The record with its LTI anchors recomputed by the current lpvgen.lti_bound (design results kept)."""
    import numpy as np

    from lpvgen.augment import build_augmented_plant
    from lpvgen.lti_bound import gamma_bracket
    from lpvgen.spec import parse_spec

    plant = next(p for p in load_library().library() if p.name == record["name"])
    bracket = gamma_bracket(build_augmented_plant(parse_spec(plant.spec)))
    lower = bracket.lower
    return {**record, "anchors": [a.as_dict() for a in bracket.anchors],
            "lti_lower": lower if np.isfinite(lower) else str(lower), "regularised": bracket.regularised}


def reestimate(record: dict) -> dict:
    """The record with its LPV infimum estimate recomputed by the current lpvgen.lti_bound (design kept)."""
    from lpvgen.augment import build_augmented_plant
    from lpvgen.lti_bound import lpv_infimum_estimate
    from lpvgen.spec import parse_spec

    plant = next(p for p in load_library().library() if p.name == record["name"])
    t0 = time.perf_counter()
    estimate = lpv_infimum_estimate(build_augmented_plant(parse_spec(plant.spec)), time_limit=120.0)
    return _json_ready({**record, "infimum": estimate.as_dict(), "infimum_time": time.perf_counter() - t0})


def run_subprocess(name: str, timeout: float) -> dict:
    """:func:`run_one` in a nice'd subprocess with a time limit."""
    command = ["nice", "-n", "10", sys.executable, str(Path(__file__).resolve()), "--worker", name]
    start = time.perf_counter()
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=os.environ.copy())
    except subprocess.TimeoutExpired as expired:
        out = expired.stdout.decode(errors="replace") if isinstance(expired.stdout, bytes) else expired.stdout
        done_lines = [line for line in (out or "").splitlines() if line.startswith("{")]
        if done_lines:  # the design finished; the infimum estimate ran out of time
            return {**json.loads(done_lines[-1]), "infimum": {"status": f"no answer within {timeout:g} s"}}
        err = expired.stderr.decode(errors="replace") if isinstance(expired.stderr, bytes) else expired.stderr
        last = (err or "").strip().splitlines()[-1:] or ["nothing logged"]
        reason = f"no answer in {timeout:g} s (last: {last[0][:160]})"
        return {"name": name, "exit": "timeout", "reason": reason, "time": timeout}
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if not lines:
        tail = (done.stderr.strip().splitlines() or ["?"])[-1]
        return {"name": name, "exit": done.returncode, "reason": f"worker died: {tail}",
                "time": time.perf_counter() - start}
    return json.loads(lines[-1])


def _number(value) -> float:
    return float(value) if isinstance(value, int | float | str) else float("nan")


def anchor_loose(record: dict) -> bool:
    """True if lpvgen's frozen controller beats the sb10dd anchor at h_min or h_max (sb10dd inaccurate)."""
    norms = record.get("frozen_norms") or {}
    anchors = record.get("anchors", [])
    return any(_number(norms.get("h_min" if a["h"] == anchors[0]["h"] else "h_max", "inf"))
               < _number(a["gamma"]) * (1 - ANCHOR_TOLERANCE) for a in anchors if a["model"] == "exact")


def false_certificate(record: dict) -> bool:
    """True if a certified γ contradicts an independent number.

    That is: a frozen closed-loop norm above γ_certified (beyond the certificate's 1e-3), or γ_certified
    below the largest LTI anchor while no frozen controller shows that anchor to be loose.
    """
    if record.get("exit") != 0:
        return False
    certified = _number(record["gamma_certified"])
    norms = record.get("frozen_norms") or {}
    if any(_number(v) > certified * (1 + 1e-3) for v in norms.values()):
        return True
    return certified < _number(record["lti_lower"]) * (1 - ANCHOR_TOLERANCE) and not anchor_loose(record)


def infimum_estimate(record: dict) -> float:
    """The bound-free γ infimum estimate of the synthesis LMIs (lpvgen.lti_bound), ``nan`` if none.

    Kept only if it is not below the LTI anchor beyond its accuracy (an estimate below a lower bound is
    a solver error, not an estimate).
    """
    value = _number((record.get("infimum") or {}).get("gamma", "nan"))
    lower = _number(record.get("lti_lower", "nan"))
    return value if value >= lower * (1 - 1e-3) else float("nan")


def table(records: list[dict]) -> str:
    """The Markdown table of docs/synthesis.md with the totals underneath."""
    import numpy as np

    lines = ["| plant | family | n (P') | γ* h_min | γ* h_max | γ_inf est. | γ_opt | γ_certified | gap "
             "| 1 Lyapunov | numerics | time (s) | outcome |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        anchors = {(a["model"], a["h"] == min(x["h"] for x in r.get("anchors", [a]))): a["gamma"]
                   for a in r.get("anchors", [])}
        low = anchors.get(("exact", True), "")
        high = anchors.get(("exact", False), low)
        reg = " (reg.)" if r.get("regularised") else ""
        cert = r.get("gamma_certified", "")
        gap = lyapunov = numerics = ""
        infimum = infimum_estimate(r)
        if np.isfinite(infimum):
            lyapunov = f"{100 * (infimum / _number(r['lti_lower']) - 1):.2f} %"
        if r.get("exit") == 0:
            gap = f"{100 * (_number(cert) / _number(r['lti_lower']) - 1):.2f} %"
            if np.isfinite(infimum):
                numerics = f"{100 * (_number(cert) / infimum - 1):.2f} %"
        outcome = "certified" if r.get("exit") == 0 else f"exit {r.get('exit')}: {r.get('reason', '')[:90]}"
        if false_certificate(r):
            outcome = "FALSE CERTIFICATE"

        def fmt(x):
            return f"{_number(x):.6g}" if x != "" else ""
        solver = (r.get("infimum") or {}).get("solver", "")
        inf_text = f"{infimum:.6g} ({solver})" if np.isfinite(infimum) else ""
        lines.append(f"| {r['name']} | {r.get('family', '')} | {r.get('order', '')} | {fmt(low)}{reg} | "
                     f"{fmt(high)} | {inf_text} | {fmt(r.get('gamma_opt', ''))} | {fmt(cert)} | {gap} | "
                     f"{lyapunov} | {numerics} | {_number(r.get('time', float('nan'))):.1f} | {outcome} |")
    lines += ["", totals(records)]
    return "\n".join(lines) + "\n"


def totals(records: list[dict]) -> str:
    """One line: certified, exit 3, timeouts, other; false certificates; median gap to the anchor."""
    import statistics

    certified = [r for r in records if r.get("exit") == 0]
    gaps = [_number(r["gamma_certified"]) / _number(r["lti_lower"]) - 1 for r in certified]
    counts = {key: sum(1 for r in records if r.get("exit") == key) for key in (3, 2, 1, "timeout")}
    split = [(infimum_estimate(r), r) for r in certified]
    split = [(value, r) for value, r in split if value == value]
    lyapunov = [value / _number(r["lti_lower"]) - 1 for value, r in split]
    numerics = [_number(r["gamma_certified"]) / value - 1 for value, r in split]
    solver_part = [_number(r["gamma_opt"]) / value - 1 for value, r in split]

    def summary(values):
        return (f"median {100 * statistics.median(values):.2f} %, worst {100 * max(values):.2f} %"
                if values else "n/a")
    share = 100 * len(certified) / max(len(records), 1)
    return (f"{len(certified)}/{len(records)} certified ({share:.0f} %), "
            f"{counts[3]} exit 3, {counts[2]} exit 2, {counts[1]} exit 1, {counts['timeout']} timeouts; "
            f"{sum(false_certificate(r) for r in records)} false certificates; gap γ_certified/γ*_LTI − 1: "
            f"{summary(gaps)}; split on the {len(split)} certified plants with an infimum estimate: one "
            f"Lyapunov function (γ_inf/γ*_LTI − 1) {summary(lyapunov)}, numerics (γ_certified/γ_inf − 1) "
            f"{summary(numerics)} (of which γ_opt/γ_inf − 1 {summary(solver_part)}, the rest the 1 % "
            "back-off and the reconstruction)")


def conditioning_table(names: list[str]) -> str:
    """Spread of the LMI data before/after the state scaling, for every plant (no solver: seconds)."""
    from lpvgen.augment import build_augmented_plant
    from lpvgen.conditioning import data_conditioning
    from lpvgen.errors import LpvgenError
    from lpvgen.spec import parse_spec

    lines = ["| plant | spread before | spread after | cond Â₀ before | cond Â₀ after |",
             "|---|---|---|---|---|"]
    plants = {p.name: p for p in load_library().library()}
    for name in names:
        try:
            c = data_conditioning(build_augmented_plant(parse_spec(plants[name].spec)))
        except LpvgenError as error:
            lines.append(f"| {name} | {str(error)[:60]} | | | |")
            continue
        lines.append(f"| {name} | {c.spread_before:.1e} | {c.spread_after:.1e} | {c.cond_A_before:.1e} | "
                     f"{c.cond_A_after:.1e} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--only", default="", help="comma-separated plant names (default: all)")
    parser.add_argument("--timeout", type=float, default=300.0, help="per-plant time limit (s)")
    parser.add_argument("--results", default="build/plant_library.jsonl", help="JSON-lines results file")
    parser.add_argument("--table", default="build/plant_library.md", help="Markdown table output")
    parser.add_argument("--resume", action="store_true", help="skip plants already in --results")
    parser.add_argument("--jobs", type=int, default=1, help="plants designed at the same time (default 1)")
    parser.add_argument("--reanchor", action="store_true",
                        help="recompute the LTI anchors of the recorded plants (after an lti_bound change)")
    parser.add_argument("--reestimate", action="store_true",
                        help="recompute the LPV infimum estimates of the recorded plants (designs kept)")
    parser.add_argument("--conditioning", action="store_true",
                        help="only print the LMI-data conditioning table (no synthesis)")
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(run_one(args.worker, lambda record: print(json.dumps(record), flush=True))))
        return 0
    names = [p.name for p in load_library().library()]
    if args.only:
        wanted = args.only.split(",")
        unknown = sorted(set(wanted) - set(names))
        if unknown:
            parser.error(f"--only: unknown plants {', '.join(unknown)}")
        names = list(dict.fromkeys(wanted))  # in the order given: a batch can put some plants first
    if args.conditioning:
        print(conditioning_table(names), end="")
        return 0
    results = Path(args.results)
    results.parent.mkdir(parents=True, exist_ok=True)
    recorded = {}
    if results.exists():
        for line in results.read_text(encoding="utf-8").splitlines():
            if line.strip():
                record = json.loads(line)
                recorded[record["name"]] = record
    if args.reanchor or args.reestimate:
        names = [n for n in names if n in recorded and "anchors" in recorded[n]]
    todo = [name for name in names if not (args.resume and name in recorded)]

    def measure(name):
        if args.reanchor:
            return reanchor(recorded[name])
        if args.reestimate:
            return reestimate(recorded[name])
        return run_subprocess(name, args.timeout)

    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for record in pool.map(measure, todo):
            name = record["name"]
            recorded[name] = record
            with results.open("a", encoding="utf-8") as handle:
                handle.write(json.dumps(record) + "\n")
            flag = "  FALSE CERTIFICATE" if false_certificate(record) else ""
            print(f"{name:10s} exit {record.get('exit')!s:8s} {record.get('time', 0):7.1f} s  "
                  f"γ*={record.get('lti_lower', '')!s:12.12s} "
                  f"γ_cert={record.get('gamma_certified', '')!s:12.12s} "
                  f"γ_inf={(record.get('infimum') or {}).get('gamma', '')!s:12.12s} "
                  f"{record.get('reason', '')[:120]}{flag}", flush=True)
    order = [p.name for p in load_library().library()]
    records = [recorded[n] for n in order if n in recorded]
    Path(args.table).write_text(table(records), encoding="utf-8")
    print(totals(records))
    return 0


if __name__ == "__main__":
    sys.exit(main())
