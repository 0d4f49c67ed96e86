"""Shared pieces of the benchmarks: the spec variants, the staged design run, tables, machine info.

Every benchmark runs from a source tree without installing lpvgen::

    PYTHONPATH=. python benchmarks/<script>.py

(or against an installed lpvgen without ``PYTHONPATH``). Nothing here writes into the
repository: scratch files go to a fresh temporary folder.
"""

import functools
import hashlib
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lpvgen.spec.builder import toml_matrix

ROOT = Path(__file__).resolve().parents[1]

PENDULUM_SPEC = ROOT / "examples" / "t_pendulum" / "design.toml"


# ------------------------------------------------------------------------------------ specs
def pendulum_spec_text(order: int = 2, polytope: str = "reduced") -> str:
    """The paper's pendulum spec (examples/t_pendulum/design.toml) at Taylor order N and polytope kind."""
    text = PENDULUM_SPEC.read_text(encoding="utf-8")
    text, n_order = re.subn(r"(?m)^taylor_order = \d+", f"taylor_order = {order}", text)
    text, n_kind = re.subn(r'(?m)^polytope = "\w+"', f'polytope = "{polytope}"', text)
    if n_order != 1 or n_kind != 1:
        raise RuntimeError(f"{PENDULUM_SPEC}: expected one taylor_order and one polytope line")
    return text


#: Eigenvalues (rad/s) of the random plants, pendulum-like: one unstable real mode, a damped pair,
#: then stable modes spread over a decade. Taken in order, as many as the plant order needs (up to
#: 32; poles appended for larger orders leave the smaller plants unchanged).
RANDOM_PLANT_POLES = (5.0, complex(-4.5, 3.0), -5.2, complex(-2.0, 6.0), -1.0, -12.0,
                      complex(-8.0, 10.0), -3.0, complex(-1.5, 2.5), -20.0, complex(-6.0, 15.0),
                      -0.5, -30.0, complex(-3.5, 4.0), -15.0, -7.0, -25.0, -9.0,
                      complex(-2.5, 8.0), -40.0, complex(-10.0, 12.0), -0.8, complex(-4.0, 20.0))


#: Seed of the random plants (seed 0 at order 8 makes the reconstruction SDP fail with CLARABEL).
PLANT_SEED = 1


