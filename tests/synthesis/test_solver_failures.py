"""Solver failure modes become clear errors; a fallback that certifies is used and logged."""

import logging

import cvxpy as cp
import pytest
from conftest import pendulum_spec_text, servo_spec_text

from lpvgen.certificate.lti_bound import gamma_bracket
from lpvgen.pipeline.design import design
from lpvgen.runtime.errors import InfeasibleError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis import lmi
from lpvgen.synthesis.augment import build_augmented_plant

SERVO = servo_spec_text("h_min = 0.01\nh_max = 0.02",
                        '[synthesis]\nsolver = "{solver}"\nfallback_solvers = {fallback}\n')


def crash_for(monkeypatch, name: str, error: Exception):
    real_solve = cp.Problem.solve

    def solve(self, *args, solver=None, **kwargs):
        if solver == name:
            raise error
        return real_solve(self, *args, solver=solver, **kwargs)

    monkeypatch.setattr(cp.Problem, "solve", solve)
    if name in lmi.DIRECT_SOLVERS:  # driven without cvxpy (lpvgen.solvers.conic): crash its own solver
        import clarabel

        def crashing_solver(*args, **kwargs):
            raise error

        monkeypatch.setattr(clarabel, "DefaultSolver", crashing_solver)


def test_solver_crash_is_reported_and_the_fallback_is_used_and_logged(monkeypatch, caplog):
    crash_for(monkeypatch, "SCS", MemoryError("simulated crash"))
    spec = parse_spec(SERVO.format(solver="SCS", fallback='["CLARABEL"]'))
    with caplog.at_level(logging.WARNING, logger="lpvgen"):
        result = design(spec)
    assert result.solver.name == "CLARABEL" and result.solver.fallback_used
    assert result.certificate.passed
    assert any("fallback CLARABEL certified" in r.getMessage() for r in caplog.records)


def test_solver_crash_without_fallback_is_a_clear_infeasible_error(monkeypatch):
    crash_for(monkeypatch, "CLARABEL", RuntimeError("segfault-like failure"))
    spec = parse_spec(SERVO.format(solver="CLARABEL", fallback="[]"))
    with pytest.raises(InfeasibleError, match=r"CLARABEL solver crashed \(RuntimeError: segfault-like"):
        design(spec)


def test_a_status_that_lies_is_caught_by_the_eigenvalue_check(monkeypatch):
    """A solver that says 'optimal' but returns a bad pair is not trusted."""
    real = lmi.minimise_gamma

    def lying(dp, bound, margin, solver, stage, time_limit, *args, **kwargs):
        gamma, R, S, report = real(dp, bound, margin, solver, stage, time_limit, *args, **kwargs)
        if stage.startswith("gamma") and R is not None:  # in both balancings' coordinates
            return gamma * 0.5, R, S, report  # claims half the γ its pair achieves
        return gamma, R, S, report

    monkeypatch.setattr(lmi, "minimise_gamma", lying)
    spec = parse_spec(SERVO.format(solver="CLARABEL", fallback="[]"))
    # The lie fails the eigenvalue check; the fixed-γ bisection from the LTI bound then
    # finds a verified pair: the design certifies with an honest γ, never the claimed half.
    result = design(spec)
    assert any(r["stage"].startswith("bisection") for r in result.solver.reports)
    lower = gamma_bracket(build_augmented_plant(spec)).lower
    assert lower * (1 - 1e-5) <= result.gamma.optimal <= result.gamma.certified


def test_a_gamma_minimisation_that_failed_is_not_solved_again(monkeypatch):
    """The design's retries at 10ρ and ρ/10 overlap the ρ, ρ/10, ρ/100 of its first synthesis: a
    bound whose γ minimisation failed the check is not solved again (9 solves before, 5 now), in each
    of the two balancings' coordinates, after one presolve round and after two."""
    real = lmi.minimise_gamma
    solved = []

    def lying(dp, bound, margin, solver, stage, time_limit, *args, **kwargs):
        gamma, R, S, report = real(dp, bound, margin, solver, stage, time_limit, *args, **kwargs)
        if stage.startswith("gamma"):
            solved.append((stage, solver, bound))
            if R is not None:
                return gamma * 0.5, R, S, report
        return gamma, R, S, report

    monkeypatch.setattr(lmi, "minimise_gamma", lying)
    import lpvgen.pipeline.design
    from lpvgen.certificate.lti_optimum import LtiOptimum

    monkeypatch.setattr(lpvgen.pipeline.design, "exact_grid_gamma", lambda *args, **kwargs: None)  # its own solves
    monkeypatch.setattr(lpvgen.pipeline.design, "lti_optimum",  # its one-period LMIs too
                        lambda *args, **kwargs: LtiOptimum(None, None, None, (), (), (), 0.0, "not computed"))
    spec = parse_spec(SERVO.format(solver="CLARABEL", fallback="[]"))
    design(spec)
    rho = spec.synthesis.lyapunov_bound
    assert len(solved) == len(set(solved)) == 20
    for stage in [f"gamma{balancing}{rounds}" for balancing in ("", lmi.EXACT_BALANCING)
                  for rounds in ("", lmi.SECOND_PRESOLVE)]:
        bounds = sorted(b / rho for s, _, b in solved if s == stage)
        assert bounds == pytest.approx([1e-3, 1e-2, 1e-1, 1.0, 10.0]), stage


def test_pendulum_design_uses_the_primary_solver_without_fallback(pendulum_design):
    assert pendulum_design.solver.name == "CLARABEL" and not pendulum_design.solver.fallback_used
    assert pendulum_design.spec.source == pendulum_spec_text()
