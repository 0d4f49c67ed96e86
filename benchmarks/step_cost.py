"""Instructions per p_step and p_set_period of generated controllers, against a plain mat-vec.

For each design and precision it emits the C, compiles ``{prefix}.c``, ``lpv_runtime.c``, a
driver and a baseline (each its own translation unit, ``gcc -std=c99 -O2``, x86-64), and counts
instructions with ``valgrind --tool=callgrind --toggle-collect=FUNCTION``: only instructions
executed inside FUNCTION and its callees are counted, so the driver's loop, the call setup and
the program start are not. The driver calls FUNCTION ``CALLS`` times; the count is divided by
``CALLS``.

The baseline is a plain dense row-major mat-vec ``out = M v`` of the size of the blended matrix,
``(n_K + n_u) × (n_K + n_y)``, with the dimensions as compile-time constants (as the generated
code has them), compiled with the same flags.

Targets: ``p_step <= 1.25 × baseline + 20`` instructions and ``p_set_period <= 1.25 · r ×
baseline`` (r vertices: the blend is r mat-vec-sized multiply-add passes).

Run::

    PYTHONPATH=. python benchmarks/step_cost.py [DESIGN.json ...]

Without arguments it designs the pendulum (N = 2, reduced, 3 vertices), the pendulum with the
full box at N = 3 (8 vertices) and a random plant of order 8 (``common.random_plant``).
"""

import argparse
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from common import (
    machine_summary,
    pendulum_spec_text,
    random_plant_spec_text,
    scratch_folder,
    table,
    tool_version,
)

#: Calls per measured function; the per-call count is the callgrind total over CALLS.
CALLS = 1000
COMPILE_FLAGS = ("-std=c99", "-O2")
STEP_SLOPE, STEP_OFFSET, SET_PERIOD_SLOPE = 1.25, 20.0, 1.25

DRIVER = r"""/* Benchmark driver: calls one function CALLS times (selected by argv[1]). */
#include <stdio.h>
#include <string.h>

#include "{p}.h"

#define CALLS {calls}

void baseline_matvec(const {p}_real *m, const {p}_real *v, {p}_real *out);

static {p}_real matrix[{P}_THETA_ROWS * {P}_THETA_COLS];
static {p}_real vector[{P}_THETA_COLS];
static {p}_real result[{P}_THETA_ROWS];

int main(int argc, char **argv)
{{
    {p}_state_t s;
    {p}_real y[{P}_NY];
    {p}_real u[{P}_NU];
    volatile {p}_real sink = 0;
    const char *mode = argc > 1 ? argv[1] : "";
    const {p}_real h_a = {P}_H_MIN + ({P}_H_MAX - {P}_H_MIN) * ({p}_real)0.25;
    const {p}_real h_b = {P}_H_MIN + ({P}_H_MAX - {P}_H_MIN) * ({p}_real)0.75;

    for (int i = 0; i < {P}_NY; ++i) {{
        y[i] = ({p}_real)(i + 1) / ({p}_real)100;
    }}
    for (int i = 0; i < {P}_THETA_ROWS * {P}_THETA_COLS; ++i) {{
        matrix[i] = ({p}_real)(i % 7) / ({p}_real)8;
    }}
    for (int i = 0; i < {P}_THETA_COLS; ++i) {{
        vector[i] = ({p}_real)(i + 1) / ({p}_real)16;
    }}
    {p}_init(&s); /* scheduled at h_min; set_period is not called outside the measured loops */
    if (strcmp(mode, "step") == 0) {{
        for (int k = 0; k < CALLS; ++k) {{
            {p}_step(&s, y, u);
            sink = sink + u[0];
        }}
    }} else if (strcmp(mode, "output") == 0) {{
        for (int k = 0; k < CALLS; ++k) {{
            {p}_output(&s, y, u);
            sink = sink + u[0];
        }}
    }} else if (strcmp(mode, "update") == 0) {{
        for (int k = 0; k < CALLS; ++k) {{
            {p}_update(&s, y);
        }}
        sink = sink + s.x[0];
    }} else if (strcmp(mode, "set_period") == 0) {{
        for (int k = 0; k < CALLS; ++k) {{ /* alternating h: every call blends */
            sink = sink + ({p}_real){p}_set_period(&s, (k & 1) ? h_a : h_b);
        }}
    }} else if (strcmp(mode, "set_period_same") == 0) {{
        for (int k = 0; k < CALLS; ++k) {{ /* h = h_min, as after init: the early return */
            sink = sink + ({p}_real){p}_set_period(&s, {P}_H_MIN);
        }}
    }} else if (strcmp(mode, "baseline") == 0) {{
        for (int k = 0; k < CALLS; ++k) {{
            baseline_matvec(matrix, vector, result);
            sink = sink + result[0];
        }}
    }} else {{
        fprintf(stderr, "unknown mode '%s'\n", mode);
        return 2;
    }}
    printf("%g\n", (double)sink);
    return 0;
}}
"""

BASELINE = r"""/* The baseline: a plain dense row-major mat-vec out = M v of the size of theta. */
#include "{p}.h"

void baseline_matvec(const {p}_real *m, const {p}_real *v, {p}_real *out);

void baseline_matvec(const {p}_real *m, const {p}_real *v, {p}_real *out)
{{
    for (int i = 0; i < {P}_THETA_ROWS; ++i) {{
        {p}_real sum = ({p}_real)0;
        for (int j = 0; j < {P}_THETA_COLS; ++j) {{
            sum += m[i * {P}_THETA_COLS + j] * v[j];
        }}
        out[i] = sum;
    }}
}}
"""

