"""The long benchmarks show life on stderr, item by item, and keep stdout (the docs tables) as it was."""

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_item_lines_go_to_stderr_with_their_seconds(capsys, monkeypatch):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from item_progress import item
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    monkeypatch.setattr(sys, "argv", ["benchmarks/some_cost.py"])
    with item("flex02", interval=0.01):
        __import__("time").sleep(0.05)
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert lines[0] == "[some_cost] flex02: started"
    assert any(re.fullmatch(r"\[some_cost\] flex02: still running, \d+ s", line) for line in lines[1:-1])
    seconds = float(re.fullmatch(r"\[some_cost\] flex02: (\d+\.\d) s", lines[-1]).group(1))
    assert 0.0 <= seconds < 5.0


def test_exact_grid_cost_prints_its_table_on_stdout_and_the_plant_on_stderr():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    result = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "exact_grid_cost.py"), "pendulum"],
                            capture_output=True, text=True, env=env, timeout=600, check=True)
    rows = result.stdout.splitlines()
    assert rows[0].startswith("| plant | γ_certified | exact grid | ")
    assert rows[1] == "|" + "---|" * (rows[0].count("|") - 1)
    assert len(rows) == 3 and rows[2].startswith("| pendulum | ")
    assert "[exact_grid_cost] pendulum: started" in result.stderr
    assert re.search(r"\[exact_grid_cost\] pendulum: \d+\.\d s", result.stderr)
