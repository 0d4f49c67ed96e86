"""The back-off β: its default costs at most its own size in γ, and a failure downstream of a small β is
retried at the larger RETRY_BACKOFF before any other bound or solver."""

import pytest
from conftest import cached_design, pendulum_spec_text

from lpvgen.pipeline import design as design_module
from lpvgen.runtime.errors import InfeasibleError
from lpvgen.spec.document import DEFAULT_BACKOFF, RETRY_BACKOFF, parse_spec

#: The example spec pins β = 0.01 (its comment says why); these tests need the default.
PINNED = "\nbackoff = 0.01"


def pendulum_at_default_backoff() -> str:
    text = pendulum_spec_text()
    assert text.count(PINNED) == 1
    return text.replace(PINNED, "")


def test_the_default_backoff_costs_its_own_size_in_gamma_not_ten_times_it():
    """γ_certified/γ_opt − 1 on the pendulum (without the example's pinned β) is the back-off plus the exact-plant remainder: 1.02 % with
    the former default β = 0.01, 0.16 % with 0.001. The coupling margin stays above 1 (R̂Ŝ ≻ I) and the
    frozen closed loops are checked against γ_certified by test_verify on this same cached design."""
    design = cached_design(pendulum_at_default_backoff())
    assert design.spec.synthesis.backoff == DEFAULT_BACKOFF == 0.001
    numerics = design.gamma.certified / design.gamma.optimal - 1.0
    assert 0.0 < numerics < 2.0 * DEFAULT_BACKOFF
    assert design.solver.coupling_margin > 1.0 + 1e-4
    assert design.solver.options["backoff"] == DEFAULT_BACKOFF


def test_a_reconstruction_failure_at_a_small_backoff_is_retried_at_the_larger_one(monkeypatch):
    """The first reconstruction (β = 0.001) is made to fail; the next attempt must be the same solver and
    bound at β = RETRY_BACKOFF, not another bound: its γ_backoff is (1 + 0.01)·γ_opt."""
    real = design_module.reconstruct_with_fallbacks
    seen = []

    def failing_first(solution, solvers, deadline):
        seen.append((solution.solver, solution.bound, solution.gamma_backoff / solution.gamma_opt_verified))
        if len(seen) == 1:
            raise InfeasibleError("simulated reconstruction failure")
        return real(solution, solvers, deadline)

    monkeypatch.setattr(design_module, "reconstruct_with_fallbacks", failing_first)
    result = design_module.design(parse_spec(pendulum_at_default_backoff()))
    assert len(seen) == 2
    (solver_1, bound_1, ratio_1), (solver_2, bound_2, ratio_2) = seen
    assert (solver_2, bound_2) == (solver_1, bound_1)
    assert ratio_1 == pytest.approx(1.0 + DEFAULT_BACKOFF, rel=1e-4)
    assert ratio_2 == pytest.approx(1.0 + RETRY_BACKOFF, rel=1e-4)
    assert result.solver.options["backoff"] == RETRY_BACKOFF
    # the design kept is the β = 0.01 one (its γ_certified is a fresh Lyapunov matrix's, which may lie
    # below the synthesis pair's γ_backoff, so it does not identify the attempt)
    assert result.gamma.backoff == pytest.approx(result.gamma.optimal_verified * (1.0 + RETRY_BACKOFF), rel=1e-4)
