"""Emit a :class:`~lpvgen.codegen.fixedpoint.plan.FixedPointPlan` as C99 sources (``--precision q31|q15``).

The same pipeline as the floating-point target (:mod:`lpvgen.codegen.c`): a template context of plain
strings, ``templates/c/fixed_*.j2`` rendered with it by :func:`lpvgen.codegen.c.render_files`, the
hand-written ``c_runtime/lpv_fixed.{h,c}`` added, and :func:`lpvgen.runtime.outputs.write_folder` puts them
in place. Every number written is an integer of the plan, so the C and the Python reference share
them; the output is byte-reproducible.
"""

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from lpvgen.codegen.c import (
    PERIOD_TO_PASS,
    check_prefix,
    macro_namer,
    provenance_lines,
    render_files,
    runtime_version,
    safe_comment,
    switching_words,
)
from lpvgen.codegen.fixedpoint.plan import FixedPointPlan
from lpvgen.codegen.fixedpoint.schedule import seconds_frac_bits
from lpvgen.runtime.errors import SpecError
from lpvgen.runtime.outputs import write_folder
from lpvgen.spec.identifiers import identifier_problem
from lpvgen.spec.signals import Signals, controller_inputs
from lpvgen.spec.switching import ARBITRARY, SwitchingClass
from lpvgen.synthesis.controller import LPVController

#: Templates (in ``templates/c/``) of the fixed-point target and the files they render to.
FIXED_TEMPLATES: tuple[tuple[str, str], ...] = (
    ("fixed_{prefix}.h.j2", "{prefix}.h"),
    ("fixed_{prefix}.c.j2", "{prefix}.c"),
    ("fixed_CMakeLists.txt.j2", "CMakeLists.txt"),
    ("fixed_main.c.j2", "main.c"),
    ("fixed_README.md.j2", "README.md"),
)

#: The integer runtime copied from ``c_runtime/``.
FIXED_RUNTIME_FILES: tuple[str, ...] = ("lpv_fixed.h", "lpv_fixed.c")


def int_literal(value: int, bits: int) -> str:
    """A C literal of a signed ``bits``-bit integer (the most negative one as ``(-MAX - 1)``)."""
    if value == -(1 << (bits - 1)):
        return f"(-{(1 << (bits - 1)) - 1} - 1)"
    if bits > 32:
        return f"INT64_C({value})"
    return str(value)


#: Macros of the fixed-point header that do not come from the signal names.
FIXED_POINT_MACROS = ("NX", "NY", "NU", "NUM_VERTICES", "TAYLOR_ORDER", "WORD_BITS", "TICK_HZ", "TICKS_MIN",
                      "TICKS_MAX", "H_FRAC", "THETA_ROWS", "THETA_COLS", "THETA_SIZE", "H")


def _signal_rows(plan: FixedPointPlan, controller: LPVController, signals: Signals | None,
                 PREFIX: str) -> dict[str, Any]:
    macro = macro_namer(PREFIX, FIXED_POINT_MACROS)
    bits = plan.word.bits
    entries = controller_inputs(signals) if signals is not None else ()
    y_rows = []
    for j, fmt in enumerate(plan.y_formats):
        name = entries[j].signal.name if entries else controller.input_names[j]
        role = entries[j].role if entries else ""
        y_rows.append({
            "name": name, "unit": safe_comment(fmt.unit), "role": role, "format": fmt.describe(),
            "frac": fmt.frac,
            "low": fmt.low, "high": fmt.high, "low_literal": int_literal(fmt.low, bits),
            "high_literal": int_literal(fmt.high, bits),
            "low_repr": repr(fmt.to_value(fmt.low)), "high_repr": repr(fmt.to_value(fmt.high)),
            "macro": macro(f"Y_{name}", f"y[{j}] = {name!r}"), "frac_macro": macro(f"Y_FRAC_{name}", name),
            "min_macro": macro(f"Y_MIN_{name}", name), "max_macro": macro(f"Y_MAX_{name}", name)})
    u_rows = []
    for i, fmt in enumerate(plan.u_formats):
        name = signals.inputs[i].name if signals is not None else controller.output_names[i]
        clamp = plan.u_clamps[i]
        error = float(plan.error_output[i])
        limited = clamp.flag == 32
        u_rows.append({
            "name": name, "unit": safe_comment(fmt.unit), "format": fmt.describe(), "frac": fmt.frac,
            "clamp": (f"clamped to the actuator limits [{fmt.to_value(clamp.low)!r}, "
                      f"{fmt.to_value(clamp.high)!r}]" if limited else "saturated to its word"),
            "low_literal": int_literal(clamp.low, bits), "high_literal": int_literal(clamp.high, bits),
            "flag": clamp.flag, "error_repr": repr(error), "error_lsb": math.ceil(error * 2.0**fmt.frac),
            "macro": macro(f"U_{name}", f"u[{i}] = {name!r}"), "frac_macro": macro(f"U_FRAC_{name}", name),
            "min_macro": macro(f"U_MIN_{name}", name), "max_macro": macro(f"U_MAX_{name}", name),
            "error_macro": macro(f"U_ERROR_LSB_{name}", name)})
    x_rows = [{"format": fmt.describe(), "bound_repr": repr(float(plan.state_bound[k])), "low": fmt.low,
               "high": fmt.high, "error_repr": repr(float(plan.error_state[k]))}
              for k, fmt in enumerate(plan.x_formats)]
    return {"y_rows": y_rows, "u_rows": u_rows, "x_rows": x_rows}


