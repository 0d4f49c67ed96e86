"""Where design time goes, against the solver's own time: targets, stages, explicit vs SDP, scaling.

Every design runs in a fresh Python process (``--child``), so that its wall time, CPU time
(user + system, ``os.wait4``) and peak resident memory (``ru_maxrss``) are its own. The child
times each library call of :func:`lpvgen.pipeline.design.design` (spec, augment, presolve, γ, back-off,
reconstruct, certificate) and sums the solve times the solvers themselves report (the exact
certificate's fresh-Lyapunov SDP included: ``certificate.exact.solver_time``).

Rows:

1. targets: ``lpvgen design`` on the pendulum end to end (N = 2, reduced) against
   1.0 s and against 2.5 × its solver time + import time; ``lpvgen --version`` and ``import
   lpvgen``; ``lpvgen emit`` from design.json; full box N = 4 / 6; plant order 16 and 32;
   peak memory;
2. the stage breakdown and the solver's share of every configuration;
3. the explicit reconstruction against the per-vertex SDP on the same Lyapunov pair (same
   process), up to ``--sdp-max-order``;
4. the scaling table: plant order 4, 8, 16, 24, 32 (reduced N = 2, 3 vertices) and the pendulum
   with 3 to 64 vertices (reduced and full box), with wall, CPU, solver, memory and γ.

With ``--before TREE`` (a checkout of an older lpvgen, e.g. ``git worktree add /tmp/before
c2db1f9``) each CLI row and each design up to ``--before-max-order`` also runs with that tree
first on ``PYTHONPATH``, interleaved with this one, so that before and after see the same load.
The machine is shared: each row prints the 1-minute load average when it ran, and CPU time,
which depends less on the load than wall time.

Run::

    PYTHONPATH=. python benchmarks/design_cost.py [--before TREE] [--quick]
"""

import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import (
    PENDULUM_SPEC,
    ROOT,
    child_environment,
    machine_summary,
    pendulum_spec_text,
    random_plant_spec_text,
    table,
    timed_synthesis,
)
from item_progress import item

END_TO_END_TARGET_S = 1.0
SOLVER_FACTOR_TARGET = 2.5
VERSION_TARGET_S = 0.3
EMIT_TARGET_S = 0.5
#: Wall-time targets (s) of configurations.
DESIGN_TARGETS = {"pendulum N=4 full": 3.0, "pendulum N=6 full": 6.0, "random n=16": 6.0, "random n=32": 60.0}
MEMORY_TARGET_MB = 2048.0
#: What ``lpvgen design`` imports (slycot and the solver are imported when the design runs).
DESIGN_IMPORTS = ("import lpvgen.cli.main, lpvgen.cli.commands, lpvgen.cli.commands_analysis, "
                  "lpvgen.pipeline.design, lpvgen.spec.document, slycot, clarabel")


def design_imports(tree: Path) -> str:
    """:data:`DESIGN_IMPORTS`, with cvxpy for a tree that drives Clarabel through it (no
    lpvgen/solvers/conic.py).

    Since Clarabel is called directly, the pendulum's ``lpvgen design`` never imports cvxpy
    (tests/test_imports.py), so counting its ~0.6 s would loosen the 2.5 × solver + imports bound.
    """
    direct = (tree / "lpvgen" / "solvers" / "conic.py").exists()
    return DESIGN_IMPORTS if direct else DESIGN_IMPORTS + ", cvxpy"


# ------------------------------------------------------------------------------------ child
def config_text(config: str) -> str:
    """Spec text of a configuration name: ``pendulum N=<N> <reduced|full> [beta=<β>]`` or
    ``random n=<n>``."""
    kind, *words = config.split(" ")
    if kind != "pendulum":
        return random_plant_spec_text(int(words[0].split("=")[1]))
    text = pendulum_spec_text(int(words[0].split("=")[1]), words[1])
    if len(words) > 2:
        text = text.replace("[synthesis]\n", f"[synthesis]\nbackoff = {float(words[2].split('=')[1])!r}\n")
    return text


