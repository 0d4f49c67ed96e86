"""What actuator saturation does to the T-pendulum, with and without the static anti-windup.

Designs the bundled example (examples/t_pendulum/design.toml) twice: as it is (``anti_windup =
"none"``) and with ``problem.anti_windup = "static"`` (the same linear controller plus the gain E of
docs/antiwindup.md). Then, on the linear plant (exact ZOH; the plant the design and its region are
for) with the force clamped to ±F_max by the controller, it finds by bisection

* the largest initial θ (rad; everything else at rest, reference 0) the loop recovers from, and
* the largest θ reference step (rad, from rest) it follows,

for F_max = 0.15 N and 1 N, at h = 1 ms, at 3 ms and under switching (a new period, uniform in [1, 3]
ms, at every sample; seeded). Recovered: no state beyond 1e3 and, after SETTLE_S = 20 s, |θ − r| within
5 % of the step or of the initial θ (the anti-windup loop unwinds its slow states slowly: from θ(0) =
0.02 rad at ±1 N it is at 5 % of it after 12 s on the nonlinear plant). Next to them: what no controller
can beat (the null-controllable bound of the plant's unstable mode, |w·x₀| < |w·B| F_max / λ) and what
the anti-windup design certifies (its region ℰ: an initial θ and, at a constant period, a reference
step). It prints a Markdown table and writes saturation.png (θ(t) from one initial θ under switching,
with and without anti-windup, and the recoverable initial θ of every case).

    python examples/t_pendulum/saturation.py            # ~10 min on one core
"""

import sys
from pathlib import Path

import numpy as np

import lpvgen.analysis as sim
from lpvgen.analysis.plotting import new_figure, write_png
from lpvgen.pipeline.design import design
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.antiwindup import design_antiwindup, observer_gain, saturated_plant

HERE = Path(__file__).resolve().parent
LIMITS = (0.15, 1.0)  # N
SETTLE_S = 20.0
BISECTIONS = 10
SEED = 7


class EverySamplePeriod:
    """A new period, uniform in [h_min, h_max], at every sample (seeded: a function of k)."""

    def __init__(self, h_min: float, h_max: float, seed: int = SEED):
        self.h_min, self.h_max = h_min, h_max
        self.levels = np.random.default_rng(seed).uniform(h_min, h_max, 200_000)

    def period(self, k: int, t: float) -> float:
        return float(self.levels[k % len(self.levels)])


def recovers(controller, schedule, theta0: float = 0.0, step: float = 0.0) -> bool:
    plant = sim.model_plant("t_pendulum", linear=True)
    x0 = np.array([0.0, 0.0, theta0, 0.0])
    run = sim.run_loop(plant, controller, schedule, SETTLE_S, lambda t: np.array([step]), x0=x0,
                       state_limit=1e3, warn_on_divergence=False)
    if run.diverged or not np.all(np.isfinite(run.x)):
        return False
    return bool(abs(run.x[-1, 2] - step) <= 0.05 * max(abs(step), abs(theta0)))


def largest(test, high: float) -> float:
    """The largest value in [0, high] for which ``test`` holds, by bisection (0 if none)."""
    low = 0.0
    if test(high):
        return high
    for _ in range(BISECTIONS):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if test(middle) else (low, middle)
    return low


def null_controllable_theta(spec, limit: float) -> float:
    """The largest initial θ any controller can recover with |u| ≤ limit (unstable mode bound)."""
    A, B = spec.plant.A, spec.plant.B
    eigenvalues, vectors = np.linalg.eig(A)
    left = np.linalg.inv(vectors)
    bound = np.inf
    for i, lam in enumerate(eigenvalues):
        if lam.real > 0:
            w = left[i]
            bound = min(bound, abs(w @ B[:, 0]) * limit / lam.real / abs(w[2]))
    return float(bound)


