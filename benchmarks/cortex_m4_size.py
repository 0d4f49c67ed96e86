"""Flash and RAM of the generated pendulum controller on a Cortex-M4F, single and double precision.

``{prefix}.c`` and ``lpv_runtime.c`` are compiled as emitted with ``arm-none-eabi-gcc -std=c99
-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -Os`` and measured three ways:

1. **objects**: ``arm-none-eabi-size`` of ``{prefix}.o + lpv_runtime.o`` (text, data, bss).
   Flash = text + data; the objects' own RAM = data + bss.
2. **RAM in use**: the caller-owned state struct (``sizeof({prefix}_state_t)``) plus the deepest
   stack of any API call, from GCC's ``-fcallgraph-info=su`` (stack per function and call
   edges, summed along the deepest path). RAM total = data + bss + state + stack.
3. **in an image**: a minimal firmware (the PIL harness's startup and linker script, a main that
   calls every API function once on a static state) linked with ``--gc-sections`` against
   libgcc, minus the same firmware whose main calls nothing. This adds what a real link adds:
   libgcc's soft-float routines for double precision, and drops unused runtime functions.

Target: single precision flash <= 2 KiB and RAM <= 512 B.

Run::

    PYTHONPATH=. python benchmarks/cortex_m4_size.py [--design design.json]
"""

import argparse
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from common import machine_summary, pendulum_spec_text, scratch_folder, table, tool_version

sys.path.insert(0, str(Path(__file__).resolve().parent / "pil"))
import run_pil  # noqa: E402

FLASH_TARGET, RAM_TARGET = 2048, 512
#: Stack bound (bytes) charged to a call into libgcc (``__aeabi_dadd`` ...: the soft-float double
#: routines) or to memset/memcpy (GCC may turn a zeroing loop into memset). They come without
#: call-graph info; libgcc's largest push is 16 bytes (``push {r4, r5, r6, lr}`` in __aeabi_dmul,
#: objdump of libgcc.a), its comparison helpers nest one level, so 32 bytes bounds them.
LIBRARY_STACK_BOUND = 32
LIBRARY_FUNCTIONS = ("memset", "memcpy")
ARM_FLAGS = run_pil.ARM_FLAGS

APP = r"""/* A minimal firmware that uses every API function of the controller once. */
#include "{p}.h"

static {p}_state_t state;

int main(void)
{{
#if USE_CONTROLLER
    {p}_real y[{P}_NY] = {{0}};
    {p}_real u[{P}_NU];
    {p}_init(&state);
    (void){p}_set_period(&state, {P}_H_MAX);
    {p}_output(&state, y, u);
    {p}_update(&state, y);
    {p}_step(&state, y, u);
    return {p}_flags(&state) + (int)u[0];
#else
    return 0;
#endif
}}
"""

PROBE = r"""#include "{p}.h"
/* Its size (arm-none-eabi-nm -S) is sizeof({p}_state_t) on the target. */
char state_size_probe[sizeof({p}_state_t)];
"""


@dataclass
class Sizes:
    """Sizes in bytes of one precision."""

    precision: str
    objects: dict
    state: int
    stack: int
    stack_path: list
    image_text: int
    image_data: int
    image_bss: int

    @property
    def text(self) -> int:
        return sum(v[0] for v in self.objects.values())

    @property
    def data(self) -> int:
        return sum(v[1] for v in self.objects.values())

    @property
    def bss(self) -> int:
        return sum(v[2] for v in self.objects.values())

    @property
    def flash(self) -> int:
        return self.text + self.data

    @property
    def ram(self) -> int:
        return self.data + self.bss + self.state + self.stack


def _run(command: list[str], cwd: Path | None = None) -> str:
    done = subprocess.run(command, capture_output=True, text=True, cwd=cwd, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)}\n{done.stdout}{done.stderr}")
    return done.stdout


def size_of(objects: list[Path]) -> dict:
    """``{file name: (text, data, bss)}`` from arm-none-eabi-size (Berkeley format)."""
    lines = _run(["arm-none-eabi-size", *map(str, objects)]).splitlines()[1:]
    return {Path(line.split()[5]).name: tuple(int(v) for v in line.split()[:3]) for line in lines}


def deepest_stack(callgraphs: list[Path], entries: list[str]) -> tuple[int, list[str]]:
    """Deepest stack (bytes) over ``entries``, from GCC ``.ci`` files (VCG) of all units."""
    usage, edges = {}, {}
    for path in callgraphs:
        text = path.read_text()
        for title, label in re.findall(r'node: \{ title: "([^"]+)" label: "([^"]*)"', text):
            found = re.search(r"\\n(\d+) bytes \((static|dynamic[^)]*)\)", label)
            if found:
                if found.group(2) != "static":
                    raise RuntimeError(f"{title}: {found.group(2)} stack, no static bound")
                usage[title] = int(found.group(1))
        for source, target in re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
            edges.setdefault(source, set()).add(target)

    def depth(name: str, seen: tuple[str, ...]) -> tuple[int, list[str]]:
        if name in seen:
            raise RuntimeError(f"recursion through {name}")
        if name not in usage and (name.startswith("__") or name in LIBRARY_FUNCTIONS):
            return LIBRARY_STACK_BOUND, [f"{name} (library, bound)"]
        if name not in usage:
            raise RuntimeError(f"{name}: no stack usage (an external function?)")
        best, path = 0, []
        for callee in sorted(edges.get(name, ())):
            d, p = depth(callee, (*seen, name))
            if d > best:
                best, path = d, p
        return usage[name] + best, [_short(name), *path]

    return max(depth(entry, ()) for entry in entries)


def _short(title: str) -> str:
    return title.rsplit(":", 1)[-1]


