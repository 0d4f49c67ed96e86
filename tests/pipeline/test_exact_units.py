"""The exact-plant certificate with states in mixed units (the library plant units03).

``‖Z‖ = ‖[[A, B], [0, 0]]‖`` of such a plant is huge while its dynamics are slow, so the remainder
bound ``e^{‖Z‖r}‖Z⁴‖`` of the proof held on no cell (and its exponential overflowed): the proof
split cells until its budget ran out and gave γ = ∞ after minutes. The expansion now runs in
balanced coordinates; the proof is the same.
"""

import warnings

import numpy as np
import pytest
from test_lmi import matrix_toml

from lpvgen.certificate.verify import _exact_loops
from lpvgen.linear.norms import linf_norm_discrete
from lpvgen.pipeline.design import design
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant


def _servo_in_units(units: np.ndarray) -> str:
    """The servo 1/(s(s+1)) of the tests on [1, 3] ms, its states in other units (x_new = diag(units) x)."""
    A, Bw, Bu = np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[0.0], [1.0]])
    Cz, Cy = np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([[1.0, 0.0]])
    D, Di = np.diag(units), np.diag(1.0 / units)
    lines = ['name = "servo_units"', "[plant]", matrix_toml("A", D @ A @ Di), matrix_toml("Bw", D @ Bw),
             matrix_toml("Bu", D @ Bu), matrix_toml("Cz", Cz @ Di), matrix_toml("Dzu", [[0.0], [0.3]]),
             matrix_toml("Cy", Cy @ Di), matrix_toml("Dyw", [[0.0, 0.1]]),
             "[sampling]", "h_min = 0.001", "h_max = 0.003", "taylor_order = 2", 'polytope = "reduced"',
             "[problem]", 'kind = "general"', "[problem.input_filter]", "bandwidth = 50.0"]
    return "\n".join(lines) + "\n"


def test_the_exact_proof_holds_for_states_in_mixed_units_without_overflow():
    """‖A‖ = 1e8 in units 10^4 and 10^-4: before the fix numpy warned of an overflow and the proof
    ran out of cells (units03: γ = ∞); now it proves the γ its cell centres need, near the same
    servo's in plain units, above the frozen-period H∞ norm of the exact loop (an independent lower
    bound)."""
    mixed = parse_spec(_servo_in_units(np.array([1e4, 1e-4])))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # the overflow was one
        result = design(mixed)
    plain = design(parse_spec(_servo_in_units(np.array([1.0, 1.0]))))
    augmented = build_augmented_plant(mixed)
    # the user's A is that badly scaled; the synthesis and the proof work in its unit-free states
    assert np.linalg.norm(mixed.problem.plant.A, 2) > 1e7 > 1e6 * np.linalg.norm(augmented.continuous.A, 2)
    gamma = result.gamma.certified
    proof = result.certificate.exact["synthesis"]
    assert np.isfinite(gamma) and proof["stable"] and proof["gamma"] == gamma
    # the proof reached the γ its cell centres need (rtol 1e-4), without raising γ for want of cells:
    # before, the useless bound ran the cell budget out and γ was raised to 0.66036 (+3.5e-4)
    assert gamma <= proof["gamma_grid"] * (1 + 1.5e-4)
    # the same servo in plain units: the same γ up to the reconstruction's own differences
    assert gamma == pytest.approx(plain.gamma.certified, rel=2e-2)
    assert gamma <= result.gamma.taylor_vertices * 1.001
    raw = result.synthesis_controller.vertices
    frozen = max(linf_norm_discrete(*_exact_loops(augmented, raw, result.controller.vertices, h)[1], h)
                 for h in np.linspace(0.001, 0.003, 7))
    assert frozen <= gamma * (1 + 1e-9)
