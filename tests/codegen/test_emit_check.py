"""``lpvgen emit --check``: strict compile of the emitted folder and closed-loop replay against Python."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lpvgen.codegen import check
from lpvgen.codegen.emit import emit
from lpvgen.runtime.errors import NotCertifiedError, SpecError


def _emit(design, tmp_path, precision="double"):
    out = tmp_path / f"out_{precision}"
    emit(design, out, precision=precision)
    return out


def _distinct_compilers() -> set[str]:
    """The resolved paths of gcc and clang on PATH (what the check must use with $CC unset)."""
    return {os.path.realpath(path) for path in map(shutil.which, ("gcc", "clang")) if path is not None}


@pytest.mark.parametrize("precision", ["double", "single"])
def test_check_passes_on_the_pendulum_with_every_compiler(pendulum_design, tmp_path, monkeypatch, precision):
    monkeypatch.delenv("CC", raising=False)
    out = _emit(pendulum_design, tmp_path, precision)
    before = {path.name: path.read_bytes() for path in out.iterdir()}
    results = check.check_folder(pendulum_design, out)
    assert {os.path.realpath(r.compiler) for r in results} == _distinct_compilers()
    for result in results:
        assert result.precision == precision and result.steps == check.REPLAY_STEPS
        assert result.measure.ratio <= check.SAFETY_FACTOR
        assert result.measure.one_step_ratio <= check.SAFETY_FACTOR
        if precision == "single":  # float rounding shows, so the replay compares something real
            assert result.max_error > 1e-9
    assert {path.name: path.read_bytes() for path in out.iterdir()} == before  # nothing added or changed


def test_each_compiler_compiles_and_builds_the_replayed_controller(pendulum_design, tmp_path, monkeypatch):
    """A wrapper compiler logs its calls: the strict compile and the replay's cffi build (compile and
    link) both go through the compiler named, not the platform's default."""
    gcc = shutil.which("gcc") or shutil.which("cc")
    log = tmp_path / "calls.log"
    wrapper = tmp_path / "bin" / "logging-cc"
    wrapper.parent.mkdir()
    wrapper.write_text(f'#!/bin/sh\necho "$@" >> "{log}"\nexec "{gcc}" "$@"\n')
    wrapper.chmod(0o755)
    monkeypatch.setenv("CC", str(wrapper))
    assert check.find_compilers()[0] == str(wrapper)
    assert {os.path.realpath(c) for c in check.find_compilers()[1:]} == _distinct_compilers()
    out = _emit(pendulum_design, tmp_path)
    check.compile_strict(out, str(wrapper))
    strict = log.read_text().splitlines()
    assert len(strict) == len(list(out.glob("*.c"))) >= 3  # {prefix}.c, lpv_runtime.c, main.c
    assert all("-Werror" in line and " -c " in line for line in strict)
    measure = check.replay(pendulum_design, out, steps=50, compiler=str(wrapper))
    assert measure.precision == "double" and measure.ratio <= check.SAFETY_FACTOR
    built = log.read_text().splitlines()[len(strict):]
    compiled = [line for line in built if " -c " in line and "-shared" not in line]
    assert len(compiled) == 3  # the cffi module, the controller, the runtime
    assert any(line.startswith("-shared") for line in built)  # and the link


def test_cc_naming_the_same_compiler_as_gcc_or_clang_is_listed_once(monkeypatch):
    monkeypatch.setenv("CC", "cc")
    compilers = check.find_compilers()
    assert compilers[0] == shutil.which("cc")
    assert {os.path.realpath(c) for c in compilers} == _distinct_compilers() | {os.path.realpath(compilers[0])}
    assert len(compilers) == len({os.path.realpath(c) for c in compilers})


def test_cc_with_arguments_is_one_compiler_command(pendulum_design, tmp_path, monkeypatch):
    """CC as make and setuptools take it, a program and its arguments (``ccache gcc``, ``gcc -m32``):
    it was refused as "not a program on PATH"; now the command compiles and builds the replay."""
    gcc = shutil.which("gcc") or shutil.which("cc")
    monkeypatch.setenv("CC", "gcc -fno-common")
    command = check.find_compilers()[0]
    assert command == f"{gcc} -fno-common"
    assert check.compiler_name(command) == "gcc -fno-common"
    out = _emit(pendulum_design, tmp_path)
    check.compile_strict(out, command)
    measure = check.replay(pendulum_design, out, steps=50, compiler=command)
    assert measure.precision == "double" and measure.ratio <= check.SAFETY_FACTOR
    assert check.compiler_version(command).startswith("gcc")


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
    check.compile_strict(out, check.find_compilers()[0])  # still valid C
    with pytest.raises(NotCertifiedError, match="departs from the Python reference"):
        check.replay(pendulum_design, out)


def test_an_injected_warning_fails_the_strict_compile(pendulum_design, tmp_path):
    out = _emit(pendulum_design, tmp_path)
    source = out / "lpv_runtime.c"
    source.write_text(source.read_text() + "\nstatic int lpv_unused_helper(void) { int unused = 0; return 1; }\n")
    with pytest.raises(NotCertifiedError, match=r"lpv_runtime\.c: does not compile warning-free .*unused"):
        check.compile_strict(out, check.find_compilers()[0])


