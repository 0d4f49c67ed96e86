"""What actuator saturation does to a θ step of the T-pendulum (no anti-windup in the controller).

Designs the bundled example (examples/t_pendulum/design.toml), then runs the nonlinear plant in closed
loop at a constant period with a square θ reference of ±0.05 rad (period 20 s) and looks at the step
from +0.05 to −0.05 rad at t = 10 s, first without limits, then with the force clamped to ±F_max by
the controller (``LPVController.with_output_limits``: the clamp of the generated C). For each case it
prints the largest |u| (N), the share of the step's samples that saturate, the overshoot (% of the
0.1 rad step) and the settling time (5 % band, s after the step).

    python examples/t_pendulum/saturation.py            # ~1 min on one core
"""

import sys
from pathlib import Path

import numpy as np

import lpvgen.analysis as sim
from lpvgen.pipeline.design import design
from lpvgen.spec.document import load_spec

HERE = Path(__file__).resolve().parent
AMPLITUDE, PERIOD, STEP_AT = 0.05, 20.0, 10.0
LIMITS = (None, 0.2, 0.15, 0.12, 0.1)  # N


def step_response(controller, h: float) -> dict:
    plant = sim.model_plant("t_pendulum", linear=False)
    reference = sim.square_reference(AMPLITUDE, PERIOD)
    run = sim.run_loop(plant, controller, sim.constant_period(h), PERIOD, reference,
                       state_limit=1e3)
    after = run.t >= STEP_AT
    theta = run.x[after, 2]
    target = -AMPLITUDE
    if run.diverged:
        return {"max_u": float(np.abs(run.u).max()), "saturated": float("nan"), "overshoot": float("inf"),
                "settling": float("inf")}
    return {
        "max_u": float(np.abs(run.u).max()),
        "saturated": float(np.mean(np.abs(run.u[after, 0]) >= np.abs(run.u).max() * (1 - 1e-12))),
        "overshoot": float(max(0.0, (target - theta.min()) / (2 * AMPLITUDE)) * 100.0),
        "settling": sim.settling_time(run.t[after], theta, target),
    }


def main() -> int:
    result = design(load_spec(HERE / "design.toml"))
    print("| h (ms) | force limit (N) | max abs u (N) | saturated samples after the step | overshoot (%) "
          "| settling time (s) |")
    print("|---|---|---|---|---|---|")
    for h in (result.polytope.h_min, result.polytope.h_max):
        for limit in LIMITS:
            controller = result.controller.with_output_limits(
                ((-limit, limit),) if limit is not None else (None,))
            r = step_response(controller, h)
            saturated = "-" if limit is None else f"{100 * r['saturated']:.1f} %"
            limit_text = "none" if limit is None else f"±{limit:g}"
            print(f"| {h * 1e3:g} | {limit_text} | {r['max_u']:.3f} | {saturated} "
                  f"| {r['overshoot']:.1f} | {r['settling']:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
