"""Fixed-point bounds measured on the bundled examples: how loose, how fast, how many bits.

For the pendulum and the DC motor it prints

* the proved signal bounds (:func:`lpvgen.codegen.fixedpoint.bounds.signal_bounds`) against the peaks that
  admissible inputs and periodic switching patterns (length <= 2) reach, and the CPU time;
* the exact-plant certificate of the controller with its tables ``[A − I, B; C, D]`` rounded to
  ``b`` fractional bits (:func:`lpvgen.certificate.quantised_certificate.quantised_certificate`);
* the proved error bound (:func:`lpvgen.codegen.fixedpoint.bounds.error_bound`) for a *model* of a Q31
  controller (tables rounded to 2^-28, each state rounded to 2^-31 of its proved range per update,
  α to 2^-31, u to 2^-31 of its range), against the largest |u_fixed − u_exact| of a float64
  emulation of that model over random inputs in range and random periods, and against what the
  bound's own model reaches (the error system with d free in its box). The arithmetic of the
  real generated code is i17a's (lpvgen.codegen.fixedpoint); this only measures the bound's looseness.

The controller input ranges are assumptions (the spec has no output ranges yet): pendulum θ_ref
±0.1 rad, z ±0.1 m, θ ±0.2 rad; motor angle_ref and angle ±π rad, speed ±240 rad/s (the motor's
no-load speed at 12 V: 400·12/20).

Run::

    PYTHONPATH=. python benchmarks/fixed_bounds.py
"""

import time
from pathlib import Path

import numpy as np
from common import ROOT, machine_summary, table

from lpvgen.certificate.quantised_certificate import quantised_certificate
from lpvgen.codegen.fixedpoint.bounds import error_bound, signal_bounds
from lpvgen.codegen.fixedpoint.bounds_lower import achieved_peaks
from lpvgen.pipeline.design import design
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.controller import VertexMatrices

EXAMPLES = {
    "t_pendulum": (ROOT / "examples" / "t_pendulum" / "design.toml", np.array([0.1, 0.1, 0.2])),
    "dc_motor": (ROOT / "examples" / "dc_motor" / "design.toml", np.array([np.pi, np.pi, 240.0])),
}
FRACTION_BITS = (24, 22, 20, 18, 16, 12)
SIMULATED_STEPS = 20000


def quantised_tables(vertices, fraction_bits: int) -> tuple[VertexMatrices, ...]:
    """The vertices with ``[A − I, B; C, D]`` rounded to ``2^-fraction_bits`` (A − I is what the C blends)."""
    step = 2.0 ** -fraction_bits
    result = []
    for v in vertices:
        n = v.A.shape[0]
        A = np.round((v.A - np.eye(n)) / step) * step + np.eye(n)
        result.append(VertexMatrices(A, *(np.round(getattr(v, k) / step) * step for k in "BCD")))
    return tuple(result)


def q31_model(bounds) -> tuple[np.ndarray, np.ndarray]:
    """LSB per state and per output of a Q31 format holding each proved range (power-of-two range)."""
    state_range = np.exp2(np.ceil(np.log2(bounds.state)))
    output_range = np.exp2(np.ceil(np.log2(bounds.output)))
    return state_range * 2.0 ** -31, output_range * 2.0 ** -31


def simulate_error(result, quantised, y_max, state_lsb, output_lsb, alpha_lsb, rng) -> float:
    """Largest |u_fixed − u_exact| of the float64 emulation of the Q31 model (random y, random h)."""
    controller = result.controller
    polytope = controller.polytope
    vertices = controller.vertices
    x = np.zeros(controller.nx)
    x_fixed = np.zeros(controller.nx)
    worst = 0.0
    h = polytope.h_min
    for k in range(SIMULATED_STEPS):
        if k % 7 == 0:
            h = rng.uniform(polytope.h_min, polytope.h_max)
        alpha = polytope.coordinates(h)
        alpha_fixed = np.round(alpha / alpha_lsb) * alpha_lsb
        alpha_fixed[-1] = 1.0 - alpha_fixed[:-1].sum()
        extreme = k % 200 < 100                  # bang-bang half the time, uniform the other half
        y = y_max * (np.sign(rng.standard_normal(len(y_max))) if extreme else rng.uniform(-1, 1, len(y_max)))
        exact = list(zip(alpha, vertices, strict=True))
        fixed = list(zip(alpha_fixed, quantised, strict=True))
        u = sum(a * (v.C @ x + v.D @ y) for a, v in exact)
        u_fixed = np.round(sum(a * (q.C @ x_fixed + q.D @ y) for a, q in fixed) / output_lsb) * output_lsb
        worst = max(worst, float(np.max(np.abs(u_fixed - u))))
        x = sum(a * (v.A @ x + v.B @ y) for a, v in exact)
        x_fixed = np.round(sum(a * (q.A @ x_fixed + q.B @ y) for a, q in fixed) / state_lsb) * state_lsb
    return worst


def measure(name: str, spec_path: Path, y_max: np.ndarray) -> None:
    """Print the three measurements for one example."""
    result = design(parse_spec(spec_path.read_text(encoding="utf-8"), origin=str(spec_path)))
    vertices = result.controller.vertices
    start = time.process_time()
    bounds = signal_bounds(vertices, y_max)
    seconds = time.process_time() - start
    switching = achieved_peaks(vertices, y_max, max_pattern=2)
    rows = [[f"x{j}", bounds.state[j], switching.state[j], bounds.state[j] / switching.state[j]]
            for j in range(len(bounds.state))]
    rows += [[f"u{j}", bounds.output[j], switching.output[j], bounds.output[j] / switching.output[j]]
             for j in range(len(bounds.output))]
    print(table(["signal", "proved bound", "achieved", "bound / achieved"], rows,
                f"{name}: signal bounds, y_max = {list(y_max)} ({seconds:.1f} s CPU)"))
    rows = []
    for bits in FRACTION_BITS:
        certificate = quantised_certificate(result, quantised_tables(vertices, bits))
        rows.append([bits, certificate.gamma, certificate.gamma / certificate.design_gamma - 1.0,
                     certificate.frozen_gamma, "kept" if certificate.passed else "LOST"])
    print(table(["fraction bits", "γ quantised", "relative change", "frozen-period γ (lower bound)",
                 "certificate"], rows,
                f"{name}: quantised certificate (design γ_certified = {result.gamma.certified:.6g})"))
    state_lsb, output_lsb = q31_model(bounds)
    quantised = quantised_tables(vertices, 28)
    bound = error_bound(vertices, quantised, y_max, state_lsb / 2, output_lsb / 2, 2.0 ** -31, signals=bounds)
    measured = simulate_error(result, quantised, y_max, state_lsb, output_lsb, 2.0 ** -31,
                              np.random.default_rng(17))
    rows = [[j, bound.output[j], bound.model_peak_output[j], measured, bound.output[j] / measured]
            for j in range(len(bound.output))]
    headers = ["u", "proved |Δu| bound", "reached by the bound's model (d free)",
               f"simulated max |Δu| ({SIMULATED_STEPS} steps)", "bound / simulated"]
    print(table(headers, rows, f"{name}: error bound of the Q31 model"))


def main() -> None:
    """Measure every example."""
    print(machine_summary())
    for name, (path, y_max) in EXAMPLES.items():
        measure(name, path, y_max)


if __name__ == "__main__":
    main()
