"""The fixed-point anti-windup controller in an independent closed loop: |u_fixed − u_exact| measured.

The emitted C (through cffi) drives the plant of the spec, sampled exactly (ZOH by the matrix
exponential of the augmented matrix, computed here with scipy, not with lpvgen) at the period of each
sample, a new period drawn uniformly in [h_min, h_max] at every sample and rounded to the timer's
ticks. The reference of the tracked output is a square wave (levels ±A, the plant's start at rest), so
the actuator saturates after each step. The exact controller (float64, exact α of h = ticks/tick_hz,
its anti-windup seeing its own clamp) reads the same inputs (the words' values). Printed: the largest
|u_fixed − u_exact| before and after the clamp, in the unit and in % of the actuator range
(max − min), the share of samples with the output clamped, and the flags.

    PYTHONPATH=. python benchmarks/fixedpoint_antiwindup_loop.py DESIGN.json --precision q31 \
        --amplitude 30 --half-period 600 --duration 2400
"""

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.linalg import expm


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH of ẋ = Ax + Bu over h: the exponential of [[A, B], [0, 0]]·h."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * h)
    return E[:n, :n], E[:n, n:]


def run(design, precision: str, amplitude: float, half_period: float, duration: float, seed: int = 5):
    """The loop of the module doc; returns a dict of what was measured."""
    from lpvgen.codegen.fixedpoint.c_source import emit_fixed_c
    from lpvgen.codegen.fixedpoint.cffi_build import build_fixed_controller
    from lpvgen.codegen.fixedpoint.plan import plan_fixed_point
    from lpvgen.synthesis.controller import LPVController

    spec, controller = design.spec, design.controller
    plan = plan_fixed_point(controller, spec.signals, spec.sampling.tick_hz, precision)
    with tempfile.TemporaryDirectory() as scratch:
        emit_fixed_c(plan, controller, Path(scratch) / "c", prefix="loop", signals=spec.signals)
        fixed = build_fixed_controller(Path(scratch) / "c", "loop")
    exact = LPVController(controller.polytope, controller.vertices, controller.input_names,
                          controller.output_names, controller.output_limits,
                          anti_windup=controller.anti_windup)
    A, B, C = spec.plant.A, spec.plant.B, spec.plant.C
    M = spec.problem.tracked
    limits = np.array([pair for pair in controller.output_limits])
    span = limits[:, 1] - limits[:, 0]
    rng = np.random.default_rng(seed)
    poly = controller.polytope
    tick_hz = float(spec.sampling.tick_hz)
    lo, hi = int(np.ceil(poly.h_min * tick_hz)), int(np.floor(poly.h_max * tick_hz))
    y_frac = np.array([f.frac for f in plan.y_formats])
    u_lsb = np.array([f.lsb for f in plan.u_formats])
    x = np.zeros(A.shape[0])
    t, worst, worst_clamped, clamped, flags, steps, cache = 0.0, 0.0, 0.0, 0, 0, 0, {}
    while t < duration:
        ticks = int(rng.integers(lo, hi + 1))
        h = ticks / tick_hz
        r = amplitude * (1.0 if int(t // half_period) % 2 == 0 else -1.0) * np.ones(M.shape[0])
        y = np.concatenate([r, C @ x])
        words = np.clip(np.rint(np.ldexp(y, y_frac)), plan.word.word_min, plan.word.word_max).astype(np.int64)
        values = np.ldexp(words.astype(float), -y_frac)
        fixed.set_period_ticks(ticks)
        u_words = fixed.step(words)
        u_fixed = u_words * u_lsb
        exact.set_period(h)
        u_exact_raw = exact.output_unclamped(values)
        u_exact = exact.output(values)
        exact.update(values)
        # the C's unclamped word is not exposed: the clamped outputs are compared, and where neither
        # is clamped that is the unclamped difference
        worst_clamped = max(worst_clamped, float(np.max(np.abs(u_fixed - u_exact) / span)))
        inside = np.all((u_exact_raw > limits[:, 0]) & (u_exact_raw < limits[:, 1]))
        if inside:
            worst = max(worst, float(np.max(np.abs(u_fixed - u_exact_raw) / span)))
        clamped += int(not inside)
        flags |= int(fixed.flags)
        if ticks not in cache:
            cache[ticks] = zoh(A, B, h)
        Ad, Bd = cache[ticks]
        x = Ad @ x + Bd @ u_fixed
        t += h
        steps += 1
    return {"plan": plan, "steps": steps, "worst_unclamped": worst, "worst_clamped": worst_clamped,
            "clamped_share": clamped / steps, "flags": flags, "span": span}


def main() -> int:
    from lpvgen.artifact.design_record import Design

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("design")
    parser.add_argument("--precision", default="q31", choices=["q31", "q15"])
    parser.add_argument("--amplitude", type=float, default=30.0)
    parser.add_argument("--half-period", type=float, default=600.0)
    parser.add_argument("--duration", type=float, default=2400.0)
    args = parser.parse_args()
    result = run(Design.load(args.design), args.precision, args.amplitude, args.half_period, args.duration)
    plan, span = result["plan"], result["span"]
    print(f"{args.precision}: {result['steps']} samples, output clamped at "
          f"{100 * result['clamped_share']:.1f} % of them, flags {result['flags']}")
    print(f"max |u_fixed - u_exact| (samples where u_exact is not clamped) = "
          f"{result['worst_unclamped'] * span[0]:.4g} ({100 * result['worst_unclamped']:.3g} % of the range)")
    print(f"max |sat(u_fixed) - sat(u_exact)| = {result['worst_clamped'] * span[0]:.4g} "
          f"({100 * result['worst_clamped']:.3g} % of the range)")
    print(f"proved |u_fixed - u_exact| <= {float(plan.error_output[0]):.4g} "
          f"({100 * float(plan.error_output[0]) / span[0]:.3g} % of the range)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
