"""The congruence SDP solver (lpvgen.solvers.congruence_sdp): its operator against the explicit
matrices, its normal equations against Gᵀ(WᵀW)⁻¹G formed column by column, and its optimum against
Clarabel through cvxpy."""

import numpy as np
import pytest
from test_conic import fresh_sdp_inputs

from lpvgen.solvers.congruence_sdp import CongruenceLmi, _Operator, solve_congruence_sdp


def _random_lmis(rng, n=4, d=6, count=3, scalars=1):
    lmis = []
    for _ in range(count):
        factors = rng.standard_normal((2, n, d))
        S = rng.standard_normal((scalars, d, d))
        C = rng.standard_normal((d, d))
        lmis.append(CongruenceLmi(C + C.T, factors, np.array([1.0, -0.5]), S + np.swapaxes(S, 1, 2)))
    return lmis


def _columns(operator, size):
    return np.array([operator.forward(e) for e in np.eye(size)]).T


def assert_normal_matrix_by_columns(operator, rng, d, linear):
    """The structured normal matrix at random scalings V (one per LMI of order d) is symmetric and
    equal to :func:`normal_matrix_by_columns`."""
    V = []
    for _ in operator.lmis:
        M = rng.standard_normal((d, d))
        V.append(M @ M.T + np.eye(d))
    expected = normal_matrix_by_columns(operator, V, linear)
    H = operator.normal_matrix(V, linear)
    assert np.allclose(H, H.T, atol=1e-10 * np.abs(expected).max())
    assert np.allclose(H, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())


def normal_matrix_by_columns(operator, V, linear):
    """``Gᵀ(WᵀW)⁻¹G`` formed column by column from the operator (one bound scalar, then the LMIs)."""
    scaled = []
    for col in _columns(operator, operator.num_x + 1).T:
        blocks = operator.blocks(col)
        scaled.append(np.concatenate([linear * col[:1]] + [(Vj @ B @ Vj).reshape(-1, order="F")
                                                           for Vj, B in zip(V, blocks, strict=True)]))
    return np.array([operator.transpose(col) for col in scaled]).T


def test_operator_is_the_lmi_map_and_its_transpose_the_adjoint_under_the_trace_inner_product():
    rng = np.random.default_rng(1)
    n = 4
    lmis = _random_lmis(rng, n)
    operator = _Operator(lmis, n, 1, np.array([0]))
    X = rng.standard_normal((n, n))
    X = X + X.T
    s = np.array([0.7])
    x = np.concatenate([X[np.triu_indices(n)], s])
    Gx = operator.forward(x)
    for lmi, block in zip(lmis, operator.blocks(Gx), strict=True):
        direct = sum(w * L.T @ X @ L for w, L in zip(lmi.weights, lmi.factors, strict=True)) + 0.7 * lmi.scalars[0]
        assert np.allclose(block, direct, atol=1e-12)
    z = rng.standard_normal(len(Gx))
    Zs = operator.blocks(z)
    inner = z[0] * Gx[0] + sum(np.trace(Z @ B) for Z, B in zip(Zs, operator.blocks(Gx), strict=True))
    assert operator.transpose(z) @ x == pytest.approx(inner, rel=1e-12)


def test_normal_matrix_is_g_transpose_scaled_g_formed_column_by_column():
    rng = np.random.default_rng(2)
    n, d = 4, 6
    lmis = _random_lmis(rng, n, d)
    operator = _Operator(lmis, n, 1, np.array([0]))
    assert_normal_matrix_by_columns(operator, rng, d, np.array([2.5]))


def test_optimum_is_clarabels_through_cvxpy():
    cp = pytest.importorskip("cvxpy")
    rng = np.random.default_rng(3)
    n, d = 4, 6
    lmis = []
    for _ in range(3):  # C + LᵀXL − t·I ⪯ 0 with X ⪰ 0 bounded: the smallest t
        factors = rng.standard_normal((1, n, d))
        C = rng.standard_normal((d, d))
        lmis.append(CongruenceLmi(C + C.T, factors, np.array([1.0]), -np.eye(d)[None]))
    eye = np.eye(n)[None]
    lmis.append(CongruenceLmi(0.1 * np.eye(n), eye, np.array([-1.0]), np.zeros((1, n, n))))   # X ⪰ 0.1 I
    lmis.append(CongruenceLmi(-10 * np.eye(n), eye, np.array([1.0]), np.zeros((1, n, n))))   # X ⪯ 10 I
    result = solve_congruence_sdp(lmis, n, np.array([1.0]), upper={0: 100.0})
    assert result.status in ("optimal", "optimal_inaccurate")
    X, t = cp.Variable((n, n), symmetric=True), cp.Variable()
    constraints = [lmi.constant + lmi.factors[0].T @ X @ lmi.factors[0] - t * np.eye(d) << 0 for lmi in lmis[:3]]
    constraints += [X >> 0.1 * np.eye(n), X << 10 * np.eye(n), t <= 100]
    problem = cp.Problem(cp.Minimize(t), constraints)
    problem.solve(solver="CLARABEL")
    assert result.scalars[0] == pytest.approx(problem.value, rel=1e-6, abs=1e-7)
    # the point is feasible on the data itself
    for lmi in lmis:
        M = lmi.constant + lmi.apply(result.X) + result.scalars[0] * lmi.scalars[0]
        assert np.linalg.eigvalsh(M)[-1] < 1e-6


