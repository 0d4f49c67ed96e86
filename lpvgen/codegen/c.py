"""Emit an :class:`~lpvgen.synthesis.controller.LPVController` as C99 sources.

The pipeline is three small stages: :func:`template_context` turns the controller into plain
strings (exact C literals, sanitised comments), :func:`render_files` renders ``templates/c/*.j2``
with it and adds the hand-written ``c_runtime/`` files, and :func:`lpvgen.runtime.outputs.write_folder`
puts the result in place (only lpvgen's own files, listed in a manifest, are ever replaced).
:func:`emit_c` runs the three. The output depends on nothing but the arguments: no timestamps,
no paths, no dictionary order.
"""

import logging
import math
import re
from collections.abc import Callable, Mapping
from fractions import Fraction
from pathlib import Path
from typing import Any, Literal

import jinja2
import numpy as np

from lpvgen.codegen.template_cache import template_cache
from lpvgen.runtime.errors import SpecError
from lpvgen.runtime.outputs import write_folder
from lpvgen.runtime.resources import data_folder
from lpvgen.spec.identifiers import prefix_problem
from lpvgen.spec.signals import Signals, controller_inputs
from lpvgen.spec.switching import ARBITRARY, SwitchingClass
from lpvgen.synthesis.controller import (
    PERIOD_END_TOLERANCE,
    SINGLE_END_ULPS,
    LPVController,
    has_one_output_map,
    period_end_tolerance,
)

log = logging.getLogger(__name__)

Precision = Literal["double", "single"]

#: Templates (in ``templates/c/``) and the files they render to; ``{prefix}`` is substituted.
TEMPLATES: tuple[tuple[str, str], ...] = (
    ("{prefix}.h.j2", "{prefix}.h"),
    ("{prefix}.c.j2", "{prefix}.c"),
    ("CMakeLists.txt.j2", "CMakeLists.txt"),
    ("main.c.j2", "main.c"),
    ("README.md.j2", "README.md"),
)

#: Hand-written runtime files copied verbatim from ``c_runtime/``.
RUNTIME_FILES: tuple[str, ...] = ("lpv_runtime.h", "lpv_runtime.c")



# ------------------------------------------------------------------------------------ literals
def _float32_neighbours(value: np.float32) -> tuple[Fraction, Fraction]:
    """The exact values of the float32 numbers just below and above ``value``."""
    target = Fraction(float(value))
    below = np.nextafter(value, np.float32(-np.inf))
    above = np.nextafter(value, np.float32(np.inf))
    low = Fraction(float(below)) if np.isfinite(below) else 2 * target - Fraction(float(above))
    high = Fraction(float(above)) if np.isfinite(above) else 2 * target - Fraction(float(below))
    return low, high


def _rounds_to_float32(text: str, value: np.float32) -> bool:
    """True if the decimal ``text`` rounds to nearest float32 as ``value``, without a tie."""
    exact, target = Fraction(text), Fraction(float(value))
    low, high = _float32_neighbours(value)
    distance = abs(exact - target)
    return distance < abs(exact - low) and distance < abs(exact - high)


def c_literal(value: float, precision: Precision, what: str) -> str:
    """An exact C floating literal of ``value`` in the given precision.

    Parameters
    ----------
    value : float
        The number.
    precision : {"double", "single"}
        ``"double"``: ``repr(value)``, the shortest decimal that reads back as the same double.
        ``"single"``: ``value`` rounded to float32 first, then the shortest decimal that a
        correctly rounding compiler reads back as that float32 (checked exactly with
        fractions), with the ``f`` suffix.
    what : str
        What the number is, for the error message.

    Returns
    -------
    str
        The literal, e.g. ``"0.001"`` or ``"0.001f"``.

    Raises
    ------
    SpecError
        If ``value`` is not finite, or overflows single precision.

    """
    number = float(value)
    if not math.isfinite(number):
        raise SpecError(f"{what} = {number!r}: the controller must be finite to be emitted as C")
    if precision == "double":
        return repr(number)
    with np.errstate(over="ignore"):
        single = np.float32(number)
    if not np.isfinite(single):
        raise SpecError(f"{what} = {number!r} overflows single precision; emit with precision=\"double\"")
    for text in (str(single), repr(float(single))):
        if re.fullmatch(r"-?\d+(\.\d*)?([eE][-+]?\d+)?", text) and ("." in text or "e" in text):
            if _rounds_to_float32(text, single):
                return text + "f"
    return float(single).hex() + "f"  # a C99 hexadecimal literal, always exact


