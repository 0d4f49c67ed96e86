"""The dense normal-equations interior-point method (lpvgen.solvers.dense_sdp) against independent answers."""

import numpy as np
import pytest

from lpvgen.solvers import dense_sdp
from lpvgen.solvers.conic import ConicBuilder, congruence, scalar_times
from lpvgen.solvers.conic import solve as clarabel_solve
from lpvgen.synthesis.lmi import SOLVER_OPTIONS


def _largest_eigenvalue_problem(A: np.ndarray, floor: float | None = None):
    """``min t`` s.t. ``A − tI ⪯ 0`` (and ``t ≥ floor``): the optimum is max(λ_max(A), floor)."""
    builder = ConicBuilder()
    t = builder.scalar()
    builder.lmi(A, [scalar_times(t, -np.eye(A.shape[0]))])
    if floor is not None:
        builder.at_least(t, floor)
    return builder.problem([(t, 1.0)]), t


@pytest.mark.parametrize("seed", range(5))
def test_largest_eigenvalue_against_eigvalsh(seed):
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((9, 9))
    A = (M + M.T) / 2
    problem, t = _largest_eigenvalue_problem(A)
    result = dense_sdp.solve(problem)
    assert result.status == "optimal"
    assert t.value(result.x)[0, 0] == pytest.approx(np.linalg.eigvalsh(A)[-1], abs=1e-8)
    # the slack is svec(tI − A), and the dual a unit-trace matrix on the top eigenvector
    assert np.linalg.norm(problem.b - problem.A @ result.x - result.s) < 1e-8


def test_linear_rows_bind():
    """The nonnegative rows: with ``t ≥ floor`` above λ_max the optimum is the floor."""
    A = np.diag([1.0, -2.0, 0.5])
    problem, t = _largest_eigenvalue_problem(A, floor=3.0)
    result = dense_sdp.solve(problem)
    assert result.status == "optimal"
    assert t.value(result.x)[0, 0] == pytest.approx(3.0, abs=1e-8)


def _hinf_norm_sweep(A, B, C, D, points=20000) -> float:
    """The discrete-time H∞ norm by a dense frequency sweep on the unit circle (independent of any LMI)."""
    n = A.shape[0]
    best = 0.0
    for w in np.linspace(0.0, np.pi, points):
        G = C @ np.linalg.solve(np.exp(1j * w) * np.eye(n) - A, B) + D
        best = max(best, np.linalg.svd(G, compute_uv=False)[0])
    return best


def _bounded_real_problem(A, B, C, D):
    """``min γ`` s.t. the discrete bounded-real LMI holds with a common P ≻ 0 (γ = ‖G‖∞ at the optimum)."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    size = n + m + p
    builder = ConicBuilder()
    P = builder.symmetric(n)
    gamma = builder.scalar()
    top = np.hstack([A, B, np.zeros((n, p))])  # [A B 0]ᵀ P [A B 0] − [I 0 0]ᵀ P [I 0 0]
    first = np.hstack([np.eye(n), np.zeros((n, m + p))])
    half = 0.5
    plus = congruence(P, top.T, top.T)
    minus = congruence(P, first.T, first.T)
    output = np.zeros((size, size))
    output[n + m:, :n] = C
    output[n + m:, n:n + m] = D
    constant = output + output.T
    mask = np.diag(np.r_[np.zeros(n), np.ones(m + p)])
    builder.lmi(constant, [(P, half * (plus[1] - minus[1])), scalar_times(gamma, -mask)], 1e-10)
    builder.lmi(np.zeros((n, n)), [(P, -half * congruence(P, np.eye(n), np.eye(n))[1])], 1e-8)
    return builder.problem([(gamma, 1.0)]), gamma


@pytest.mark.parametrize("seed", range(3))
def test_bounded_real_lemma_against_frequency_sweep(seed):
    rng = np.random.default_rng(10 + seed)
    n, m, p = 4, 2, 2
    A = rng.standard_normal((n, n))
    A *= 0.8 / max(abs(np.linalg.eigvals(A)))
    B, C, D = rng.standard_normal((n, m)), rng.standard_normal((p, n)), 0.1 * rng.standard_normal((p, m))
    problem, gamma = _bounded_real_problem(A, B, C, D)
    result = dense_sdp.solve(problem)
    assert result.status in dense_sdp.SOLVED
    value = gamma.value(result.x)[0, 0]
    sweep = _hinf_norm_sweep(A, B, C, D)
    # the sweep is a lower bound; the LMI's γ may exceed it only by the sweep's resolution
    assert sweep * (1 - 1e-6) <= value <= sweep * (1 + 1e-4)
    reference = clarabel_solve(problem, SOLVER_OPTIONS["CLARABEL"])
    assert value == pytest.approx(reference.objective, rel=1e-6)


def test_infeasible_problem_falls_back_to_clarabel(monkeypatch):
    """``t ≥ 1`` and ``t ≤ 0``: the dense method cannot solve it, Clarabel says infeasible, and the
    failed attempt's time is counted in the result (the attempt's reported times are made 1000 s here,
    so the sum is checked, not the machine's speed)."""
    from dataclasses import replace

    builder = ConicBuilder()
    t = builder.scalar()
    builder.at_least(t, 1.0)
    builder.at_most(t, 0.0)
    builder.lmi(np.zeros((2, 2)), [scalar_times(t, np.eye(2))])
    problem = builder.problem([(t, 1.0)])
    alone = dense_sdp.solve(problem)
    assert alone.status not in dense_sdp.SOLVED
    original = dense_sdp.solve
    monkeypatch.setattr(dense_sdp, "solve", lambda *a, **k: replace(original(*a, **k), wall_time=1000.0,
                                                                      solve_time=1000.0))
    result, name = dense_sdp.solve_or_clarabel(problem, SOLVER_OPTIONS["CLARABEL"])
    assert name == "CLARABEL"
    assert result.status.startswith("infeasible")
    assert result.wall_time >= 1000.0 and result.solve_time >= 1000.0


