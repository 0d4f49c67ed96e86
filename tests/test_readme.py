"""Every ```python block of README.md runs as written, in order, in one namespace.

The blocks are a session: later blocks use what earlier ones defined, as in a notebook. They run in
a temporary folder (the README writes under ``build/``), once per test session; the motor design in
them takes ~10 s.
"""

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def python_blocks(text: str) -> list[str]:
    """The bodies of the fenced ```python blocks, in order."""
    return re.findall(r"^```python\n(.*?)^```$", text, flags=re.MULTILINE | re.DOTALL)


def test_readme_has_python_blocks():
    blocks = python_blocks(README.read_text(encoding="utf-8"))
    assert len(blocks) >= 3
    assert any("lpvgen.Spec.tracking" in b for b in blocks) and any("lpvgen.design(" in b for b in blocks)


def test_every_readme_python_block_runs_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__readme__"}
    for i, block in enumerate(python_blocks(README.read_text(encoding="utf-8"))):
        try:
            exec(compile(block, f"README.md python block {i}", "exec"), namespace)
        except Exception as error:  # noqa: BLE001 - report which block failed
            pytest.fail(f"README.md python block {i} failed: {type(error).__name__}: {error}\n{block}")
    assert (tmp_path / "build" / "dc_motor_c" / "dc_motor.h").is_file()
    assert (tmp_path / "build" / "dc_motor_run.png").is_file()
    assert "DC_MOTOR_U_MAX_VOLTAGE" in (tmp_path / "build" / "dc_motor_c" / "dc_motor.h").read_text()


def test_nothing_in_the_repository_points_outside_it():
    """docs/numerics.md replaced the notes outside the repository."""
    pattern = re.compile(r"\.\./shared|/work/|NUMERICS\b|ARCHITECTURE\.md|STYLE\.md|paper\.txt")
    offenders = []
    for folder, _, files in os.walk(ROOT):
        parts = Path(folder).relative_to(ROOT).parts
        if any(part.startswith(".") or part in ("build", "__pycache__", "_data") or part.endswith(".egg-info")
               for part in parts):  # caches, tools' folders, build output: not the repository's text
            continue
        for name in files:
            path = Path(folder) / name
            if name == ".git" or path.suffix not in {".py", ".md", ".toml", ".j2", ".c", ".h", ".txt", ".cfg",
                                                     ".json", ""}:
                continue
            try:
                text = path.read_text(encoding="utf-8")
            except (UnicodeDecodeError, OSError):
                continue
            offenders += [f"{path.relative_to(ROOT)}: {m.group(0)}" for m in pattern.finditer(text)
                          if path != Path(__file__).resolve()]
    assert not offenders, offenders