def _provenance_value(value: Any) -> str:
    """Floats (γ, say) with ``repr`` so that they are written exactly, the rest with ``str``."""
    return repr(float(value)) if isinstance(value, float) else str(value)


def provenance_lines(provenance: Mapping[str, Any] | None) -> list[str]:
    """``key: value`` lines for the header comments, sorted by key, each safe in a comment."""
    return [f"{_comment(key)}: {_comment(_provenance_value(value))}"
            for key, value in sorted((str(k), v) for k, v in (provenance or {}).items())]


def _parenthesised(literal: str) -> str:
    """``literal`` in parentheses if negative, to read well after a binary minus."""
    return f"({literal})" if literal.startswith("-") else literal


def _comment(text: Any) -> str:
    """``text`` as one line that is safe inside a C block comment and a Markdown or CMake line.

    Whitespace runs (newlines included) become one space and other unprintable characters ``?``;
    ``/*`` and ``*/`` get a backslash between their characters (no nested or early end of the
    comment, no ``-Wcomment``), and so does every ``??`` (no trigraph such as ``??/``, a line
    splice, under ``-trigraphs`` or C89). A trailing backslash gets a space after it.
    """
    line = " ".join(str(text).split())
    line = "".join(ch if ch.isprintable() else "?" for ch in line)
    while "/*" in line or "*/" in line or "??" in line:
        line = line.replace("/*", "/\\*").replace("*/", "*\\/").replace("??", "?\\?")
    return line + " " if line.endswith("\\") else line


#: ``text`` as one line safe in a C block comment (the fixed-point target uses it too).
safe_comment = _comment


# ----------------------------------------------------------------------------------- validation
def check_prefix(prefix: str) -> str:
    """Return ``prefix`` if it can name the generated C files, CMake targets and identifiers.

    The rule is the one the spec reader applies (:mod:`lpvgen.spec.identifiers`), so a prefix that a
    spec accepts is never refused here, and the reverse.

    Parameters
    ----------
    prefix : str
        The candidate prefix.

    Returns
    -------
    str
        ``prefix`` unchanged.

    Raises
    ------
    SpecError
        If :func:`lpvgen.spec.identifiers.prefix_problem` finds a problem (not a C identifier, a
        runtime name, a system header, a CMake reserved target, too long).

    """
    problem = prefix_problem(prefix)
    if problem is not None:
        raise SpecError(f"prefix = {prefix!r}: {problem}; it names the generated files and functions")
    return prefix


def _check_precision(precision: str) -> None:
    if precision not in ("double", "single"):
        raise SpecError(f"precision = {precision!r}: use \"double\" or \"single\"")


def _check_controller(controller: LPVController) -> tuple[int, int, int]:
    nx, ny, nu = controller.nx, controller.ny, controller.nu
    if min(nx, ny, nu) < 1:
        raise SpecError(
            f"controller: nx = {nx}, ny = {ny}, nu = {nu}; the C target needs at least one state, "
            "one input and one output"
        )
    for i, vertex in enumerate(controller.vertices):
        for name, matrix, shape in (("A", vertex.A, (nx, nx)), ("B", vertex.B, (nx, ny)),
                                    ("C", vertex.C, (nu, nx)), ("D", vertex.D, (nu, ny))):
            if np.shape(matrix) != shape:
                raise SpecError(f"controller vertex {i}: {name} has shape {np.shape(matrix)}, "
                                f"expected {shape}")
    if len(controller.input_names) != ny or len(controller.output_names) != nu:
        raise SpecError(
            f"controller: {len(controller.input_names)} input_names for {ny} inputs and "
            f"{len(controller.output_names)} output_names for {nu} outputs; give one name each"
        )
    return nx, ny, nu


