"""SDPs straight to Clarabel (lpvgen.solvers.conic): the data against numpy and cvxpy, the optima
against cvxpy and closed forms, and an infeasibility certificate read from the returned z."""

import numpy as np
import pytest
from conftest import pendulum_spec_text
from test_lmi import noisy_pendulum, random_mimo, servo

from lpvgen.solvers import conic
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis import lmi
from lpvgen.synthesis import reconstruct as reconstruct_module
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.explicit import affine_cov_lmi
from lpvgen.synthesis.lyapunov import projected_lmis, psd_sqrt

SETTINGS = lmi.SOLVER_OPTIONS["CLARABEL"]


def test_svec_is_clarabels_triangle_with_the_trace_inner_product():
    rng = np.random.default_rng(0)
    M, N = (rng.standard_normal((5, 5)) for _ in range(2))
    M, N = M + M.T, N + N.T
    assert np.allclose(conic.smat(conic.svec(M)), M, atol=1e-15)
    assert conic.svec(M) @ conic.svec(N) == pytest.approx(np.trace(M @ N), rel=1e-12)
    rows, cols = conic.svec_indices(3)  # upper triangle, column by column
    assert list(zip(rows.tolist(), cols.tolist(), strict=True)) == [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)]


def _largest_eigenvalue_problem(M):
    builder = conic.ConicBuilder()
    t = builder.scalar()
    builder.lmi(M, [conic.scalar_times(t, -np.eye(len(M)))])  # M − tI ⪯ 0
    return builder, t


def test_smallest_t_with_m_below_t_i_is_the_largest_eigenvalue():
    M = np.random.default_rng(1).standard_normal((6, 6))
    M = M + M.T
    builder, t = _largest_eigenvalue_problem(M)
    result = conic.solve(builder.problem([(t, 1.0)]), SETTINGS)
    assert result.status == "optimal" and result.solve_time > 0 and result.iterations > 0
    assert t.value(result.x)[0, 0] == pytest.approx(np.linalg.eigvalsh(M)[-1], rel=1e-7)


def test_smallest_trace_above_m_and_zero_is_the_sum_of_positive_eigenvalues():
    """A symmetric matrix variable: min trace X s.t. X ⪰ M, X ⪰ 0 (trace as a 1×1 LMI ≤ τ)."""
    M = np.random.default_rng(2).standard_normal((5, 5))
    M = M + M.T
    builder = conic.ConicBuilder()
    X, tau = builder.symmetric(5), builder.scalar()
    half = 0.5 * np.eye(5)
    builder.lmi(M, [conic.congruence(X, -np.eye(5), half)])             # M − X ⪯ 0
    builder.lmi(np.zeros((5, 5)), [conic.congruence(X, -np.eye(5), half)])  # −X ⪯ 0
    builder.lmi(np.zeros((1, 1)), [conic.congruence(X, e[None], 0.5 * e[None]) for e in np.eye(5)]
                + [conic.scalar_times(tau, -np.ones((1, 1)))])        # trace X − τ ≤ 0
    result = conic.solve(builder.problem([(tau, 1.0)]), SETTINGS)
    w = np.linalg.eigvalsh(M)
    assert result.objective == pytest.approx(w[w > 0].sum(), rel=1e-7)
    assert np.linalg.eigvalsh(X.value(result.x) - M)[0] > -1e-7


def test_an_infeasible_problem_returns_a_dual_certificate_on_the_exported_data():
    """t ≥ λ_max(M) and t ≤ λ_max(M) − 1: Clarabel's z satisfies Aᵀz = 0, bᵀz < 0, z ∈ K*."""
    M = np.diag([3.0, 1.0, -2.0])
    builder, t = _largest_eigenvalue_problem(M)
    builder.at_most(t, 2.0)
    problem = builder.problem([(t, 1.0)])
    result = conic.solve(problem, SETTINGS)
    assert result.status == "infeasible" and result.x is None
    z = result.z
    assert np.abs(problem.A.T @ z).max() <= 1e-8 * np.abs(z).max()
    assert problem.b @ z < 0
    rows = problem.cone_rows
    assert np.linalg.eigvalsh(conic.smat(z[:rows[0]]))[0] >= -1e-9 and z[rows[0]] >= 0


