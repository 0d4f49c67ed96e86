"""The emitted C99 controller: it compiles cleanly and matches the Python reference step.

Synthetic controllers (random vertex matrices, ||A_i||_2 = 0.9 so that every blend and every
switching sequence is contractive) are emitted for both polytope kinds, N in {1, 2, 3, 4}, a
single vertex, two sizes and both precisions. Each emitted folder is compiled once (cffi, see
cbuild.py) and compared with :class:`lpvgen.synthesis.controller.LPVController`.
"""

import hashlib
import json
import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from cbuild import build_c_controller

from lpvgen.codegen import c as codegen_c
from lpvgen.codegen import emit_c
from lpvgen.runtime.errors import SpecError
from lpvgen.synthesis.controller import (
    FLAG_H_ABOVE_RANGE,
    FLAG_H_BELOW_RANGE,
    FLAG_H_NOT_A_NUMBER,
    FLAG_OK,
    FLAG_Y_NOT_FINITE,
    LPVController,
    VertexMatrices,
)
from lpvgen.synthesis.polytope import Polytope

H_MIN, H_MAX = 1e-3, 3e-3
PREFIX = "t_lpv"
WARNING_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion",
                 "-Wshadow", "-Werror", "-O2"]
#: max |u_C - u_py| / (1 + |u_py|) per precision
U_TOLERANCE = {"double": 1e-12, "single": 1e-4}
#: max |α_C - α_py| per precision (α is in [0, 1])
ALPHA_TOLERANCE = {"double": 1e-14, "single": 2e-6}
PRECISIONS = ["double", "single"]
STEPS = 10_000


@dataclass(frozen=True)
class Case:
    name: str
    kind: str
    order: int
    nx: int
    ny: int
    nu: int
    h0: float | None = None
    h_max: float = H_MAX
    feedthrough: bool = True

    def __str__(self) -> str:
        return self.name


CASES = [
    Case("reduced-N1", "reduced", 1, 6, 3, 1),
    Case("reduced-N2", "reduced", 2, 3, 2, 2),
    Case("reduced-N4-proper", "reduced", 4, 6, 3, 1, feedthrough=False),
    Case("full-N1", "full", 1, 3, 2, 2),
    Case("full-N2-proper", "full", 2, 6, 3, 1, feedthrough=False),
    Case("full-N4", "full", 4, 3, 2, 2),
    Case("full-N3-h0-inside", "full", 3, 3, 2, 2, h0=1.8e-3),
    Case("single-vertex", "reduced", 2, 3, 2, 2, h_max=H_MIN),
]
CASE_IDS = [case.name for case in CASES]
#: Every code path of α(h) (N = 1 has no power loop and no doubling), for the compiler checks.
COMPILE_CASES = [CASES[0], CASES[1], CASES[3], CASES[5], CASES[6], CASES[7]]


def synthetic_controller(case: Case, seed: int = 0) -> LPVController:
    polytope = Polytope.build(case.kind, case.order, H_MIN, case.h_max, case.h0)
    rng = np.random.default_rng([seed, case.order, case.nx, len(case.name)])
    vertices = []
    for _ in range(polytope.num_vertices):
        A = rng.standard_normal((case.nx, case.nx))
        A *= 0.9 / np.linalg.norm(A, 2)
        B = rng.standard_normal((case.nx, case.ny)) / np.sqrt(case.ny)
        C = rng.standard_normal((case.nu, case.nx)) / np.sqrt(case.nx)
        D = rng.standard_normal((case.nu, case.ny)) if case.feedthrough else np.zeros((case.nu, case.ny))
        vertices.append(VertexMatrices(A, B, C, D))
    inputs = tuple(f"r_{k}" for k in range(case.ny - 1)) + ("y_meas",)
    outputs = tuple(f"u_{k}" for k in range(case.nu))
    return LPVController(polytope, tuple(vertices), inputs, outputs)