def test_cc_that_is_not_installed_is_one_named_error(monkeypatch):
    monkeypatch.setenv("CC", "no-such-cc-lpvgen")
    with pytest.raises(SpecError, match=r"^--check: CC = 'no-such-cc-lpvgen' is not a program on PATH; "):
        check.require_tools()


def test_no_compiler_at_all_is_one_tool_error(monkeypatch, tmp_path):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty folder: no gcc, clang or cc
    with pytest.raises(SpecError, match=r"^--check needs a C compiler \(gcc/clang\) and cffi"):
        check.require_tools()


def _cli(*args, env=None, cwd):
    return subprocess.run([sys.executable, "-m", "lpvgen", *args], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, **(env or {})}, timeout=300)


def test_cli_check_prints_a_line_per_compiler_and_refuses_without_a_compiler(pendulum_design, tmp_path):
    design_file = tmp_path / "design.json"
    design_file.write_text(pendulum_design.dumps())
    environment = {key: value for key, value in os.environ.items() if key != "CC"}
    done = subprocess.run([sys.executable, "-m", "lpvgen", "emit", str(design_file), "-o", str(tmp_path / "c"),
                           "--check"], capture_output=True, text=True, cwd=tmp_path, env=environment, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stdout.splitlines() if line.startswith("check: ")]
    assert len(lines) == len(_distinct_compilers())
    for line in lines:
        assert "compiled warning-free (" in line and "-Werror" in line, line
        found = re.search(r"max \|u_C - u_Python\| = ([0-9.e+-]+) \(rounding bound there ([0-9.e+-]+)\), "
                          r"at most ([0-9.e+-]+) x the bound over the run, ([0-9.e+-]+) x per step "
                          r"\(allowed 2 x\)", line)
        measured, bound, over_run, per_step = map(float, found.groups())
        assert measured <= 1e-12 and measured <= bound  # double rounding of a pendulum u of order 1
        assert over_run <= 2.0 and per_step <= 2.0
    missing = _cli("emit", str(design_file), "-o", str(tmp_path / "none"), "--check",
                   env={"CC": "no-such-cc-lpvgen"}, cwd=tmp_path)
    assert missing.returncode == 2
    assert missing.stderr.strip() == ("lpvgen emit: error: --check: CC = 'no-such-cc-lpvgen' is not a program on "
                                      "PATH; set CC to an installed C compiler, or unset it to use gcc and clang")
    none = _cli("emit", str(design_file), "-o", str(tmp_path / "none"), "--check",
                env={"CC": "", "PATH": str(tmp_path / "empty")}, cwd=tmp_path)
    assert none.returncode == 2
    assert none.stderr.strip() == ("lpvgen emit: error: --check needs a C compiler (gcc/clang) and cffi; "
                                   "install them or drop --check")
    assert not (tmp_path / "none").exists()


def test_cli_check_failure_is_exit_3_and_the_folder_stays_written(pendulum_design, tmp_path, monkeypatch,
                                                                  capsys):
    from lpvgen.cli.main import main

    design_file = tmp_path / "design.json"
    design_file.write_text(pendulum_design.dumps())
    # A zero safety factor: the double replay differs by rounding (~1e-14), so it must be refused.
    monkeypatch.setattr(check, "SAFETY_FACTOR", 0.0)
    out = tmp_path / "c"
    code = main(["emit", str(design_file), "-o", str(out), "--check"])
    captured = capsys.readouterr()
    errors = [line for line in captured.err.splitlines() if ": error: " in line]
    assert code == 3 and len(errors) == 1 and "Traceback" not in captured.err, captured.err
    assert errors[0].startswith(f"lpvgen emit: error: {out}: written but failed the check: ")
    assert "departs from the Python reference" in errors[0] and "(double; allowed 0 x)" in errors[0]
    assert ": built with " in errors[0]  # the compiler is named
    assert (out / f"{pendulum_design.name}.c").is_file() and (out / "lpvgen-manifest.json").is_file()


def test_check_failures_are_in_the_error_table():
    doc = (Path(__file__).resolve().parents[2] / "docs" / "errors.md").read_text()
    for name in ("emit_check_no_compiler", "emit_check_cc_missing", "emit_check_cc_not_compiling", "emit_check_warning",
                 "emit_check_replay_mismatch"):
        assert f"`{name}`" in doc, name


def test_a_cc_that_compiles_nothing_is_one_error_not_an_internal_one(pendulum_design, tmp_path):
    """``CC=true``: it exits 0 without writing anything; the replay's module then failed to load
    ("internal error: ImportError: … cannot open shared object file")."""
    design_file = tmp_path / "design.json"
    design_file.write_text(pendulum_design.dumps())
    done = _cli("emit", str(design_file), "-o", str(tmp_path / "c"), "--check", env={"CC": "true"}, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == ("lpvgen emit: error: --check: true wrote no object file for lpv_runtime.c: it "
                                   "is not a working C compiler; set CC to one (gcc, clang), or unset it")
