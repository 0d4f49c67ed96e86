"""``lpvgen emit --check`` (issue 16): strict compile of the emitted folder and closed-loop replay against Python."""

import re
import subprocess
import sys

import pytest

from lpvgen.codegen import check
from lpvgen.emit import emit
from lpvgen.errors import NotCertifiedError, SpecError


def _emit(design, tmp_path, precision="double"):
    out = tmp_path / f"out_{precision}"
    emit(design, out, precision=precision)
    return out


@pytest.mark.parametrize("precision", ["double", "single"])
def test_check_passes_on_the_pendulum(pendulum_design, tmp_path, precision):
    out = _emit(pendulum_design, tmp_path, precision)
    before = {path.name: path.read_bytes() for path in out.iterdir()}
    result = check.check_folder(pendulum_design, out)
    assert result.precision == precision and result.steps == check.REPLAY_STEPS
    assert result.max_error <= check.U_TOLERANCE[precision]
    if precision == "single":  # float rounding shows, so the replay compares something real
        assert result.max_error > 1e-9
    assert {path.name: path.read_bytes() for path in out.iterdir()} == before  # nothing added or changed


def test_period_sequence_covers_the_range_switches_and_leaves_it(pendulum_design):
    poly = pendulum_design.polytope
    values = check._PeriodSequence(poly.h_min, poly.h_max, check.REPLAY_STEPS).values
    inside = values[(values >= poly.h_min) & (values <= poly.h_max)]
    assert inside.min() == poly.h_min and inside.max() == poly.h_max
    assert (values < poly.h_min).any() and (values > poly.h_max).any()
    ends = {poly.h_min, poly.h_max}
    switches = sum(1 for a, b in zip(values[:-1], values[1:], strict=True) if {a, b} == ends)
    assert switches >= 8  # h_min -> h_max once, then every 50 steps over 400 steps


def test_a_corrupted_table_literal_fails_the_replay(pendulum_design, tmp_path):
    out = _emit(pendulum_design, tmp_path)
    source = out / f"{pendulum_design.name}.c"
    text = source.read_text()
    # The first literal of the vertex tables (vertex 0, D entry of u[0]), changed by 1e-9 relative.
    match = re.search(r"vertex_tables\[[^]]*\] = \{\s*/\*[^*]*\*/\s*/\* u\[0\] \*/ ([-0-9.e]+),", text)
    value = float(match.group(1))
    source.write_text(text[:match.start(1)] + repr(value * (1.0 + 1e-9)) + text[match.end(1):])
    check.compile_strict(out)  # still valid C
    with pytest.raises(NotCertifiedError, match="departs from the Python reference"):
        check.replay(pendulum_design, out)


def test_an_injected_warning_fails_the_strict_compile(pendulum_design, tmp_path):
    out = _emit(pendulum_design, tmp_path)
    source = out / "lpv_runtime.c"
    source.write_text(source.read_text() + "\nstatic int lpv_unused_helper(void) { int unused = 0; return 1; }\n")
    with pytest.raises(NotCertifiedError, match=r"lpv_runtime\.c: does not compile warning-free .*unused"):
        check.compile_strict(out)


def test_a_missing_compiler_is_one_tool_error(monkeypatch):
    monkeypatch.setenv("CC", "no-such-cc-lpvgen")
    with pytest.raises(SpecError, match="--check needs a C compiler"):
        check.require_tools()


def _cli(*args, env_cc=None, cwd):
    import os

    env = dict(os.environ)
    if env_cc is not None:
        env["CC"] = env_cc
    return subprocess.run([sys.executable, "-m", "lpvgen", *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=300)


def test_cli_check_prints_its_line_and_refuses_without_a_compiler(pendulum_design, tmp_path):
    design_file = tmp_path / "design.json"
    design_file.write_text(pendulum_design.dumps())
    done = _cli("emit", str(design_file), "-o", str(tmp_path / "c"), "--check", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    line = done.stdout.strip().splitlines()[-1]
    assert line.startswith("check: compiled warning-free (") and "-Werror" in line, line
    measured = float(re.search(r"= ([0-9.e+-]+) \(tolerance 1e-12\)", line).group(1))
    assert measured <= 1e-12
    missing = _cli("emit", str(design_file), "-o", str(tmp_path / "none"), "--check",
                   env_cc="no-such-cc-lpvgen", cwd=tmp_path)
    assert missing.returncode == 2
    assert missing.stderr.strip() == ("lpvgen emit: error: --check needs a C compiler (gcc/clang) and cffi; "
                                      "install them or drop --check")
    assert not (tmp_path / "none").exists()


def test_cli_check_failure_is_exit_3_and_the_folder_stays_written(pendulum_design, tmp_path, monkeypatch,
                                                                  capsys):
    from lpvgen.cli import main

    design_file = tmp_path / "design.json"
    design_file.write_text(pendulum_design.dumps())
    # A zero tolerance: the double replay differs by rounding (~1e-14), so it must be refused.
    monkeypatch.setitem(check.U_TOLERANCE, "double", 0.0)
    out = tmp_path / "c"
    code = main(["emit", str(design_file), "-o", str(out), "--check"])
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if ": error: " in line]
    assert code == 3 and len(errors) == 1 and "Traceback" not in captured.err, captured.err
    assert errors[0].startswith(f"lpvgen emit: error: {out}: written but failed the check: ")
    assert "departs from the Python reference" in errors[0] and "> 0 (double)" in errors[0]
    assert (out / f"{pendulum_design.name}.c").is_file() and (out / "lpvgen-manifest.json").is_file()


def test_check_failures_are_in_the_error_table():
    from pathlib import Path

    doc = (Path(__file__).resolve().parent.parent / "docs" / "errors.md").read_text()
    for name in ("emit_check_no_compiler", "emit_check_warning", "emit_check_replay_mismatch"):
        assert f"`{name}`" in doc, name