def run_child(config: str, compare_sdp: bool) -> dict:
    """One design, stage by stage (the calls of ``lpvgen.pipeline.design.design``, primary solver only)."""
    import inspect
    import resource

    from lpvgen.synthesis import lmi
    from lpvgen.synthesis.realisation import implemented_controller
    from lpvgen.synthesis.reconstruct import reconstruct

    if not getattr(lmi, "DIRECT_SOLVERS", ()):  # an older tree drives Clarabel through cvxpy
        import cvxpy  # noqa: F401  (imported before the clock starts: imports are measured apart)
    solver_calls = _count_direct_solves()
    from lpvgen.certificate.verify import certify

    has_methods = "method" in inspect.signature(reconstruct).parameters  # False on an older tree
    run = timed_synthesis(config_text(config), config)
    spec, augmented, solution, lyapunov = run.spec, run.augmented, run.solution, run.lyapunov()
    t0, t1, t2, t3 = run.times

    def reconstruct_and_certify(method: str | None) -> dict:
        start = time.perf_counter()
        kwargs = {"method": method} if method else {}
        recon = reconstruct(solution, time_limit=spec.synthesis.time_limit, **kwargs)
        middle = time.perf_counter()
        cert = certify(augmented, recon.vertex_controllers,
                       implemented_controller(recon.vertex_controllers, augmented), lyapunov,
                       max(recon.vertex_gammas), spec.synthesis.certificate_periods)
        return {"reconstruct": middle - start, "certificate": time.perf_counter() - middle,
                "reconstruct_solver": sum(float(r.solve_time or 0.0) for r in recon.reports),
                "exact_solver": float(cert.exact.get("solver_time", 0.0)),
                "fresh_method": cert.exact.get("fresh_method"),
                "methods": list(getattr(recon, "methods", ())) or ["sdp"] * len(recon.vertex_gammas),
                "gamma_certified": cert.gamma_certified, "certified": cert.passed}

    default = reconstruct_and_certify(None)  # what `lpvgen design` does
    default["all_solver"] = sum(solver_calls)  # every direct Clarabel solve, the fresh SDP's included
    wall = time.perf_counter() - t0
    cpu = time.process_time() - run.cpu_start
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    explicit = reconstruct_and_certify("explicit") if compare_sdp and has_methods else None
    sdp = reconstruct_and_certify("sdp") if compare_sdp and has_methods else None

    def stage(name: str, field: str) -> float:
        return sum(float(getattr(r, field) or 0.0) for r in solution.reports if r.stage == name)

    solves = sum(r.wall_time for r in solution.reports)
    return {
        "config": config, "spec": t1 - t0, "augment": t2 - t1,
        "presolve": stage("presolve", "wall_time"), "gamma": stage("gamma", "wall_time"),
        "backoff": stage("backoff", "wall_time"), "synthesis_other": (t3 - t2) - solves,
        "lmi_solver": sum(float(r.solve_time or 0.0) for r in solution.reports),
        "default": default, "explicit": explicit, "sdp": sdp, "wall": wall, "cpu": cpu,
        "peak_mb": peak_kb / 1024.0,
        "vertices": augmented.polytope.num_vertices, "augmented_order": augmented.order,
        "gamma_opt": solution.gamma_opt,
    }


def _count_direct_solves() -> list[float]:
    """Wrap ``lpvgen.solvers.conic.solve`` (if this tree has it) to collect every solve time Clarabel reports.

    ``Design.timings["solver"]`` counts the synthesis and reconstruction solves; this also sees the
    fresh-Lyapunov SDP of the exact-plant certificate. An older tree (cvxpy) gives an empty list.
    """
    times: list[float] = []
    try:
        from lpvgen.solvers import conic
    except ImportError:
        return times
    solve = conic.solve

    def counted(*args, **kwargs):
        result = solve(*args, **kwargs)
        times.append(float(result.solve_time or 0.0))
        return result

    conic.solve = counted
    return times


