"""Fuzz: random mutations of valid specs and of a valid design.json through the CLI (Done when).

For every input: the exit code is 0, 2 or 3; on failure stderr holds exactly one ``error`` line
(other lines, if any, are ``lpvgen <cmd>:`` warnings), never a traceback; nothing outside the
output path changes; and a failed run writes nothing at all.

Speed: CI runs a few hundred examples in-process (``lpvgen.cli.main.main``). The synthesis itself is
replaced by a stub that fails with exit 3, so a mutation that leaves the spec valid costs the spec
checks, the augmented plant and the SDP size check, not minutes of solving; the real pipeline is
fuzzed by ``benchmarks/fuzz_inputs.py`` (more examples, real solves, verify and emit).
A few examples run as subprocesses to check the same through ``python -m lpvgen``.
"""

import contextlib
import io
import json
import math
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from conftest import cached_design, pendulum_spec_text, servo_spec_text
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from lpvgen.cli.main import main

SERVO = servo_spec_text("h_min = 0.01\nh_max = 0.03", "[[weights.input]]\ngain = 1.0\n[[weights.input]]\n"
                        "gain = 1.0\n[[weights.output]]\ngain = 0.5\nzeros = [-3.0]\npoles = [-0.015]\n"
                        "[[weights.output]]\ngain = 1.0\n")
VALID_SPECS = (pendulum_spec_text(), SERVO)
EXIT_CODES = (0, 2, 3)


# -------------------------------------------------------------------------------- TOML writer
def _key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


class Deep:
    """``depth`` nested arrays around 1.0, written out without recursion (RecursionError bait)."""

    def __init__(self, depth: int):
        self.depth = depth

    def text(self) -> str:
        return "[" * self.depth + "1.0" + "]" * self.depth


def toml_value(value) -> str:
    """TOML text of a value (inline tables and arrays, so any nesting is one line)."""
    if isinstance(value, Deep):
        return value.text()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(type(value))


def to_toml(data: dict) -> str:
    """A TOML document whose top-level keys are all ``key = value`` lines."""
    return "".join(f"{_key(k)} = {toml_value(v)}\n" for k, v in data.items())


# ------------------------------------------------------------------------------ mutation kit
#: Numbers and values that broke lpvgen before and their neighbours.
HOSTILE_SCALARS = [0, -1, 1, 2, 10**400, -(10**400), 2**63, 1e308, -1e308, 1e300, 1e-300, 5e-324, -0.0,
                   float("nan"), float("inf"), float("-inf"), 1e6, 1e9, 1e-9, "", "x", "1 ms", True, [],
                   {}, [["x", 0]], [[[1.0]]], "a" * 300, "CLARABEL", "full"]
hostile = st.one_of(
    st.sampled_from(HOSTILE_SCALARS),
    st.integers(), st.floats(),
    st.text(max_size=12),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.lists(st.lists(st.integers(-3, 3), min_size=1, max_size=3), max_size=3),
    st.sampled_from([2, 40, 3000, 100000]).map(Deep),
)


def to_json(document) -> str:
    """JSON text of a mutated document, with each :class:`Deep` written out."""
    deep: list[Deep] = []

    def placeholder(value):
        if isinstance(value, Deep):
            deep.append(value)
            return f"@@deep{len(deep) - 1}@@"
        raise TypeError(type(value))
    text = json.dumps(document, default=placeholder)
    for i, value in enumerate(deep):
        text = text.replace(f'"@@deep{i}@@"', value.text())
    return text


def _paths(value, prefix=()):
    """Every path (tuple of keys/indices) to a node of a parsed document, the root excluded."""
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in items:
        yield prefix + (key,)
        yield from _paths(child, prefix + (key,))


def _parent(document, path):
    node = document
    for key in path[:-1]:
        node = node[key]
    return node


@st.composite
def mutated_document(draw, documents: tuple):
    """A deep copy of one of ``documents`` (parsed JSON/TOML) with one to three mutations."""
    document = json.loads(json.dumps(draw(st.sampled_from(documents))))
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(document))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _parent(document, path)
        action = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add", "wrap"]))
        if action == "replace":
            parent[path[-1]] = draw(hostile)
        elif action == "delete":
            del parent[path[-1]]
        elif action == "add" and isinstance(parent, dict):
            parent[draw(st.sampled_from(["extra", "taylor", "M_S", "h0", "max_memory"]))] = draw(hostile)
        elif action == "wrap":
            parent[path[-1]] = [parent[path[-1]]]
    return document


@st.composite
def mutated_spec_text(draw):
    """A valid spec mutated in its structure (through TOML) or in its text (characters)."""
    if draw(st.booleans()):
        documents = tuple(tomllib.loads(text) for text in VALID_SPECS)
        return to_toml(draw(mutated_document(documents)))
    text = draw(st.sampled_from(VALID_SPECS))
    for _ in range(draw(st.integers(1, 4))):
        at = draw(st.integers(0, len(text)))
        cut = draw(st.integers(0, 8))
        text = text[:at] + draw(st.text(alphabet="[]{}=\"'.,#-+e0123456789\n x_", max_size=6)) + text[at + cut:]
    return text