PLANTS = {"pendulum": lambda: parse_spec(pendulum_spec_text()), "servo": lambda: servo(0.05),
          "random MIMO": lambda: random_mimo(0.01), "noisy pendulum": lambda: noisy_pendulum(1e-3)}


@pytest.fixture(scope="module", params=list(PLANTS))
def delta_plant(request):
    dp = lmi.delta_form(build_augmented_plant(PLANTS[request.param]()))
    return request.param, dp.transformed(lmi.balancing_transform(dp))


def test_the_conic_data_is_the_synthesis_lmis_at_a_random_point(delta_plant):
    """The slacks b − Ax at a random x are −(33)-(34) − margin·I (numpy, lyapunov.projected_lmis),
    then the coupling and the bounds, block by block."""
    _, dp = delta_plant
    problem, R, S, gamma = lmi.gamma_conic(dp, 1e3, 1e-8)
    x = np.random.default_rng(4).standard_normal(problem.A.shape[1])
    slack, blocks = problem.b - problem.A @ x, []
    for start, rows in zip(np.cumsum((0,) + problem.cone_rows[:-1]), problem.cone_rows, strict=True):
        blocks.append(conic.smat(slack[start:start + rows]))
    R_x, S_x, gamma_x, n = R.value(x), S.value(x), gamma.value(x)[0, 0], dp.n
    expected = [-F - 1e-8 * np.eye(len(F)) for F in projected_lmis(dp, R_x, S_x, gamma_x)]
    expected += [np.block([[R_x, np.eye(n)], [np.eye(n), S_x]]), 1e3 * np.eye(n) - R_x, 1e3 * np.eye(n) - S_x]
    assert len(blocks) == len(expected)
    for got, want in zip(blocks, expected, strict=True):
        assert np.abs(got - want).max() <= 1e-12 * max(1.0, np.abs(want).max())


def test_the_conic_data_is_cvxpys_up_to_rounding(delta_plant):
    """The same A, b, cones as cvxpy's own compilation for Clarabel (γ first, as cvxpy orders it)."""
    import cvxpy as cp

    _, dp = delta_plant
    problem, *_ = lmi.gamma_conic(dp, 1e5, 1e-8)
    data = lmi.gamma_problem(dp, 1e5, 1e-8)[0].get_problem_data(cp.CLARABEL)[0]
    assert data["A"].shape == problem.A.shape
    assert np.abs(data["A"] - problem.A).max() <= 1e-12 * np.abs(problem.A).max()
    assert np.abs(data["b"] - problem.b).max() <= 1e-12 * np.abs(problem.b).max()
    assert np.array_equal(data["c"], problem.q)


@pytest.mark.parametrize("name", ["servo", "random MIMO"])
def test_direct_and_cvxpy_gamma_minimisation_agree(name, monkeypatch):
    """On plants whose γ optimum is well posed the two paths agree to 1e-6. (The pendulum's tracking
    problem is singular: there the solver's answer moves by ~1e-4 with the rounding of the data,
    docs/benchmarks.md; its data is checked equal to cvxpy's above.)"""
    dp = lmi.delta_form(build_augmented_plant(PLANTS[name]()))
    dp = dp.transformed(lmi.balancing_transform(dp))
    direct = lmi.minimise_gamma(dp, 1e2, 1e-8, "CLARABEL", "direct", None)
    monkeypatch.setattr(lmi, "DIRECT_SOLVERS", ())
    through_cvxpy = lmi.minimise_gamma(dp, 1e2, 1e-8, "CLARABEL", "cvxpy", None)
    assert direct[0] == pytest.approx(through_cvxpy[0], rel=1e-6)
    assert direct[3].solve_time > 0 and direct[3].iterations > 0


