"""The SDP size estimate counts what cvxpy builds: the same PSD blocks, rows and variables.

The memory part of the estimate is compared with measured peak RSS in benchmarks/sdp_memory.py.
"""

import cvxpy as cp
import pytest
from conftest import pendulum_spec_text, servo_spec_text

from lpvgen.solvers import sdp_size
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis import lmi
from lpvgen.synthesis.augment import build_augmented_plant

SERVO = servo_spec_text("h_min = 0.01\nh_max = 0.03\ntaylor_order = 3", "[[weights.input]]\ngain = 1.0\n"
                        "[[weights.input]]\ngain = 1.0\n[[weights.output]]\ngain = 0.5\nzeros = [-3.0]\n"
                        "poles = [-0.015]\n[[weights.output]]\ngain = 1.0\n")


@pytest.mark.parametrize("text", [pendulum_spec_text(), pendulum_spec_text(3, "full"), SERVO],
                         ids=["pendulum_reduced", "pendulum_full3", "servo_general"])
def test_estimate_counts_the_blocks_rows_and_variables_cvxpy_builds(text):
    augmented = build_augmented_plant(parse_spec(text))
    size = sdp_size.estimate_for(augmented)
    problem, _, _, _ = lmi.gamma_problem(lmi.delta_form(augmented), 1e5, 1e-8)
    data, _, _ = problem.get_problem_data(cp.CLARABEL)
    assert sorted(size.lmi_sizes) == sorted(data["dims"].psd)
    assert size.cone_rows == data["A"].shape[0]
    assert size.variables == data["A"].shape[1]


def test_check_refuses_above_the_limit_and_warns_above_half(caplog):
    size = sdp_size.estimate(3, 62, 2, 1, 2, 3)
    assert 8e9 < size.memory_bytes < 1e10
    with pytest.raises(sdp_size.InfeasibleError, match="synthesis.max_memory = 4 GB"):
        sdp_size.check(size, 4.0)
    with caplog.at_level("WARNING", logger="lpvgen.solvers.sdp_size"):
        sdp_size.check(size, 1.5 * size.memory_bytes / 1e9)
    assert "the synthesis SDP is large" in caplog.text