# -------------------------------------------------------------------------------------- context
def _coordinate_context(controller: LPVController, lit: Callable[[float, str], str]) -> dict[str, Any]:
    """The constants of α(h) (polytope.py, eqs. 37-40 corrected) as literals."""
    poly = controller.polytope
    if poly.num_vertices == 1:
        return {"kind": "single", "kind_description": "single vertex (h_min = h_max)"}
    if poly.kind == "grid":
        delta_max = poly.h_max - poly.h_min
        intervals = poly.num_vertices - 1
        return {
            "kind": "grid",
            "kind_description": (f"grid of {poly.num_vertices} periods (the exact sampled plant at each in "
                                 "the synthesis; K(h) linear between neighbours)"),
            "delta_max_repr": repr(delta_max),
            "inv_delta_max": lit(1.0 / delta_max, "1/delta_max"),
            "intervals": intervals,
            "intervals_literal": lit(float(intervals), "the number of grid intervals"),
            "periods_repr": ", ".join(repr(float(h)) for h in poly.periods),
        }
    if poly.kind == "reduced":
        delta_max = poly.h_max - poly.h_min
        return {
            "kind": "reduced",
            "kind_description": "reduced simplex (eq. 19)",
            "delta_max_repr": repr(delta_max),
            "inv_delta_max": lit(1.0 / delta_max, "1/delta_max"),
        }
    lower, upper = poly.power_bounds
    coordinates = []
    for j in range(1, poly.order + 1):
        low, high = float(lower[j - 1]), float(upper[j - 1])
        span = high - low
        coordinates.append({
            "j": j,
            "half": 2 ** (j - 1),
            "lo": _parenthesised(lit(low, f"lo_{j}")),
            "lo_repr": repr(low),
            "hi_repr": repr(high),
            "inv_span": lit(1.0 / span, f"1/span_{j}") if span > 0.0 else None,
        })
    return {
        "kind": "full",
        "kind_description": "full box (eq. 14)",
        "h0": lit(poly.h0, "h0"),
        "h0_repr": repr(poly.h0),
        "coordinates": coordinates,
    }


def _vertex_context(controller: LPVController, lit: Callable[[float, str], str]) -> list[dict[str, Any]]:
    """Each vertex table Θ_i = [C_i D_i; A_i − I B_i], row by row, as literals.

    The state rows hold ``A_i − I`` (computed in double, then rounded): the runtime updates
    ``x ← x + ((A − I) x + B y)``, the δ-operator form, which keeps the slow controller poles
    (0.99998 for the pendulum) accurate in single precision (docs/synthesis.md).
    """
    vertices = []
    for i, vertex in enumerate(controller.vertices):
        theta = np.block([[vertex.C, vertex.D], [vertex.A - np.eye(controller.nx), vertex.B]])
        labels = [f"u[{k}]" for k in range(controller.nu)] + [f"x[{k}]" for k in range(controller.nx)]
        rows = [
            {"label": label, "entries": [lit(v, f"controller vertex {i} entry ({r}, {c})")
                                        for c, v in enumerate(row)]}
            for r, (label, row) in enumerate(zip(labels, theta.tolist(), strict=True))
        ]
        omega = ", ".join(repr(float(w)) for w in controller.polytope.vertices[i])
        vertices.append({"index": i, "omega": omega, "rows": rows})
    return vertices


#: Macros of the header that do not come from the signal names.
_FIXED_MACROS = ("NX", "NY", "NU", "NUM_VERTICES", "TAYLOR_ORDER", "H_MIN", "H_MAX", "H_END_TOLERANCE",
                 "HAS_FEEDTHROUGH", "THETA_ROWS", "THETA_COLS", "THETA_SIZE", "H")


#: Significant initial characters of a macro name that C99 guarantees (5.2.4.1).
MAX_MACRO_LENGTH = 63


def macro_namer(PREFIX: str, reserved: tuple[str, ...] = ()) -> Callable[[str, str], str]:
    """A function ``macro(name, where)`` giving ``{PREFIX}_{NAME}``, refusing a macro given twice.

    ``reserved`` are the header's other macro names (without the prefix); a clash, or a macro
    longer than the :data:`MAX_MACRO_LENGTH` characters C99 keeps significant (a 32-character
    prefix with a 32-character signal name), raises :class:`SpecError` naming ``where`` (the signal).
    """
    macros = {f"{PREFIX}_{name}" for name in reserved}

    def macro(name: str, where: str) -> str:
        full = f"{PREFIX}_{name.upper()}"
        if len(full) > MAX_MACRO_LENGTH:
            raise SpecError(f"{where}: its C macro {full[:24]}… is {len(full)} characters long, over the "
                            f"{MAX_MACRO_LENGTH} that C99 keeps significant; shorten the signal name or the "
                            "prefix (--prefix)")
        if full in macros:
            raise SpecError(f"{where}: its C macro {full} clashes with another macro of the header; rename "
                            "the signal")
        macros.add(full)
        return full

    return macro