def test_solved_problem_stays_dense():
    problem, t = _largest_eigenvalue_problem(np.diag([1.0, 2.0]))
    result, name = dense_sdp.solve_or_clarabel(problem, SOLVER_OPTIONS["CLARABEL"])
    assert name == dense_sdp.NAME and result.status == "optimal"
    assert t.value(result.x)[0, 0] == pytest.approx(2.0, abs=1e-8)


def test_zero_cones_are_not_taken():
    problem, _ = _largest_eigenvalue_problem(np.eye(2))
    from dataclasses import replace

    with_zero = replace(problem, cones=(("zero", 1),) + problem.cones[1:], )
    assert not dense_sdp.suitable(with_zero)
    with pytest.raises(ValueError, match="zero cone"):
        dense_sdp.solve(with_zero)


def test_iteration_limit_is_not_optimal():
    rng = np.random.default_rng(3)
    M = rng.standard_normal((6, 6))
    problem, _ = _largest_eigenvalue_problem(M + M.T)
    result = dense_sdp.solve(problem, max_iterations=2)
    assert result.status not in ("optimal",)


def test_the_pendulum_design_uses_the_dense_method_and_certifies_without_it(monkeypatch):
    """Its reconstruction and fresh SDPs go to the dense method; with that method failing, Clarabel
    solves them and the design is certified as well (the fallback of solve_or_clarabel)."""
    from conftest import pendulum_spec_text

    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import parse_spec

    spec = parse_spec(pendulum_spec_text())
    first = design(spec)
    solvers = {r["stage"]: r["solver"] for r in first.solver.reports}
    assert all(solvers[f"reconstruct vertex {i}"] == dense_sdp.NAME for i in range(3))
    assert list(first.certificate.exact["fresh_solvers"]) == [dense_sdp.NAME]
    assert first.certificate.passed

    from dataclasses import replace

    original = dense_sdp.solve

    def failing(problem, time_limit=None, max_iterations=dense_sdp.MAX_ITERATIONS):
        return replace(original(problem, time_limit, max_iterations=1), status="solver_error: forced", x=None)

    monkeypatch.setattr(dense_sdp, "solve", failing)
    second = design(spec)
    solvers = {r["stage"]: r["solver"] for r in second.solver.reports}
    assert all(solvers[f"reconstruct vertex {i}"] == "CLARABEL" for i in range(3))
    assert list(second.certificate.exact["fresh_solvers"]) == ["CLARABEL"]
    assert second.certificate.passed
    # The two reconstructions stop at different points of the face of optimal vertex controllers (their
    # digits depend on the solver and on the BLAS kernel), so the properties are: the same synthesis
    # (γ_opt, γ_backoff bit for bit); each γ_certified inside the certificate's bracket (at or above its
    # loop's frozen-period H∞ maximum, slycot ab13dd on the exact plant; at most the accepted excess over
    # the Taylor-vertex γ); and the two within 1 % of each other (same problem, same controller quality).
    from lpvgen.certificate.verify import EXACT_TOLERANCE

    assert second.gamma.optimal == first.gamma.optimal and second.gamma.backoff == first.gamma.backoff
    for result in (first, second):
        g = result.gamma
        assert g.frozen_loop_norm <= g.certified <= g.taylor_vertices * (1 + EXACT_TOLERANCE)
    assert second.gamma.certified == pytest.approx(first.gamma.certified, rel=1e-2)


def test_the_result_does_not_depend_on_the_number_of_blas_threads(pendulum_design):
    """The reconstruction SDPs of the pendulum, solved with 1 and 2 BLAS threads around the call: the
    same bits (without the solver's own one-thread limit, OpenBLAS's threaded normal-matrix product
    moved the pendulum's γ_certified by 2e-6 between OPENBLAS_NUM_THREADS=1 and 2)."""
    from threadpoolctl import threadpool_limits

    from lpvgen.synthesis import reconstruct
    from lpvgen.synthesis.augment import build_augmented_plant
    from lpvgen.synthesis.explicit import affine_cov_lmi
    from lpvgen.synthesis.lmi import synthesise
    from lpvgen.synthesis.lyapunov import psd_sqrt

    solution = synthesise(build_augmented_plant(pendulum_design.spec))
    roots = psd_sqrt(solution.R_hat) + psd_sqrt(solution.S_hat)
    problem, _, _ = reconstruct.vertex_problem(affine_cov_lmi(solution.delta_plant, 0, roots), 1e-8)
    assert reconstruct.sdp_unknowns(solution.delta_plant) > 0
    results = []
    for threads in (1, 2):
        with threadpool_limits(limits=threads, user_api="blas"):
            results.append(dense_sdp.solve(problem))
    assert results[0].status == results[1].status == "optimal"
    assert np.array_equal(results[0].x, results[1].x)
