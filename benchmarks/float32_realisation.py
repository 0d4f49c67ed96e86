"""Single precision: how the state basis and the update form set the accuracy (float32 emulation).

The generated single-precision controller differs from the float64 reference by rounding, which
the controller's slow poles integrate. Two choices of the generator set how much (commit
23c9e9e): the state basis (the designed coordinates, or ``realisation.balanced_realisation``,
which balances the summed vertex Gramians) and the update form (shift ``x ← A x + B y`` with
tables holding A, or increment ``x ← x + ((A − I) x + B y)`` with tables holding A − I, computed
in float64 and then rounded). This script measures the four combinations on the same design:

* open-loop replay of the recorded closed loop (benchmarks/pil/run_pil.py), max |Δu| against the
  float64 reference and its ratio to the PIL's trajectory tolerance
  ``1e-4·|u_ref| + 1e-4·max|u_ref|`` (below 1 passes);
* a closed loop with the nonlinear pendulum (the recorded loop, run with the float32 controller).

Each runs in a numpy float32 emulation of the generated C (same clamp, α(h), blend order and
dot-product order, no fused multiply-add as with ``-std=c99``); the emulation of what
``lpvgen emit --precision single`` writes now (balanced, increment form) is first checked bit for
bit against the compiled C (host build, tests/cbuild.py).

Run::

    PYTHONPATH=. python benchmarks/float32_realisation.py [--design design.json]
"""

import argparse
import sys
from pathlib import Path

import numpy as np
from common import machine_summary, pendulum_spec_text, scratch_folder, table

sys.path.insert(0, str(Path(__file__).resolve().parent / "pil"))
import run_pil  # noqa: E402

F32 = np.float32


class Float32Controller:
    """The generated reduced-polytope C kernels, emulated in float32 (duck-typed like LPVController)."""

    def __init__(self, controller, vertices, delta: bool) -> None:
        poly = controller.polytope
        if poly.kind != "reduced" or poly.num_vertices < 2:
            raise ValueError("the emulation covers the reduced polytope with N >= 1 only")
        self.nx, self.nu, self.ny = controller.nx, controller.nu, controller.ny
        self.order = poly.order
        self.h_min, self.h_max = F32(poly.h_min), F32(poly.h_max)
        self.inv_delta = F32(1.0 / (poly.h_max - poly.h_min))
        eye = np.eye(self.nx) if delta else 0.0
        self.tables = [np.block([[v.C, v.D], [v.A - eye, v.B]]).astype(F32) for v in vertices]
        self.delta = delta
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros(self.nx, F32)
        self.h = self.h_min
        self._schedule()

    def _alpha(self) -> np.ndarray:
        s = (self.h - self.h_min) * self.inv_delta
        s = F32(0) if not s > 0 else (F32(1) if s > 1 else s)
        alpha = [F32(1) - s]
        power = s
        for _ in range(2, self.order + 1):
            alpha.append(power - power * s)
            power = power * s
        alpha.append(power)
        return np.array(alpha, F32)

    def _schedule(self) -> None:
        alpha = self._alpha()
        theta = alpha[0] * self.tables[0]
        for a, t in zip(alpha[1:], self.tables[1:], strict=True):
            theta = theta + a * t
        self.theta = theta

    def set_period(self, h: float) -> int:
        h = F32(h)
        if h != h:
            return 4
        flags = 1 if h < self.h_min else (2 if h > self.h_max else 0)
        h = min(max(h, self.h_min), self.h_max)
        if h != self.h:
            self.h = h
            self._schedule()
        return flags

    def _products(self, v) -> np.ndarray:
        z = np.concatenate([self.x, np.asarray(v, dtype=float).astype(F32)])
        total = np.zeros(self.theta.shape[0], F32)
        for j in range(z.size):
            total = total + self.theta[:, j] * z[j]
        return total

    def output(self, v) -> np.ndarray:
        return self._products(v)[: self.nu].astype(float)

    def update(self, v) -> int:
        increment = self._products(v)[self.nu:]
        self.x = self.x + increment if self.delta else increment
        return 0

    @property
    def state(self) -> np.ndarray:
        return self.x.astype(float)