def _signal_context(controller: LPVController, signals: Signals | None, PREFIX: str,
                    lit: Callable[[float, str], str], precision: Precision = "double") -> dict[str, Any]:
    """The header's table of y and u entries (index, name, unit, role, limits) and their index macros.

    Without ``signals`` the table holds the controller's own names and no macros are defined.
    """
    if signals is None:
        y_rows = [{"name": _comment(n), "unit": "", "role": "", "macro": None}
                  for n in controller.input_names]
        u_rows = [{"name": _comment(n), "unit": "", "macro": None, "limits": None}
                  for n in controller.output_names]
        return {"y_rows": y_rows, "u_rows": u_rows, "limited_outputs": []}
    entries = controller_inputs(signals)
    if len(entries) != controller.ny or len(signals.inputs) != controller.nu:
        raise SpecError(f"signals: {len(entries)} controller inputs and {len(signals.inputs)} outputs named "
                        f"for a controller with {controller.ny} and {controller.nu}; re-run `lpvgen design`")
    macro = macro_namer(PREFIX, _FIXED_MACROS)
    y_rows = [{"name": e.signal.name, "unit": _comment(e.signal.unit), "role": e.role,
               "macro": macro(f"Y_{e.signal.name}", f"y[{i}] = {e.signal.name!r}")}
              for i, e in enumerate(entries)]
    u_rows = []
    for i, signal in enumerate(signals.inputs):
        where = f"plant.inputs[{i}].name = {signal.name!r}"
        row: dict[str, Any] = {"name": signal.name, "unit": _comment(signal.unit), "limits": None,
                               "macro": macro(f"U_{signal.name}", where)}
        if signal.limited:
            assert signal.min is not None and signal.max is not None
            low, high = lit(signal.min, f"plant.inputs[{i}].min"), lit(signal.max, f"plant.inputs[{i}].max")
            rounded = np.float32 if precision == "single" else float
            if not rounded(signal.min) < rounded(signal.max):  # min < max as doubles, one float
                raise SpecError(f"plant.inputs[{i}].min = {signal.min!r} and max = {signal.max!r}: both "
                                f"round to {low} in single precision, so the C would clamp u[{i}] to one "
                                "value; widen the limits or emit with --precision double")
            row["limits"] = {
                "min_repr": repr(signal.min), "max_repr": repr(signal.max),
                "min": _parenthesised(low),
                "max": _parenthesised(high),
                "min_macro": macro(f"U_MIN_{signal.name}", where),
                "max_macro": macro(f"U_MAX_{signal.name}", where),
            }
        u_rows.append(row)
    return {"y_rows": y_rows, "u_rows": u_rows,
            "limited_outputs": [row for row in u_rows if row["limits"] is not None]}


def runtime_version(header: str = "lpv_runtime.h", macro: str = "LPV_RUNTIME_VERSION") -> str:
    """The interface version ``macro`` defined by ``c_runtime/<header>``."""
    text = data_folder("c_runtime").joinpath(header).read_text(encoding="utf-8")
    match = re.search(rf"^#define {macro} (\d+)\s*$", text, re.MULTILINE)
    if match is None:  # pragma: no cover - a broken installation
        raise RuntimeError(f"c_runtime/{header} does not define {macro}")
    return match.group(1)


#: The header's sentence on which period to pass to ``*_set_period``, per ``sampling.schedule``.
PERIOD_TO_PASS = {
    "ahead": ("pass h = the interval ahead, from this sample to the next (the period the",
              "scheduler programs for the next release): the loop gamma_certified covers "
              "(sampling.schedule = \"ahead\")"),
    "behind": ("pass h = the interval behind, measured from the previous sample to this one: the loop",
               "gamma_certified covers (sampling.schedule = \"behind\")"),
}