def test_direct_and_cvxpy_reconstruction_sdps_agree_on_the_pendulum(monkeypatch):
    spec = parse_spec(pendulum_spec_text())
    solution = lmi.synthesise(build_augmented_plant(spec))
    roots = psd_sqrt(solution.R_hat) + psd_sqrt(solution.S_hat)
    dp = solution.delta_plant
    for i in range(dp.num_vertices):
        lmi_i = affine_cov_lmi(dp, i, roots)
        theta_d, gamma_d, report = reconstruct_module._sdp_vertex(dp, i, roots, lmi_i, "CLARABEL", 1e-8, None)
        monkeypatch.setattr(reconstruct_module, "DIRECT_SOLVERS", ())
        theta_c, gamma_c, _ = reconstruct_module._sdp_vertex(dp, i, roots, lmi_i, "CLARABEL", 1e-8, None)
        monkeypatch.undo()
        assert gamma_d == pytest.approx(gamma_c, rel=1e-6)
        # the direct path solves these by the dense normal-equations method (lpvgen.solvers.dense_sdp)
        assert report.solver == "DENSE-IPM" and report.status == "optimal" and report.solve_time > 0


def fresh_sdp_inputs(design):
    """The fresh-Lyapunov SDP's inputs for a design, as the certificate builds them: the augmented
    plant, the controllers, the synthesis's coordinates, the periods, the scaling, the target γ and
    the Taylor-vertex γ."""
    from dataclasses import replace

    from lpvgen.certificate.brl import CongruentBrl
    from lpvgen.certificate.exact_certificate import FRESH_PERIODS, FRESH_TRIGGER, _expand

    augmented = build_augmented_plant(design.spec)
    raw = design.synthesis_controller.vertices
    brl = CongruentBrl.from_lyapunov(replace(design.lyapunov, exact=None), raw[0].A.shape[0])
    scale_gamma = design.gamma.taylor_vertices
    scale = _expand(augmented, raw, brl, scale_gamma).scale
    periods = np.linspace(augmented.polytope.h_min, augmented.polytope.h_max, FRESH_PERIODS)
    return augmented, raw, brl, periods, scale, scale_gamma * (1 + FRESH_TRIGGER), scale_gamma


def test_fresh_lyapunov_sdp_is_the_same_with_the_supernodal_and_the_default_kkt_factor(pendulum_design,
                                                                                     monkeypatch):
    """The fresh-Lyapunov SDP factors its KKT with faer: on the pendulum the γ proved on
    the continuum of h with its X is the one of qdldl's X, and below the synthesis's P̂'s."""
    from lpvgen.certificate import exact_lyapunov
    from lpvgen.certificate.exact_certificate import prove_exact

    design = pendulum_design
    augmented, raw, brl, periods, scale, target, scale_gamma = fresh_sdp_inputs(design)
    found = {}
    for method in ("faer", "qdldl"):
        monkeypatch.setattr(exact_lyapunov, "KKT_METHOD", method)
        candidate = exact_lyapunov.fresh_lyapunov(augmented, raw, brl, periods, scale, target,
                                                  method="clarabel").coordinates
        found[method] = (candidate.calP, prove_exact(augmented, raw, candidate, scale_gamma).gamma)
    X_faer, gamma_faer = found["faer"]
    X_qdldl, gamma_qdldl = found["qdldl"]
    # the widest-margin X is not unique (they differ by 0.3 % here); the γ it proves is the same
    assert np.all(np.linalg.eigvalsh(X_faer) > 0) and np.all(np.linalg.eigvalsh(X_qdldl) > 0)
    assert gamma_faer == pytest.approx(gamma_qdldl, rel=1e-6)
    assert gamma_faer < prove_exact(augmented, raw, brl, scale_gamma).gamma
    assert gamma_faer == pytest.approx(design.gamma.certified, rel=1e-6)