def test_congruence_factors_are_the_x_part_of_the_scaled_delta_brl():
    from lpvgen.certificate.exact_lyapunov import congruence_factors, delta_brl

    rng = np.random.default_rng(4)
    n, m, p, h = 5, 2, 3, 0.37
    At, Bt, Ct, Dd = (rng.standard_normal(shape) for shape in ((n, n), (n, m), (p, n), (p, m)))
    scale = rng.uniform(0.5, 2.0, n + m + p)
    X = rng.standard_normal((n, n))
    X = X + X.T
    factors, weights = congruence_factors(At, Bt, n + m + p, h, scale)
    lmi = CongruenceLmi(np.zeros((n + m + p,) * 2), factors, weights, np.zeros((0, n + m + p, n + m + p)))
    expected = (delta_brl(X, At, Bt, Ct, Dd, h) - delta_brl(np.zeros((n, n)), At, Bt, Ct, Dd, h)) \
        * np.outer(scale, scale)
    assert np.allclose(lmi.apply(X), expected, atol=1e-12)


@pytest.fixture
def pendulum_fresh_sdp(pendulum_design):
    """The pendulum's fresh-SDP inputs as the certificate builds them."""
    return fresh_sdp_inputs(pendulum_design)


def test_fresh_sdp_by_cvxopt_on_the_normal_equations_proves_the_gamma_of_clarabels_x(pendulum_fresh_sdp,
                                                                                    pendulum_design):
    """The two solver paths of the fresh SDP give X's that prove the same γ on the continuum of h
    (the widest-margin X is not unique: within 1e-5 relative), below the synthesis's P̂'s; the
    pendulum (78 unknowns) keeps Clarabel, the certified γ of the README."""
    from lpvgen.certificate.exact_certificate import prove_exact
    from lpvgen.certificate.exact_lyapunov import fresh_lyapunov, fresh_method

    augmented, raw, brl, periods, scale, target, scale_gamma = pendulum_fresh_sdp
    proved = {}
    for method in ("congruence", "clarabel"):
        found = fresh_lyapunov(augmented, raw, brl, periods, scale, target, method=method)
        assert found.method == method and found.solver_seconds > 0 and found.iterations[0] > 5
        assert np.all(np.linalg.eigvalsh(found.coordinates.calP) > 0)
        proved[method] = prove_exact(augmented, raw, found.coordinates, scale_gamma).gamma
    # the widest-margin X is not unique, and the proof fixes γ at (1 + rtol) times the largest γ a cell
    # centre needs (rtol = 1e-4): two equally good X's prove γ's that agree to that resolution
    assert proved["congruence"] == pytest.approx(proved["clarabel"], rel=2e-4)
    assert proved["congruence"] < prove_exact(augmented, raw, brl, scale_gamma).gamma
    assert fresh_method(brl.calP.shape[0]) == "clarabel"
    # the design's own fresh SDP (the dense method first) proves the same γ to that resolution
    assert proved["clarabel"] == pytest.approx(pendulum_design.gamma.certified, rel=2e-4)
    assert pendulum_design.gamma.frozen_loop_norm <= min(proved.values())


def test_design_timings_solver_counts_the_fresh_sdp(pendulum_design):
    """timings.solver is the sum of the solver-reported times of every SDP of the design, the exact
    certificate's fresh-Lyapunov SDP included (it was left out before)."""
    exact = pendulum_design.certificate.exact
    assert exact["fresh_method"] == "clarabel" and exact["solver_time"] > 0
    reported = sum(r["solve_time"] or 0.0 for r in pendulum_design.solver.reports)
    assert pendulum_design.timings["solver"] == pytest.approx(reported + exact["solver_time"], rel=1e-9)


@pytest.mark.parametrize("blocks", [None, (3, 4)])
def test_normal_matrix_of_a_badly_scaled_x_matches_column_by_column_entry_by_entry(blocks):
    """Rows of the factors 8 decades apart (X's entries in mixed units), one X or two blocks: every
    entry of the normal matrix (per row q, one BLAS-3 product) against the column-by-column
    ``Gᵀ(WᵀW)⁻¹G``, relative to ``√(H_kk H_ll)`` (H is a Gram matrix), so that small entries count."""
    rng = np.random.default_rng(11)
    n, d = 7, 9
    rows = np.diag(10.0 ** np.linspace(-4, 4, n))
    lmis = []
    for _ in range(3):
        factors = rows @ rng.standard_normal((2, n, d))
        C = rng.standard_normal((d, d))
        lmis.append(CongruenceLmi(C + C.T, factors, np.array([0.8, -1.3]), np.eye(d)[None]))
    operator = _Operator(lmis, n, 1, np.array([0]), blocks)
    V = []
    for _ in lmis:
        M = rng.standard_normal((d, d))
        V.append(M @ M.T + 0.1 * np.eye(d))
    H = operator.normal_matrix(V, np.array([2.5]))
    expected = normal_matrix_by_columns(operator, V, np.array([2.5]))
    scale = np.sqrt(np.outer(np.diag(expected), np.diag(expected)))
    assert np.all(np.abs(H - expected) <= 1e-12 * scale)
    assert np.all(np.abs(H - H.T) <= 1e-12 * scale)