def template_context(controller: LPVController, *, prefix: str, precision: Precision = "double",
                     provenance: Mapping[str, Any] | None = None,
                     signals: Signals | None = None, schedule: str = "ahead",
                     switching: SwitchingClass = ARBITRARY) -> dict[str, Any]:
    """Everything the C templates need, as strings and plain values.

    Parameters
    ----------
    controller : LPVController
        The controller to emit.
    prefix : str
        C prefix of the generated names and files.
    precision : {"double", "single"}
        Arithmetic of the generated code.
    provenance : mapping, optional
        Key-value pairs for the header comments (lpvgen version, design name, spec sha256, γ);
        written sorted by key.
    signals : Signals, optional
        Names, units and actuator limits (``spec.signals``): the header's signal table, the index
        macros ``{PREFIX}_Y_<name>``/``{PREFIX}_U_<name>`` and, for inputs with limits,
        ``{PREFIX}_U_MIN_<name>``/``_MAX_`` and the clamp of u. Without it the table uses the
        controller's names and there are no macros and no clamp.
    schedule : {"ahead", "behind"}
        ``sampling.schedule``: the header says which period to pass to ``*_set_period``; with
        ``"behind"`` the C also has ``{prefix}_step_behind`` (the update a sample late, over the
        measured interval), which needs one output map (``has_one_output_map``).
    switching : SwitchingClass
        The switching class the design claims (``sampling.max_rate``, ``dwell``): a header comment
        line and the macros ``{PREFIX}_MAX_RATE`` (0: no bound) and ``{PREFIX}_DWELL`` (1: none).

    Returns
    -------
    dict
        The template context.

    """
    check_prefix(prefix)
    _check_precision(precision)
    nx, ny, nu = _check_controller(controller)
    if schedule == "behind" and not has_one_output_map(controller.vertices):
        raise SpecError("sampling.schedule = \"behind\": the controller's output map differs between "
                        "vertices (or D != 0), so u would need the interval ahead; use schedule = "
                        "\"ahead\"")

    def lit(value: float, what: str) -> str:
        return c_literal(value, precision, what)

    poly = controller.polytope
    context: dict[str, Any] = {
        "prefix": prefix,
        "PREFIX": prefix.upper(),
        "precision": precision,
        "use_float": precision == "single",
        "real_type": "float" if precision == "single" else "double",
        "runtime_version": runtime_version(),
        "provenance": provenance_lines(provenance),
        "nx": nx, "ny": ny, "nu": nu,
        "num_vertices": poly.num_vertices,
        "order": poly.order,
        "h_min": lit(poly.h_min, "h_min"),
        "h_max": lit(poly.h_max, "h_max"),
        "h_min_repr": repr(poly.h_min),
        "h_max_repr": repr(poly.h_max),
        "h_end_tolerance": lit(period_end_tolerance(poly.h_max, precision), "h end tolerance"),
        "h_end_tolerance_rule": (f"{PERIOD_END_TOLERANCE!r} h_max" if precision == "double" else
                                 f"the larger of {PERIOD_END_TOLERANCE!r} h_max and {SINGLE_END_ULPS} float "
                                 "ulps of h_max"),
        "zero": lit(0.0, "0"),
        "one": lit(1.0, "1"),
        "has_feedthrough": any(bool(np.any(np.asarray(v.D) != 0.0)) for v in controller.vertices),
        "vertices": _vertex_context(controller, lit),
        "period_to_pass": PERIOD_TO_PASS[schedule],
        "behind": schedule == "behind",
        "anti_windup": _anti_windup_context(controller, lit),
        "switching": _switching_context(switching, lit),
    }
    context.update(_signal_context(controller, signals, prefix.upper(), lit, precision))
    if context["anti_windup"] is not None and len(context["limited_outputs"]) != nu:
        raise SpecError("problem.anti_windup = \"static\": every output needs actuator limits in the C "
                        "(pass the spec's signals)")
    context.update(_coordinate_context(controller, lit))
    return context


def switching_words(switching: SwitchingClass) -> str:
    """The header's "Switching class the design claims" line (a safe C comment), for every precision."""
    words = switching.describe()
    if not switching.arbitrary:
        words += " (sampling.max_rate, sampling.dwell); gamma_certified also holds for arbitrary switching"
    return _comment(words)


def _switching_context(switching: SwitchingClass, lit) -> dict[str, str]:
    """The header's switching line and the literals of its two macros."""
    return {"words": switching_words(switching), "kind": switching.kind,
            "max_rate": lit(switching.max_rate or 0.0, "max_rate"), "dwell": str(switching.dwell or 1)}


def _anti_windup_context(controller: LPVController, lit) -> list[dict[str, Any]] | None:
    """The rows of the static anti-windup gain E as literals (one per state), or None without it."""
    if controller.anti_windup is None:
        return None
    if not has_one_output_map(controller.vertices):  # u = C x is what the update recomputes
        raise SpecError("problem.anti_windup: the controller's output map differs between vertices")
    E = np.asarray(controller.anti_windup, dtype=float)
    return [{"label": f"x[{i}]", "entries": [lit(float(v), f"E[{i}][{j}]") for j, v in enumerate(row)]}
            for i, row in enumerate(E)]