def _vertex_rows(plan: FixedPointPlan, controller: LPVController) -> list[dict[str, Any]]:
    labels = [f"u[{i}]" for i in range(plan.nu)] + [f"x[{k}]" for k in range(plan.nx)]
    bits = plan.word.bits
    result = []
    for i in range(plan.num_vertices):
        table = plan.tables.array(i)
        rows = [{"label": label, "entries": [int_literal(int(v), bits) for v in row]}
                for label, row in zip(labels, table.tolist(), strict=True)]
        omega = ", ".join(repr(float(w)) for w in controller.polytope.vertices[i])
        result.append({"index": i, "omega": omega, "rows": rows})
    return result


def _time_base_literal(base) -> list[str]:
    return [f"{base.lowest}u", f"{base.highest}u", f"INT64_C({base.scale})", f"INT64_C({base.offset})",
            str(base.shift)]


def fixed_template_context(plan: FixedPointPlan, controller: LPVController, *, prefix: str,
                           provenance: Mapping[str, Any] | None = None,
                           signals: Signals | None = None, schedule: str = "ahead",
                           switching: SwitchingClass = ARBITRARY) -> dict[str, Any]:
    """Everything the fixed-point templates need, as strings and plain values.

    Parameters
    ----------
    plan : FixedPointPlan
        The formats, tables and bounds (:func:`lpvgen.codegen.fixedpoint.plan.plan_fixed_point`).
    controller : LPVController
        The controller the plan was made of (names, polytope).
    prefix : str
        C prefix.
    provenance : mapping, optional
        Key-value pairs for the header comments.
    signals : Signals, optional
        The spec's signals (names, units, roles).
    schedule : {"ahead", "behind"}
        ``sampling.schedule``: the header says which period to pass.
    switching : SwitchingClass
        The switching class the design claims: a header line, ``{PREFIX}_MAX_RATE_TICKS`` (the rate in
        timer ticks per sample, rounded down so that it implies the bound in seconds; 0: no bound) and
        ``{PREFIX}_DWELL`` (1: none).
    """
    check_prefix(prefix)
    if identifier_problem(prefix) is not None:  # pragma: no cover - check_prefix is stricter
        raise SpecError(f"prefix = {prefix!r}: not a C identifier")
    poly = controller.polytope
    PREFIX = prefix.upper()
    tick_hz = float(plan.ticks.rate)
    context: dict[str, Any] = {
        "prefix": prefix, "PREFIX": PREFIX, "precision": plan.word.precision, "q15": plan.word.bits == 16,
        "word_type": plan.word.word_type, "acc_type": plan.word.accumulator_type, "word_bits": plan.word.bits,
        "word_max": plan.word.word_max, "alpha_bits": plan.word.alpha_bits,
        "fixed_version": runtime_version("lpv_fixed.h", "LPV_FIXED_VERSION"),
        "provenance": provenance_lines(provenance),
        "nx": plan.nx, "ny": plan.ny, "nu": plan.nu, "num_vertices": poly.num_vertices, "order": poly.order,
        "h_min_repr": repr(poly.h_min), "h_max_repr": repr(poly.h_max),
        "kind_description": ("single vertex (h_min = h_max)" if poly.num_vertices == 1
                             else f"grid of {poly.num_vertices} periods (the exact sampled plant at each in "
                                  "the synthesis; K(h) linear between neighbours)" if poly.kind == "grid"
                             else "reduced simplex (eq. 19)"),
        "kind": "single" if poly.num_vertices == 1 else poly.kind,
        "intervals": poly.num_vertices - 1,
        "tick_hz": (f"{int(tick_hz)}u" if tick_hz.is_integer() and tick_hz < 2**32
                    else safe_comment(repr(tick_hz))),
        "ticks_min": f"{plan.ticks.lowest}u", "ticks_max": f"{plan.ticks.highest}u",
        "h_frac": seconds_frac_bits(plan.seconds),
        "tick_base": _time_base_literal(plan.ticks), "h_base": _time_base_literal(plan.seconds),
        "shifts": [str(s) for s in plan.tables.shifts],
        "methods": safe_comment("; ".join(plan.methods)),
        "vertices": _vertex_rows(plan, controller),
        "period_to_pass": PERIOD_TO_PASS[schedule],
        "behind": schedule == "behind",
        "switching": {"words": switching_words(switching), "dwell": str(switching.dwell or 1),
                      "max_rate_ticks": f"{math.floor((switching.max_rate or 0.0) * tick_hz)}u"},
        "anti_windup": ("states bounded through x+ = (A - EC)x + B y + E sat(u), the error through the "
                        "clamp's slope in [0, 1]" if plan.anti_windup else ""),
    }
    context.update(_signal_rows(plan, controller, signals, PREFIX))
    return context


def emit_fixed_c(plan: FixedPointPlan, controller: LPVController, outdir: str | Path, *, prefix: str,
                 provenance: Mapping[str, Any] | None = None, force: bool = False,
                 signals: Signals | None = None, schedule: str = "ahead",
                 switching: SwitchingClass = ARBITRARY) -> Path:
    """Emit the fixed-point controller of ``plan`` as a folder of C99 sources.

    The folder holds ``{prefix}.h`` (API, Q formats, guarantees), ``{prefix}.c`` (integer tables),
    ``lpv_fixed.h/.c`` (kernels), ``main.c``, ``CMakeLists.txt`` and ``README.md``; see
    :func:`lpvgen.codegen.emit_c` for ``outdir`` and ``force``.

    Returns
    -------
    Path
        The output folder.
    """
    context = fixed_template_context(plan, controller, prefix=prefix, provenance=provenance, signals=signals,
                                     schedule=schedule, switching=switching)
    return write_folder(render_files(context, FIXED_TEMPLATES, FIXED_RUNTIME_FILES), outdir, force=force)