def random_plant(n: int, seed: int = PLANT_SEED) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random single-input, two-output plant of order n with the pendulum-like poles above.

    ``A = Q Λ Qᵀ``: ``Λ`` real block diagonal with the first poles of :data:`RANDOM_PLANT_POLES`
    (a pair takes a 2×2 block), ``Q`` a random orthogonal matrix; B (n×1) and C (2×n) Gaussian.
    """
    rng = np.random.default_rng([seed, n])
    blocks, size = [], 0
    for pole in RANDOM_PLANT_POLES:
        if size == n:
            break
        if isinstance(pole, complex) and size + 2 <= n:
            blocks.append(np.array([[pole.real, pole.imag], [-pole.imag, pole.real]]))
            size += 2
        elif not isinstance(pole, complex):
            blocks.append(np.array([[pole]]))
            size += 1
    if size != n:
        raise ValueError(f"cannot make a plant of order {n} from RANDOM_PLANT_POLES")
    from scipy.linalg import block_diag

    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = Q @ block_diag(*blocks) @ Q.T
    return A, rng.standard_normal((n, 1)), rng.standard_normal((2, n))



def random_plant_spec_text(n: int, order: int = 2, polytope: str = "reduced", seed: int = PLANT_SEED) -> str:
    """The pendulum's spec (:func:`pendulum_spec_text`: its sampling, weights and solver) for
    :func:`random_plant` of order n: the name, the [plant] table and the tracked row replaced.

    The tracked signal is the first output ``C[0] x``.
    """
    A, B, C = random_plant(n, seed)
    text = pendulum_spec_text(order, polytope)
    replacements = [
        (r"\A(?:#[^\n]*\n)+", f"# A random plant of order {n} with the pendulum's sampling and weights.\n"),
        (r'(?m)^name = "t_pendulum".*$', f'name = "random_n{n}"'),
        (r"(?ms)^\[plant\]\n.*?(?=^\[sampling\])",
         f"[plant]\nA = {toml_matrix(A)}\nB = {toml_matrix(B)}\nC = {toml_matrix(C)}\n\n"),
        (r"(?m)^tracked = .*$", f"tracked = {toml_matrix(C[:1])}"),
    ]
    for pattern, replacement in replacements:
        text, count = re.subn(pattern, lambda _, r=replacement: r, text)
        if count != 1:
            raise RuntimeError(f"{PENDULUM_SPEC}: expected one match of {pattern!r}")
    return text


# ---------------------------------------------------------------------------- staged design
@dataclass
class StagedDesign:
    """Wall times (s) of each stage of one design, measured around the library calls.

    ``*_solver`` is the time the solver itself reports; ``*_wall`` of a solve stage includes
    cvxpy's canonicalisation (compile) around it. ``synthesis_other`` is the rest of
    :func:`lpvgen.synthesis.lmi.synthesise`: building the cvxpy expressions, balancing and the eigenvalue
    checks of each returned pair. ``cpu`` is the process CPU time of the whole run (all
    threads), less sensitive than wall time to other load on the machine.
    """

    spec: float
    augment: float
    presolve_wall: float
    presolve_solver: float
    gamma_wall: float
    gamma_solver: float
    backoff_wall: float
    backoff_solver: float
    synthesis_other: float
    reconstruct_wall: float
    reconstruct_solver: float
    certificate: float
    num_vertices: int
    augmented_order: int
    controller_order: int
    gamma_opt: float
    gamma_certified: float
    certified: bool
    cpu: float = float("nan")

    @property
    def lmi(self) -> float:
        """Presolve + γ minimisation, as ``Design.timings["lmi"]`` counts it (s)."""
        return self.presolve_wall + self.gamma_wall

    @property
    def synthesis(self) -> float:
        """All of :func:`lpvgen.synthesis.lmi.synthesise` (s)."""
        return self.presolve_wall + self.gamma_wall + self.backoff_wall + self.synthesis_other

    @property
    def total(self) -> float:
        """Spec to certificate (s)."""
        return self.spec + self.augment + self.synthesis + self.reconstruct_wall + self.certificate

    @property
    def solver(self) -> float:
        """Time inside the solver over every SDP (s)."""
        return self.presolve_solver + self.gamma_solver + self.backoff_solver + self.reconstruct_solver


@dataclass
class TimedSynthesis:
    """Spec, augmented plant and LMI solution of one design, with the clock readings around them."""

    spec: object
    augmented: object
    solution: object
    times: tuple[float, float, float, float]  # perf_counter before spec, after spec, augment, synthesis
    cpu_start: float

    def lyapunov(self):
        """The certificate's view of the solution's Lyapunov pair."""
        from lpvgen.certificate.verify import LyapunovData

        dp = self.solution.delta_plant
        return LyapunovData(dp.h_scale, dp.transform, self.solution.R_hat, self.solution.S_hat)


def timed_synthesis(text: str, origin: str = "<benchmark>") -> TimedSynthesis:
    """Parse, augment and solve the LMIs as :func:`lpvgen.pipeline.design.design` does (its first solver)."""
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant
    from lpvgen.synthesis.lmi import LmiOptions, synthesise

    cpu0 = time.process_time()
    t0 = time.perf_counter()
    spec = parse_spec(text, origin)
    t1 = time.perf_counter()
    augmented = build_augmented_plant(spec)
    t2 = time.perf_counter()
    options = LmiOptions(bound=spec.synthesis.lyapunov_bound, backoff=spec.synthesis.backoff)
    try:  # the chain's first solver (CVXOPT-NE above augmented order 13); an older tree: the spec's
        from lpvgen.synthesis.solver_chain import solver_order

        first = solver_order(spec.synthesis, augmented.order)[0]
    except (ImportError, TypeError):
        first = spec.synthesis.solver
    solution = synthesise(augmented, (first,), options, spec.synthesis.time_limit)
    return TimedSynthesis(spec, augmented, solution, (t0, t1, t2, time.perf_counter()), cpu0)


def run_design_stages(text: str, origin: str = "<benchmark>") -> StagedDesign:
    """Run the design pipeline of :func:`lpvgen.pipeline.design.design` stage by stage, timing each.

    It calls the same library functions in the same order with the spec's primary solver (no
    fallback), and returns the times even when the certificate fails (``certified`` False).
    """
    from lpvgen.certificate.verify import certify
    from lpvgen.synthesis.realisation import implemented_controller
    from lpvgen.synthesis.reconstruct import reconstruct

    run = timed_synthesis(text, origin)
    spec, augmented, solution, cpu0 = run.spec, run.augmented, run.solution, run.cpu_start
    t0, t1, t2, t3 = run.times
    recon = reconstruct(solution, time_limit=spec.synthesis.time_limit)
    t4 = time.perf_counter()
    implemented = implemented_controller(recon.vertex_controllers, augmented)
    cert = certify(augmented, recon.vertex_controllers, implemented, run.lyapunov(), max(recon.vertex_gammas),
                   spec.synthesis.certificate_periods)
    t5 = time.perf_counter()

    def stage(name: str, field: str) -> float:
        return sum(float(getattr(r, field) or 0.0) for r in solution.reports if r.stage == name)

    solves = sum(r.wall_time for r in solution.reports)
    return StagedDesign(
        spec=t1 - t0, augment=t2 - t1,
        presolve_wall=stage("presolve", "wall_time"), presolve_solver=stage("presolve", "solve_time"),
        gamma_wall=stage("gamma", "wall_time"), gamma_solver=stage("gamma", "solve_time"),
        backoff_wall=stage("backoff", "wall_time"), backoff_solver=stage("backoff", "solve_time"),
        synthesis_other=(t3 - t2) - solves,
        reconstruct_wall=t4 - t3,
        reconstruct_solver=sum(float(r.solve_time or 0.0) for r in recon.reports),
        certificate=t5 - t4,
        num_vertices=augmented.polytope.num_vertices, augmented_order=augmented.order,
        controller_order=implemented[0].A.shape[0],
        gamma_opt=solution.gamma_opt, gamma_certified=cert.gamma_certified, certified=cert.passed,
        cpu=time.process_time() - cpu0,
    )


# ------------------------------------------------------------------------------------ output
def append_json_line(path: Path | None, record: dict) -> None:
    """Append ``record`` to ``path`` as one JSON line (nothing when ``path`` is None): the rows a long
    benchmark has measured survive its interruption."""
    if path is not None:
        import json

        with Path(path).open("a") as out:
            out.write(json.dumps(record) + "\n")


def table(headers: Sequence[str], rows: Sequence[Sequence[object]], title: str | None = None) -> str:
    """A GitHub-markdown table (it also reads well in a terminal)."""
    cells = [[str(h) for h in headers]] + [[_cell(v) for v in row] for row in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(headers))]
    lines = [] if title is None else [f"### {title}", ""]
    lines.append("| " + " | ".join(c.ljust(w) for c, w in zip(cells[0], widths, strict=True)) + " |")
    lines.append("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for row in cells[1:]:
        lines.append("| " + " | ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) + " |")
    return "\n".join(lines) + "\n"


def _cell(value: object) -> str:
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, float):
        if not np.isfinite(value):
            return str(value)
        return f"{value:.3g}" if abs(value) < 100 else f"{value:.0f}"
    return str(value)


def tool_version(command: Sequence[str]) -> str:
    """First line of ``command`` (e.g. ``["gcc", "--version"]``), or "not installed"."""
    if shutil.which(command[0]) is None:
        return "not installed"
    done = subprocess.run(list(command), capture_output=True, text=True, check=False)
    lines = (done.stdout or done.stderr).strip().splitlines()
    return lines[0] if lines else "?"


def machine_summary() -> str:
    """CPU, cores, memory, load and Python, on a few lines (for the head of each benchmark)."""
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory = "?"
    try:
        kib = int(Path("/proc/meminfo").read_text().split()[1])
        memory = f"{kib / 2**20:.1f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    load = " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    return (f"machine: {cpu}, {os.cpu_count()} logical CPUs, {memory} RAM, load average {load}\n"
            f"python {platform.python_version()} ({sys.executable}), numpy {np.__version__}")


# ---------------------------------------------------------------------------- child processes
@functools.cache
def caches_folder() -> Path:
    """Scratch folder of the child processes' bytecode and template caches (one subfolder per tree)."""
    return Path(tempfile.mkdtemp(prefix="lpvgen-benchmark-caches-"))


