"""The γ cost of giving the C the interval behind instead of the interval ahead (docs/synthesis.md).

For the bundled pendulum and the quick subset of the plant library it designs the standard
(``schedule = "ahead"``) controller and prints:

* γ_certified (the loop with the controller at the interval ahead);
* the worst ℓ2 gain the falsifier of ``tests/switching_falsifier.py`` finds with the controller at the
  interval ahead (must not exceed γ_certified) and at the interval behind (a lower bound of the
  behind loop's gain), over the periodic patterns ``a^j b^k`` of a 5-point period grid, j, k <= 9;
* the γ the any-period proof of ``lpvgen/certificate/schedule_certificate.py`` proves (what a
  ``schedule = "behind"`` design would claim; inf: it proves none) and its wall time.

With ``--mode-dependent`` it prints instead, for the pendulum given the interval behind and the
period switching among M points of the range only (cell centres), the smallest γ of a Lyapunov
matrix that depends on the previous period (``V_k = x_kᵀX(h_(k−1))x_k``: an SDP over M matrices,
one LMI per pair (h_k, h_(k−1)), solved by Clarabel, not proved in numpy): how a mode-dependent
certificate of the behind loop would grow as the set of periods fills the range.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python benchmarks/schedule_cost.py [--pendulum-only]
    OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python benchmarks/schedule_cost.py --mode-dependent
"""

import argparse
import sys
import time
from itertools import combinations
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import switching_falsifier as sf  # noqa: E402  (independent of lpvgen's certificate)
from item_progress import item  # noqa: E402
from plants.library import QUICK, library  # noqa: E402

from lpvgen.certificate.schedule_certificate import certify_any_period  # noqa: E402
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


def row(name: str, text: str) -> str:
    result = design(parse_spec(text))
    augmented = build_augmented_plant(result.spec)
    worst = worst_patterns(result, augmented)
    start = time.perf_counter()
    proof = certify_any_period(augmented, result.synthesis_controller.vertices, result.lyapunov,
                               result.gamma.certified)
    seconds = time.perf_counter() - start
    behind, pattern = worst["behind"]
    runs = []                                  # the pattern as runs "a ms ×j"
    for h in pattern:
        if runs and runs[-1][0] == h:
            runs[-1][1] += 1
        else:
            runs.append([h, 1])
    shown = ", ".join(f"{1e3 * h:.3g}" + (f" ×{count}" if count > 1 else "") for h, count in runs)
    return (f"| {name} | [{1e3 * result.polytope.h_min:.3g}, {1e3 * result.polytope.h_max:.3g}] ms | "
            f"{result.gamma.certified:.4g} | {worst['ahead'][0]:.4g} | {behind:.4g} ({shown}) | "
            f"{proof.gamma:.4g} | {seconds:.1f} |")


