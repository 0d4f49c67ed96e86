"""A DC motor position servo written through the Python API: spec, design, C, figures.

The motor: armature voltage u (V, ±12 V), angle θ and speed ω measured,
``dω/dt = −ω/τ + (K/τ)·u`` with τ = 0.05 s and K = 20 rad/s/V; the angle is tracked. The sampling
period may vary in [0.5, 5] ms. Run from the repository root::

    python examples/dc_motor/motor.py            # ~30 s: writes examples/dc_motor/design.toml,
                                                 # build/dc_motor/{design.json, c/}, figures/

It is also a notebook: each block below runs on its own after the previous ones.
"""

from pathlib import Path

import control
import numpy as np

import lpvgen

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
TAU, GAIN = 0.05, 20.0  # s, rad/s/V

#: The weights chosen in docs/spec.md, "Choosing weights for a new plant".
WEIGHTS = {"M_S": 2.0, "eps_S": 0.01, "w_S_max": 10.0, "M_U": 20.0}


def motor_spec(weights: dict = WEIGHTS) -> lpvgen.Spec:
    """The motor's spec, built in Python."""
    plant = control.ss([[0.0, 1.0], [0.0, -1.0 / TAU]], [[0.0], [GAIN / TAU]], np.eye(2), np.zeros((2, 1)))
    return lpvgen.Spec.tracking(
        plant, h=(0.0005, 0.005), tracked=["angle"], name="dc_motor",
        inputs=[lpvgen.Signal("voltage", "V", -12.0, 12.0)],
        outputs=[lpvgen.Signal("angle", "rad"), lpvgen.Signal("speed", "rad/s")],
        weights=weights, filter_bandwidth=300.0)


def main() -> None:
    spec = motor_spec()
    (HERE / "design.toml").write_text(spec.to_toml(), encoding="utf-8")
    design = lpvgen.design(spec)
    print(f"γ_opt = {design.gamma.optimal:.4f}, γ_certified = {design.gamma.certified:.4f}")
    out = ROOT / "build" / "dc_motor"
    out.mkdir(parents=True, exist_ok=True)
    design.save(out / "design.json")
    lpvgen.emit(design, out / "c")
    figures = HERE / "figures"
    figures.mkdir(exist_ok=True)
    analysis = lpvgen.analysis
    reference = analysis.square_reference(1.0, 4.0)  # ±1 rad
    for name, profile in (("step_h_min", analysis.constant_period(0.0005)),
                          ("step_h_max", analysis.constant_period(0.005)),
                          ("sine_period", analysis.sine_period(0.0005, 0.005, omega=2.0))):
        run = analysis.simulate(design, profile=profile, duration=4.0, reference=reference)
        run.plot(figures / f"{name}.png", title=f"DC motor, {name.replace('_', ' ')}")
        print(f"{name}: max |voltage| {np.abs(run.u).max():.2f} V, final angle {run.y[-1, 0]:+.4f} rad")


if __name__ == "__main__":
    main()
