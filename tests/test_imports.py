"""What `import lpvgen` and the light CLI paths import (issue 14): cvxpy, python-control and
matplotlib only where they are used. Each check runs in a fresh interpreter and reads sys.modules."""

import json
import subprocess
import sys

import pytest

HEAVY = ("cvxpy", "control", "matplotlib")


def imported_after(code: str) -> set[str]:
    """The heavy packages present in ``sys.modules`` after running ``code`` in a new interpreter."""
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


def test_import_lpvgen_imports_no_heavy_package():
    assert imported_after("import lpvgen") == set()


def test_version_imports_no_heavy_package():
    code = ("import sys\nfrom lpvgen.cli import main\nsys.argv = ['lpvgen', '--version']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass")
    assert imported_after(code) == set()


def test_loading_and_emitting_a_design_imports_no_heavy_package(pendulum_design, tmp_path):
    path = pendulum_design.save(tmp_path / "design.json")
    code = (f"from lpvgen.design import Design\nfrom lpvgen.emit import emit\n"
            f"emit(Design.load({str(path)!r}), {str(tmp_path / 'out')!r})")
    assert imported_after(code) == set()
    assert any((tmp_path / "out").iterdir())


@pytest.mark.parametrize("module", ["lpvgen.design", "lpvgen.lmi", "lpvgen.reconstruct", "lpvgen.verify"])
def test_design_modules_import_cvxpy_and_control_only_when_they_run(module):
    assert imported_after(f"import {module}") == set()


def test_the_probe_sees_a_heavy_import():
    """The check above can fail: a module that imports cvxpy is seen."""
    assert imported_after("import lpvgen.lmi, cvxpy") == {"cvxpy"}