def measure(design, precision: str, folder: Path) -> Sizes:
    """Emit ``design`` in ``precision`` and measure it (see the module docstring)."""
    from lpvgen.codegen.emit import emit

    prefix, P = design.name, design.name.upper()
    emitted = emit(design, folder / f"emit-{precision}", precision=precision)
    build = folder / f"build-{precision}"
    build.mkdir(parents=True)
    defines = ["-DLPV_USE_FLOAT"] if precision == "single" else []
    objects = []
    for name in (f"{prefix}.c", "lpv_runtime.c"):
        obj = build / f"{Path(name).stem}.o"
        _run(["arm-none-eabi-gcc", *ARM_FLAGS, *defines, f"-I{emitted}", "-fcallgraph-info=su",
              "-c", str(emitted / name), "-o", str(obj)], cwd=build)
        objects.append(obj)
    sizes = size_of(objects)
    stack, path = deepest_stack(sorted(build.glob("*.ci")),
                                [f"{prefix}_{f}" for f in ("init", "set_period", "output", "update", "step")])

    (build / "probe.c").write_text(PROBE.format(p=prefix))
    _run(["arm-none-eabi-gcc", *ARM_FLAGS, *defines, f"-I{emitted}", "-c", "probe.c", "-o", "probe.o"],
         cwd=build)
    nm = _run(["arm-none-eabi-nm", "-S", str(build / "probe.o")])
    state = int(re.search(r"^[0-9a-f]+ ([0-9a-f]+) [BbCc] state_size_probe$", nm, re.MULTILINE).group(1), 16)

    # The image: startup + semihosting (exit) + app, and the controller compiled with
    # -ffunction-sections -fdata-sections so that --gc-sections keeps only what app uses.
    (build / "app.c").write_text(APP.format(p=prefix, P=P))
    sections = build / "sections"
    sections.mkdir()
    common_objects = [run_pil.compile_object(run_pil.HARNESS / name, sections,
                                             [*ARM_FLAGS, "-ffreestanding", f"-I{run_pil.HARNESS}"])
                      for name in ("startup.c", "semihosting.c")]
    common_objects += [run_pil.compile_object(emitted / name, sections,
                                              [*ARM_FLAGS, *defines, f"-I{emitted}"])
                       for name in (f"{prefix}.c", "lpv_runtime.c")]
    images = {}
    for use in (0, 1):
        app = sections / f"app{use}.o"
        _run(["arm-none-eabi-gcc", *ARM_FLAGS, *defines, f"-DUSE_CONTROLLER={use}", f"-I{emitted}",
              "-ffunction-sections", "-fdata-sections", "-c", str(build / "app.c"), "-o", str(app)])
        elf = build / f"app{use}.elf"
        _run(["arm-none-eabi-gcc", *ARM_FLAGS, "-nostdlib", "-T", str(run_pil.LINKER_SCRIPT),
              "-Wl,--gc-sections", *common_objects, str(app), "-lgcc", "-o", str(elf)])
        images[use] = run_pil.elf_size(elf)
    delta = [images[1][i] - images[0][i] for i in range(3)]
    return Sizes(precision, sizes, state, stack, path, *delta)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", help="design.json (default: design the pendulum now)")
    args = parser.parse_args(argv)
    if "arm-none-eabi-gcc" in run_pil.missing_tools():
        print("cortex_m4_size: arm-none-eabi-gcc is not installed", file=sys.stderr)
        return 2
    from lpvgen.pipeline.design import Design, design
    from lpvgen.spec.document import parse_spec

    made = Design.load(args.design) if args.design else design(parse_spec(pendulum_spec_text(), "pendulum"))
    folder = scratch_folder("m4-size")
    results = [measure(made, precision, folder) for precision in ("single", "double")]
    c = made.controller
    print(machine_summary())
    print(f"{tool_version(['arm-none-eabi-gcc', '--version'])}; flags {' '.join(ARM_FLAGS)}")
    print(f"design {made.name}: n_K = {c.nx}, n_y = {c.ny}, n_u = {c.nu}, r = {c.polytope.num_vertices} "
          f"vertices ({c.polytope.kind}, N = {c.polytope.order}); "
          f"vertex tables {c.polytope.num_vertices * (c.nx + c.nu) * (c.nx + c.ny)} coefficients\n")
    rows = []
    for s in results:
        for name, (text, data, bss) in s.objects.items():
            rows.append([s.precision, name, text, data, bss])
        rows.append([s.precision, "**sum**", s.text, s.data, s.bss])
    print(table(["precision", "object", "text", "data", "bss"], rows,
                "arm-none-eabi-size of the objects (bytes)"))
    tables = c.polytope.num_vertices * (c.nx + c.nu) * (c.nx + c.ny)
    rows = [[s.precision, s.flash, tables * (4 if s.precision == "single" else 8),
             f"{s.flash / FLASH_TARGET:.2f}", s.data + s.bss, s.state, s.stack,
             " > ".join(s.stack_path), s.ram, f"{s.ram / RAM_TARGET:.2f}",
             (s.flash <= FLASH_TARGET and s.ram <= RAM_TARGET) if s.precision == "single" else "(no target)"]
            for s in results]
    print(table(["precision", "flash = text+data", "of it vertex tables", "/ 2 KiB", "static RAM",
                 "state struct", "deepest stack", "deepest call path", "RAM total", "/ 512 B", "target met"],
                rows,
                "Flash and RAM (bytes)"))
    rows = [[s.precision, s.image_text, s.image_data, s.image_bss, s.image_text + s.image_data]
            for s in results]
    print(table(["precision", "text", "data", "bss (the static state)", "flash"], rows,
                "Added to a firmware image by using the controller (--gc-sections, with libgcc; bytes)"))
    print(f"scratch: {folder}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