def period_profile(h_min: float, h_max: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """Constant, sine, square, random, then random with out-of-range, ±inf and NaN periods."""
    k = np.arange(n)
    part = np.array_split(k, 5)
    mid, half = 0.5 * (h_min + h_max), 0.5 * (h_max - h_min)
    h = np.empty(n)
    h[part[0]] = np.where(part[0] < part[0][len(part[0]) // 2], h_min, mid)
    h[part[1]] = mid + 0.999 * half * np.sin(2 * np.pi * part[1] / 250)
    h[part[2]] = np.where((part[2] // 50) % 2 == 0, h_min, h_max)
    h[part[3]] = rng.uniform(h_min, h_max, len(part[3]))
    wild = rng.uniform(0.5 * h_min, 1.5 * h_max, len(part[4]))
    specials = np.array([np.nan, np.inf, -np.inf, 0.0, -1.0, 1.0])
    pick = rng.random(len(part[4])) < 0.05
    wild[pick] = rng.choice(specials, pick.sum())
    h[part[4]] = wild
    return h


def input_profile(ny: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """Gaussian inputs; in the last fifth, 2 % of the entries are NaN or ±inf."""
    y = rng.standard_normal((n, ny))
    tail = y[4 * n // 5:]
    pick = rng.random(tail.shape) < 0.02
    tail[pick] = rng.choice([np.nan, np.inf, -np.inf], pick.sum())
    return y


class Workshop:
    """Emits and compiles each (case, precision) once per module, and runs each reference once."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._emitted: dict[tuple[str, str], Path] = {}
        self._references: dict[str, dict[str, np.ndarray]] = {}

    def controller(self, case: Case) -> LPVController:
        return synthetic_controller(case)

    def emitted(self, case: Case, precision: str) -> Path:
        key = (case.name, precision)
        if key not in self._emitted:
            self._emitted[key] = emit_c(self.controller(case), self.root / "emit" / f"{case}-{precision}",
                                        prefix=PREFIX, precision=precision,
                                        provenance={"design": case.name, "gamma": 1.25})
        return self._emitted[key]

    def c_controller(self, case: Case, precision: str):
        return build_c_controller(self.emitted(case, precision), PREFIX,
                                  build_dir=self.root / "cffi" / f"{case}-{precision}")

    def reference(self, case: Case) -> dict[str, np.ndarray]:
        """The Python reference run over the period and input profiles."""
        if case.name not in self._references:
            rng = np.random.default_rng(7)
            controller = self.controller(case)
            h = period_profile(H_MIN, case.h_max, STEPS, rng)
            y = input_profile(controller.ny, STEPS, rng)
            u = np.empty((STEPS, controller.nu))
            x = np.empty((STEPS, controller.nx))
            flags = np.empty(STEPS, dtype=int)
            controller.reset()
            for k in range(STEPS):
                controller.set_period(h[k])
                u[k] = controller.output(y[k])
                flags[k] = controller.update(y[k])
                x[k] = controller.state
            self._references[case.name] = {"h": h, "y": y, "u": u, "x": x, "flags": flags}
        return self._references[case.name]


@pytest.fixture(scope="module")
def workshop(tmp_path_factory) -> Workshop:
    return Workshop(tmp_path_factory.mktemp("codegen_c"))


def strip_comments_and_strings(source: str) -> str:
    source = re.sub(r"/\*.*?\*/", " ", source, flags=re.DOTALL)
    source = re.sub(r"//[^\n]*", " ", source)
    return re.sub(r'"(\\.|[^"\\])*"', '""', source)


# ----------------------------------------------------------------------------- compilation
def test_emitted_folder_holds_the_generated_and_runtime_files(workshop):
    folder = workshop.emitted(CASES[0], "double")
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [f"{PREFIX}.h", f"{PREFIX}.c", "CMakeLists.txt", "main.c", "README.md", "lpv_runtime.h",
         "lpv_runtime.c", "lpvgen-manifest.json"])
    manifest = json.loads((folder / "lpvgen-manifest.json").read_text())
    assert sorted(manifest["files"]) == sorted(p.name for p in folder.iterdir() if p.name != "lpvgen-manifest.json")
    for name, digest in manifest["files"].items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest, name


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("case", COMPILE_CASES, ids=[c.name for c in COMPILE_CASES])
def test_generated_code_compiles_warning_free_and_example_runs(workshop, tmp_path, compiler, precision,
                                                                  case):
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} is not installed")
    folder = workshop.emitted(case, precision)
    defines = ["-DLPV_USE_FLOAT"] if precision == "single" else []
    sources = [str(folder / f"{PREFIX}.c"), str(folder / "lpv_runtime.c"), str(folder / "main.c")]
    compiled = subprocess.run([compiler, *WARNING_FLAGS, *defines, "-c", *sources], cwd=tmp_path,
                              capture_output=True, text=True)
    assert compiled.returncode == 0 and compiled.stderr == "", compiled.stderr
    objects = [str(tmp_path / f"{Path(s).stem}.o") for s in sources]
    linked = subprocess.run([compiler, *objects, "-o", str(tmp_path / "example")], capture_output=True,
                            text=True)
    assert linked.returncode == 0, linked.stderr
    run = subprocess.run([str(tmp_path / "example")], capture_output=True, text=True, timeout=10)
    assert run.returncode == 0
    lines = run.stdout.splitlines()
    assert len(lines) == 8 and all(" u = " in line for line in lines)


def test_runtime_compiled_in_the_wrong_precision_fails_to_link(workshop, tmp_path):
    folder = workshop.emitted(CASES[1], "single")
    objects = []
    for source in (f"{PREFIX}.c", "main.c", "lpv_runtime.c"):  # none with -DLPV_USE_FLOAT
        obj = tmp_path / f"{Path(source).stem}.o"
        subprocess.run(["gcc", "-std=c99", "-c", str(folder / source), "-o", str(obj)], check=True)
        objects.append(str(obj))
    linked = subprocess.run(["gcc", *objects, "-o", str(tmp_path / "example")], capture_output=True,
                            text=True)
    assert linked.returncode != 0 and "lpv_blend_f" in linked.stderr


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed")
@pytest.mark.parametrize("precision", PRECISIONS)
def test_cmake_builds_the_library_and_runs_the_example(workshop, tmp_path, precision):
    folder = workshop.emitted(CASES[2], precision)
    build = tmp_path / "build"
    configure = subprocess.run(["cmake", "-S", str(folder), "-B", str(build)], capture_output=True,
                               text=True)
    assert configure.returncode == 0, configure.stdout + configure.stderr
    made = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True)
    assert made.returncode == 0, made.stdout + made.stderr
    assert (build / f"lib{PREFIX}.a").is_file()
    run = subprocess.run([str(build / f"{PREFIX}_example")], capture_output=True, text=True, timeout=10)
    assert run.returncode == 0 and len(run.stdout.splitlines()) == 8


@pytest.mark.skipif(shutil.which("cppcheck") is None, reason="cppcheck is not installed")
@pytest.mark.parametrize("precision", PRECISIONS)
def test_cppcheck_finds_nothing(workshop, precision):
    defines = ["-DLPV_USE_FLOAT"] if precision == "single" else []
    sources = []
    for case in COMPILE_CASES[2:5]:
        folder = workshop.emitted(case, precision)
        sources += [str(folder / f"{PREFIX}.c"), str(folder / "main.c")]
    sources.append(str(folder / "lpv_runtime.c"))
    checked = subprocess.run(["cppcheck", "--enable=warning,style,performance,portability",
                              "--error-exitcode=1", "--quiet", "--std=c99", *defines, *sources],
                             capture_output=True, text=True)
    assert checked.returncode == 0 and checked.stderr == "", checked.stderr


# ----------------------------------------------------------------------------- equivalence
@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_c_coordinates_equal_python_coordinates(workshop, case, precision):
    c_controller = workshop.c_controller(case, precision)
    polytope = workshop.controller(case).polytope
    rng = np.random.default_rng(3)
    periods = np.concatenate([[polytope.h_min, polytope.h_max],
                              rng.uniform(polytope.h_min, polytope.h_max, 10_000)])
    worst = 0.0
    for h in periods:
        alpha_c = c_controller.coordinates(h)
        assert alpha_c.min() >= 0.0
        worst = max(worst, float(np.max(np.abs(alpha_c - polytope.coordinates(h)))))
    assert worst <= ALPHA_TOLERANCE[precision]


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("case", [CASES[1], CASES[6]], ids=[CASES[1].name, CASES[6].name])
def test_set_period_clamps_and_flags_nan_inf_and_out_of_range(workshop, case, precision):
    c_controller = workshop.c_controller(case, precision)
    reference = workshop.controller(case)
    inside = 0.5 * (H_MIN + H_MAX)
    expected = [
        (inside, FLAG_OK, inside),
        (0.5 * H_MIN, FLAG_H_BELOW_RANGE, H_MIN),
        (2 * H_MAX, FLAG_H_ABOVE_RANGE, H_MAX),
        (-np.inf, FLAG_H_BELOW_RANGE, H_MIN),
        (np.inf, FLAG_H_ABOVE_RANGE, H_MAX),
        (0.0, FLAG_H_BELOW_RANGE, H_MIN),
        (2.2e-3, FLAG_OK, 2.2e-3),
        (np.nan, FLAG_H_NOT_A_NUMBER, 2.2e-3),  # keeps the last valid h
    ]
    scale = np.float32 if precision == "single" else float
    for h, flags, scheduled in expected:
        assert c_controller.set_period(h) == flags == reference.set_period(h)
        assert c_controller.flags == flags
        assert c_controller.period == float(scale(scheduled)) and reference.period == scheduled
        np.testing.assert_allclose(c_controller.matrices.A, reference.matrices_at(scheduled).A,
                                   rtol=0, atol=1e-13 if precision == "double" else 1e-5)


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_step_matches_python_reference_over_a_varying_period_profile(workshop, case, precision):
    reference = workshop.reference(case)
    c_controller = workshop.c_controller(case, precision)
    c_controller.reset()
    u = np.empty_like(reference["u"])
    x = np.empty_like(reference["x"])
    flags = np.empty_like(reference["flags"])
    for k, (h, y) in enumerate(zip(reference["h"], reference["y"], strict=True)):
        u[k] = c_controller.step(y, h)
        x[k] = c_controller.state
        flags[k] = c_controller.flags
    # the profiles cover every flag
    assert set(reference["flags"]) >= {FLAG_OK, FLAG_H_BELOW_RANGE, FLAG_H_ABOVE_RANGE, FLAG_H_NOT_A_NUMBER}
    assert np.any(reference["flags"] & FLAG_Y_NOT_FINITE)
    np.testing.assert_array_equal(flags, reference["flags"])
    error = np.abs(u - reference["u"]) / (1.0 + np.abs(reference["u"]))
    assert error.max() <= U_TOLERANCE[precision]
    state_error = np.abs(x - reference["x"]) / (1.0 + np.abs(reference["x"]))
    assert state_error.max() <= U_TOLERANCE[precision]
    assert np.all(np.isfinite(x)) and np.abs(x).max() < 100.0  # bounded


def test_output_then_update_equals_step_bit_for_bit(workshop):
    reference = workshop.reference(CASES[5])
    stepped = workshop.c_controller(CASES[5], "double")
    split = workshop.c_controller(CASES[5], "double")
    stepped.reset()
    split.reset()
    for h, y in zip(reference["h"][:2000], reference["y"][:2000], strict=True):
        u_step = stepped.step(y, h)
        split.set_period(h)
        u_split = split.output(y)
        split.update(y)
        assert np.array_equal(u_step, u_split)
        assert np.array_equal(stepped.state, split.state)


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_y_sets_the_flag_and_leaves_the_state_unchanged(workshop, precision, bad):
    case = CASES[1]
    c_controller = workshop.c_controller(case, precision)
    reference = workshop.controller(case)
    c_controller.reset()
    reference.reset()
    rng = np.random.default_rng(5)
    for _ in range(20):
        y = rng.standard_normal(case.ny)
        c_controller.step(y, 2e-3)
        reference.step(y, 2e-3)
    y = rng.standard_normal(case.ny)
    y[1] = bad
    state = c_controller.state
    u_bad = c_controller.output(y)
    assert c_controller.update(y) == FLAG_Y_NOT_FINITE == reference.update(y)
    assert np.array_equal(c_controller.state, state)
    u_zero = c_controller.output(np.where(np.isfinite(y), y, 0.0))  # non-finite counts as 0
    assert np.array_equal(u_bad, u_zero)
    c_controller.step(y, 2e-3)  # step skips the update too
    assert np.array_equal(c_controller.state, state)
    assert c_controller.flags == FLAG_Y_NOT_FINITE
    assert c_controller.set_period(2.5e-3) == FLAG_OK == c_controller.flags  # cleared by set_period


@pytest.mark.parametrize("precision", PRECISIONS)
def test_strictly_proper_output_does_not_depend_on_the_new_sample(workshop, precision):
    case = CASES[2]  # D = 0 at every vertex
    assert not case.feedthrough
    header = (workshop.emitted(case, precision) / f"{PREFIX}.h").read_text()
    assert f"#define {PREFIX.upper()}_HAS_FEEDTHROUGH 0" in header
    c_controller = workshop.c_controller(case, precision)
    c_controller.reset()
    rng = np.random.default_rng(2)
    for _ in range(10):
        c_controller.step(rng.standard_normal(case.ny), 2e-3)
    assert np.array_equal(c_controller.output(rng.standard_normal(case.ny)),
                          c_controller.output(rng.standard_normal(case.ny)))


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("case", [CASES[1], CASES[5]], ids=[CASES[1].name, CASES[5].name])
def test_vertex_table_literals_are_exact(workshop, case, precision):
    # At h = h0 = h_min, α = (1, 0, ..., 0) exactly, so the blended Θ is vertex 0's table.
    c_controller = workshop.c_controller(case, precision)
    vertex = workshop.controller(case).vertices[0]
    expected = np.block([[vertex.C, vertex.D], [vertex.A - np.eye(vertex.A.shape[0]), vertex.B]])
    if precision == "single":
        expected = expected.astype(np.float32).astype(float)
    c_controller.reset()
    assert np.array_equal(c_controller.theta, expected)


# ------------------------------------------------------------------------------- the emitter
def test_two_emits_are_byte_identical(tmp_path):
    controller = synthetic_controller(CASES[5])
    first = emit_c(controller, tmp_path / "first", prefix=PREFIX, provenance={"b": 1, "a": "x"})
    second = emit_c(controller, tmp_path / "elsewhere" / "second", prefix=PREFIX,
                    provenance={"a": "x", "b": 1})
    names = sorted(p.name for p in first.iterdir())
    assert names == sorted(p.name for p in second.iterdir())
    for name in names:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name


def test_emit_replaces_an_earlier_emit(tmp_path):
    """The shared files are replaced; the old prefix's stay (lpvgen deletes nothing) but leave the manifest."""
    outdir = tmp_path / "out"
    emit_c(synthetic_controller(CASES[0]), outdir, prefix="old_name")
    emit_c(synthetic_controller(CASES[1]), outdir, prefix=PREFIX)
    assert (outdir / "old_name.h").exists() and (outdir / f"{PREFIX}.h").is_file()
    assert "old_name.h" not in (outdir / "lpvgen-manifest.json").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder left


def test_emit_into_unwritable_folder_raises_and_leaves_nothing(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    outdir = blocker / "out"
    with pytest.raises(SpecError, match=re.escape(str(outdir))):
        emit_c(synthetic_controller(CASES[0]), outdir, prefix=PREFIX)
    assert not outdir.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root ignores permissions")
def test_emit_into_read_only_parent_raises_and_leaves_nothing(tmp_path):
    parent = tmp_path / "read_only"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        with pytest.raises(SpecError, match="cannot be written"):
            emit_c(synthetic_controller(CASES[0]), parent / "out", prefix=PREFIX)
        assert list(parent.iterdir()) == []
    finally:
        parent.chmod(0o755)


def test_emit_refuses_to_replace_a_folder_it_did_not_write(tmp_path):
    outdir = tmp_path / "src"
    outdir.mkdir()
    (outdir / "precious.c").write_text("int x;\n")
    with pytest.raises(SpecError, match="holds files lpvgen did not write"):
        emit_c(synthetic_controller(CASES[0]), outdir, prefix=PREFIX)
    assert [p.name for p in outdir.iterdir()] == ["precious.c"]


@pytest.mark.parametrize("prefix", ["", "1abc", "a-b", "a b", "_private", "héllo", "main", "lpv", "LPV",
                                    "lpv_runtime"])
def test_invalid_prefix_raises_spec_error(tmp_path, prefix):
    with pytest.raises(SpecError, match="prefix"):
        emit_c(synthetic_controller(CASES[0]), tmp_path / "out", prefix=prefix)
    assert not (tmp_path / "out").exists()


def test_invalid_precision_raises_spec_error(tmp_path):
    with pytest.raises(SpecError, match="precision"):
        emit_c(synthetic_controller(CASES[0]), tmp_path / "out", prefix=PREFIX, precision="half")


@pytest.mark.parametrize(("value", "precision"), [(np.nan, "double"), (np.inf, "double"), (1e39, "single")])
def test_unrepresentable_coefficient_raises_spec_error(tmp_path, value, precision):
    controller = synthetic_controller(CASES[0])
    controller.vertices[0].B[0, 0] = value
    with pytest.raises(SpecError, match="controller vertex 0"):
        emit_c(controller, tmp_path / "out", prefix=PREFIX, precision=precision)
    assert not (tmp_path / "out").exists()


def test_single_precision_literals_have_f_suffix_and_code_has_no_dynamic_memory_or_libm(workshop):
    float_literal = re.compile(r"(?<![\w.])(\d+\.\d*|\.\d+|\d+(?=[eE]))([eE][-+]?\d+)?([fFlL]?)(?![\w.])")
    for case in CASES:
        folder = workshop.emitted(case, "single")
        for name in (f"{PREFIX}.h", f"{PREFIX}.c", "main.c", "lpv_runtime.h", "lpv_runtime.c"):
            text = (folder / name).read_text()
            code = strip_comments_and_strings(text)
            literals = float_literal.findall(code)
            assert all(suffix == "f" for *_, suffix in literals), (name, literals)
            assert "double" not in code.replace("(double)", "") or name == "lpv_runtime.h", name
            for forbidden in ("malloc", "calloc", "realloc", "free(", "math.h"):
                assert forbidden not in text, (name, forbidden)
        assert len(float_literal.findall(strip_comments_and_strings((folder / f"{PREFIX}.c").read_text()))) > 10


def test_provenance_is_written_sorted_and_cannot_end_the_comment(tmp_path):
    outdir = emit_c(synthetic_controller(CASES[0]), tmp_path / "out", prefix=PREFIX,
                    provenance={"spec_sha256": "ab12", "design": "evil */ name\nnext", "gamma": 1.5})
    header = (outdir / f"{PREFIX}.h").read_text()
    first_comment = header[:header.index("*/") + 2]
    assert "design: evil *\\/ name next" in first_comment
    assert first_comment.index("design") < first_comment.index("gamma: 1.5") < first_comment.index("spec_sha256")


def test_header_lists_inputs_and_outputs_in_order(workshop):
    case = CASES[0]
    header = (workshop.emitted(case, "double") / f"{PREFIX}.h").read_text()
    controller = workshop.controller(case)
    positions = [header.index(f"y[{k}]  {name}") for k, name in enumerate(controller.input_names)]
    positions += [header.index(f"u[{k}]  {name}") for k, name in enumerate(controller.output_names)]
    assert positions == sorted(positions)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_c_literal_reads_back_as_the_same_number(precision):
    rng = np.random.default_rng(11)
    values = np.concatenate([rng.standard_normal(2000) * 10.0 ** rng.integers(-40, 38, 2000),
                             [0.0, -0.0, 1.0, 0.1, 1e-45, 3.4e38, 5e-324, 1e300]])
    for value in values:
        with np.errstate(over="ignore"):
            if precision == "single" and not np.isfinite(np.float32(value)):
                continue
        text = codegen_c.c_literal(value, precision, "x")
        if precision == "double":
            assert float(text) == value and ("." in text or "e" in text)
        else:
            single = np.float32(value)
            assert text.endswith("f") and codegen_c._rounds_to_float32(text[:-1], single)
            # and independently: the exact decimal is nearer to this float32 than to its neighbours
            exact = Fraction(text[:-1])
            for neighbour in (np.nextafter(single, np.float32(-np.inf)), np.nextafter(single, np.float32(np.inf))):
                if np.isfinite(neighbour):
                    assert abs(exact - Fraction(float(single))) < abs(exact - Fraction(float(neighbour)))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_a_period_a_few_roundings_past_an_end_is_scheduled_there_unflagged(workshop, precision):
    # A period measured in the C's own arithmetic lands a few roundings past h_min or h_max. In single
    # precision 1e-9·h_max is below one float ulp, so the end tolerance must be a few float ulps (this
    # flagged H_ABOVE_RANGE in float before); both C and the Python reference of that precision agree.
    case = CASES[1]
    c_controller = workshop.c_controller(case, precision)
    reference = workshop.controller(case).for_precision(precision)
    real = np.float32 if precision == "single" else np.float64
    for end, direction in ((H_MIN, -np.inf), (case.h_max, np.inf)):
        h = real(end)
        for _ in range(3):
            h = np.nextafter(h, real(direction))
        assert c_controller.set_period(float(h)) == FLAG_OK == reference.set_period(float(h))
        assert c_controller.period == float(real(end)) and reference.period == end
    far = case.h_max * (1 + 1e-4)
    assert c_controller.set_period(far) == FLAG_H_ABOVE_RANGE == reference.set_period(far)


def test_the_example_main_prints_the_sample_s_flags_saturation_included(pendulum_design, tmp_path):
    """main.c printed set_period's return value, the period flags alone: the saturation never showed."""
    import shutil

    from lpvgen.codegen.emit import emit

    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        pytest.skip("needs a C compiler")
    folder = tmp_path / "c"
    emit(pendulum_design, folder)
    name = pendulum_design.name
    sources = [str(folder / f"{name}.c"), str(folder / "lpv_runtime.c"), str(folder / "main.c")]
    built = subprocess.run([compiler, *WARNING_FLAGS, *sources, "-o", str(tmp_path / "example")],
                           capture_output=True, text=True)
    assert built.returncode == 0, built.stderr
    lines = subprocess.run([str(tmp_path / "example")], capture_output=True, text=True, timeout=10).stdout.splitlines()
    saturated = [line for line in lines if " flags=32 " in line]
    assert saturated and all(line.endswith((" u = 1", " u = -1")) for line in saturated)  # clamped to ±1 N
