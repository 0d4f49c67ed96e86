"""``sampling.schedule``: which period the C is given, and the proof for the interval behind.

The Bernstein form of the blended controller is checked against the implementation's blend
(``LPVController.matrices_at``); the class proof against the falsifier's behind patterns
(tests/switching_falsifier.py, code independent of the certificate).
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import switching_falsifier as sf
from conftest import cached_design, pendulum_spec_text

from lpvgen.artifact.design_record import Design
from lpvgen.certificate.schedule_certificate import bernstein_controllers, reprove_schedule
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant

ROOT = Path(__file__).resolve().parents[2]


def with_schedule(text: str, schedule: str) -> str:
    return text.replace('polytope = "reduced"', f'polytope = "reduced"\nschedule = "{schedule}"', 1)


def test_schedule_defaults_to_ahead_and_refuses_other_values():
    assert parse_spec(pendulum_spec_text()).sampling.schedule == "ahead"
    assert parse_spec(with_schedule(pendulum_spec_text(), "behind")).sampling.schedule == "behind"
    with pytest.raises(SpecError, match=r"sampling.schedule = 'late': use one of 'ahead', 'behind'"):
        parse_spec(with_schedule(pendulum_spec_text(), "late"))


@pytest.mark.parametrize("order, kind", [(2, "reduced"), (2, "full"), (3, "full")])
def test_bernstein_controllers_reproduce_the_blend_on_each_cell(order, kind):
    """``Σ_j B_j(u)K̃_j`` is the implementation's K(θ) on the cell (B_j the Bernstein basis)."""
    from math import comb

    design = cached_design(pendulum_spec_text(order, kind))
    controller = design.synthesis_controller
    polytope = design.polytope
    span = polytope.h_max - polytope.h_min
    for low, high in ((0.0, 1.0), (0.25, 0.5), (0.9, 1.0)):
        coefficients = bernstein_controllers(controller.vertices, polytope, low, high)
        degree = len(coefficients) - 1
        for u in (0.0, 0.3, 0.77, 1.0):
            basis = [comb(degree, j) * u**j * (1 - u) ** (degree - j) for j in range(degree + 1)]
            direct = controller.matrices_at(polytope.h_min + span * (low + (high - low) * u))
            for key in "ABCD":
                blended = sum(b * getattr(k, key) for b, k in zip(basis, coefficients, strict=True))
                np.testing.assert_allclose(blended, getattr(direct, key), rtol=0,
                                           atol=1e-10 * (1 + np.max(np.abs(getattr(direct, key)))))


