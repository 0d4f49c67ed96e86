"""A closed, full or broken stdout, or a closed stderr: one line and exit 2, never "internal error"."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(args, **streams):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "lpvgen", *args], env=env, timeout=120, **streams)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_stdout_on_a_full_device_is_one_error_line_and_exit_2():
    with open("/dev/full", "w") as full:
        done = _run(["--help"], stdout=full, stderr=subprocess.PIPE, text=True)
    assert done.returncode == 2, done.stderr
    assert done.stderr == "lpvgen: error: cannot write to standard output: No space left on device\n"


def test_a_broken_pipe_on_stdout_is_one_error_line_and_exit_2():
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the first write: EPIPE
    try:
        done = _run(["--help"], stdout=write_end, stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write_end)
    assert done.returncode == 2, done.stderr
    assert done.stderr == "lpvgen: error: cannot write to standard output: Broken pipe\n"


def test_a_closed_stdout_is_refused_before_any_work(tmp_path):
    """Before: the command ran and exited 0 with its summary lost."""
    (tmp_path / "spec.toml").write_text((ROOT / "examples/t_pendulum/design.toml").read_text())
    done = subprocess.run(f'"{sys.executable}" -m lpvgen design spec.toml -o d.json >&-', shell=True,
                          cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)}, stderr=subprocess.PIPE,
                          text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr == ("lpvgen: error: standard output is closed; run with stdout open (redirect it to "
                           "/dev/null to discard the summary)\n")
    assert not (tmp_path / "d.json").exists()


def test_a_closed_stderr_still_runs_the_command_and_keeps_the_exit_code(tmp_path):
    """Before: exit 1 from an AttributeError (sys.stderr is None) before the command ran."""
    (tmp_path / "bad.toml").write_text('name = "x"\n')
    shell = f'"{sys.executable}" -m lpvgen design bad.toml -o d.json 2>&-'
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(shell, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    ok = subprocess.run(f'"{sys.executable}" -m lpvgen --help 2>&-', shell=True, cwd=tmp_path, env=env,
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and ok.stdout.startswith("usage: lpvgen")