# ----------------------------------------------------------------------------------- parent
def run_process(command: list[str], tree: Path, cwd: Path | None = None) -> tuple[float, float, float, str]:
    """(wall s, CPU s, peak MB, stdout) of ``command`` with ``tree`` first on PYTHONPATH.

    The child runs as an installed lpvgen does, with bytecode (:func:`common.child_environment`).
    It runs in ``cwd``, by default the temporary folder: ``python -c`` puts the working folder
    first on sys.path, and the repository root would shadow ``tree``.
    """
    env = child_environment(tree)
    cwd = cwd or Path(tempfile.gettempdir())
    start = time.perf_counter()
    with tempfile.TemporaryFile() as out:
        process = subprocess.Popen(command, env=env, cwd=cwd, stdout=out, stderr=subprocess.PIPE)
        _, status, usage = os.wait4(process.pid, 0)
        wall = time.perf_counter() - start
        out.seek(0)
        text = out.read().decode()
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(command)} failed: {process.stderr.read().decode()[-500:]}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, text


def design_in_child(config: str, tree: Path, compare_sdp: bool) -> dict:
    load = os.getloadavg()[0]
    command = [sys.executable, str(Path(__file__).resolve()), "--child", config]
    if compare_sdp:
        command.append("--compare-sdp")
    wall, cpu, peak, text = run_process(command, tree)
    result = json.loads(text.strip().splitlines()[-1])
    result.update({"process_wall": wall, "process_cpu": cpu, "process_peak_mb": peak, "load": load})
    return result