# ------------------------------------------------------------------------------------ rendering
def jinja_environment() -> jinja2.Environment:
    """The Jinja environment of ``templates/c/`` (strict undefined, trimmed blocks, no escaping).

    Compiled templates are kept between runs (:mod:`lpvgen.codegen.template_cache`).
    """
    folder = data_folder("templates").joinpath("c")

    def load(name: str) -> str:
        return folder.joinpath(name).read_text(encoding="utf-8")

    options = dict(undefined=jinja2.StrictUndefined, keep_trailing_newline=True, trim_blocks=True,
                   lstrip_blocks=True, autoescape=False)
    return jinja2.Environment(loader=jinja2.FunctionLoader(load),
                              bytecode_cache=template_cache(repr(options)), **options)


def render_files(context: Mapping[str, Any], templates: tuple[tuple[str, str], ...] = TEMPLATES,
                 runtime_files: tuple[str, ...] = RUNTIME_FILES) -> dict[str, bytes]:
    """Render every template with ``context`` and add the runtime files.

    Parameters
    ----------
    context : mapping
        As made by :func:`template_context`.
    templates : tuple of (str, str)
        Template names and the files they render to (``{prefix}`` substituted); default the
        floating-point target's (the fixed-point target passes its own).
    runtime_files : tuple of str
        Files copied verbatim from ``c_runtime/``.

    Returns
    -------
    dict of str to bytes
        File name to content, in a fixed order.

    """
    env = jinja_environment()
    files: dict[str, bytes] = {}
    for template_name, output_name in templates:
        text = env.get_template(template_name).render(context)
        files[output_name.replace("{prefix}", context["prefix"])] = text.encode("utf-8")
    runtime = data_folder("c_runtime")
    for name in runtime_files:
        files[name] = runtime.joinpath(name).read_bytes()
    return files


def emit_c(controller: LPVController, outdir: str | Path, *, prefix: str,
           precision: Precision = "double", provenance: Mapping[str, Any] | None = None,
           force: bool = False, signals: Signals | None = None, schedule: str = "ahead",
           switching: SwitchingClass = ARBITRARY) -> Path:
    """Emit ``controller`` as a folder of C99 sources.

    The folder holds ``{prefix}.h`` (the API), ``{prefix}.c`` (vertex tables and α(h)),
    ``lpv_runtime.h/.c`` (kernels), ``main.c`` (an example), ``CMakeLists.txt`` and
    ``README.md``. Two emits with equal arguments give byte-identical folders.

    Parameters
    ----------
    controller : LPVController
        The controller: vertex matrices and polytope.
    outdir : str or Path
        Output folder, created if needed. lpvgen owns the files listed in its manifest
        ``lpvgen-manifest.json`` and replaces only those; every other file stays
        (:func:`lpvgen.runtime.outputs.write_folder`).
    prefix : str
        C identifier that prefixes every generated name (``{prefix}_step``, ``{PREFIX}_NX``, ...).
    precision : {"double", "single"}, default "double"
        Arithmetic of the generated code (``float`` with ``-DLPV_USE_FLOAT`` for single).
    provenance : mapping, optional
        Key-value pairs written sorted into the header comments, e.g. ``lpvgen`` version,
        design name, spec sha256, γ.
    force : bool, default False
        Passed to :func:`lpvgen.runtime.outputs.write_folder`: also write into a folder that has foreign
        files and no manifest.
    signals : Signals, optional
        Names, units and limits of the signals (``spec.signals``), see :func:`template_context`.
    schedule : {"ahead", "behind"}
        ``sampling.schedule``, see :func:`template_context`.
    switching : SwitchingClass
        The switching class the design claims, see :func:`template_context`.

    Returns
    -------
    Path
        The output folder ``outdir``.

    Raises
    ------
    SpecError
        On an invalid ``prefix`` or ``precision``, a controller that cannot be emitted (non-finite
        or too large for the precision), or an ``outdir`` that cannot be written or holds
        files that are not lpvgen's where the generated ones go.

    """
    context = template_context(controller, prefix=prefix, precision=precision, provenance=provenance,
                               signals=signals, schedule=schedule, switching=switching)
    files = render_files(context)
    path = write_folder(files, outdir, force=force)
    log.info("emitted C controller '%s' (%s precision) into %s", prefix, precision, path)
    return path
