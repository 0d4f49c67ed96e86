"""The badly scaled plant library (benchmarks/plants/library.py) through `lpvgen design`, plant by plant.

    PYTHONPATH=. python benchmarks/plant_library.py [--only flex00,unst02] [--timeout 300] [--jobs 2]
        [--results build/plant_library.jsonl] [--table build/plant_library.md]

Each plant runs in its own subprocess (``nice -n 10``, killed after ``--timeout`` s), ``--jobs`` at a
time (default 1). Per plant it records the sb10dd LTI anchors at h_min and h_max
(lpvgen.certificate.lti_bound; the
largest is a lower bound of any LPV γ), the bound-free γ infimum estimate of the synthesis LMIs by a
second solver (lpvgen.certificate.lti_bound.lpv_infimum_estimate: the gap split into "one Lyapunov function"
and
"numerics"; computed after the design and timed apart, ``infimum_time``), lpvgen's γ_opt and
γ_certified, the wall time of the sb10dd anchors + design, the exit code and the first line of the
error. The LMI anchors (below) run after the design, timed apart (``lmi_anchor_time``).
Results are appended to a JSON-lines file as they come, so a run can be split into small batches
(``--resume`` skips the plants already recorded); the Markdown table for docs/synthesis.md and the
totals are written at the end from everything recorded.

Per period (h_min on the exact plant, h_max on the exact and the Taylor plant) the LTI optimum γ*(h)
is bracketed three ways (lpvgen.certificate.lti_bound): sb10dd's and the one-period synthesis LMI's achieved γ
(upper bounds of γ*(h); the anchor is the smaller, ``lti_anchor``), the LMI's dual (an estimate from
below, not proved) and the frequency-wise Parrott bound (a proved lower bound, usually loose). Every
certified design is then checked directly: its LPV controller frozen at 5 periods from h_min to
h_max, closed here with the exact ZOH plant, H∞ norm by a dense frequency sweep (lpvgen.certificate.lti_bound,
not ab13dd nor the certificate's code path).

A **false certificate** (counted and printed as ``FALSE CERTIFICATE``) is a certified γ that an
independent number contradicts: a frozen loop that is unstable or whose swept gain exceeds
γ_certified by more than :data:`FROZEN_TOLERANCE` (the gain is attained, the certificate covers the
exact plant at every period), or γ_certified below a proved lower bound, or more than
:data:`DUAL_TOLERANCE` below a dual estimate. None of these can be excused by a loose sb10dd anchor.
Records of earlier runs without these numbers are judged by the old rule (below the sb10dd anchor
unless a frozen loop shows that anchor loose).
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
#: A swept frozen gain above (1 + this)·γ_certified is a false certificate (the sweep's rounding is ~1e-12).
FROZEN_TOLERANCE = 1e-6
#: γ_certified below (1 − this)·(a dual estimate) is a false certificate. The dual is an estimate from
#: below good to ~1e-6 relative (lpvgen.certificate.lti_bound.dual_estimate; unst02: 5e-7 above sb10dd).
DUAL_TOLERANCE = 1e-4
#: Periods of the frozen-loop check, uniform on [h_min, h_max].
FROZEN_PERIODS = 5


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

    from lpvgen.certificate.lti_bound import gamma_bracket, lmi_anchors, lpv_infimum_estimate
    from lpvgen.pipeline.design import design
    from lpvgen.runtime.errors import LpvgenError
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant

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
        record["frozen_sweep"] = frozen_sweep(augmented, result)
        record["frozen_norms"] = {"h_min": record["frozen_sweep"][0]["gain"],
                                  "h_max": record["frozen_sweep"][-1]["gain"]}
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
    if "anchors" in record:  # the LMI anchors, after the design (CVXOPT alone takes 20 s on units07)
        t0 = time.perf_counter()
        try:
            record["lmi_anchors"] = [a.as_dict() for a in lmi_anchors(augmented, time_limit=60.0)]
            record.update(anchor_summary(record))
        except Exception as error:  # noqa: BLE001 - a failed anchor is a result too
            record["lmi_anchor_error"] = f"internal {type(error).__name__}: {error}"
        record["lmi_anchor_time"] = time.perf_counter() - t0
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


def frozen_loop(P, K) -> tuple:
    """The discrete closed loop of the generalised plant P with u = K y, built here (not
    lpvgen.certificate.verify).

    ``u = C_K x_K + D_K y``, ``y = C_y x + D_yw w + D_yu u``, solved for u with ``(I − D_K D_yu)⁻¹``.
    """
    import numpy as np

    E = np.linalg.inv(np.eye(K.D.shape[0]) - K.D @ P.Dyu)          # u = E(C_K x_K + D_K C_y x + D_K D_yw w)
    Fu = E @ np.hstack([K.D @ P.Cy, K.C])                              # u in terms of (x, x_K)
    Gu = E @ K.D @ P.Dyw                                               # u in terms of w
    y_x = np.hstack([P.Cy, np.zeros((P.Cy.shape[0], K.A.shape[0]))]) + P.Dyu @ Fu
    y_w = P.Dyw + P.Dyu @ Gu
    A = np.vstack([np.hstack([P.A, np.zeros((P.A.shape[0], K.A.shape[0]))]) + P.Bu @ Fu,
                   np.hstack([np.zeros((K.A.shape[0], P.A.shape[0])), K.A]) + K.B @ y_x])
    B = np.vstack([P.Bw + P.Bu @ Gu, K.B @ y_w])
    C = np.hstack([P.Cz, np.zeros((P.Cz.shape[0], K.A.shape[0]))]) + P.Dzu @ Fu
    D = P.Dzw + P.Dzu @ Gu
    return A, B, C, D


def frozen_sweep(augmented, result) -> list[dict]:
    """The certified LPV controller frozen at FROZEN_PERIODS periods, closed with the exact ZOH plant.

    Per period: the swept gain (lpvgen.certificate.lti_bound.swept_hinf_norm, a gain the loop attains,
    ``inf`` if
    unstable), its frequency θ = ωh, and ab13dd's norm of the same loop (lpvgen.linear.norms) beside it.
    """
    import numpy as np

    from lpvgen.certificate.lti_bound import swept_hinf_norm
    from lpvgen.linear.norms import linf_norm_discrete

    checks = []
    polytope = augmented.polytope
    for h in np.linspace(polytope.h_min, polytope.h_max, FROZEN_PERIODS):
        loop = frozen_loop(augmented.exact_at_period(h), result.synthesis_controller.matrices_at(h))
        gain, theta = swept_hinf_norm(*loop)
        ab13dd = linf_norm_discrete(*loop, h) if np.isfinite(gain) else float("inf")
        checks.append({"h": float(h), "gain": gain, "theta": theta, "ab13dd": float(ab13dd)})
    return checks


def anchor_summary(record: dict) -> dict:
    """The anchors of a record with ``anchors`` (sb10dd) and ``lmi_anchors``, per period and overall.

    ``periods``: per period and model, ``anchor = min(sb10dd, LMI upper)`` (an achieved γ: an upper
    bound of γ*(h)) and which gave it; ``lti_anchor`` the largest of them (the anchor of the gap);
    ``lti_dual`` the largest dual estimate; ``lti_proved`` the largest proved (Parrott) lower bound.
    """
    import numpy as np

    periods = []
    for sb, lmi in zip(record.get("anchors", []), record.get("lmi_anchors", []), strict=True):
        sb_gamma, lmi_gamma = _number(sb["gamma"]), _number(lmi["upper"])
        method = "LMI" if lmi_gamma < sb_gamma else "sb10dd"
        periods.append({"h": sb["h"], "model": sb["model"], "anchor": min(sb_gamma, lmi_gamma),
                        "method": method})

    def largest(values):
        finite = [v for v in values if np.isfinite(v)]
        return max(finite) if finite else float("nan")
    return {"periods": periods, "lti_anchor": largest([p["anchor"] for p in periods]),
            "lti_dual": largest([_number(a["dual"]) for a in record.get("lmi_anchors", [])]),
            "lti_proved": largest([_number(a["lower"]) for a in record.get("lmi_anchors", [])])}


def reanchor(record: dict) -> dict:
    """The record with its LTI anchors recomputed by the current lpvgen.certificate.lti_bound (design
    results kept).
    """
    import numpy as np

    from lpvgen.certificate.lti_bound import gamma_bracket, lmi_anchors
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant

    plant = next(p for p in load_library().library() if p.name == record["name"])
    augmented = build_augmented_plant(parse_spec(plant.spec))
    bracket = gamma_bracket(augmented)
    lower = bracket.lower
    updated = {**record, "anchors": [a.as_dict() for a in bracket.anchors],
               "lti_lower": lower if np.isfinite(lower) else str(lower), "regularised": bracket.regularised,
               "lmi_anchors": [a.as_dict() for a in lmi_anchors(augmented, time_limit=60.0)]}
    return _json_ready({**updated, **anchor_summary(updated)})


def reestimate(record: dict) -> dict:
    """The record with its LPV infimum estimate recomputed by the current lpvgen.certificate.lti_bound
    (design kept).
    """
    from lpvgen.certificate.lti_bound import lpv_infimum_estimate
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant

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
        if done_lines:  # the design finished; the LMI anchors or the infimum estimate ran out of time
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


def anchor(record: dict) -> float:
    """The LTI anchor of the gap: ``lti_anchor`` (min of sb10dd and the LMI per period, max over
    periods), or the sb10dd ``lti_lower`` of a record from before the LMI anchors."""
    return _number(record.get("lti_anchor", record.get("lti_lower", "nan")))


def certificate_contradictions(record: dict) -> list[str]:
    """What independent numbers contradict a certified γ (empty: none; see the module docstring)."""
    if record.get("exit") != 0:
        return []
    certified = _number(record["gamma_certified"])
    found = []
    if "frozen_sweep" in record:
        for check in record["frozen_sweep"]:
            if not _number(check["gain"]) <= certified * (1 + FROZEN_TOLERANCE):
                found.append(f"frozen loop at h = {check['h']:.6g} s: swept gain {check['gain']} "
                             f"> {certified:.9g}")
    else:  # a record of an earlier run: ab13dd at h_min and h_max against the certificate's 1e-3
        found += [f"frozen {k}: {v}" for k, v in (record.get("frozen_norms") or {}).items()
                  if _number(v) > certified * (1 + 1e-3)]
    if "lti_proved" in record:
        if certified < _number(record["lti_proved"]) * (1 - 1e-9):
            found.append(f"below the proved LTI lower bound {record['lti_proved']}")
        if certified < _number(record["lti_dual"]) * (1 - DUAL_TOLERANCE):
            found.append(f"below the LTI dual estimate {record['lti_dual']}")
    elif certified < _number(record["lti_lower"]) * (1 - ANCHOR_TOLERANCE) and not anchor_loose(record):
        found.append(f"below the sb10dd anchor {record['lti_lower']}")
    return found


def false_certificate(record: dict) -> bool:
    """True if an independent number contradicts the certified γ (:func:`certificate_contradictions`)."""
    return bool(certificate_contradictions(record))


def infimum_estimate(record: dict) -> float:
    """The bound-free γ infimum estimate of the synthesis LMIs (lpvgen.certificate.lti_bound), ``nan`` if
    none.

    Kept only if it is not below the LTI anchor beyond its accuracy (an estimate below a lower bound is
    a solver error, not an estimate).
    """
    value = _number((record.get("infimum") or {}).get("gamma", "nan"))
    lower = _number(record.get("lti_dual", record.get("lti_lower", "nan")))
    return value if not value < lower * (1 - 1e-3) else float("nan")


def _period_anchors(record: dict) -> tuple[str, str]:
    """The h_min and h_max (exact) anchors of a record as text, with the method that gave each."""
    def text(value, method=""):
        return f"{_number(value):.6g}{f' ({method})' if method else ''}"
    if "periods" in record:
        exact = [p for p in record["periods"] if p["model"] == "exact"]
        cells = [text(p["anchor"], p["method"]) for p in exact]
    else:
        exact = [a for a in record.get("anchors", []) if a["model"] == "exact"]
        cells = [text(a["gamma"]) for a in exact]
    cells = cells or ["", ""]
    return cells[0], cells[-1]


def table(records: list[dict]) -> str:
    """The Markdown table of docs/synthesis.md with the totals underneath."""
    import numpy as np

    lines = ["| plant | family | n (P') | γ* h_min | γ* h_max | LTI dual | proved ≥ | γ_inf est. | γ_opt "
             "| γ_certified | frozen max | gap | 1 Lyapunov | numerics | time (s) | outcome |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        low, high = _period_anchors(r)
        reg = " (reg.)" if r.get("regularised") else ""
        cert = r.get("gamma_certified", "")
        gap = lyapunov = numerics = ""
        infimum = infimum_estimate(r)
        if np.isfinite(infimum):
            lyapunov = f"{100 * (infimum / anchor(r) - 1):.2f} %"
        if r.get("exit") == 0:
            gap = f"{100 * (_number(cert) / anchor(r) - 1):.2f} %"
            if np.isfinite(infimum):
                numerics = f"{100 * (_number(cert) / infimum - 1):.2f} %"
        outcome = "certified" if r.get("exit") == 0 else f"exit {r.get('exit')}: {r.get('reason', '')[:90]}"
        if false_certificate(r):
            outcome = "FALSE CERTIFICATE: " + "; ".join(certificate_contradictions(r))[:120]

        def fmt(x):
            return f"{_number(x):.6g}" if x != "" else ""
        solver = (r.get("infimum") or {}).get("solver", "")
        inf_text = f"{infimum:.6g} ({solver})" if np.isfinite(infimum) else ""
        sweep = [_number(c["gain"]) for c in r.get("frozen_sweep", [])]
        frozen = f"{max(sweep):.6g}" if sweep else ""
        lines.append(f"| {r['name']} | {r.get('family', '')} | {r.get('order', '')} | {low}{reg} | {high} | "
                     f"{fmt(r.get('lti_dual', ''))} | {fmt(r.get('lti_proved', ''))} | {inf_text} | "
                     f"{fmt(r.get('gamma_opt', ''))} | {fmt(cert)} | {frozen} | {gap} | {lyapunov} | "
                     f"{numerics} | {_number(r.get('time', float('nan'))):.1f} | {outcome} |")
    lines += ["", totals(records)]
    return "\n".join(lines) + "\n"


def totals(records: list[dict]) -> str:
    """One line: certified, exit 3, timeouts, other; false certificates; median gap to the anchor."""
    import statistics

    certified = [r for r in records if r.get("exit") == 0]
    gaps = [_number(r["gamma_certified"]) / anchor(r) - 1 for r in certified]
    counts = {key: sum(1 for r in records if r.get("exit") == key) for key in (3, 2, 1, "timeout")}
    split = [(infimum_estimate(r), r) for r in certified]
    split = [(value, r) for value, r in split if value == value]
    lyapunov = [value / anchor(r) - 1 for value, r in split]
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
            f"{summary(numerics)} (of which γ_opt/γ_inf − 1 {summary(solver_part)}, the rest the "
            "back-off β and the reconstruction)")


def conditioning_table(names: list[str]) -> str:
    """Spread of the LMI data before/after the state scaling, for every plant (no solver: seconds)."""
    from lpvgen.runtime.errors import LpvgenError
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant
    from lpvgen.synthesis.conditioning import data_conditioning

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
    parser.add_argument("--compare", type=Path, metavar="OLD.jsonl",
                        help="also print how γ_certified and the design time moved against older results")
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

    from item_progress import item  # benchmarks/ is on sys.path when this file runs as a script

    def measure(name):
        with item(name):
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
                  f"γ*={record.get('lti_anchor', record.get('lti_lower', ''))!s:12.12s} "
                  f"γ_cert={record.get('gamma_certified', '')!s:12.12s} "
                  f"γ_inf={(record.get('infimum') or {}).get('gamma', '')!s:12.12s} "
                  f"{record.get('reason', '')[:120]}{flag}", flush=True)
    order = [p.name for p in load_library().library()]
    records = [recorded[n] for n in order if n in recorded]
    Path(args.table).write_text(table(records), encoding="utf-8")
    print(totals(records))
    if args.compare:
        lines = args.compare.read_text(encoding="utf-8").splitlines()
        old = [json.loads(line) for line in lines if line.strip()]
        print(comparison(records, {record["name"]: record for record in old}))
    return 0


def comparison(records: list[dict], old: dict[str, dict]) -> str:
    """γ_certified and design time of ``records`` against the same plants in ``old`` (by name)."""
    lines, moved, unchanged, both, sums = [], [], 0, 0, [0.0, 0.0]
    for record in records:
        before = old.get(record["name"])
        if before is None:
            continue
        new_gamma, old_gamma = record.get("gamma_certified"), before.get("gamma_certified")
        if new_gamma is None or old_gamma is None:
            lines.append(f"{record['name']}: certified before {old_gamma is not None}, "
                         f"now {new_gamma is not None}")
            continue
        both += 1
        sums[0] += before.get("design_time") or 0.0
        sums[1] += record.get("design_time") or 0.0
        change = new_gamma / old_gamma - 1.0
        if abs(change) <= 1e-6:
            unchanged += 1
        else:
            moved.append((abs(change), record["name"], change, old_gamma, new_gamma))
    lines.append(f"certified in both: {both}; γ_certified unchanged to 1e-6 relative: {unchanged}; "
                 f"moved: {len(moved)} ({sum(1 for m in moved if m[2] > 0)} up, "
                 f"{sum(1 for m in moved if m[2] < 0)} down)")
    for _, name, change, before, after in sorted(moved, reverse=True):
        lines.append(f"  {name:10s} {before:.9g} -> {after:.9g} ({100 * change:+.4f} %)")
    lines.append(f"design time summed over those plants: {sums[0]:.1f} s before, {sums[1]:.1f} s now")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
