"""The generated pendulum C under hostile input: sanitizers, valgrind and cppcheck.

The T-pendulum example is designed once per module (reduced polytope as shipped, and the full
box) and emitted in both precisions. The C driver ``tests/c/fuzz_driver.c`` is compiled with
each folder and makes a million random calls (set_period / output / update / step / flags /
coordinates, in random order, with NaN, ±inf, huge, tiny, negative and out-of-range h and NaN,
±inf and huge finite y); it checks the flags, the clamping, that a non-finite y leaves the state
bit for bit unchanged, that ``step`` equals ``output`` then ``update``, and that the state stays
finite in epochs fed only moderate finite y (its header comment lists every check). A run passes if the driver exits with 0 and nothing at
all is written to stderr (no sanitizer report, no driver complaint).

Measured on the 2-core CI machine (load ≈ 3 from parallel jobs): the whole file takes 22 s
(up to 33 s under heavier load); one sanitizer run of 10^6 steps takes 0.4-0.7 s plus about 1 s
to compile, one valgrind run of 10^5 steps about 1.2 s, each design 1-5 s.

Set ``LPVGEN_FUZZ_STEPS`` (and optionally ``LPVGEN_FUZZ_SEED``) for a longer local run.
"""

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from cbuild import build_c_controller

from lpvgen.codegen.emit import emit
from lpvgen.pipeline.design import design
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.controller import FLAG_OK

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE_SPEC = ROOT / "examples" / "t_pendulum" / "design.toml"
DRIVER = Path(__file__).resolve().parents[1] / "c" / "fuzz_driver.c"
RUNTIME_DIR = ROOT / "c_runtime"
PREFIX = "t_pendulum"

PRECISIONS = ["double", "single"]
POLYTOPES = ["reduced", "full"]
COMPILERS = ["gcc", "clang"]
SANITIZE_FLAGS = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g", "-O1",
                  "-fno-omit-frame-pointer"]
PLAIN_FLAGS = ["-g", "-O1"]
C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic"]
SANITIZER_ENV = {
    "ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1:abort_on_error=0:strict_string_checks=1",
    "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
}
FUZZ_STEPS = int(os.environ.get("LPVGEN_FUZZ_STEPS", 1_000_000))
VALGRIND_STEPS = min(FUZZ_STEPS, 100_000)
#: A fixed seed per run, so that a failure is reproducible (the driver prints it).
BASE_SEED = int(os.environ.get("LPVGEN_FUZZ_SEED", 20240601))
CPPCHECK_FLAGS = ["--enable=warning,style,performance,portability", "--error-exitcode=1",
                  "--inline-suppr", "--std=c99", "--quiet"]


def pendulum_spec_text(polytope: str) -> str:
    """The shipped example, with a 40-period certificate grid instead of 200 to save 3 s a design.

    The grid only sets how densely the certificate checks; the controller, hence the emitted C
    (but for the γ_certified and spec_sha256 comments), is the same.
    """
    text = EXAMPLE_SPEC.read_text(encoding="utf-8")
    if polytope == "full":
        text, replaced = re.subn(r'^polytope = "reduced"', 'polytope = "full"', text, flags=re.MULTILINE)
        assert replaced == 1, "examples/t_pendulum/design.toml no longer sets polytope = \"reduced\""
    text, replaced = re.subn(r"^\[synthesis\]\n", "[synthesis]\ncertificate_periods = 40\n", text,
                             flags=re.MULTILINE)
    assert replaced == 1, "examples/t_pendulum/design.toml has no [synthesis] table"
    return text