def designed_basis(design):
    """The implemented controller's vertices in the designed coordinates (before balancing)."""
    from lpvgen.synthesis.augment import build_augmented_plant
    from lpvgen.synthesis.realisation import implemented_controller

    return implemented_controller(design.synthesis_controller.vertices, build_augmented_plant(design.spec))


def replay(controller, recording) -> np.ndarray:
    controller.reset()
    u = np.empty((len(recording.h), controller.nu))
    for k in range(len(recording.h)):
        controller.set_period(recording.h[k])
        u[k] = controller.output(recording.v[k])
        controller.update(recording.v[k])
    return u


def closed_loop(design, controller, steps: int):
    from lpvgen import analysis as sim

    poly = design.polytope
    profile = sim.square_period(poly.h_min, poly.h_max, run_pil.PERIOD_SWITCH_S)
    run = sim.run_loop(sim.model_plant("t_pendulum"), controller, profile, 1.05 * steps * poly.h_max,
                       sim.square_reference(run_pil.REFERENCE_AMPLITUDE_RAD, run_pil.REFERENCE_PERIOD_S))
    return run.u[:steps, 0], run.y[:steps, 1]


def main(argv: list[str] | None = None) -> int:
    from lpvgen.codegen.emit import emit
    from lpvgen.pipeline.design import Design, design

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", help="design.json (default: design the pendulum now)")
    parser.add_argument("--steps", type=int, default=run_pil.STEPS)
    args = parser.parse_args(argv)
    from lpvgen.spec.document import parse_spec

    made = Design.load(args.design) if args.design else design(parse_spec(pendulum_spec_text(), "pendulum"))
    c = made.controller
    recording = run_pil.record_closed_loop(made, args.steps)
    fed = recording.rounded("single")
    u_ref, _, _ = run_pil.replay_reference(c, fed)
    u_cl, theta_cl = closed_loop(made, c, args.steps)

    folder = scratch_folder("float32")
    emitted = emit(made, folder / "emit", precision="single")
    u_c, _ = run_pil.host_replay(emitted, made.name, fed, folder / "host")
    emulated = Float32Controller(c, c.vertices, delta=True)
    u_emulated = replay(emulated, fed)
    exact = np.array_equal(u_c, u_emulated)

    designed = designed_basis(made)
    variants = {"designed basis, shift form (before 23c9e9e)": (designed, False),
                "designed basis, increment form": (designed, True),
                "balanced basis, shift form": (c.vertices, False),
                "balanced basis, increment form (emitted now)": (c.vertices, True)}
    scale = float(np.max(np.abs(u_ref)))
    rtol, atol = run_pil.TRAJECTORY_TOLERANCE["single"]
    rows = []
    for name, (vertices, delta) in variants.items():
        u = replay(Float32Controller(c, vertices, delta), fed)
        error = np.abs(u - u_ref)[:, 0]
        u_loop, theta_loop = closed_loop(made, Float32Controller(c, vertices, delta), args.steps)
        rows.append([name, f"{error.max():.2e}", f"{error.max() / scale:.1e}",
                     f"{np.max(error / (rtol * np.abs(u_ref[:, 0]) + atol * scale)):.3g}",
                     f"{np.abs(u_loop - u_cl).max():.2e}", f"{np.abs(theta_loop - theta_cl).max():.2e}"])
    mid = 0.5 * (c.polytope.h_min + c.polytope.h_max)
    eig = max(np.max(np.abs(np.linalg.eigvals(c.matrices_at(h).A))) for h in (c.polytope.h_min, mid,
                                                                                  c.polytope.h_max))
    print(machine_summary())
    print(f"design {made.name}: n_K = {c.nx}, max |eig A_K(h)| over h_min, mid, h_max = {eig:.6f} "
          f"(> 1: open-loop unstable); {args.steps} samples; max |u_ref| = {scale:.3g} N")
    print(f"float32 emulation of the emitted tables equals the compiled C bit for bit: {exact}\n")
    print(table(["realisation", "open-loop replay max abs Δu (N)", "/ max abs u", "ratio to tolerance",
                 "closed loop max abs Δu (N)", "closed loop max abs Δθ (rad)"], rows,
                "float32 controller against the float64 reference"))
    print(f"scratch: {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