def test_a_fixed_period_behind_design_is_certified_stored_and_reproved(tmp_path):
    """With h_min = h_max the interval behind is the interval ahead: the class γ is proved, stored in
    design.json, re-proved by verify, and the falsifier's behind search stays below it."""
    from lpvgen.pipeline.design import design as run_design

    text = with_schedule(pendulum_spec_text(), "behind").replace("h_max = 0.003", "h_max = 0.001")
    result = run_design(parse_spec(text))
    record = result.certificate.schedule
    assert record is not None and record["gamma"] == result.gamma.certified
    assert np.isfinite(result.gamma.certified)
    path = result.save(tmp_path / "design.json")
    loaded = Design.load(path)
    assert json.loads(path.read_text())["certificate"]["schedule"]["gamma"] == result.gamma.certified
    augmented = build_augmented_plant(loaded.spec)
    again = reprove_schedule(augmented, loaded.synthesis_controller.vertices, loaded.lyapunov,
                             loaded.certificate.schedule, record["gamma_ahead"])
    assert again == pytest.approx(result.gamma.certified, rel=1e-9)
    witness = sf.check_design(loaded, augmented)
    assert witness.gain <= loaded.gamma.certified
    run = subprocess.run([sys.executable, "-m", "lpvgen", "verify", str(path)], capture_output=True,
                         text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert "interval behind" in run.stdout
    from lpvgen.codegen.emit import emit

    header = (emit(loaded, tmp_path / "c") / "t_pendulum.h").read_text()
    assert "pass h = the interval behind" in header and "interval ahead" not in header
    ahead_header = (emit(cached_design(pendulum_spec_text()), tmp_path / "ahead") / "t_pendulum.h").read_text()
    assert "pass h = the interval ahead" in ahead_header and 'schedule = "ahead"' in ahead_header


def test_the_ahead_design_file_has_no_schedule_record():
    design = cached_design(pendulum_spec_text())
    assert "schedule" not in design.to_dict()["certificate"]


def test_the_screened_pair_is_unstable_by_the_falsifiers_own_loop():
    """The pendulum with the plant over one period and the controller blended at another is not stable
    for some pairs of [1, 3] ms; the screen's pair is one, by the falsifier's independent closed loop."""
    from lpvgen.certificate.schedule_certificate import unstable_frozen_pair

    design = cached_design(pendulum_spec_text())
    augmented = build_augmented_plant(design.spec)
    h, theta, radius = unstable_frozen_pair(augmented, design.synthesis_controller.vertices)
    assert h != theta
    A = sf.exact_loops(design, augmented, (h,), (theta,))[0][0]
    independent = float(np.max(np.abs(np.linalg.eigvals(A))))
    assert independent >= 1.0 and independent == pytest.approx(radius, rel=1e-9)
    matched = sf.exact_loops(design, augmented, (h,), (h,))[0][0]
    assert np.max(np.abs(np.linalg.eigvals(matched))) < 1.0


def library_spec(name: str) -> str:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from plants.library import library

    return next(p.spec for p in library() if p.name == name)


def test_a_behind_design_of_an_unstable_plant_bounds_the_falsifiers_behind_patterns(tmp_path, monkeypatch):
    """unst02 of the plant library given the interval behind: the pattern 16.6, 33.2 ms reaches far more
    than the ahead γ_certified, and the design that declares "behind" proves a γ above every behind
    pattern the falsifier finds; `lpvgen verify` re-proves it from the file.

    The any-period proof is conservative enough to depend on the controller: it holds for the controller
    of the synthesis in LAPACK's coordinates (γ_certified 0.48129 ahead) and for no γ with the one in the
    exactly balanced coordinates, which the synthesis now prefers (0.48128 ahead). The test designs in
    the first (docs/synthesis.md, "Which period the controller is given").
    """
    from lpvgen.pipeline.design import design as run_design
    from lpvgen.synthesis import lmi

    monkeypatch.setattr(lmi, "exact_balancing_transform", lmi.balancing_transform)

    ahead = run_design(parse_spec(library_spec("unst02")))
    behind = run_design(parse_spec(with_schedule(library_spec("unst02"), "behind")))
    augmented = build_augmented_plant(behind.spec)
    assert behind.certificate.schedule["gamma_ahead"] == pytest.approx(ahead.gamma.certified, rel=1e-9)
    gap = behind.gamma.certified / behind.gamma.lti_lower_bound - 1
    assert behind.gamma.conservatism_gap == pytest.approx(gap, rel=1e-12) and gap > 1.0
    pattern = (behind.polytope.h_min, behind.polytope.h_max)
    loops = sf.exact_loops(behind, augmented, pattern, sf.controller_periods(pattern, "behind"))
    behind_gain = sf.hinf_sweep(*sf.lifted(loops))
    assert behind_gain > 2 * ahead.gamma.certified
    witness = sf.check_design(behind, augmented)         # the behind patterns (the design's schedule)
    assert witness.spectral_radius < 1.0
    assert max(witness.gain, behind_gain) <= behind.gamma.certified, (witness, behind.gamma.certified)
    path = behind.save(tmp_path / "design.json")
    run = subprocess.run([sys.executable, "-m", "lpvgen", "verify", str(path)], capture_output=True,
                         text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert f"γ = {behind.gamma.certified:.6g}" in run.stdout.splitlines()[0]
