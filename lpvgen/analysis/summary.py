"""``summary.md`` of a report: γ, the polytope, the certificate, the frequency table and the claims.

Names and units come from ``spec.signals``; a claim that fails is listed first. A named model may add
one paragraph under the frequency table (``REPORT_NOTE`` of ``lpvgen.models.<name>``).
"""

import importlib
import math

from lpvgen.analysis.claims import failed_claims
from lpvgen.analysis.figures import ms as _ms


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def _labels(signals) -> str:
    return ", ".join(s.label() for s in signals)


def _model_note(design) -> str:
    plant = design.spec.plant
    if plant is None or not plant.model:
        return ""
    return getattr(importlib.import_module(f"lpvgen.models.{plant.model}"), "REPORT_NOTE", "")


def _fmt(value: float, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.{digits}g}"


def _seconds(value: float) -> str:
    return "not settled" if math.isinf(value) else f"{_fmt(value)} s"


def structure_lines(p) -> list[str]:
    """The section on the design's structure: the Taylor polytope's vertices ω_i, or the grid's periods."""
    if p.kind == "grid":
        return [f"## Grid: {p.num_vertices} periods of the exact ZOH plant (no Taylor model)", "",
                f"h ∈ [{_ms(p.h_min)}, {_ms(p.h_max)}]; the vertex plants are the exact sampled plant at "
                "h_i, K(h) linear in h between neighbouring periods.", "",
                "| i | h_i |", "|---|---|"] + [f"| {i + 1} | {_ms(h)} |" for i, h in enumerate(p.periods)]
    lines = [f"## Polytope: {p.kind}, Taylor order N = {p.order}, {p.num_vertices} vertices", "",
             f"h ∈ [{_ms(p.h_min)}, {_ms(p.h_max)}], h0 = {_ms(p.h0)}; ω_i = (δ, δ², …, δ^N) with "
             "δ = h − h0 (s^j).", "",
             "| i | " + " | ".join(f"ω_i,{j + 1} (s^{j + 1})" for j in range(p.order)) + " |",
             "|---|" + "---|" * p.order]
    return lines + [f"| {i + 1} | " + " | ".join(f"{v:.6g}" for v in vertex) + " |"
                    for i, vertex in enumerate(p.vertices)]


