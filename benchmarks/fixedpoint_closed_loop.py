"""Nonlinear pendulum in closed loop: the q31 controller against the floating-point one.

The same closed loop (nonlinear plant, ±0.05 rad square θ reference of period 8 s, 20 s) runs with
the design's float64 controller and with the q31 controller (its Python reference, which the C
equals bit for bit; h to timer ticks at 1 MHz, y to words), under three period profiles: h_min,
h_max, and random switching in [h_min, h_max] (hold 0.5 s). Printed: max |θ_q31 − θ_float|,
max |u_q31 − u_float|, both ISEs and max |θ|. q15 is tried too: its plan is refused for the pendulum
(the proved state error does not fit 16 bits; the message is printed).

    PYTHONPATH=. python benchmarks/fixedpoint_closed_loop.py [--duration 20]
"""

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# the fixed-point pendulum spec of the tests
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "codegen")]


def main() -> int:
    from test_fixed_point import fixed_spec_text

    from lpvgen import analysis as sim
    from lpvgen.analysis.plants import model_plant
    from lpvgen.codegen.fixedpoint.adapter import RealValuedController
    from lpvgen.codegen.fixedpoint.plan import plan_fixed_point
    from lpvgen.codegen.fixedpoint.reference import FixedPointController
    from lpvgen.pipeline.design import design
    from lpvgen.runtime.errors import LpvgenError
    from lpvgen.spec.document import parse_spec

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0)
    args = parser.parse_args()
    made = design(parse_spec(fixed_spec_text()))
    poly = made.polytope
    plan = plan_fixed_point(made.controller, made.spec.signals, 1e6, "q31")
    reference = sim.square_reference(0.05, 8.0)
    profiles = {"h_min": sim.constant_period(poly.h_min), "h_max": sim.constant_period(poly.h_max),
                "random": sim.random_period(poly.h_min, poly.h_max, seed=1)}
    print(f"{'profile':8} {'max|dtheta| rad':>15} {'max|du| N':>11} {'ISE float':>10} {'ISE q31':>10} "
          f"{'max|theta| float':>16} {'max|theta| q31':>14} {'flags q31':>9}")
    for name, profile in profiles.items():
        runs = []
        for controller in (made.controller, RealValuedController(FixedPointController(plan), plan)):
            runs.append(sim.run_loop(model_plant("t_pendulum", linear=False), controller, profile,
                                     args.duration, reference))
        exact, fixed = runs
        count = min(len(exact.t), len(fixed.t))
        theta_e, theta_f = exact.y[:count, 1], fixed.y[:count, 1]
        ise = [float(np.sum((r.y[:count, 1] - r.r[:count, 0]) ** 2 * r.h[:count])) for r in runs]
        print(f"{name:8} {np.max(np.abs(theta_f - theta_e)):15.3g} "
              f"{np.max(np.abs(fixed.u[:count] - exact.u[:count])):11.3g} {ise[0]:10.5g} {ise[1]:10.5g} "
              f"{np.max(np.abs(theta_e)):16.4g} {np.max(np.abs(theta_f)):14.4g} "
              f"{sorted(set(int(f) for f in fixed.flags))!s:>9}")
    try:
        plan_fixed_point(made.controller, made.spec.signals, 1e6, "q15")
        print("q15: planned (unexpected for the pendulum)")
    except LpvgenError as error:
        print(f"q15: refused: {error}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