class Emitted:
    """The pendulum designs (made on first use) and their emitted folders."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._designs = {}
        self._folders = {}

    def design(self, polytope: str):
        if polytope not in self._designs:
            self._designs[polytope] = design(parse_spec(pendulum_spec_text(polytope)))
        return self._designs[polytope]

    def folder(self, polytope: str, precision: str) -> Path:
        key = (polytope, precision)
        if key not in self._folders:
            self._folders[key] = emit(self.design(polytope), self.root / f"{polytope}-{precision}",
                                      precision=precision)
        return self._folders[key]


@pytest.fixture(scope="module")
def emitted(tmp_path_factory) -> Emitted:
    return Emitted(tmp_path_factory.mktemp("c_hardening"))


def build_driver(folder: Path, output: Path, compiler: str, flags: list[str], precision: str) -> Path:
    defines = ["-DLPV_USE_FLOAT"] if precision == "single" else []
    command = [compiler, *C_FLAGS, *flags, *defines, f"-I{folder}", f'-DFUZZ_HEADER="{PREFIX}.h"',
               f"-DFUZZ_PREFIX={PREFIX}_", f"-DFUZZ_MACRO={PREFIX.upper()}_", str(DRIVER),
               str(folder / f"{PREFIX}.c"), str(folder / "lpv_runtime.c"), "-o", str(output), "-lm"]
    built = subprocess.run(command, capture_output=True, text=True)
    assert built.returncode == 0 and built.stderr == "", " ".join(command) + "\n" + built.stderr
    return output


def counters(stdout: str) -> dict[str, float]:
    pairs = (line.split("=", 1) for line in stdout.splitlines() if "=" in line)
    return {key: float(value) for key, value in pairs}


def assert_every_path_was_exercised(counts: dict[str, float], steps: int) -> None:
    assert counts["steps"] == steps
    for key in ("op_set_period", "op_output", "op_update", "op_step", "op_flags", "op_coordinates",
                "mode_clean", "mode_skipped", "mode_dirty", "flag_ok", "flag_below", "flag_above",
                "flag_nan", "skipped_updates", "finite_checks", "theta_rechecks"):
        assert counts[key] > 0, key
    assert all(counts[f"h_category_{i}"] > 0 for i in range(16))


def sanitizers_work(compiler: str, tmp_path: Path) -> bool:
    probe = tmp_path / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    built = subprocess.run([compiler, *SANITIZE_FLAGS, str(probe), "-o", str(tmp_path / "probe")],
                           capture_output=True, text=True)
    if built.returncode != 0:
        return False
    return subprocess.run([str(tmp_path / "probe")], env={**os.environ, **SANITIZER_ENV},
                          capture_output=True).returncode == 0


def run(binary: Path, seed: int, steps: int, prefix: list[str] | None = None,
        timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*(prefix or []), str(binary), str(seed), str(steps)], capture_output=True,
                          text=True, env={**os.environ, **SANITIZER_ENV}, timeout=timeout)


# ----------------------------------------------------------------------- sanitizers + fuzz
@pytest.mark.parametrize("compiler", COMPILERS)
@pytest.mark.parametrize("polytope", POLYTOPES)
@pytest.mark.parametrize("precision", PRECISIONS)
def test_million_random_calls_under_asan_and_ubsan_report_nothing(emitted, tmp_path, compiler, polytope,
                                                                  precision):
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} is not installed")
    if not sanitizers_work(compiler, tmp_path):
        pytest.skip(f"{compiler} cannot build or run -fsanitize=address,undefined programs here")
    folder = emitted.folder(polytope, precision)
    binary = build_driver(folder, tmp_path / "fuzz", compiler, SANITIZE_FLAGS, precision)
    seed = BASE_SEED + 10 * POLYTOPES.index(polytope) + PRECISIONS.index(precision)
    result = run(binary, seed, FUZZ_STEPS)
    assert result.returncode == 0 and result.stderr == "", result.stderr[-4000:]
    counts = counters(result.stdout)
    assert_every_path_was_exercised(counts, FUZZ_STEPS)
    # 1e4 is what the (open-loop slightly unstable, ρ ≈ 1.003) controller reaches in 2000 steps.
    assert counts["largest_clean_state"] < 1e8


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("precision", PRECISIONS)
def test_random_calls_under_valgrind_report_nothing(emitted, tmp_path, precision):
    folder = emitted.folder("reduced", precision)
    binary = build_driver(folder, tmp_path / "fuzz", "gcc", PLAIN_FLAGS, precision)
    result = run(binary, BASE_SEED + 100, VALGRIND_STEPS,
                 prefix=["valgrind", "-q", "--error-exitcode=1", "--leak-check=full",
                         "--errors-for-leak-kinds=all"])
    assert result.returncode == 0 and result.stderr == "", result.stderr[-4000:]
    assert_every_path_was_exercised(counters(result.stdout), VALGRIND_STEPS)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_a_huge_finite_y_never_gives_a_non_finite_state_or_u_unflagged(emitted, precision):
    controller = build_c_controller(emitted.folder("reduced", precision), PREFIX)
    y = np.zeros(controller.ny)
    y[1] = float(np.finfo(controller.dtype).max)  # finite: the y check lets it through
    unflagged = []
    for k in range(10):
        u = controller.step(y, 2e-3)
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(controller.state))) and controller.flags == FLAG_OK:
            unflagged.append(k)
        y[1] = 0.1  # then ordinary samples
    assert not unflagged, f"non-finite u or x with flags 0 at steps {unflagged}"


# ------------------------------------------------------- the driver catches planted defects
def planted(folder: Path, tmp_path: Path, name: str, old: str, new: str) -> Path:
    """A copy of the emitted ``folder`` with one edit in its file ``name`` (the sources are not touched)."""
    copy = tmp_path / "planted"
    shutil.copytree(folder, copy)
    edited = copy / name
    text = edited.read_text(encoding="utf-8")
    assert text.count(old) == 1, f"{name} changed: {old!r} is not there once"
    edited.write_text(text.replace(old, new), encoding="utf-8")
    return copy


PLANTED_DEFECTS = {
    # reads y[ny] (heap, one past the end) and writes z[nx + ny] (stack)
    "out_of_bounds": ("for (int k = 0; k < ny; ++k) {", "for (int k = 0; k <= ny; ++k) {",
                      "AddressSanitizer"),
    # a signed overflow (INT_MAX + 1) whenever lpv_is_nan sees a NaN
    "signed_overflow": ("return x != x;",
                        "volatile int largest = 2147483647;\n    return (largest + (x != x)) != 0 && x != x;",
                        "runtime error: signed integer overflow"),
    # update and step no longer skip a non-finite y (it is still counted as 0)
    "nan_not_skipped": ("            finite = 0;\n", "", "with a non-finite y changed the state"),
}


@pytest.mark.parametrize("defect", list(PLANTED_DEFECTS))
def test_fuzz_driver_catches_a_planted_defect(emitted, tmp_path, defect):
    if not sanitizers_work("gcc", tmp_path):
        pytest.skip("gcc cannot build or run -fsanitize=address,undefined programs here")
    old, new, report = PLANTED_DEFECTS[defect]
    folder = planted(emitted.folder("reduced", "double"), tmp_path, "lpv_runtime.h", old, new)
    binary = build_driver(folder, tmp_path / "fuzz", "gcc", SANITIZE_FLAGS, "double")
    result = run(binary, BASE_SEED, 20_000)
    assert result.returncode != 0 and report in result.stderr, result.stderr[-4000:]


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_valgrind_run_catches_a_planted_uninitialised_read(emitted, tmp_path):
    folder = planted(emitted.folder("reduced", "double"), tmp_path, f"{PREFIX}.c",
                     "    s->flags = LPV_FLAG_OK;\n", "")  # init forgets the flags
    binary = build_driver(folder, tmp_path / "fuzz", "gcc", PLAIN_FLAGS, "double")
    result = run(binary, BASE_SEED, 1000, prefix=["valgrind", "-q", "--error-exitcode=1"])
    assert result.returncode != 0 and "uninitialised value" in result.stderr, result.stderr[-4000:]


# ----------------------------------------------------------------------------------- cppcheck
def cppcheck(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run(["cppcheck", *CPPCHECK_FLAGS, *arguments], capture_output=True, text=True)


@pytest.mark.skipif(shutil.which("cppcheck") is None,
                    reason="cppcheck is not installed; install it to lint the generated C")
@pytest.mark.parametrize("polytope", POLYTOPES)
@pytest.mark.parametrize("precision", PRECISIONS)
def test_cppcheck_is_clean_on_the_emitted_pendulum_folder(emitted, polytope, precision):
    folder = emitted.folder(polytope, precision)
    defines = ["-DLPV_USE_FLOAT"] if precision == "single" else []  # as the header says to build it
    checked = cppcheck(*defines, str(folder))
    assert checked.returncode == 0 and checked.stderr == "", checked.stderr


@pytest.mark.skipif(shutil.which("cppcheck") is None,
                    reason="cppcheck is not installed; install it to lint the C runtime")
def test_cppcheck_invocation_reports_a_planted_defect(emitted, tmp_path):
    folder = planted(emitted.folder("reduced", "double"), tmp_path, "main.c", "    return 0;\n}",
                     "    int unused[2];\n    unused[2] = 0;\n    return unused[0];\n}")
    checked = cppcheck(str(folder))
    assert checked.returncode == 1 and "arrayIndexOutOfBounds" in checked.stderr, checked.stderr


@pytest.mark.skipif(shutil.which("cppcheck") is None,
                    reason="cppcheck is not installed; install it to lint the C runtime")
def test_cppcheck_is_clean_on_the_c_runtime_in_every_configuration():
    checked = cppcheck(str(RUNTIME_DIR))  # cppcheck tries both LPV_USE_FLOAT configurations
    assert checked.returncode == 0 and checked.stderr == "", checked.stderr