#: mode -> the function whose inclusive instructions are counted.
MODES = {"step": "{p}_step", "set_period": "{p}_set_period", "set_period_same": "{p}_set_period",
         "output": "{p}_output", "update": "{p}_update", "baseline": "baseline_matvec"}


@dataclass
class Counts:
    """Instructions per call of each mode, and the sizes they relate to."""

    name: str
    precision: str
    nx: int
    ny: int
    nu: int
    vertices: int
    per_call: dict

    @property
    def macs(self) -> int:
        """Multiply-adds of one mat-vec of theta."""
        return (self.nx + self.nu) * (self.nx + self.ny)


def build(emitted: Path, prefix: str, precision: str, folder: Path) -> Path:
    """Compile the emitted controller, the driver and the baseline into one executable."""
    folder.mkdir(parents=True, exist_ok=True)
    P = prefix.upper()
    (folder / "driver.c").write_text(DRIVER.format(p=prefix, P=P, calls=CALLS))
    (folder / "baseline.c").write_text(BASELINE.format(p=prefix, P=P))
    defines = ["-DLPV_USE_FLOAT"] if precision == "single" else []
    objects = []
    for source in (emitted / f"{prefix}.c", emitted / "lpv_runtime.c", folder / "driver.c",
                   folder / "baseline.c"):
        obj = folder / f"{source.stem}.o"
        subprocess.run(["gcc", *COMPILE_FLAGS, *defines, f"-I{emitted}", "-c", str(source), "-o", str(obj)],
                       check=True)
        objects.append(str(obj))
    executable = folder / "bench"
    subprocess.run(["gcc", *objects, "-o", str(executable)], check=True)
    return executable


def count(executable: Path, mode: str, function: str) -> float:
    """Instructions executed inside ``function`` (inclusive) per call, for one run of ``mode``."""
    out = executable.parent / f"callgrind.{mode}.out"
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                    f"--toggle-collect={function}", str(executable), mode],
                   check=True, capture_output=True, text=True)
    match = re.search(r"^summary:\s+(\d+)", out.read_text(), re.MULTILINE)
    if match is None:
        raise RuntimeError(f"{out}: no summary line")
    return int(match.group(1)) / CALLS


def measure(controller, name: str, precision: str, folder: Path) -> Counts:
    """Emit ``controller`` in ``precision`` and count every mode."""
    from lpvgen.codegen import emit_c

    prefix = "bench"
    emitted = emit_c(controller, folder / f"emit-{precision}", prefix=prefix, precision=precision)
    executable = build(emitted, prefix, precision, folder / f"build-{precision}")
    per_call = {mode: count(executable, mode, function.format(p=prefix)) for mode, function in MODES.items()}
    return Counts(name, precision, controller.nx, controller.ny, controller.nu,
                  controller.polytope.num_vertices, per_call)


def default_designs() -> list[tuple[str, object]]:
    """The pendulum (N = 2 reduced and N = 3 full) and a random plant of order 8, designed now."""
    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import parse_spec

    designs = []
    for name, text in (("pendulum N=2 reduced", pendulum_spec_text(2, "reduced")),
                       ("pendulum N=3 full", pendulum_spec_text(3, "full")),
                       ("random n=8 N=2 reduced", random_plant_spec_text(8))):
        print(f"designing {name} ...", file=sys.stderr, flush=True)
        designs.append((name, design(parse_spec(text, name)).controller))
    return designs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("designs", nargs="*", help="design.json files (default: design three now)")
    args = parser.parse_args(argv)
    for tool in ("gcc", "valgrind"):
        if shutil.which(tool) is None:
            print(f"step_cost: {tool} is not installed", file=sys.stderr)
            return 2
    if args.designs:
        from lpvgen.pipeline.design import Design

        designs = [(Path(p).name, Design.load(p).controller) for p in args.designs]
    else:
        designs = default_designs()
    folder = scratch_folder("step-cost")
    results = []
    for i, (name, controller) in enumerate(designs):
        for precision in ("double", "single"):
            results.append(measure(controller, name, precision, folder / f"design{i}"))

    print(machine_summary())
    print(f"{tool_version(['gcc', '--version'])}; {tool_version(['valgrind', '--version'])}; "
          f"flags {' '.join(COMPILE_FLAGS)}; {CALLS} calls per function\n")
    rows = []
    for c in results:
        base, step, setp = c.per_call["baseline"], c.per_call["step"], c.per_call["set_period"]
        step_limit = STEP_SLOPE * base + STEP_OFFSET
        set_limit = SET_PERIOD_SLOPE * c.vertices * base
        rows.append([c.name, c.precision, f"{c.nx + c.nu}x{c.nx + c.ny}", c.vertices, base,
                     f"{base / c.macs:.2f}", step, f"{step / base:.3f}", f"{step_limit:.0f}",
                     step <= step_limit, setp, f"{setp / (c.vertices * c.macs):.2f}",
                     f"{setp / base:.2f} ({setp / (c.vertices * base):.3f} r)", f"{set_limit:.0f}",
                     setp <= set_limit])
    print(table(["design", "precision", "theta", "r", "baseline Ir", "Ir/MAC", "p_step Ir",
                 "step/base", "step target", "met", "p_set_period Ir", "Ir/MAC (r passes)",
                 "set/base", "set target", "met"], rows,
                "Instructions per call (callgrind, x86-64 gcc -O2)"))
    rows = [[c.name, c.precision, c.per_call["output"], c.per_call["update"], c.per_call["step"],
             f"{c.per_call['step'] / (c.per_call['output'] + c.per_call['update']):.3f}",
             c.per_call["set_period_same"]] for c in results]
    print(table(["design", "precision", "p_output Ir", "p_update Ir", "p_step Ir", "step/(output+update)",
                 "p_set_period, h unchanged"], rows, "The other entry points"))
    print(f"scratch: {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