def median_design(config: str, tree: Path, compare_sdp: bool, runs: int) -> dict:
    """The run of median wall time among ``runs`` child runs of ``config`` (all its stages from that run).

    The machine's noise moves one run by ±20-30 %; the scaling rows divide by the first row, so one
    slow or fast base run moves every ratio. ``runs`` counts the runs in the row (``design runs``)."""
    results = [design_in_child(config, tree, compare_sdp) for _ in range(runs)]
    ok = sorted((r for r in results if "error" not in r), key=lambda r: r["wall"])
    chosen = ok[(len(ok) - 1) // 2] if ok else results[0]
    chosen["design_runs"] = runs
    chosen["walls"] = [round(r["wall"], 3) for r in results]
    return chosen


def best_cli(trees: dict[str, Path], arguments: list[str], runs: int, folder: Path) -> dict:
    """Min over ``runs`` of ``python -m lpvgen <arguments>`` per tree, interleaved; with CPU, memory."""
    best = {label: None for label in trees}
    for _ in range(runs):
        for label, tree in trees.items():
            load = os.getloadavg()[0]
            wall, cpu, peak, _ = run_process([sys.executable, "-m", "lpvgen", *arguments], tree, folder)
            if best[label] is None or wall < best[label][0]:
                best[label] = (wall, cpu, peak, load)
    return best


def python_wall(statement: str, tree: Path, runs: int) -> float:
    return min(run_process([sys.executable, "-c", statement], tree)[0] for _ in range(runs))


def solver_time_of(design_json: Path) -> float:
    """Every solve time the solver reported in the design: ``timings.solver``, which counts the exact
    certificate's fresh-Lyapunov SDP too; the sum of ``solver.reports`` (the synthesis and the
    reconstruction only) on a tree whose design.json has no ``timings.solver``."""
    data = json.loads(design_json.read_text())
    if "solver" in data.get("timings", {}):
        return float(data["timings"]["solver"])
    return sum(float(r["solve_time"] or 0.0) for r in data["solver"]["reports"])


def warm_up(trees: dict[str, Path], folder: Path) -> None:
    """Fill each tree's bytecode and template caches (:func:`common.child_environment`) before anything
    is timed: a pendulum design and its emit through the CLI, and the modules only larger designs import."""
    modules = ("cvxopt.solvers", "lpvgen.solvers.structured_synthesis", "lpvgen.solvers.congruence_sdp",
               "lpvgen.synthesis.explicit")
    statement = ("import importlib\nfor name in " + repr(modules) + ":\n    try:\n"
                 "        importlib.import_module(name)\n    except ImportError:\n        pass")
    for label, tree in trees.items():
        out = folder / f"warm-up-{label}.json"
        python = [sys.executable, "-m", "lpvgen"]
        run_process([*python, "design", str(PENDULUM_SPEC), "-o", str(out)], tree, folder)
        run_process([*python, "emit", str(out), "-o", str(folder / f"warm-up-{label}")], tree, folder)
        run_process([sys.executable, "-c", statement], tree, folder)


def cli_rows(trees: dict[str, Path], runs: int, folder: Path) -> tuple[list, dict]:
    """The CLI targets: design end to end, --version, import lpvgen, emit."""
    rows, facts = [], {}
    warm_up(trees, folder)
    start = {label: python_wall("pass", tree, runs) for label, tree in trees.items()}
    imports = {label: python_wall(design_imports(tree), tree, runs) - start[label]
               for label, tree in trees.items()}
    designs = {}
    for label in trees:
        designs[label] = folder / f"design-{label}.json"
    best = {label: None for label in trees}
    solver = {}
    for i in range(runs):
        for label, tree in trees.items():
            load = os.getloadavg()[0]
            out = folder / f"design-{label}-{i}.json"
            wall, cpu, peak, _ = run_process([sys.executable, "-m", "lpvgen", "design", str(PENDULUM_SPEC),
                                              "-o", str(out)], tree, folder)
            if best[label] is None or wall < best[label][0]:
                best[label] = (wall, cpu, peak, load)
                solver[label] = solver_time_of(out)
                out.replace(designs[label])
    for label in trees:
        wall, cpu, peak, load = best[label]
        allowance = SOLVER_FACTOR_TARGET * solver[label] + imports[label]
        rows.append([f"`lpvgen design` pendulum N=2 reduced ({label})", f"{wall:.2f}", f"{cpu:.2f}",
                     f"{peak:.0f}", f"{load:.1f}",
                     f"solver {solver[label]:.3f}, imports {imports[label]:.2f}",
                     f"≤ {END_TO_END_TARGET_S} and ≤ {allowance:.2f}",
                     wall <= END_TO_END_TARGET_S and wall <= allowance])
        facts[label] = {"design_wall": wall, "solver": solver[label], "imports": imports[label],
                        "start": start[label]}
    for name, arguments, target in (("`lpvgen --version`", ["--version"], VERSION_TARGET_S),):
        for label, (wall, cpu, peak, load) in best_cli(trees, arguments, runs, folder).items():
            rows.append([f"{name} ({label})", f"{wall:.3f}", f"{cpu:.3f}", f"{peak:.0f}", f"{load:.1f}",
                         f"interpreter start {start[label]:.3f}", f"≤ {target}", wall <= target])
    for label, tree in trees.items():
        wall = python_wall("import lpvgen", tree, runs)
        rows.append([f"`import lpvgen` ({label})", f"{wall:.3f}", "", "", f"{os.getloadavg()[0]:.1f}",
                     f"interpreter start {start[label]:.3f}", f"≤ {VERSION_TARGET_S}",
                     wall <= VERSION_TARGET_S])
    for label, tree in trees.items():
        emit_best = None
        for i in range(runs):
            load = os.getloadavg()[0]
            wall, cpu, peak, _ = run_process([sys.executable, "-m", "lpvgen", "emit", str(designs[label]),
                                              "-o", str(folder / f"emit-{label}-{i}")], tree, folder)
            if emit_best is None or wall < emit_best[0]:
                emit_best = (wall, cpu, peak, load)
        wall, cpu, peak, load = emit_best
        rows.append([f"`lpvgen emit` from design.json ({label})", f"{wall:.3f}", f"{cpu:.3f}", f"{peak:.0f}",
                     f"{load:.1f}", f"interpreter start {start[label]:.3f}", f"≤ {EMIT_TARGET_S}",
                     wall <= EMIT_TARGET_S])
    return rows, facts


def failed_rows(results: list[dict]) -> list:
    """Designs that raised: wall, CPU and memory until the error, and the error."""
    return [[r["label"], r["config"], f"{r['wall']:.1f}", f"{r['cpu']:.1f}", f"{r['process_peak_mb']:.0f}",
             f"{r['load']:.1f}", r["error"]] for r in results if "error" in r]


def solver_total(r: dict) -> float:
    """Every solve time the solver reported in a design, the fresh SDP's included (an older tree
    does not report that one: it is seen there only when it ran on Clarabel, through conic.solve)."""
    d = r["default"]
    own = r["lmi_solver"] + d["reconstruct_solver"] + d.get("exact_solver", 0.0)
    return max(own, d.get("all_solver", 0.0))


def stage_rows(results: list[dict]) -> list:
    rows = []
    for r in results:
        d = r["default"]
        solver = solver_total(r)
        rows.append([r["label"], r["config"], r["vertices"], r["augmented_order"],
                     f"{r['spec'] + r['augment']:.3f}",
                     f"{r['presolve']:.2f}", f"{r['gamma']:.2f}", f"{r['backoff']:.2f}",
                     f"{r['synthesis_other']:.2f}", f"{d['reconstruct']:.3f}", f"{d['certificate']:.2f}",
                     f"{r['wall']:.2f}", f"{solver:.2f}", f"{solver / r['wall']:.0%}", f"{r['cpu']:.2f}",
                     f"{r['process_wall']:.2f}", f"{r['peak_mb']:.0f}", f"{r['load']:.1f}"])
    return rows


def comparison_rows(results: list[dict]) -> list:
    rows = []
    for r in results:
        e, s = r["explicit"], r["sdp"]
        if s is None:
            continue
        rows.append([r["config"], r["vertices"], f"{e['reconstruct']:.3f}", f"{s['reconstruct']:.2f}",
                     f"{s['reconstruct_solver']:.2f}", f"{s['reconstruct'] / e['reconstruct']:.0f}",
                     "".join("e" if m == "explicit" else "s" for m in e["methods"]),
                     f"{e['gamma_certified']:.10g}", f"{s['gamma_certified']:.10g}",
                     f"{e['gamma_certified'] / s['gamma_certified'] - 1:+.1e}", e["certified"],
                     s["certified"]])
    return rows


def scaling_rows(results: list[dict]) -> list:
    rows = []
    base = results[0]

    solver_of = solver_total

    base_rest = base["wall"] - solver_of(base)
    for r in results:
        solver = solver_of(r)
        rows.append([r["config"], r["augmented_order"], r["vertices"], f"{r['wall']:.2f}", f"{r['cpu']:.2f}",
                     f"{solver:.2f}", f"{r['wall'] - solver:.2f}", f"{r['wall'] / base['wall']:.1f}",
                     f"{solver / solver_of(base):.1f}", f"{(r['wall'] - solver) / base_rest:.1f}",
                     f"{r['peak_mb']:.0f}", f"{r['gamma_opt']:.6g}",
                     f"{r['default']['gamma_certified']:.6g}", r["default"]["certified"], f"{r['load']:.1f}"])
    return rows


def growth_line(results: list[dict], size: str) -> str:
    """The least-squares slopes of log(wall − solver) and log(solver) against log(size) over the rows.

    A slope is the exponent p of cost ∝ size^p fitted to all rows at once, so one noisy row (the
    first, which every ratio column divides by) moves it less than it moves the ratios."""
    sizes = np.log([float(r[size]) for r in results])
    own = np.log([max(r["wall"] - solver_total(r), 1e-9) for r in results])
    solver = np.log([max(solver_total(r), 1e-9) for r in results])
    if len(results) < 2 or np.ptp(sizes) == 0:
        return ""
    slope_own, slope_solver = np.polyfit(sizes, own, 1)[0], np.polyfit(sizes, solver, 1)[0]
    runs = results[0].get("design_runs", 1)
    return (f"Fitted growth over {len(results)} rows against {size.replace('_', ' ')} (log-log least "
            f"squares; each row the median of {runs} run(s)): wall − solver ∝ size^{slope_own:.2f}, solver ∝ "
            f"size^{slope_solver:.2f}: the pipeline's own cost grows "
            f"{'no faster' if slope_own <= slope_solver else 'faster'} than the solver's.\n")


def target_rows(results: list[dict]) -> list:
    rows = []
    for r in results:
        target = DESIGN_TARGETS.get(r["config"])
        if target is None or r["label"] != "after":
            continue
        if "error" in r:
            rows.append([f"design {r['config']}", f"{r['process_wall']:.2f}", f"{r['process_cpu']:.2f}",
                         f"{r['process_peak_mb']:.0f}", f"{r['load']:.1f}", f"failed: {r['error'][:60]}",
                         f"≤ {target}", False])
            continue
        # The design's own times (spec to certificate, imports excluded): the process totals also
        # hold the SDP comparison that follows it.
        solver = solver_total(r)
        rows.append([f"design {r['config']}", f"{r['wall']:.2f}", f"{r['cpu']:.2f}",
                     f"{r['peak_mb']:.0f}", f"{r['load']:.1f}", f"solver {solver:.2f}", f"≤ {target}",
                     r["wall"] <= target and r["default"]["certified"]])
    peak = max((r["peak_mb"] for r in results if r["label"] == "after"), default=0.0)  # failed ones too
    rows.append(["peak memory of any design above (after)", "", "", f"{peak:.0f}", "", "MB",
                 f"< {MEMORY_TARGET_MB:.0f} MB", peak < MEMORY_TARGET_MB])
    return rows


#: The configurations of the README's γ table and of the β table of docs/synthesis.md.
GAMMA_TABLE = ("pendulum N=2 full", "pendulum N=2 reduced", "pendulum N=4 full", "pendulum N=4 reduced",
               *(f"pendulum N=2 reduced beta={b}" for b in (0.001, 0.003, 0.03, 0.1)))


def gamma_table_rows(results: list[dict]) -> list:
    rows = []
    for r in results:
        e, s = r["explicit"], r["sdp"]
        rows.append([r["config"], f"{r['gamma_opt']:.7g}", f"{e['gamma_certified']:.10g}",
                     f"{s['gamma_certified']:.10g}",
                     f"{e['gamma_certified'] / s['gamma_certified'] - 1:+.1e}",
                     "".join("e" if m == "explicit" else "s" for m in e["methods"]), e["certified"]])
    return rows


def configurations(quick: bool) -> tuple[list[str], list[str]]:
    """(scaling over plant order, scaling over vertices)."""
    if quick:
        return ["random n=4", "random n=8"], ["pendulum N=2 reduced", "pendulum N=4 full"]
    orders = [f"random n={n}" for n in (4, 8, 16, 24, 32)]
    vertices = [f"pendulum N={N} reduced" for N in (2, 4, 6)] + [f"pendulum N={N} full" for N in range(2, 7)]
    return orders, vertices


#: The pendulum configurations also run with ``--before`` (the targets' rows).
BEFORE_PENDULUM = ("pendulum N=2 reduced", "pendulum N=4 full", "pendulum N=6 full")


def order_of(config: str) -> int:
    return int(config.split("n=")[1]) if config.startswith("random") else 4


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--compare-sdp", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--before", type=Path, help="an older lpvgen tree to run side by side")
    parser.add_argument("--before-max-order", type=int, default=16,
                        help="largest plant order run with --before (its SDP reconstruction is slow)")
    parser.add_argument("--sdp-max-order", type=int, default=16,
                        help="largest plant order where the SDP reconstruction is compared (default 16)")
    parser.add_argument("--runs", type=int, default=3, help="runs of each CLI command (the fastest is shown)")
    parser.add_argument("--design-runs", type=int, default=1,
                        help="child runs of each design; the run of median wall time is shown (default 1)")
    parser.add_argument("--quick", action="store_true", help="a few small configurations only")
    parser.add_argument("--only", nargs="+", metavar="CONFIG",
                        help='only these designs, e.g. "pendulum N=6 full" "random n=16"')
    parser.add_argument("--no-compare", action="store_true",
                        help="skip the explicit-against-SDP comparison (saves its CPU)")
    parser.add_argument("--gamma-table", action="store_true",
                        help="only γ_certified, explicit against SDP, of the documented γ tables")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    if args.child:
        start, cpu = time.perf_counter(), time.process_time()
        try:
            result = run_child(args.child, args.compare_sdp)
        except Exception as error:  # noqa: BLE001 - a failed design is a row of the tables, not a crash
            import resource

            result = {"config": args.child, "error": f"{type(error).__name__}: {error}"[:300],
                      "wall": time.perf_counter() - start, "cpu": time.process_time() - cpu,
                      "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
        print(json.dumps(result))
        return 0
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI sets it; inherited by children
    if args.gamma_table:
        results = [design_in_child(config, ROOT, True) for config in GAMMA_TABLE]
        print(table(["config", "γ_opt", "γ_certified explicit", "γ_certified SDP", "relative", "vertices",
                     "certified"], gamma_table_rows(results),
                    "γ of the README and docs/synthesis.md tables: explicit reconstruction against the SDP"))
        return 0
    trees = {"after": ROOT}
    if args.before is not None:
        trees = {"before": args.before.resolve(), "after": ROOT}
    folder = Path(tempfile.mkdtemp(prefix="lpvgen-design-cost-"))
    print(machine_summary(), file=sys.stderr)
    print(f"scratch folder {folder}", file=sys.stderr)
    with item("CLI rows"):
        cli, facts = cli_rows(trees, args.runs, folder)
    orders, vertices = configurations(args.quick)
    if args.only:
        orders = [c for c in args.only if c.startswith("random")]
        vertices = [c for c in args.only if not c.startswith("random")]
    results = []
    for config in orders + vertices:
        for label, tree in trees.items():
            if label == "before" and (order_of(config) > args.before_max_order or (
                    config.startswith("pendulum") and config not in BEFORE_PENDULUM and not args.only)):
                continue
            compare = label == "after" and order_of(config) <= args.sdp_max_order and not args.no_compare
            with item(f"{config} ({label})"):
                result = median_design(config, tree, compare, args.design_runs)
            result["label"] = label
            results.append(result)

    failed = [r for r in results if "error" in r]
    results = [r for r in results if "error" not in r]
    print(machine_summary())
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}; trees: "
          + ", ".join(f"{k} = {v}" for k, v in trees.items()) + "\n")
    target_headers = ["measure", "wall (s)", "CPU (s)", "peak MB", "load", "measured alongside", "target",
                      "met"]
    print(table(target_headers, cli + target_rows(results + failed),
                "Targets (min of the CLI runs; one run per design)"))
    print(table(["tree", "config", "r", "n aug", "spec+augment", "presolve", "gamma", "backoff",
                 "synth. other", "reconstruct", "certificate", "total", "solver", "solver share", "CPU",
                 "process wall", "peak MB", "load"], stage_rows(results),
                "Stages (s, in the child process, imports excluded; process wall includes them)"))
    print(table(["config", "r", "explicit (s)", "SDP (s)", "of it solver", "SDP / explicit", "vertices",
                 "γ_certified explicit", "γ_certified SDP", "relative", "explicit certified",
                 "SDP certified"], comparison_rows([r for r in results if r["label"] == "after"]),
                "Reconstruction: explicit (e) or SDP fallback (s) per vertex, against the SDP everywhere"))
    if failed:
        print(table(["tree", "config", "wall (s)", "CPU (s)", "peak MB", "load", "error"],
                    failed_rows(failed), "Designs that failed"))
    after = [r for r in results if r["label"] == "after"]
    for title, group in (("plant order (reduced N = 2)", orders), ("vertices (pendulum)", vertices)):
        chosen = [r for r in after if r["config"] in group]
        if not chosen:
            continue
        print(table(["config", "n aug", "r", "wall (s)", "CPU (s)", "solver (s)", "wall − solver",
                     "wall / first", "solver / first", "(wall − solver) / first", "peak MB", "γ_opt",
                     "γ_certified", "certified", "load"], scaling_rows(chosen), f"Scaling over {title}"))
        print(growth_line(chosen, "vertices" if group is vertices else "augmented_order"))
    print(json.dumps({"cli": facts, "designs": results + failed}, indent=1), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
