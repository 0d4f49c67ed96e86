"""SIGINT and SIGTERM end `lpvgen design` within 2 s, with nothing written.

Measured on a subprocess: the signal is sent once the child reports (with -v) that it is inside
the stage under test, and the time until it exits is asserted. Before the fix, a signal during a
Clarabel solve was honoured only when the solve returned (tens of seconds), and SIGTERM printed a
traceback-free death only by luck of the default handler.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import pendulum_spec_text, random_plant

#: Reaction budget of the issue.
REACTION_S = 2.0


def _matrix(m: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in row) + "]" for row in m) + "]"


def _slow_spec() -> str:
    """A 20-state plant: even its one-vertex presolve runs for seconds inside a solver's native code
    (CVXOPT-NE's cone LP first, then Clarabel)."""
    A, B, C = random_plant(np.random.default_rng(1), 20, 1, 2, stable=True)
    M = np.random.default_rng(2).standard_normal((1, 20))
    return pendulum_spec_text().replace('model = "t_pendulum"', f"A = {_matrix(A)}\nB = {_matrix(B)}\n"
                                        f"C = {_matrix(C)}").replace("tracked = [[0, 0, 1, 0]]",
                                                                     f"tracked = {_matrix(M)}")


def _run_until(argv: list[str], marker: str, signum: int, tmp_path: Path, delay: float = 0.3,
               code: str | None = None) -> tuple[int, float, str]:
    """Start the CLI, wait for ``marker`` on stderr, send ``signum``; return (code, reaction s, stderr)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    command = [sys.executable, "-c", code] if code else [sys.executable, "-m", "lpvgen"]
    child = subprocess.Popen(command + argv, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                             cwd=tmp_path, env=env)
    lines = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = child.stderr.readline()
            if not line:
                break
            lines.append(line)
            if marker in line:
                break
        assert any(marker in line for line in lines), "".join(lines)
        time.sleep(delay)
        sent = time.monotonic()
        child.send_signal(signum)
        _, rest = child.communicate(timeout=30)
        reaction = time.monotonic() - sent
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    return child.returncode, reaction, "".join(lines) + rest


# The real Clarabel solve, or CVXOPT's cone LP (CVXOPT-NE, first for the slow spec's 20 states), with a
# marker printed when it starts (the cvxpy compile before it is Python code and would answer a signal
# anyway).
IN_CLARABEL = textwrap.dedent("""
    import sys
    import clarabel
    import cvxopt.solvers
    import lpvgen.cli.main
    native = clarabel.DefaultSolver
    class MarkedSolver:
        def __init__(self, *args):
            self._solver = native(*args)
        def solve(self):
            print("hook: inside a native solver", file=sys.stderr, flush=True)
            return self._solver.solve()
        def __getattr__(self, name):
            return getattr(self._solver, name)
    clarabel.DefaultSolver = MarkedSolver
    native_conelp = cvxopt.solvers.conelp
    def marked_conelp(*args, **kwargs):
        print("hook: inside a native solver", file=sys.stderr, flush=True)
        return native_conelp(*args, **kwargs)
    cvxopt.solvers.conelp = marked_conelp
    sys.exit(lpvgen.cli.main.main(sys.argv[1:]))
""")


@pytest.mark.parametrize("signum, codes", [(signal.SIGINT, (130, -signal.SIGINT)),
                                           (signal.SIGTERM, (143, -signal.SIGTERM))],
                         ids=["SIGINT", "SIGTERM"])
def test_signal_during_a_native_solve_ends_the_design_within_2_s(tmp_path, signum, codes):
    (tmp_path / "spec.toml").write_text(_slow_spec())
    code, reaction, err = _run_until(["design", "spec.toml", "-o", "d.json"], "hook: inside a native solver",
                                     signum, tmp_path, delay=0.5, code=IN_CLARABEL)
    assert code in codes, err[-2000:]
    assert reaction < REACTION_S, f"{reaction:.2f} s"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml"], "something was written"
    assert "Traceback" not in err


# A stage in Python code (the augmented plant), held open by a test hook: the CLI's own handler
# answers with one line and the exit code 128 + signal.
HOOK = textwrap.dedent("""
    import sys, time
    import lpvgen.pipeline.design, lpvgen.cli.main
    def slow_augment(spec):
        print("hook: in the augmented plant", file=sys.stderr, flush=True)
        while True:
            time.sleep(0.01)
    lpvgen.pipeline.design.build_augmented_plant = slow_augment
    sys.exit(lpvgen.cli.main.main(sys.argv[1:]))
""")


@pytest.mark.parametrize("signum, expected", [(signal.SIGTERM, 143)], ids=["SIGTERM"])  # SIGINT: as before
def test_signal_in_python_code_gives_one_line_and_128_plus_signal(tmp_path, signum, expected):
    (tmp_path / "spec.toml").write_text(pendulum_spec_text())
    code, reaction, err = _run_until(["design", "spec.toml", "-o", "d.json"], "hook: in the augmented plant",
                                     signum, tmp_path, code=HOOK)
    assert code == expected, err
    assert reaction < REACTION_S
    name = signal.Signals(signum).name
    assert err.strip().splitlines()[-1] == f"lpvgen design: interrupted ({name}); nothing written"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml"]


@pytest.mark.parametrize("signum, expected", [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["SIGTERM", "SIGINT"])
def test_a_signal_during_the_report_s_parallel_runs_ends_it_within_2_s(tmp_path, signum, expected):
    """The process pool's ``with`` block waited for every running simulation: 6-8 s after the signal."""
    from conftest import cached_design

    (tmp_path / "d.json").write_text(cached_design(pendulum_spec_text()).dumps())
    code, reaction, err = _run_until(["report", "d.json", "-o", "rep", "-v"], "simulating", signum, tmp_path,
                                     delay=0.5)
    assert code == expected, err[-2000:]
    assert reaction < REACTION_S, f"{reaction:.2f} s"
    assert not (tmp_path / "rep").exists()
    assert "Traceback" not in err


def test_sigint_during_an_scs_solve_ends_the_design_within_2_s(tmp_path):
    """SCS catches SIGINT itself and ends the solve as failed: the design went on with the fallback
    solvers and finished (exit 0)."""
    (tmp_path / "spec.toml").write_text(pendulum_spec_text().replace('solver = "CLARABEL"', 'solver = "SCS"'))
    code, reaction, err = _run_until(["design", "spec.toml", "-o", "d.json", "-v"], "with SCS", signal.SIGINT,
                                     tmp_path, delay=0.5)
    assert code == 130, err[-2000:]
    assert reaction < REACTION_S, f"{reaction:.2f} s"
    assert err.strip().splitlines()[-1] == "lpvgen design: interrupted (SIGINT); nothing written"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml"]
