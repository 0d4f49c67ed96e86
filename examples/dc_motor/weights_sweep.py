"""What each tracking weight does on the DC motor: one weight changed at a time from the chosen set.

For each setting it designs the motor (examples/dc_motor/motor.py), then steps the angle reference by
1 rad on the linear motor at h_min and at h_max (constant periods, the controller clamps the voltage at
±12 V) and prints γ_certified, the settling time (5 % band), the overshoot and the peak voltage::

    python examples/dc_motor/weights_sweep.py       # 9 designs, ~2 min on one quiet core

The table is in docs/spec.md, "Choosing weights for a new plant".
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from motor import WEIGHTS, motor_spec  # noqa: E402

import lpvgen  # noqa: E402

CHANGES = [{}, {"M_S": 1.5}, {"M_S": 3.0}, {"eps_S": 0.001}, {"eps_S": 0.1}, {"w_S_max": 5.0},
           {"w_S_max": 20.0}, {"M_U": 5.0}, {"M_U": 80.0}]
DURATION = 8.0  # s, step at t = 0


def step(design: "lpvgen.Design", h: float) -> tuple[float, float, float]:
    analysis = lpvgen.analysis
    run = analysis.simulate(design, profile=analysis.constant_period(h), duration=DURATION,
                            reference=analysis.square_reference(1.0, 2 * DURATION))
    angle = run.y[:, 0]
    settling = analysis.settling_time(run.t, angle, 1.0)
    return settling, max(0.0, angle.max() - 1.0) * 100.0, float(np.abs(run.u).max())


def main() -> int:
    print("| change | γ_certified | settling at h_min (s) | overshoot (%) | peak voltage (V) "
          "| settling at h_max (s) | overshoot (%) | peak voltage (V) |")
    print("|---|---|---|---|---|---|---|---|")
    for change in CHANGES:
        spec = motor_spec({**WEIGHTS, **change})
        try:
            design = lpvgen.design(spec)
        except lpvgen.LpvgenError as error:
            print(f"| {change or 'chosen set'} | {type(error).__name__}: {error} | | | | | | |")
            continue
        cells = [f"{design.gamma.certified:.3f}"]
        for h in (spec.sampling.h_min, spec.sampling.h_max):
            settling, overshoot, peak = step(design, h)
            cells += [f"{settling:.3f}", f"{overshoot:.1f}", f"{peak:.2f}"]
        label = ", ".join(f"{k} = {v:g}" for k, v in change.items()) or "chosen set"
        print(f"| {label} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