# ----------------------------------------------------------------------------------- harness
def snapshot(folder: Path) -> dict:
    """Relative path → bytes of every file under ``folder`` (folders as None)."""
    return {p.relative_to(folder).as_posix(): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


def check_run(code: int, err: str, command: str) -> None:
    """The promises about one run's exit code and stderr."""
    assert code in EXIT_CODES, err
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert all(line.startswith(("lpvgen ", "lpvgen:")) for line in lines), err
    if code != 0:
        errors = [line for line in lines if line.startswith(f"lpvgen {command}: error: ")]
        assert len(errors) == 1, err


def run_cli(argv: list[str]) -> tuple[int, str]:
    """``lpvgen.cli.main.main`` in-process with stderr captured."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    return code, err.getvalue()


def check_spec(text: str, folder: Path, command: str = "design") -> int:
    """Run ``lpvgen design`` on ``text`` in ``folder`` and check every promise; returns the exit code."""
    for child in folder.iterdir():
        if child.is_dir():
            import shutil

            shutil.rmtree(child)
        else:
            child.unlink()
    (folder / "spec.toml").write_text(text, encoding="utf-8", errors="surrogatepass")
    before = snapshot(folder)
    out = folder / "design.json"
    code, err = run_cli([command, str(folder / "spec.toml"), "-o", str(out)])
    check_run(code, err, command)
    after = snapshot(folder)
    if code != 0:
        assert after == before, "a failed run wrote something"
    else:
        assert {k: v for k, v in after.items() if k != "design.json"} == before
    return code


def check_design_json(text: str, folder: Path, command: str) -> int:
    """Run ``lpvgen emit`` (into ``out/``) or ``verify`` on a design file; check every promise."""
    import shutil

    for child in folder.iterdir():
        shutil.rmtree(child) if child.is_dir() else child.unlink()
    (folder / "design.json").write_text(text, encoding="utf-8")
    before = snapshot(folder)
    argv = ["emit", str(folder / "design.json"), "-o", str(folder / "out")] if command == "emit" else \
        ["verify", str(folder / "design.json")]
    code, err = run_cli(argv)
    check_run(code, err, command)
    after = {k: v for k, v in snapshot(folder).items() if not (k == "out" or k.startswith("out/"))}
    assert after == before, "something outside the output folder changed"
    if code != 0:
        assert not (folder / "out").exists(), "a failed emit wrote its folder"
    return code


@pytest.fixture
def stub_synthesis(monkeypatch):
    """The synthesis fails at once with exit 3 (see the module docstring)."""
    import lpvgen.pipeline.design
    from lpvgen.runtime.errors import InfeasibleError

    def stub(*args, **kwargs):
        raise InfeasibleError("synthesis stubbed by the fuzz test")
    monkeypatch.setattr(lpvgen.pipeline.design, "synthesise", stub)


#: Derandomised (the same examples every run), no shrinking (a failing example is printed as found).
FUZZ = dict(deadline=None, derandomize=True, database=None, phases=[Phase.explicit, Phase.generate],
            suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@settings(max_examples=200, **FUZZ)
@given(text=mutated_spec_text())
def test_mutated_specs_exit_0_2_3_with_one_line_and_write_nothing(text, tmp_path, stub_synthesis):
    check_spec(text, tmp_path)


@pytest.fixture(scope="module")
def design_document():
    return json.loads(cached_design(pendulum_spec_text()).dumps())


@settings(max_examples=60, **FUZZ)
@given(data=st.data())
def test_mutated_design_json_never_crashes_emit(data, design_document, tmp_path):
    document = data.draw(mutated_document((design_document,)))
    if check_design_json(to_json(document), tmp_path, "emit") == 0:
        # no C for a design that does not re-check: what emit accepted, the full certificate accepts
        code, err = run_cli(["verify", str(tmp_path / "design.json")])
        assert code == 0, f"emit wrote C for a design that verify refuses: {err}"


@pytest.mark.parametrize("text", [VALID_SPECS[0].replace("h_max = 0.003", "h_max = " + "9" * 400),
                                  VALID_SPECS[0].replace("M_U = 5.0", "M_U = " + "[" * 5000 + "]" * 5000)],
                         ids=["big_int", "deep"])
def test_mutations_through_python_m_lpvgen(text, tmp_path):
    (tmp_path / "spec.toml").write_text(text)
    result = subprocess.run([sys.executable, "-m", "lpvgen", "design", "spec.toml", "-o", "d.json"], cwd=tmp_path,
                            capture_output=True, text=True)
    check_run(result.returncode, result.stderr, "design")
    assert result.returncode == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml"]