def main() -> int:
    text = (HERE / "design.toml").read_text()
    marker = "input_disturbance = true"
    plain = design(parse_spec(text, "design.toml"))
    static = design(parse_spec(text.replace(marker, marker + '\nanti_windup = "static"', 1),
                               "design.toml + anti_windup"))
    poly = plain.polytope
    schedules = {"1 ms": sim.constant_period(poly.h_min), "3 ms": sim.constant_period(poly.h_max),
                 "switching": EverySamplePeriod(poly.h_min, poly.h_max)}
    check = static.saturation
    print(f"certified (anti-windup, any switching): initial θ ≤ {check.radius:.4g} rad × F_max/1 N; "
          f"reference step ≤ {check.reference_step:.4g} rad × F_max/1 N (constant period)")
    _certified_regions(static)
    print("| F_max (N) | h | initial θ, none (rad) | initial θ, static (rad) | step, none (rad) "
          "| step, static (rad) | physical limit of initial θ (rad) |")
    print("|---|---|---|---|---|---|---|")
    rows = {}
    for limit in LIMITS:
        bound = null_controllable_theta(plain.spec, limit)
        clamp = ((-limit, limit),)
        for label, schedule in schedules.items():
            row = []
            for kind in ("theta", "step"):
                for result in (plain, static):
                    controller = result.controller.with_output_limits(clamp)
                    if kind == "theta":
                        row.append(largest(lambda v, c=controller, s=schedule: recovers(c, s, theta0=v),
                                           2 * bound))
                    else:
                        row.append(largest(lambda v, c=controller, s=schedule: recovers(c, s, step=v), 0.6))
            rows[(limit, label)] = row
            print(f"| ±{limit:g} | {label} | {row[0]:.4f} | {row[1]:.4f} | {row[2]:.4f} | {row[3]:.4f} "
                  f"| {bound:.4f} |", flush=True)
    _figure(plain, static, schedules["switching"], rows, HERE / "saturation.png")
    return 0


def _certified_regions(static) -> None:
    """The region of the same LMIs with E fixed at 0 and at the observer baseline, against the designed E."""
    plant, controller, aw = saturated_plant(static.spec), static.controller, static.anti_windup
    radii = {"designed E": aw.radius}
    for name, gain in (("E = 0", np.zeros_like(aw.E)), ("observer E", observer_gain(controller))):
        radii[name] = design_antiwindup(plant, controller.with_anti_windup(gain), aw.direction, aw.limits,
                                        E_fixed=gain, start=aw.P).radius
    print("certified initial θ at ±1 N, any switching: "
          + ", ".join(f"{name} {value:.4g} rad" for name, value in radii.items()))


def _figure(plain, static, schedule, rows, path: Path) -> None:
    figure = new_figure(9.0, 3.4)
    left, right = figure.subplots(1, 2)
    theta0 = 0.5 * (rows[(1.0, "switching")][0] + rows[(1.0, "switching")][1])
    plant = sim.model_plant("t_pendulum", linear=True)
    for result, name in ((plain, "none"), (static, "static")):
        run = sim.run_loop(plant, result.controller.with_output_limits(((-1.0, 1.0),)), schedule, 6.0,
                           lambda t: np.array([0.0]), x0=np.array([0.0, 0.0, theta0, 0.0]), state_limit=1e1,
                           warn_on_divergence=False)
        left.plot(run.t, run.x[:, 2], label=f"anti_windup = {name}")
    left.set_ylim(-0.3, 0.3)
    left.set_xlabel("t (s)")
    left.set_ylabel("θ (rad)")
    left.set_title(f"±1 N, switching, θ(0) = {theta0:.4f} rad")
    left.legend()
    labels = [f"±{limit:g} N\n{h}" for (limit, h) in rows]
    x = np.arange(len(rows))
    values = np.array(list(rows.values()))
    right.bar(x - 0.2, values[:, 0], 0.4, label="none")
    right.bar(x + 0.2, values[:, 1], 0.4, label="static")
    right.set_xticks(x, labels, fontsize=7)
    right.set_yscale("log")
    right.set_ylabel("largest recoverable θ(0) (rad)")
    right.legend()
    figure.tight_layout()
    write_png(figure, path, dpi=80)


if __name__ == "__main__":
    sys.exit(main())
