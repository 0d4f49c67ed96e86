"""Checked infeasibility certificates (lpvgen.synthesis.infeasibility): "infeasible" only with a Farkas proof."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from lpvgen.certificate.lti_bound import GammaBracket, LtiAnchor
from lpvgen.pipeline.failure import synthesis_failure
from lpvgen.runtime.errors import InfeasibleError, NumericalFailureError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.infeasibility import (
    ConicData,
    FarkasCheck,
    check_farkas,
    dual_cone_violation,
    prove_lmis_infeasible,
)
from lpvgen.synthesis.lmi import balancing_transform, delta_form

ROOT = Path(__file__).resolve().parents[2]

# x >= 1 and x <= 0 as Ax + s = b, s >= 0: s1 = -1 + x, s2 = -x. Farkas: z = (1, 1).
CONTRADICTION = ConicData(sp.csc_matrix(np.array([[-1.0], [1.0]])), np.array([-1.0, 0.0]), 0, 2, (), ())


def test_a_hand_made_farkas_certificate_checks_and_its_perturbations_do_not():
    good = check_farkas(CONTRADICTION, np.array([1.0, 1.0]))
    assert good.valid and good.dual_residual == 0.0 and good.cone_violation == 0.0
    assert good.objective == pytest.approx(-1.0 / np.sqrt(2.0), rel=1e-12)  # bᵀz/(‖b‖‖z‖)
    assert good.excluded_radius == float("inf")
    not_orthogonal = check_farkas(CONTRADICTION, np.array([1.0, 0.9]))  # Aᵀz = -0.1
    assert not not_orthogonal.valid
    assert not_orthogonal.dual_residual == pytest.approx(0.1 / (np.sqrt(2.0) * np.hypot(1.0, 0.9)), rel=1e-12)
    assert not_orthogonal.excluded_radius == pytest.approx(10.0, rel=1e-12)  # |x| < 1/‖Aᵀz‖ is excluded
    outside = check_farkas(CONTRADICTION, np.array([-1.0, -1.0]))  # bᵀz = +1
    assert not outside.valid and outside.objective > 0 and outside.excluded_radius == 0.0


def test_the_psd_part_of_the_dual_cone_is_read_as_clarabel_s_scaled_triangle():
    # one 2x2 PSD block: svec (column-wise upper triangle, off-diagonal ×√2) of [[1, 2], [2, 1]],
    # eigenvalues -1 and 3: the distance to the PSD cone is 1
    data = ConicData(sp.csc_matrix((3, 1)), np.zeros(3), 0, 0, (), (2,))
    assert dual_cone_violation(data, np.array([1.0, 2.0 * np.sqrt(2.0), 1.0])) == pytest.approx(1.0, rel=1e-12)
    assert dual_cone_violation(data, np.array([3.0, np.sqrt(2.0), 1.0])) == 0.0  # [[3, 1], [1, 1]] ⪰ 0


def _prop4_delta_plant():
    spec = importlib.util.spec_from_file_location("plant_library_data", ROOT / "benchmarks" / "plants" / "library.py")
    library = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(library)
    dp = delta_form(build_augmented_plant(parse_spec(library.property_reproducer().spec)))
    return dp.transformed(balancing_transform(dp))


def test_the_synthesis_lmis_are_proved_infeasible_below_the_lti_optimum_and_not_above():
    """prop4: γ* = 171.97 (sb10dd), certified 174.6. At γ = 86 no pair can exist (vertex 0 is the exact
    plant at h_min, whose LTI optimum is 172): Clarabel's certificate must check out. At 350 the LMIs are
    feasible: no certificate."""
    dp = _prop4_delta_plant()
    status, check = prove_lmis_infeasible(dp, 86.0)
    assert "Infeasible" in status and check is not None and check.valid
    assert check.dual_residual < 1e-9 and check.cone_violation < 1e-9
    status, check = prove_lmis_infeasible(dp, 350.0)
    assert status == "Solved" and check is None


def _bracket(gamma):
    return GammaBracket((LtiAnchor(1e-3, "exact", gamma, False, 1),))


def test_infeasible_is_said_only_with_a_checked_certificate():
    problems = ["no verified solution of the synthesis LMIs (CLARABEL numerical failure)"]
    proved = FarkasCheck(True, 1e-12, -0.3, 0.0, 1e6)
    error = synthesis_failure(problems, _bracket(2.0), None, ("CLARABEL",), (1e5,), ("PrimalInfeasible", proved))
    assert type(error) is InfeasibleError and str(error).startswith("synthesis: infeasible: no common Lyapunov")
    assert "Farkas certificate checked" in str(error) and "narrow the period range" in str(error)
    rejected = FarkasCheck(False, 1e-3, -0.3, 0.0, 1.0)
    error = synthesis_failure(problems, _bracket(2.0), None, ("CLARABEL",), (1e5,), ("PrimalInfeasible", rejected))
    assert isinstance(error, NumericalFailureError) and "certificate did not check out" in str(error)
    error = synthesis_failure(problems, _bracket(2.0), None, ("CLARABEL",), (1e5,), ("InsufficientProgress", None))
    assert isinstance(error, NumericalFailureError)
    assert "Clarabel returned no infeasibility certificate (InsufficientProgress)" in str(error)