def mode_dependent_gamma(result, augmented, points: int) -> float:
    """The smallest γ of a previous-period-dependent X on ``points`` periods (see the module doc).

    The δ-form BRL of step k with ``X_before = X(h_(k−1))`` and ``X_after = X(h_k)`` is the δ-BRL of
    :func:`lpvgen.certificate.exact_lyapunov._delta_brl` with X_after plus ``(X_after − X_before)/h`` on its
    state
    block (``h`` the δ scale): the discrete BRL with two matrices, divided by h.
    """
    from lpvgen.certificate.brl import CongruentBrl, closed_loop
    from lpvgen.certificate.exact_certificate import jacobi_scale
    from lpvgen.certificate.exact_lyapunov import _delta_brl, _options
    from lpvgen.solvers.conic import ConicBuilder, scalar_times, stacked_coefficients
    from lpvgen.solvers.dense_sdp import solve_or_clarabel

    raw = result.synthesis_controller.vertices
    base = CongruentBrl.from_lyapunov(result.lyapunov, raw[0].A.shape[0])
    brl = base if result.lyapunov.exact is None else base.with_lyapunov(result.lyapunov.exact)
    polytope = augmented.polytope
    edges = np.linspace(polytope.h_min, polytope.h_max, points + 1)
    periods = 0.5 * (edges[1:] + edges[:-1])
    scale = jacobi_scale(augmented, raw, brl, result.gamma.certified)
    Pi1, h = brl.Pi1, brl.h_scale
    Pi1_inv = np.linalg.inv(Pi1)
    n2 = Pi1.shape[0]
    rows, cols = np.triu_indices(n2)
    basis = np.zeros((len(rows), n2, n2))
    basis[np.arange(len(rows)), rows, cols] = 1.0
    basis[np.arange(len(rows)), cols, rows] = 1.0
    builder = ConicBuilder()
    X = [builder.symmetric(n2) for _ in periods]
    gamma = builder.scalar()
    for after, h_plant in enumerate(periods):
        plant = augmented.exact_at_period(float(h_plant))
        for before, h_controller in enumerate(periods):
            A, B, C, D = closed_loop(plant, result.synthesis_controller.matrices_at(float(h_controller)))
            A_delta = (brl.S_in @ A @ brl.S_out - np.eye(n2)) / h
            At, Bt, Ct = Pi1_inv @ A_delta @ Pi1, Pi1_inv @ brl.S_in @ B / h, C @ brl.S_out @ Pi1
            s = scale[:n2 + Bt.shape[1] + Ct.shape[0]]
            outer = s[:, None] * s[None, :]
            constant = _delta_brl(np.zeros((n2, n2)), At, Bt, Ct, D, h) * outer
            linear = np.array([_delta_brl(E, At, Bt, Ct, D, h) for E in basis]) * outer[None] - constant[None]
            jump = np.zeros((len(basis), len(s), len(s)))
            jump[:, :n2, :n2] = basis / h
            jump *= outer[None]
            mask = np.diag(np.concatenate([np.zeros(n2), np.ones(len(s) - n2)]) * s**2)
            terms = ([stacked_coefficients(X[after], linear)] if after == before else
                     [stacked_coefficients(X[after], linear + jump), stacked_coefficients(X[before], -jump)])
            builder.lmi(constant, terms + [scalar_times(gamma, -mask)], 1e-9)
    for variable in X:
        builder.lmi(1e-6 * np.eye(n2), [stacked_coefficients(variable, -basis)])
        builder.lmi(-1e4 * np.eye(n2), [stacked_coefficients(variable, basis)])
    solved, _ = solve_or_clarabel(builder.problem([(gamma, 1.0)]), _options("CLARABEL"))
    if solved.x is None or solved.status not in ("optimal", "optimal_inaccurate"):
        return float("inf")
    return float(gamma.value(solved.x)[0, 0])


def _mode_dependent_row(result, augmented, points: int) -> str:
    """The table row of ``points`` periods: the mode-dependent γ and the falsifier's, behind."""
    edges = np.linspace(result.polytope.h_min, result.polytope.h_max, points + 1)
    centres = 0.5 * (edges[1:] + edges[:-1])
    lower = 0.0
    for a, b in combinations(centres, 2):
        for j in REPEATS:
            for k in REPEATS:
                pattern = (a,) * j + (b,) * k
                given = sf.controller_periods(pattern, "behind")
                loops = sf.exact_loops(result, augmented, pattern, given)
                lower = max(lower, sf.hinf_sweep(*sf.lifted(loops)))
    return f"| {points} | {mode_dependent_gamma(result, augmented, points):.4g} | {lower:.4g} |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pendulum-only", action="store_true")
    parser.add_argument("--mode-dependent", action="store_true")
    args = parser.parse_args()
    if args.mode_dependent:
        result = design(parse_spec((ROOT / "examples/t_pendulum/design.toml").read_text()))
        augmented = build_augmented_plant(result.spec)
        print("| periods M | mode-dependent γ (behind, M periods) | falsifier, behind (same M periods) |")
        print("|---|---|---|")
        for points in (2, 3, 5, 9):
            with item(f"mode-dependent, {points} periods"):
                line = _mode_dependent_row(result, augmented, points)
            print(line, flush=True)
        return
    print("| plant | range | γ_certified (ahead) | falsifier, ahead | falsifier, behind (pattern, ms) | "
          "any-period proof γ | proof (s) |")
    print("|---|---|---|---|---|---|---|")
    with item("t_pendulum"):
        line = row("t_pendulum (bundled)", (ROOT / "examples/t_pendulum/design.toml").read_text())
    print(line, flush=True)
    if args.pendulum_only:
        return
    for plant in library():
        if plant.name in QUICK:
            with item(plant.name):
                line = row(plant.name, plant.spec)
            print(line, flush=True)


if __name__ == "__main__":
    main()
