"""``emit --check``'s rounding-error bound: certified designs pass, planted defects in the C fail.

The designs: the pendulum, the DC motor (examples/dc_motor) and a badly scaled plant, the magnetic
levitation in mm (tests/data/maglev_mm.toml), on which the fixed 1e-12 / 1e-4 tolerances failed
certified designs. A planted defect is a change of the emitted C the check must catch: a table
entry off by 1e-9 relative (double; 1e-5 in single, where the table itself is rounded to 6e-8: caught
by 4.4 (DC motor) to 11 (maglev) x its one-step bound), and two entries of a table row swapped. Before the bound, the fixed tolerances refused the certified maglev design in both precisions:
at N = 2, 3.5e-12 > 1e-12 and 0.00174 > 1e-4; at N = 3,
max |u_C − u_Py| / (1 + |u_Py|) = 1.85 in both, its controller, run open loop by the C's inputs,
drifting from the C (the check now compares that part of the run only while its bound is below u's
size, and every step from the C's own state).
"""

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import cached_design, pendulum_spec_text

from lpvgen.codegen import check
from lpvgen.codegen.emit import emit
from lpvgen.codegen.rounding_bound import LocalBounds, ReferenceRun, propagate
from lpvgen.runtime.errors import NotCertifiedError
from lpvgen.synthesis.controller import FLAG_U_SATURATED

ROOT = Path(__file__).resolve().parents[2]
SPECS = {
    "pendulum": lambda: pendulum_spec_text(),
    "dc_motor": lambda: (ROOT / "examples/dc_motor/design.toml").read_text(),
    "maglev_mm": lambda: (ROOT / "tests/data/maglev_mm.toml").read_text(),
}
_FOLDERS: dict = {}

needs_cc = pytest.mark.skipif(shutil.which("gcc") is None and shutil.which("cc") is None,
                              reason="needs a C compiler")


def _folder(name: str, precision: str, tmp_path_factory) -> tuple[object, Path]:
    """The design and its emitted folder (once per session; tests copy it before editing)."""
    key = (name, precision)
    if key not in _FOLDERS:
        design = cached_design(SPECS[name]())
        out = tmp_path_factory.mktemp(f"{name}_{precision}") / "c"
        emit(design, out, precision=precision)
        _FOLDERS[key] = (design, out, check.replay_record(design, out))
    return _FOLDERS[key]


def _table_literals(text: str) -> list[tuple[int, int]]:
    """(start, end) of each literal of the vertex tables, in table order (vertex by vertex, row by row)."""
    start = text.index("_vertex_tables[")
    end = text.index("};", start)
    spans = []
    for line in re.finditer(r"^ */\* [ux]\[\d+\] \*/ (.*),$", text[start:end], re.MULTILINE):
        offset = start + line.start(1)
        for entry in re.finditer(r"[^, ]+", line.group(1)):
            spans.append((offset + entry.start(), offset + entry.end()))
    return spans


def _influential_entry(design, record) -> tuple[int, int]:
    """(vertex, column) of the u[0] row entry with the largest |entry| · max_k α_i |z_c| over the replay."""
    reference = record.reference
    best, where = -1.0, (0, 0)
    for i, vertex in enumerate(design.controller.vertices):
        row = np.concatenate((vertex.C[0], vertex.D[0]))  # the C's table row u[0]: [C_i D_i]
        weight = np.max(reference.alpha[:, i, None] * np.abs(reference.z), axis=0)
        influence = np.abs(row) * weight
        column = int(np.argmax(influence))
        if influence[column] > best:
            best, where = float(influence[column]), (i, column)
    return where


def _plant(folder: Path, tmp_path: Path, edit) -> Path:
    """A copy of ``folder`` with the table literals edited by ``edit(literals, text) -> text``."""
    out = tmp_path / "planted"
    shutil.copytree(folder, out)
    source = next(path for path in out.glob("*.c") if "_vertex_tables[" in path.read_text())
    text = source.read_text()
    source.write_text(edit(_table_literals(text), text))
    return out


def _literal_value(literal: str) -> float:
    return float(literal.strip("()").rstrip("f"))


