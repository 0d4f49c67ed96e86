"""An inexact γ minimisation is not taken for the optimum (issue: same problem, same controller).

The magnetic-levitation plant of the report (3 states, open-loop unstable, SI units): in the user's
states Clarabel's γ minimisation ended ``optimal_inaccurate`` at γ_opt 4.75 (γ_certified 4.69),
CVXOPT's ``optimal`` at 2.08 (2.07). In the unit-free states Clarabel alone still certifies only 1.94,
its γ stages "optimal" or not: its status does not say it stopped far from the optimum. With the default
chain CVXOPT-NE competes in every γ stage (0.690): within 2 % of the best that any configured solver
certifies, the issue's target.
"""

import control
import numpy as np
import pytest

import lpvgen


def maglev_spec(solver: str = "CLARABEL", fallbacks: tuple[str, ...] | None = None) -> lpvgen.Spec:
    A = np.array([[0.0, 1.0, 0.0], [1962.0, 0.0, -19.6], [0.0, 0.0, -50.0]])
    plant = control.ss(A, [[0.0], [0.0], [25.0]], [[1.0, 0.0, 0.0]], [[0.0]])
    synthesis = {"solver": solver} if fallbacks is None else {"solver": solver, "fallback_solvers": list(fallbacks)}
    return lpvgen.Spec.tracking(
        plant, h=(0.0005, 0.002), tracked=["position"], name="maglev",
        inputs=[lpvgen.Signal("voltage", "V", min=-12.0, max=12.0)], outputs=[lpvgen.Signal("position", "m")],
        weights={"M_S": 2.0, "eps_S": 0.01, "w_S_max": 20.0, "M_U": 2e4}, filter_bandwidth=500.0,
        taylor_order=2, polytope="reduced", synthesis=synthesis)


@pytest.fixture(scope="module")
def designs() -> dict:
    return {"default": lpvgen.design(maglev_spec()),
            "clarabel only": lpvgen.design(maglev_spec(fallbacks=())),
            "cvxopt only": lpvgen.design(maglev_spec("CVXOPT", fallbacks=()))}


def test_an_inexact_optimum_gets_a_second_solver_and_the_better_design_is_kept(designs):
    alone = designs["clarabel only"]
    assert not any(r["solver"] == "CVXOPT-NE" for r in alone.solver.reports)  # Clarabel alone, as configured
    best_configured = min(designs["clarabel only"].gamma.certified, designs["cvxopt only"].gamma.certified)
    chosen = designs["default"].gamma.certified
    assert chosen <= best_configured * 1.02, (chosen, best_configured)
    assert chosen <= alone.gamma.certified
    # the kept design's own certificate: at or above its frozen-period H∞ maximum (ab13dd on the exact plant)
    assert designs["default"].gamma.frozen_loop_norm <= chosen
