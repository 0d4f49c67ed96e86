"""What `import lpvgen` and the light CLI paths import: cvxpy, python-control and
matplotlib only where they are used. Each check runs in a fresh interpreter and reads sys.modules."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

HEAVY = ("cvxpy", "control", "matplotlib")


def imported_after(code: str, modules: tuple[str, ...] = HEAVY) -> set[str]:
    """Those of ``modules`` present in ``sys.modules`` after running ``code`` in a new interpreter."""
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps([m for m in {modules!r} if m in sys.modules]))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


def test_import_lpvgen_imports_no_heavy_package():
    assert imported_after("import lpvgen") == set()


def test_version_imports_no_heavy_package():
    code = ("import sys\nfrom lpvgen.cli.main import main\nsys.argv = ['lpvgen', '--version']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass")
    assert imported_after(code) == set()


def test_loading_and_emitting_a_design_imports_no_heavy_package(pendulum_design, tmp_path):
    path = pendulum_design.save(tmp_path / "design.json")
    code = (f"from lpvgen.artifact.design_record import Design\nfrom lpvgen.codegen.emit import emit\n"
            f"emit(Design.load({str(path)!r}), {str(tmp_path / 'out')!r})")
    assert imported_after(code) == set()
    assert any((tmp_path / "out").iterdir())


def test_emit_of_a_design_file_imports_none_of_the_synthesis(pendulum_design, tmp_path):
    """``lpvgen emit design.json``: the design class lives in lpvgen.artifact.design_record, so the pipeline
    (lpvgen.pipeline.design, the LMIs, the reconstruction, the LTI anchors) is not imported to read it."""
    path = pendulum_design.save(tmp_path / "design.json")
    code = ("import sys\nfrom lpvgen.cli.main import main\n"
            f"sys.argv = ['lpvgen', 'emit', {str(path)!r}, '-o', {str(tmp_path / 'out')!r}]\n"
            "try:\n    main()\nexcept SystemExit as stop:\n    assert not stop.code, stop.code")
    synthesis = ("lpvgen.pipeline.design", "lpvgen.synthesis.lmi", "lpvgen.synthesis.reconstruct", "lpvgen.certificate.lti_bound", "lpvgen.synthesis.gamma_bisection")
    assert imported_after(code, synthesis) == set()
    assert (tmp_path / "out" / "lpvgen-manifest.json").exists()


@pytest.mark.parametrize("module", ["lpvgen.pipeline.design", "lpvgen.synthesis.lmi", "lpvgen.solvers.conic", "lpvgen.synthesis.reconstruct",
                                    "lpvgen.certificate.exact_lyapunov", "lpvgen.certificate.verify"])
def test_design_modules_import_cvxpy_and_control_only_when_they_run(module):
    assert imported_after(f"import {module}") == set()


def test_the_probe_sees_a_heavy_import():
    """The check above can fail: a module that imports cvxpy is seen."""
    assert imported_after("import lpvgen.synthesis.lmi, cvxpy") == {"cvxpy"}


def test_a_pendulum_design_certified_by_clarabel_never_imports_cvxpy(tmp_path):
    """Clarabel is driven directly (lpvgen.solvers.conic): cvxpy is not imported by `lpvgen design`, and
    timings.solver is the sum of the solve times Clarabel itself reported (fresh SDP included)."""
    out = tmp_path / "design.json"
    spec = Path(__file__).resolve().parents[1] / "examples" / "t_pendulum" / "design.toml"
    code = ("import sys\nfrom lpvgen.cli.main import main\n"
            f"sys.argv = ['lpvgen', 'design', {str(spec)!r}, '-o', {str(out)!r}]\n"
            "try:\n    main()\nexcept SystemExit as stop:\n    assert not stop.code, stop.code")
    assert imported_after(code) == set()
    saved = json.loads(out.read_text())
    assert saved["solver"]["name"] == "CLARABEL" and saved["certificate"]["passed"]
    reports = saved["solver"]["reports"]
    assert all(r["solve_time"] > 0 and r["iterations"] > 0 for r in reports)
    fresh = saved["certificate"]["exact"]["solver_time"]  # the exact certificate's fresh SDP
    assert saved["timings"]["solver"] == pytest.approx(sum(r["solve_time"] for r in reports) + fresh, rel=1e-12)
    assert 0 < saved["timings"]["solver"] < saved["timings"]["total"]


def test_simulate_to_csv_on_the_linear_plant_imports_neither_scipy_integrate_nor_optimize(pendulum_design, tmp_path):
    """``lpvgen simulate --plant linear -o run.csv``: solve_ivp (nonlinear plant) and the figures'
    brentq are imported only where used (0.3 s of the 60 s run's ~2.5 s; docs/benchmarks.md)."""
    path = pendulum_design.save(tmp_path / "design.json")
    out = tmp_path / "run.csv"
    code = ("import sys\nfrom lpvgen.cli.main import main\n"
            f"sys.argv = ['lpvgen', 'simulate', {str(path)!r}, '--plant', 'linear', '--duration', '0.2', "
            f"'-o', {str(out)!r}]\n"
            "try:\n    main()\nexcept SystemExit as stop:\n    assert not stop.code, stop.code")
    assert imported_after(code, ("scipy.integrate", "scipy.optimize", "scipy.linalg")) == {"scipy.linalg"}
    assert out.read_text().count("\n") > 50