def _index(design, vertex: int, row: int, column: int) -> int:
    """Index of Θ_vertex[row, column] (the C's layout: u rows first, then x rows) in the literal list."""
    c = design.controller
    cols = c.nx + c.ny
    return vertex * (c.nu + c.nx) * cols + row * cols + column


@needs_cc
@pytest.mark.parametrize("precision", ["double", "single"])
@pytest.mark.parametrize("name", sorted(SPECS))
def test_certified_designs_pass_within_the_rounding_bound(name, precision, tmp_path_factory):
    design, out, record = _folder(name, precision, tmp_path_factory)
    measure = check.replay(design, out)
    assert measure.precision == precision
    assert measure.ratio <= check.SAFETY_FACTOR
    # The bound has teeth: within 1e4 of the measured rounding (a vacuous bound could not fail).
    assert measure.ratio > 1e-4, measure
    assert np.all(np.isfinite(record.bound)) and np.all(record.bound[1:] > 0.0)


@needs_cc
@pytest.mark.parametrize("precision, relative", [("double", 1e-9), ("single", 1e-5)])
@pytest.mark.parametrize("name", sorted(SPECS))
def test_a_table_entry_off_by_a_little_is_caught(name, precision, relative, tmp_path_factory, tmp_path):
    design, out, record = _folder(name, precision, tmp_path_factory)
    vertex, column = _influential_entry(design, record)
    index = _index(design, vertex, 0, column)

    def edit(literals, text):
        start, end = literals[index]
        value = _literal_value(text[start:end]) * (1.0 + relative)
        literal = repr(float(np.float32(value))) + "f" if precision == "single" else repr(value)
        return text[:start] + f"({literal})" + text[end:]

    planted = _plant(out, tmp_path, edit)
    with pytest.raises(NotCertifiedError, match=r"departs from the Python reference in closed loop: its step "
                                                r"\d+ .* differs from the reference's step from the same state"):
        check.replay(design, planted)


@needs_cc
@pytest.mark.parametrize("precision", ["double", "single"])
@pytest.mark.parametrize("name", sorted(SPECS))
def test_two_swapped_table_entries_are_caught(name, precision, tmp_path_factory, tmp_path):
    """x[0]'s row of vertex 1 with its first two entries swapped (a transposed index)."""
    design, out, _ = _folder(name, precision, tmp_path_factory)
    first = _index(design, 1, design.controller.nu, 0)

    def edit(literals, text):
        (a0, a1), (b0, b1) = literals[first], literals[first + 1]
        assert _literal_value(text[a0:a1]) != _literal_value(text[b0:b1])
        return text[:a0] + text[b0:b1] + text[a1:b0] + text[a0:a1] + text[b1:]

    planted = _plant(out, tmp_path, edit)
    with pytest.raises(NotCertifiedError, match="departs from the Python reference"):
        check.replay(design, planted)


def test_propagation_equals_the_explicit_sum_over_products():
    """β_k = c_k + Σ_{j<k} |C_k A_{k−1} ⋯ A_{j+1}| b_j, computed by explicit products."""
    rng = np.random.default_rng(3)
    steps, nx, nu = 30, 3, 2
    A = np.eye(nx) + 0.3 * rng.standard_normal((steps, nx, nx))
    C = rng.standard_normal((steps, nu, nx))
    b, c = rng.uniform(0.0, 1.0, (steps, nx)), rng.uniform(0.0, 1.0, (steps, nu))
    beta = propagate(LocalBounds(output=c, update=b, A=A, C=C))
    for k in range(steps):
        expected = c[k].copy()
        for j in range(k):
            product = np.eye(nx)
            for step in range(j + 1, k):
                product = A[step] @ product
            expected += np.abs(C[k] @ product) @ b[j]
        np.testing.assert_allclose(beta[k], expected, rtol=1e-12)


