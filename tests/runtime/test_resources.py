"""The data folders are found in an installed wheel and in a source checkout without ``lpvgen/_data``."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROBE = "from lpvgen.runtime.resources import data_folder; print(data_folder('c_runtime')); print(data_folder('templates'))"


def _checkout(tmp_path: Path, with_runtime: bool = True) -> Path:
    """A copy of the source tree as a fresh clone has it: no ``lpvgen/_data``."""
    tree = tmp_path / "checkout"
    shutil.copytree(ROOT / "lpvgen", tree / "lpvgen", ignore=shutil.ignore_patterns("_data", "__pycache__"))
    shutil.copytree(ROOT / "templates", tree / "templates")
    if with_runtime:
        shutil.copytree(ROOT / "c_runtime", tree / "c_runtime")
    shutil.copy(ROOT / "pyproject.toml", tree / "pyproject.toml")
    return tree


def test_a_source_checkout_uses_its_top_level_folders(tmp_path):
    tree = _checkout(tmp_path)
    result = subprocess.run([sys.executable, "-c", PROBE], cwd=tree, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == [str(tree / "c_runtime"), str(tree / "templates")]


def test_a_checkout_without_the_folder_is_one_clear_error(tmp_path):
    tree = _checkout(tmp_path, with_runtime=False)
    result = subprocess.run([sys.executable, "-c", PROBE], cwd=tree, capture_output=True, text=True)
    assert result.returncode != 0
    assert "lpvgen data folder 'c_runtime' is missing" in result.stderr