def summary_markdown(design, claims: dict, frequency_rows: list[dict] | None = None) -> str:
    """``summary.md``: γ, the vertices ω_i, the certificate, Fig. 6 figures of merit and the claims."""
    p, g, c = design.polytope, design.gamma, design.certificate
    verified = float("nan") if g.optimal_verified is None else g.optimal_verified  # absent in older files
    s = claims["settings"]
    units = claims.get("units", {"tracked": "", "input": ""})
    e_unit, u_unit = _unit(units["tracked"]), _unit(units["input"])
    signals = design.spec.signals
    tracked = ", ".join(sig.name for sig in signals.tracked)
    failures = failed_claims(claims)
    model_note = _model_note(design)
    vertex_model = "at the grid periods" if p.kind == "grid" else "Taylor model"
    lines = [
        f"# {design.name}: design report",
        "",
    ]
    if failures:
        lines += ["## Failing claims", ""] + [f"- **FAILS** {line}" for line in failures] + [""]
    lines += [
        f"lpvgen {design.lpvgen_version}; spec sha256 `{design.spec.sha256}`; "
        f"solver {design.solver.name}.",
        "",
        "## γ (H∞ level of eq. 43)",
        "",
        "| γ_opt (solver) | γ_opt (verified) | γ back-off | γ_certified |",
        "|---|---|---|---|",
        f"| {g.optimal:.6g} | {verified:.6g} | {g.backoff:.6g} "
        f"| {g.certified:.6g} |",
        "",
    ] + structure_lines(p) + [
        "",
        "## Certificate",
        "",
        f"- passed: {c.passed}" + (f" (failures: {'; '.join(c.failures)})" if c.failures else ""),
        f"- γ_certified = {c.gamma_certified:.6g} (common-Lyapunov closed-loop LMI at every vertex; "
        f"synthesis claimed {c.gamma_claimed:.6g})",
        f"- frozen-h H∞ norm with the exact ZOH plant: max {c.hinf_exact_max:.6g} at h = "
        f"{_ms(c.hinf_exact_worst_period)} over {c.num_periods} periods (excess over γ_certified "
        f"{100 * c.excess:.3g} %); {vertex_model} max {c.hinf_taylor_max:.6g}",
        f"- spectral radius: vertices ≤ {max(c.vertex_spectral_radii):.9f}, exact-plant grid "
        f"{c.grid_spectral_radius:.9f}, implemented loop {c.implemented_spectral_radius:.9f}",
        f"- smallest eigenvalue of the (congruent) Lyapunov matrix: {c.lyapunov_min_eigenvalue:.3g}",
        "",
    ]
    if frequency_rows:
        lines += [
            "## Frequency domain (Fig. 6, frozen h, exact ZOH plant, implemented controller)",
            "",
            "| h | S_e bandwidth (rad/s) | S_e at 1e-3 rad/s (dB) | S_e peak (dB) | S_u·K1 peak (dB) "
            "| M·S_y·G peak (dB) |",
            "|---|---|---|---|---|---|",
        ]
        lines += [f"| {_ms(r['h_s'])} | {_fmt(r['bandwidth_rad_s'])} | {r['S_e_low_frequency_dB']:.1f} "
                  f"| {r['S_e_peak_dB']:.1f} | {r['S_u_K1_peak_dB']:.1f} | {r['M_S_y_G_peak_dB']:.1f} |"
                  for r in frequency_rows]
        lines += [""] + ([model_note, ""] if model_note else [])
    st, bw, sw = claims["settling"], claims["bandwidth"], claims["switching"]
    lines += [
        f"## Measured claims ({claims['plant']} plant, closed loop)",
        "",
        f"Reference: square reference ±{s['amplitude']:g}{e_unit} on {tracked}, period "
        f"{s['reference_period_s']:g} s "
        f"(steps every {0.5 * s['reference_period_s']:g} s). Settling: {100 * st['band']:g} % band around "
        f"the reference, measured on the step at t = {st['step_time_s']:g} s (+A → −A).",
        "",
        f"1. **Settling time grows with h** — {'holds' if st['holds'] else 'DOES NOT HOLD'}: "
        f"{_seconds(st['at_h_min_s'])} at {_ms(st['h_min_s'])}, {_seconds(st['at_h_max_s'])} at "
        f"{_ms(st['h_max_s'])}, ratio {_fmt(st['ratio'], 3)} (specified bandwidth ratio "
        f"{st['specified_ratio']:.3g}). Linear plant, same loop: {_seconds(st['linear_at_h_min_s'])} and "
        f"{_seconds(st['linear_at_h_max_s'])}, ratio {_fmt(st['linear_ratio'], 3)}.",
        f"2. **S_e bandwidth scales with f = 1/h** — {'holds' if bw['holds'] else 'DOES NOT HOLD'} "
        f"(decreases with h): {_fmt(bw['at_h_min_rad_s'])} rad/s at {_ms(st['h_min_s'])}, "
        f"{_fmt(bw['at_h_max_rad_s'])} rad/s at {_ms(st['h_max_s'])}, ratio {_fmt(bw['ratio'], 3)} "
        f"(specified {bw['specified_ratio']:.3g}).",
        f"3. **No abrupt transient at period switches** (square profile, h {_ms(p.h_min)} ↔ {_ms(p.h_max)} "
        f"every {0.5 * s['square_period_s']:g} s) — {'holds' if sw['holds'] else 'DOES NOT HOLD'}: largest "
        f"|Δu| at a switch {sw['max_du_at_switch']:.3g}{u_unit} vs {sw['max_du_elsewhere']:.3g}{u_unit} "
        "elsewhere "
        f"(largest in the second before a switch: {sw['max_du_second_before_switch']:.3g}{u_unit}); switches "
        f"at t = {', '.join(f'{t:.4g}' for t in sw['switch_times_s'])} s.",
        f"4. **Stable under varying h** ({s['stability_duration_s']:g} s each; bounded: max|{tracked}| ≤ "
        f"{s['bound_factor']:g}·A and no divergence; tracking: every step within the band at the end of "
        "its half period):",
        "",
        f"| profile | holds | max abs {_labels(signals.tracked)} | max abs state entry | "
        f"max abs {_labels(signals.inputs)} | worst end-of-step error / step |",
        "|---|---|---|---|---|---|",
    ]
    for name, entry in claims["stability"].items():
        lines.append(f"| {name} | {entry['holds']} | {entry['max_abs_tracked']:.4g} | "
                     f"{entry['max_abs_state']:.4g} | {entry['max_abs_u']:.4g} | "
                     f"{entry['worst_end_of_step_error_relative']:.3g} |")
    large = claims["large_amplitude"]
    lines += [
        "",
        f"Region of attraction (informational): at constant {_ms(large['h_s'])} with ±"
        f"{large['amplitude']:g}{e_unit} the loop is "
        + ("bounded" if large["bounded"] else "**not** bounded") +
        f" (max|{tracked}| = {large['max_abs_tracked']:.3g}{e_unit}, max|u| = "
        f"{large['max_abs_u']:.3g}{u_unit}, "
        "settling: "
        f"{_seconds(large['settling_s'])}).",
        "",
        "## Figures",
        "",
        "- `fig5_taylor_error.png`: J_N (eq. 12) over h for N = 1…5, in dB"
        + (" (the grid design uses the exact plant, no Taylor model)." if p.kind == "grid" else "."),
        "- `fig6_sensitivities.png`: S_e, S_u·K1, M·S_y·G at h_min, mid-range, h_max (solid) with the "
        "bounds from γ (dashed).",
        f"- `fig7_sine_period.png`: the loop under the sinusoidal period ({s['sine_omega']:g} rad/s).",
        f"- `fig8_square_period.png`: the loop under the square period ({s['square_period_s']:g} s).",
        "",
    ]
    return "\n".join(lines)
