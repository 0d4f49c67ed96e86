"""Where the proved fixed-point error |u_fixed − u_exact| of an anti-windup design goes, and what error
feedback on the state rounding would change.

    PYTHONPATH=. python benchmarks/fixedpoint_error_split.py DESIGN.json [--precision q31]

The planner's error system (lpvgen.codegen.fixedpoint.bounds.error_bound with the anti-windup corners,
``saturation_error_system``) is driven by a box d = d_coef + d_alpha + d_blend + d_shift per state:
the vertex tables' quantisation on the exact controller's invariant ellipsoid, the error of α̃, the
blend's rounding of the tables T (1/2 coefficient LSB times each column's largest word) and the
final shift's 1/2 LSB; the clamp adds |Ẽ| times the output's own terms. Printed per state and source:

* ``norm``: the planner's norm bound in the common metric of the corners (linear in the box, so it
  splits exactly per channel; it is the method the pendulum's proof uses);
* ``l1``: the exact ℓ1 peak of each frozen corner (vertex i, clamp Θ held constant), the worst of
  them: a lower bound of the switched error system's sup, computed here from the impulse response.

Error feedback (first order): the C keeps each state's dropped bits ρ_k = w_k − round(w_k) and adds
them to the next accumulator, w_k = acc_k + ρ_(k−1). Then x̃_(k+1) = x̃_k + v_k + ρ_(k−1) − ρ_k, and
with ε_k = e_k + ρ_(k−1): ε_(k+1) = M_k ε_k + (I − M_k)ρ_(k−1) + d_k, e_k = ε_k − ρ_(k−1) (the same
M_k in both terms: per step). Only d_shift is shaped; the ℓ1 of the shaped channel from ρ to
Δu = C̃e is ``|C̃| + Σ_k≥1 |C̃M^(k−1)(I − M)|``. The closed loop with the plant (exact ZOH at frozen
periods, no saturation) is evaluated the same way: ℓ1 from each state's rounding to u with and
without the shaping, and from the coefficient drives.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lpvgen.artifact.design_record import Design  # noqa: E402
from lpvgen.codegen.fixedpoint import bounds  # noqa: E402
from lpvgen.codegen.fixedpoint.bounds_lower import achieved_peaks  # noqa: E402
from lpvgen.codegen.fixedpoint.plan import (  # noqa: E402
    anti_windup_vertices,
    clamp_formats,
    clamp_rounding,
    plan_fixed_point,
)
from lpvgen.codegen.fixedpoint.tables import quantised_vertices  # noqa: E402
from lpvgen.synthesis.antiwindup import closed_loops, saturated_plant  # noqa: E402
from lpvgen.synthesis.antiwindup_contraction import common_metric  # noqa: E402
from lpvgen.synthesis.controller import VertexMatrices  # noqa: E402

BLOCK = 4096
HORIZON = 8_000_000


def l1_rows(M: np.ndarray, C: np.ndarray, B: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Per input column j: Σ_k |(impulse response)_k e_j| of (M, B, C, D), summed to convergence (nu × m)."""
    n = M.shape[0]
    powers = np.empty((BLOCK, n, n))
    powers[0] = np.eye(n)
    for k in range(1, BLOCK):
        powers[k] = powers[k - 1] @ M
    step = powers[-1] @ M
    row = C.copy()                                  # C M^(bL)
    total = np.abs(D).astype(float)
    for _ in range(HORIZON // BLOCK):
        block = np.einsum("un,knm,mj->kuj", row, powers, B)   # C M^(bL + k) B, lag bL + k + 1
        add = np.abs(block).sum(axis=0)
        total = total + add
        row = row @ step
        if np.max(add) <= 1e-12 * np.max(total):
            break
    return total


def corners(quantised, gain, nu):
    """(M, C̃) of every vertex and clamp corner, the planner's error system."""
    out = []
    for corner in range(1 << nu):
        theta = np.diag([float(corner >> j & 1) for j in range(nu)])
        for q in quantised:
            out.append((q.A + gain @ theta @ q.C, q.C))
    return out


def drives(design, plan):
    """The planner's drive boxes per source: state part (n) and output part (nu), and Ẽ, ρ."""
    controller = design.controller
    exact = anti_windup_vertices(controller)
    nu, nx = plan.nu, plan.nx
    row_formats = tuple(plan.u_formats) + tuple(plan.x_formats)
    col_formats = tuple(plan.x_formats) + tuple(plan.y_formats) + clamp_formats(list(plan.u_formats))
    quantised = quantised_vertices(plan.tables, row_formats, col_formats, nx, nu)
    limits = design.spec.signals.input_limits
    y_max = np.concatenate([plan.y_max, [max(abs(lo), abs(hi)) for lo, hi in limits]])
    signal = bounds.signal_bounds(exact, y_max)
    ell = signal.ellipsoid
    spread = min(len(exact) * plan.alpha_error, 2.0) / 2.0
    coef_x = bounds._vertex_support(ell, [q.A - v.A for q, v in zip(quantised, exact, strict=True)],
                                    [q.B - v.B for q, v in zip(quantised, exact, strict=True)], y_max)
    alpha_x = spread * bounds._spread_support(ell, [v.A for v in exact], [v.B for v in exact], y_max)
    coef_u = bounds._vertex_support(ell, [q.C - v.C for q, v in zip(quantised, exact, strict=True)],
                                    [q.D - v.D for q, v in zip(quantised, exact, strict=True)], y_max)
    alpha_u = spread * bounds._spread_support(ell, [v.C for v in exact], [v.D for v in exact], y_max)
    shift_x = 0.5 * np.array([f.lsb for f in plan.x_formats])
    blend_x = plan.state_rounding - shift_x
    shift_u = 0.5 * np.array([f.lsb for f in plan.u_formats])
    blend_u = plan.output_rounding - shift_u
    gain = quantised[0].B[:, -nu:]
    rho = clamp_rounding(list(plan.u_formats), limits)
    E = np.abs(gain)
    sources = {  # the state drive of each source, with the clamp's |Ẽ|(output part) added
        "coefficients": coef_x + E @ coef_u,
        "alpha": alpha_x + E @ alpha_u,
        "blend rounding": blend_x + E @ blend_u,
        "final shift": shift_x + E @ (shift_u + rho),
    }
    direct = {"coefficients": coef_u, "alpha": alpha_u, "blend rounding": blend_u, "final shift": shift_u}
    state_only = {"coefficients": coef_x, "alpha": alpha_x, "blend rounding": blend_x, "final shift": shift_x}
    return quantised, gain, sources, direct, state_only, signal


def norm_split(matrices, outputs, sources):
    """Per source and state channel, the common-metric norm bound of |Δu| (linear in the box)."""
    P = common_metric(matrices)
    if P is None:
        return None
    L = np.linalg.cholesky(P)
    T, T_inv = L.T, np.linalg.inv(L.T)
    rho = max(float(np.linalg.norm(T @ M @ T_inv, 2)) for M in matrices) + bounds.NORM_ROUNDING
    out_gain = np.max([np.linalg.norm(C @ T_inv, axis=1) for C in outputs], axis=0)  # per output
    col = np.linalg.norm(T, axis=0)
    return {name: np.outer(out_gain, col * d) / (1.0 - rho) for name, d in sources.items()}, rho


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("design")
    parser.add_argument("--precision", default="q31")
    args = parser.parse_args()
    design = Design.load(args.design)
    controller = design.controller
    plan = plan_fixed_point(controller, design.spec.signals, design.spec.sampling.tick_hz, args.precision)
    unit = design.spec.signals.inputs[0].unit
    print(f"{args.design} {args.precision}: proved |Δu| <= {plan.error_output[0]:.4g} {unit}; "
          f"{plan.methods[1]}")
    quantised, gain, sources, direct, state_only, signal = drives(design, plan)
    nx, nu = plan.nx, plan.nu
    pairs = corners(quantised, gain, nu)
    matrices, outputs = [m for m, _ in pairs], [c for _, c in pairs]
    print("state LSB:", " ".join(f"{f.lsb:.3g}" for f in plan.x_formats))
    for name, d in sources.items():
        print(f"drive {name:15s}", " ".join(f"{v:.3g}" for v in d))
    split = norm_split(matrices, outputs, sources)
    if split is not None:
        table, rho = split
        total = sum(float(t[0].sum()) for t in table.values())
        print(f"norm bound in the common metric (rho = {rho:.9f}): total {total:.4g} {unit}")
        for name, t in table.items():
            print(f"  {name:15s} {t[0].sum():10.4g} ({100 * t[0].sum() / total:5.1f} %) per state:",
                  " ".join(f"{v:.3g}" for v in t[0]))
    # the planner's other method, the error system's invariant ellipsoid, per source (e is the sum of
    # the errors each source drives, so the per-source bounds add up to a bound of the whole)
    eye_n = [np.eye(nx)] * len(matrices)
    system = [VertexMatrices(M, np.eye(nx), C, np.zeros((nu, nx))) for M, C in pairs]
    for name, d in sources.items():
        peaks = achieved_peaks(system, d, max_pattern=1).state     # the planner's scaling hints, and more
        level = signal.state / np.max(signal.state)
        hints = [peaks, level * np.max(peaks), level * np.max(d) * 1e4]
        found_bounds = []
        for hint in hints:  # each hint is one state scaling of the SDP; the smallest checked bound is kept
            try:
                found, _ = bounds.box_ellipsoid(matrices, eye_n, d, [hint], refine=False)
            except bounds.NotCertifiedError:
                continue
            found_bounds.append(float(np.max([found.support(C)[0] for C in outputs])))
        print(f"  ellipsoid, {name} alone: " + (f"{min(found_bounds):.4g} {unit}" if found_bounds else
                                                  "no checked ellipsoid"))
    # with error feedback: ε⁺ = Mε + (I − M)ρ, Δu = C̃ε − C̃ρ, ρ in the final shift's box
    d = sources["final shift"]
    shaped_in = [np.eye(nx) - M for M in matrices]
    found_bounds = []
    for hint in (d, d * 1e2, d * 1e4):
        try:
            found, _ = bounds.box_ellipsoid(matrices, shaped_in, d, [hint], refine=False)
        except bounds.NotCertifiedError:
            continue
        found_bounds.append(float(np.max([found.support(C)[0] + np.abs(C[0]) @ d for C in outputs])))
    shaped = f"{min(found_bounds):.4g} {unit}" if found_bounds else "no checked ellipsoid"
    print(f"  ellipsoid, final shift with error feedback: {shaped}")
    # exact ℓ1 of each frozen corner, per state channel, without and with error feedback
    eye = np.eye(nx)
    rows = []
    for c, (M, C) in enumerate(pairs):
        plain = l1_rows(M, C, eye, np.zeros((nu, nx)))[0]          # lag ≥ 1: C M^(k−1)
        shaped = l1_rows(M, C, eye - M, -C)[0]                     # −C at lag 0, C M^(k−1)(I − M)
        parts = {name: plain * d for name, d in sources.items()}
        rows.append((sum(float(p.sum()) for p in parts.values()), parts, shaped * sources["final shift"]))
        print(f"corner {c} (vertex {c % len(quantised)}, clamp {c // len(quantised)}): "
              f"ℓ1 gain per state {' '.join(f'{v:.3g}' for v in plain)}; "
              f"shaped {' '.join(f'{v:.3g}' for v in shaped)}")
    total, parts, shaped_shift = max(rows, key=lambda row: row[0])
    print(f"frozen-corner ℓ1 peak of |Δu| at the worst corner (a lower bound of the switched sup): "
          f"{total:.4g}")
    for name, part in parts.items():
        print(f"  {name:15s} {part.sum():10.4g} per state:", " ".join(f"{v:.3g}" for v in part))
    with_ef = [row[0] - float(row[1]["final shift"].sum()) + float(row[2].sum()) for row in rows]
    print(f"  with error feedback (final shift shaped), worst corner: {max(with_ef):.4g} (the shift term "
          f"{shaped_shift.sum():.4g} instead of {parts['final shift'].sum():.4g} at the corner above); "
          f"the output's own terms add {sum(float(v[0]) for v in direct.values()):.3g}")
    limit = min(abs(lo) for lo in design.spec.signals.input_limits[0])
    print(f"1 % of the actuator range: {0.02 * limit:.4g} {unit}")
    # closed loop with the plant (frozen periods, unsaturated, exact controller matrices)
    plant = saturated_plant(design.spec)
    n = plant.order
    polytope = controller.polytope
    for h in (polytope.h_min, 0.5 * (polytope.h_min + polytope.h_max), polytope.h_max):
        (Ah, _), = closed_loops(plant, controller, np.array([h]), np.zeros((nx, nu)))
        Acl = np.eye(n + nx) + h * Ah
        Bin = np.vstack([np.zeros((n, nx)), np.eye(nx)])
        Ku = np.hstack([np.zeros((nu, n)), controller.vertices[0].C])
        plain = l1_rows(Acl, Ku, Bin, np.zeros((nu, nx)))[0]
        shaped = l1_rows(Acl, Ku, Bin - Acl @ Bin, -Ku @ Bin)[0]
        parts = {name: float((plain * d).sum()) for name, d in state_only.items()}
        rad = max(abs(np.linalg.eigvals(Acl)))
        print(f"closed loop h = {h:.4g} (spectral radius {rad:.6f}): ℓ1 of |Δu| "
              + ", ".join(f"{k} {v:.3g}" for k, v in parts.items())
              + f"; final shift with error feedback {float((shaped * state_only['final shift']).sum()):.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