def child_environment(tree: Path, **extra: str) -> dict[str, str]:
    """Environment of a child that runs ``tree`` (first on PYTHONPATH) as an installed lpvgen runs.

    pip byte-compiles a package when it installs it, so a user's ``lpvgen`` never compiles its
    sources; a source tree on ``PYTHONPATH`` with ``PYTHONDONTWRITEBYTECODE=1`` (set on the
    benchmark machine) compiles all of lpvgen in every process, about 50 ms. The children keep
    their bytecode in :func:`caches_folder` (``PYTHONPYCACHEPREFIX``; nothing is written into the
    tree) and emit's compiled templates there too (``LPVGEN_CACHE_DIR``). The first run of a command
    fills them: time the fastest of several runs, or warm up first.
    """
    folder = caches_folder() / hashlib.sha256(str(tree.resolve()).encode()).hexdigest()[:12]
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONPYCACHEPREFIX": str(folder / "pyc"),
           "LPVGEN_CACHE_DIR": str(folder / "templates"), **extra}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def scratch_folder(name: str) -> Path:
    """A new empty temporary folder for one benchmark run."""
    import tempfile

    return Path(tempfile.mkdtemp(prefix=f"lpvgen-{name}-"))


def captured_calls(owner: object, name: str, run) -> list[tuple]:
    """The positional arguments of every call of ``owner.name`` while ``run()`` runs.

    The calls still go through to the original, which is restored afterwards.
    """
    captured: list[tuple] = []
    original = getattr(owner, name)

    def capture(*args, **kwargs):
        captured.append(args)
        return original(*args, **kwargs)

    setattr(owner, name, capture)
    try:
        run()
    finally:
        setattr(owner, name, original)
    return captured
