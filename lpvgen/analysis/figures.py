"""The figures of the report (paper Figs. 5-8), in the spec's names and units.

* :func:`taylor_error_figure` — Fig. 5, J_N (eq. 12) over h;
* :func:`sensitivity_figure` — Fig. 6, ``S_e``, ``S_u·K1``, ``M·S_y·G`` at frozen h with the bounds from γ;
* :func:`response_figure` — Figs. 7-8 and ``lpvgen simulate --plot``: one closed-loop run against time.

Every figure is a matplotlib ``Figure`` on its own Agg canvas (no pyplot, no global backend state).
"""

import math
from collections.abc import Sequence

import numpy as np

from lpvgen.analysis.closed_loop import require_tracking
from lpvgen.analysis.frequency import HALF_POWER, figure_periods, sensitivities, sensitivity_bandwidth
from lpvgen.analysis.plotting import new_figure, response_figure, write_png  # noqa: F401 (the report's figures)
from lpvgen.linear.norms import gain_db
from lpvgen.synthesis.sampling import approximation_error

#: Taylor orders drawn in Fig. 5.
TAYLOR_ORDERS = (1, 2, 3, 4, 5)


def ms(h: float) -> str:
    """A period in ms, 4 significant digits: ``"2.5 ms"``."""
    return f"{1e3 * h:.4g} ms"


def reference_text(design, amplitude: float) -> str:
    """``"±0.5 V square reference on speed"``: the reference of a run, in the spec's names and unit."""
    tracked = design.spec.signals.tracked
    _, unit = _common(tracked, "")
    names = ", ".join(s.name for s in tracked)
    return f"±{amplitude:g}{' ' + unit if unit else ''} square reference on {names}"


def _common(signals, symbol: str) -> tuple[str, str]:
    """Name and unit of a single signal, or ``symbol`` and the unit all of them share ("" if they differ)."""
    if len(signals) == 1:
        return signals[0].name, signals[0].unit
    units = {s.unit for s in signals}
    return symbol, units.pop() if len(units) == 1 else ""


def _per(numerator: str, denominator: str) -> str:
    """`` V/m``-style unit of a gain, or "" when both units are unknown."""
    if not (numerator or denominator):
        return ""
    return f" {numerator or '1'}/{denominator}" if denominator else f" {numerator}"


def taylor_error_figure(design, orders: Sequence[int] = TAYLOR_ORDERS, num_periods: int = 41):
    """Fig. 5: J_N (eq. 12) over h for each Taylor order, in dB, for the design's plant and range."""
    require_tracking(design, "Fig. 5")
    plant, p = design.spec.plant, design.polytope
    figure = new_figure(7.0, 4.2)
    axis = figure.add_subplot()
    designed = None if p.kind == "grid" else p.order  # a grid design has no Taylor model
    for order in orders:
        periods, errors = approximation_error(plant.A, plant.B, plant.C, plant.D, p.h_min, p.h_max, order,
                                              p.h0, num_periods)
        keep = errors > 0.0  # J_N = 0 at h = h0
        style = dict(linewidth=2.4) if order == designed else dict(linewidth=1.2)
        label = f"N = {order}" + (" (design)" if order == designed else "")
        axis.plot(1e3 * periods[keep], gain_db(errors[keep]), marker=".", label=label, **style)
    axis.set_xlabel("sampling period h [ms]")
    axis.set_ylabel(r"$\|G_{exact}(h) - G_{Taylor,N}(h)\|_\infty$ [dB]")
    axis.set_title(f"Fig. 5 — Taylor approximation error, h0 = {ms(p.h0)} (eq. 12)")
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(loc="lower right", fontsize="small")
    axis.set_xlim(1e3 * p.h_min, 1e3 * p.h_max)
    return figure



def sensitivity_figure(design, periods: Sequence[float] | None = None, augmented=None):
    """Fig. 6: ``S_e``, ``S_u·K1`` and ``M·S_y·G`` at frozen h, in dB over rad/s up to π/h.

    Solid: the frozen loop (exact ZOH plant, implemented controller). Dashed: the bounds that the
    certified γ puts on each (γ/|W_e| and γ·M_U). The −3 dB line and the ``S_e`` bandwidths are marked.
    """
    from lpvgen.synthesis.augment import build_augmented_plant

    require_tracking(design, "Fig. 6")
    augmented = augmented or build_augmented_plant(design.spec)
    periods = figure_periods(design) if periods is None else tuple(periods)
    figure = new_figure(8.0, 9.0)
    axes = figure.subplots(3, 1, sharex=True)
    colours = ["tab:blue", "tab:green", "tab:red", "tab:purple", "tab:orange"]
    lowest = -60.0
    for i, h in enumerate(periods):
        colour = colours[i % len(colours)]
        s = sensitivities(design, h, augmented=augmented)
        w = s.frequencies
        axes[0].semilogx(w, gain_db(s.S_e), color=colour, label=f"h = {ms(h)}")
        axes[0].semilogx(w, gain_db(s.error_template), "--", color=colour, linewidth=0.9)
        bandwidth = sensitivity_bandwidth(design, h)
        if math.isfinite(bandwidth):
            axes[0].plot([bandwidth], [gain_db(HALF_POWER)], "o", color=colour)
            axes[0].annotate(f"{bandwidth:.3g} rad/s", (bandwidth, gain_db(HALF_POWER)),
                             textcoords="offset points", xytext=(4, -12 - 10 * i), color=colour,
                             fontsize="small")
        axes[1].semilogx(w, gain_db(s.S_u_K1), color=colour, label=f"h = {ms(h)}")
        axes[1].axhline(gain_db(s.control_template), linestyle="--", color=colour, linewidth=0.9)
        axes[2].semilogx(w, gain_db(s.M_S_y_G), color=colour, label=f"h = {ms(h)}")
        axes[2].semilogx(w, gain_db(s.error_template), "--", color=colour, linewidth=0.9)
        lowest = min(lowest, float(np.min(gain_db(s.M_S_y_G))))
    axes[0].axhline(gain_db(HALF_POWER), color="grey", linewidth=0.8, linestyle=":")
    axes[0].set_ylabel(r"$|S_e|$ = |e/r| [dB]")
    axes[0].set_title("Fig. 6 — sensitivity functions at frozen h (exact ZOH plant, implemented K(h))")
    signals = design.spec.signals
    u_name, u_unit = _common(signals.inputs, "u")
    e_name, e_unit = _common(signals.tracked, "Mx")
    axes[1].set_ylabel(rf"$|S_u K_1|$ = |{u_name}/r| [dB{_per(u_unit, e_unit)}]")
    axes[2].set_ylabel(rf"$|M S_y G|$ = |{e_name}/$d_u$| [dB{_per(e_unit, u_unit)}]")
    axes[2].set_xlabel("ω [rad/s] (each curve up to its Nyquist frequency π/h)")
    axes[2].set_ylim(max(lowest - 5.0, -140.0), None)
    from matplotlib.lines import Line2D

    bound = Line2D([], [], color="black", linestyle="--", linewidth=0.9)
    texts = (r"bound $\gamma/|W_e|$", r"bound $\gamma M_U$", r"bound $\gamma/|W_e|$")
    for axis, text, where in zip(axes, texts, ("lower right", "lower left", "lower left"), strict=True):
        handles, labels = axis.get_legend_handles_labels()
        axis.legend(handles + [bound], labels + [text], loc=where, fontsize="small")
        axis.grid(True, which="both", alpha=0.3)
    return figure