def test_propagation_bounds_the_error_of_a_perturbed_recursion():
    """Errors d_j with |d_j| = b_j (worst signs at random) driven through e⁺ = A e + d stay within β."""
    rng = np.random.default_rng(5)
    steps, nx = 200, 4
    A = np.eye(nx) + 0.05 * rng.standard_normal((steps, nx, nx))
    C = rng.standard_normal((steps, 1, nx))
    b, c = rng.uniform(0.0, 1.0, (steps, nx)), np.zeros((steps, 1))
    beta = propagate(LocalBounds(output=c, update=b, A=A, C=C))
    for _ in range(20):
        e = np.zeros(nx)
        for k in range(steps):
            assert abs(float((C[k] @ e)[0])) <= beta[k, 0] * (1.0 + 1e-12)
            e = A[k] @ e + b[k] * rng.choice((-1.0, 1.0), nx)


def _saturating_record(u_raw: float, bound: float):
    steps = 1
    reference = ReferenceRun(h=np.ones(steps), alpha=np.ones((steps, 1)), z=np.zeros((steps, 1)),
                             x_next=np.zeros((steps, 1)), updated=np.ones(steps, bool),
                             u_raw=np.array([[u_raw]]), u=np.array([[min(u_raw, 12.0)]]),
                             flags=np.array([FLAG_U_SATURATED if u_raw > 12.0 else 0]))

    class Run:
        h = np.ones(steps)
        flags = np.array([0 if u_raw > 12.0 else FLAG_U_SATURATED])

    return Run, reference, np.array([[bound]])


def test_a_saturation_decided_within_the_bound_of_the_limit_is_accepted():
    """A u within rounding of its limit: one side clamps, the other not (the false "C 0, Python 32")."""
    run, reference, bound = _saturating_record(12.0 + 1e-12, 1e-11)
    check._check_flags("out", run, reference, bound, ((-12.0, 12.0),))  # no error
    run, reference, bound = _saturating_record(12.0 + 1e-9, 1e-11)
    with pytest.raises(NotCertifiedError, match=r"flag differently at step 0 .*C 0, Python 32.*farther from its "
                                                r"limits \(-12.0, 12.0\) than 2 x its rounding bound 1e-11"):
        check._check_flags("out", run, reference, bound, ((-12.0, 12.0),))



def _library_plant(name: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location("plant_library_data", ROOT / "benchmarks/plants/library.py")
    library = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(library)
    return next(plant for plant in library.library() if plant.name == name)


@needs_cc
@pytest.mark.parametrize("name, precision", [("unst00", "single"), ("units00", "double"), ("units00", "single")])
def test_library_designs_at_the_edges_of_the_arithmetic_pass(name, precision, tmp_path):
    """unst00 decays into float subnormals (|u_C − u| = 4.1e-48 against a relative-only bound of 2e-54);
    units00's loop diverges once the periods leave the range and its controller, run open loop by the
    C's inputs, drifts from the C at its own rate (the reference's state overflowed: flags 0 vs 16).
    The check compares what rounding can be blamed for and says how far."""
    design = cached_design(_library_plant(name).spec)
    out = tmp_path / "c"
    emit(design, out, precision=precision)
    measure = check.replay(design, out)
    assert measure.ratio <= check.SAFETY_FACTOR and measure.one_step_ratio <= check.SAFETY_FACTOR
    if name == "units00":
        assert 1000 < measure.compared < check.REPLAY_STEPS  # stops in the last fifth (periods outside)
        assert measure.trajectory_steps < measure.compared
    else:
        assert measure.compared == measure.trajectory_steps == check.REPLAY_STEPS


@needs_cc
@pytest.mark.parametrize("name", sorted(SPECS))
def test_the_comparison_along_the_run_catches_a_planted_entry_on_its_own(name, tmp_path_factory, tmp_path,
                                                                         monkeypatch):
    """With the one-step comparison switched off, the run's carried bound still catches 1e-9 (double)."""
    design, out, record = _folder(name, "double", tmp_path_factory)
    vertex, column = _influential_entry(design, record)
    index = _index(design, vertex, 0, column)

    def edit(literals, text):
        start, end = literals[index]
        return text[:start] + f"({_literal_value(text[start:end]) * (1.0 + 1e-9)!r})" + text[end:]

    planted = _plant(out, tmp_path, edit)
    monkeypatch.setattr(check, "_one_step_ratio", lambda *args: 0.0)
    with pytest.raises(NotCertifiedError, match=r"departs from the Python reference in closed loop: at step \d+ "):
        check.replay(design, planted)
