"""Vertex controllers from R̂, Ŝ: the explicit central solution against the SDP."""

import numpy as np
import pytest
from conftest import pendulum_spec_text

from lpvgen.certificate.verify import LyapunovData, certify, closed_loop
from lpvgen.linear.norms import linf_norm_discrete
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis import explicit
from lpvgen.synthesis import reconstruct as reconstruct_module
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.explicit import AffineLmi, affine_cov_lmi, central_controller
from lpvgen.synthesis.lmi import LmiOptions, synthesise
from lpvgen.synthesis.lyapunov import psd_sqrt, scaled_max_eigenvalue
from lpvgen.synthesis.realisation import implemented_controller
from lpvgen.synthesis.reconstruct import _cov_lmi, reconstruct


@pytest.fixture(scope="module")
def pendulum_solution():
    spec = parse_spec(pendulum_spec_text())
    augmented = build_augmented_plant(spec)
    options = LmiOptions(bound=spec.synthesis.lyapunov_bound, backoff=spec.synthesis.backoff)
    return spec, augmented, synthesise(augmented, (spec.synthesis.solver,), options)


@pytest.fixture(scope="module")
def both(pendulum_solution):
    _, _, solution = pendulum_solution
    return reconstruct(solution, method="explicit"), reconstruct(solution, method="sdp")


def test_affine_split_is_the_change_of_variables_lmi(pendulum_solution):
    """Ψ(γ) + ΓΘΛ + (ΓΘΛ)ᵀ equals the cvxpy LMI of the SDP at random Θ and γ, at every vertex."""
    _, _, solution = pendulum_solution
    dp = solution.delta_plant
    roots = psd_sqrt(solution.R_hat) + psd_sqrt(solution.S_hat)
    n, py, mu = dp.n, dp.C2.shape[0], dp.B2.shape[1]
    rng = np.random.default_rng(3)
    for i in range(dp.num_vertices):
        A, B, C, D = (rng.standard_normal(s) for s in ((n, n), (n, py), (mu, n), (mu, py)))
        gamma = float(rng.uniform(0.5, 2.0))
        reference = _cov_lmi(dp, i, roots, A, B, C, D, gamma).value
        split = affine_cov_lmi(dp, i, roots).at(np.block([[A, B], [C, D]]), gamma)
        assert np.max(np.abs(split - reference)) <= 1e-12 * np.max(np.abs(reference))


def random_feasible_lmi(rng, size=14, k=4, q=3) -> tuple[AffineLmi, float]:
    """An LMI with a known solution Θ₀: Ψ(γ) = N − He(ΓΘ₀Λ) with N ≺ 0 (γ enters on two rows)."""
    Gamma, Lambda = rng.standard_normal((size, k)), rng.standard_normal((q, size))
    theta0 = rng.standard_normal((k, q))
    F = rng.standard_normal((size, size))
    negative = -(F @ F.T / size + 0.1 * np.eye(size))
    rows = np.zeros(size)
    rows[:2] = 1.0
    gamma = 1.0
    term = Gamma @ theta0 @ Lambda
    psi0 = negative - term - term.T + gamma * np.diag(rows)
    return AffineLmi(psi0, rows, Gamma, Lambda), gamma


def test_central_controller_solves_a_feasible_lmi():
    rng = np.random.default_rng(11)
    for _ in range(20):
        lmi, gamma = random_feasible_lmi(rng)
        theta = central_controller(lmi, gamma)
        assert theta is not None
        assert np.max(np.linalg.eigvalsh(lmi.at(theta, gamma))) < 0


def thin_feasible_lmi(rng, thin: float, size=14, k=4, q=3) -> tuple[AffineLmi, float]:
    """A feasible LMI whose projection on ker Γᵀ is only just negative definite (λ_max = −thin).

    The known solution Θ₀ (entries ~100) makes the LMI equal ``N ≺ 0``, whose block on ker Γᵀ has
    eigenvalues −thin and −1…−300, as at vertex 1 of the flexible library plant flex08.
    """
    Gamma, Lambda = rng.standard_normal((size, k)), rng.standard_normal((q, size))
    basis, _ = np.linalg.qr(Gamma, mode="complete")
    W, _ = np.linalg.qr(rng.standard_normal((size - k, size - k)))
    inner = np.zeros((size, size))
    inner[:k, :k] = -np.diag(rng.uniform(0.5, 2.0, k))
    inner[k:, k:] = -W @ np.diag(np.concatenate([[thin], rng.uniform(1.0, 300.0, size - k - 1)])) @ W.T
    rows = np.zeros(size)
    rows[:2] = 1.0
    term = Gamma @ (100.0 * rng.standard_normal((k, q))) @ Lambda
    return AffineLmi(basis @ inner @ basis.T - term - term.T + np.diag(rows), rows, Gamma, Lambda), 1.0


@pytest.mark.parametrize("thin", [1e-6, 1e-9, 1e-11])
def test_central_controller_solves_an_lmi_with_a_thin_projection(thin):
    """ρΓΓᵀ − Ψ is nearly singular here; its Cholesky factor (the former formula) solved 11 of these
    20 LMIs at thin = 1e-6 and none at 1e-9 or 1e-11; the blockwise inverse solves every one."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        lmi, gamma = thin_feasible_lmi(rng, thin)
        theta = central_controller(lmi, gamma)
        assert theta is not None
        assert scaled_max_eigenvalue(lmi.at(theta, gamma)) < 0


def test_central_controller_reports_an_lmi_without_solution():
    """Ψ positive on ker Γᵀ: no Θ can help (elimination lemma), so no controller is returned."""
    rng = np.random.default_rng(5)
    lmi, gamma = random_feasible_lmi(rng)
    basis, _ = np.linalg.qr(lmi.Gamma, mode="complete")
    U2 = basis[:, lmi.Gamma.shape[1]:]
    bad = AffineLmi(lmi.psi0 + 100.0 * U2 @ U2.T, lmi.gamma_rows, lmi.Gamma, lmi.Lambda)
    assert central_controller(bad, gamma) is None


def test_explicit_controllers_are_certified_with_the_sdp_gamma(pendulum_solution, both):
    spec, augmented, solution = pendulum_solution
    explicit_recon, sdp_recon = both
    assert explicit_recon.methods == ("explicit",) * augmented.polytope.num_vertices
    assert explicit_recon.reports == ()
    assert sdp_recon.methods == ("sdp",) * augmented.polytope.num_vertices
    lyapunov = LyapunovData(solution.delta_plant.h_scale, solution.delta_plant.transform,
                            solution.R_hat, solution.S_hat)
    certified = []
    for recon in both:
        cert = certify(augmented, recon.vertex_controllers,
                       implemented_controller(recon.vertex_controllers, augmented), lyapunov,
                       max(recon.vertex_gammas), spec.synthesis.certificate_periods)
        assert cert.passed, cert.failures
        certified.append(cert.gamma_taylor_vertices)
    # The Taylor-vertex LMI γ: the SDP minimises γ_i, the explicit form sits on the back-off level
    # too, within 1e-6. (The exact-plant γ_certified differs: 1.16842 explicit, 1.16751 SDP.)
    assert certified[0] == pytest.approx(certified[1], rel=1e-6)
    np.testing.assert_allclose(explicit_recon.vertex_gammas, sdp_recon.vertex_gammas, rtol=1e-6)
    assert max(explicit_recon.vertex_gammas) <= solution.gamma_backoff * (1 + 1e-5)


def test_explicit_vertex_gamma_bounds_the_frozen_closed_loop_norm(pendulum_solution, both):
    """γ_i bounds the H∞ norm of vertex i's LTI closed loop (slycot ab13dd, independent)."""
    _, augmented, _ = pendulum_solution
    explicit_recon, _ = both
    for vertex, K, gamma_i in zip(augmented.vertices, explicit_recon.vertex_controllers,
                                  explicit_recon.vertex_gammas, strict=True):
        A, B, C, D = closed_loop(vertex, K)
        assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0
        norm = linf_norm_discrete(A, B, C, D, augmented.polytope.h_min)
        assert 0.5 * gamma_i < norm <= gamma_i * (1 + 1e-9)


def test_sdp_is_the_fallback_where_the_explicit_check_fails(pendulum_solution, monkeypatch):
    _, augmented, solution = pendulum_solution
    real = explicit.central_controller
    # vertex 1 gets 50 × the central solution, which violates its LMI at every γ step (the
    # eigenvalue check must catch it); the others get the real central solution
    def broken_at_vertex_1(lmi, gamma, rho_factor=2.0):
        theta = real(lmi, gamma, rho_factor)
        return theta * 50.0 if theta is not None and lmi is broken_at_vertex_1.target else theta

    original_affine = reconstruct_module.affine_cov_lmi

    def affine(dp, i, roots):
        lmi = original_affine(dp, i, roots)
        if i == 1:
            broken_at_vertex_1.target = lmi
        return lmi

    broken_at_vertex_1.target = None
    monkeypatch.setattr(reconstruct_module, "central_controller", broken_at_vertex_1)
    monkeypatch.setattr(reconstruct_module, "affine_cov_lmi", affine)
    recon = reconstruct(solution, method="explicit")
    assert recon.methods == ("explicit", "sdp", "explicit")
    assert [r.stage for r in recon.reports] == ["reconstruct vertex 1"]


def test_unknown_method_is_refused(pendulum_solution):
    with pytest.raises(ValueError, match="unknown reconstruction method"):
        reconstruct(pendulum_solution[2], method="guess")


def test_auto_keeps_the_sdp_for_the_report_designs_and_goes_explicit_above_the_size(pendulum_solution,
                                                                                     monkeypatch):
    """The pendulum (3 vertices, n = 6, one input, three measurements: 3·7·9 = 189 unknowns) keeps the
    SDP, whose controllers hold the report's claims; above AUTO_SDP_UNKNOWNS the explicit form."""
    _, augmented, solution = pendulum_solution
    assert reconstruct_module.sdp_unknowns(solution.delta_plant) == 3 * 7 * 9
    assert reconstruct(solution).methods == ("sdp",) * 3
    monkeypatch.setattr(reconstruct_module, "AUTO_SDP_UNKNOWNS", 100)
    assert reconstruct(solution).methods == ("explicit",) * 3


def test_a_failed_vertex_sdp_falls_back_to_the_checked_explicit_controller(pendulum_solution, monkeypatch):
    """Clarabel's InsufficientProgress on a reconstruction SDP (seen on the 1 ms fixed-period pendulum)
    no longer ends the attempt: the explicit controller is used where it passes its check, and the
    failure is raised when it does not."""
    from lpvgen.runtime.errors import InfeasibleError

    _, augmented, solution = pendulum_solution

    def failing(dp, i, *args):
        raise InfeasibleError(f"controller reconstruction failed at vertex {i}")

    monkeypatch.setattr(reconstruct_module, "_sdp_vertex", failing)
    recon = reconstruct(solution, method="sdp")
    assert recon.methods == ("explicit",) * 3 and recon.reports == ()
    assert max(recon.vertex_gammas) <= solution.gamma_backoff * (1 + 1e-6)
    monkeypatch.setattr(reconstruct_module, "_explicit_vertex", lambda *args: None)
    with pytest.raises(InfeasibleError, match="vertex 0"):
        reconstruct(solution, method="sdp")



def kernel_projection_top(lmi: AffineLmi, gamma: float) -> float:
    """Largest eigenvalue of Ψ(γ) projected onto ker Γᵀ (independent of Θ)."""
    basis, _ = np.linalg.qr(lmi.Gamma, mode="complete")
    kernel = basis[:, lmi.Gamma.shape[1]:]
    return float(np.linalg.eigvalsh(kernel.T @ lmi.psi(gamma) @ kernel)[-1])


def test_an_sdp_that_no_controller_can_satisfy_is_not_solved(pendulum_solution, monkeypatch):
    """The ker Γᵀ projection does not depend on Θ: with a margin beyond it, the SDP is skipped and
    the explicit controller (its own eigenvalue check) used; at the default margin the SDP runs."""
    _, _, solution = pendulum_solution
    dp, gamma_b = solution.delta_plant, solution.gamma_backoff
    roots = psd_sqrt(solution.R_hat) + psd_sqrt(solution.S_hat)
    lmis = [affine_cov_lmi(dp, i, roots) for i in range(dp.num_vertices)]
    assert all(reconstruct_module.sdp_margin_reachable(lmi, gamma_b, 1e-8) for lmi in lmis)
    beyond = -2.0 * min(kernel_projection_top(lmi, 1.01 * gamma_b) for lmi in lmis)
    assert beyond > 0
    assert not any(reconstruct_module.sdp_margin_reachable(lmi, gamma_b, beyond) for lmi in lmis)
    solved = []
    real = reconstruct_module._sdp_vertex
    monkeypatch.setattr(reconstruct_module, "_sdp_vertex", lambda dp, i, *a: solved.append(i) or real(dp, i, *a))
    recon = reconstruct(solution, method="sdp", margin=beyond)
    assert solved == [] and set(recon.methods) == {"explicit"}


def largest(matrix: np.ndarray) -> float:
    return float(np.linalg.eigvalsh((matrix + matrix.T) / 2)[-1])


def test_threshold_gamma_is_where_the_lmi_stops_being_negative_definite():
    """The closed form against eigenvalues just below and above it, and None where no γ works."""
    from lpvgen.synthesis.lyapunov import threshold_gamma

    rng = np.random.default_rng(11)
    for _ in range(20):
        lmi, _ = random_feasible_lmi(rng, size=int(rng.integers(6, 20)))
        constant = lmi.at(np.zeros((lmi.Gamma.shape[1], lmi.Lambda.shape[0])), 0.0)
        gamma = threshold_gamma(constant, lmi.gamma_rows)
        mask = np.diag(lmi.gamma_rows)
        if gamma is None:  # then the γ-free block has an eigenvalue >= 0
            free = lmi.gamma_rows == 0
            assert np.linalg.eigvalsh(constant[np.ix_(free, free)])[-1] >= 0
            continue
        scale = max(abs(gamma), 1.0)
        assert largest(constant - (gamma + 1e-7 * scale) * mask) < 0 < largest(constant - (gamma - 1e-7 * scale) * mask)
    assert threshold_gamma(np.eye(3), np.array([1.0, 0.0, 0.0])) is None  # γ-free rows positive
    assert threshold_gamma(-np.eye(3), np.array([0.5, 0.0, 0.0])) is None  # not a 0/1 mask


@pytest.mark.parametrize("estimate", ["exact", "high", "low", "nan", None])
def test_an_estimate_only_shortens_the_bisection(pendulum_solution, estimate):
    """The explicit vertices' γ_i with a right, a wrong or no estimate agree to the tolerance."""
    from lpvgen.synthesis.lyapunov import smallest_gamma, threshold_gamma

    _, _, solution = pendulum_solution
    dp = solution.delta_plant
    roots = psd_sqrt(solution.R_hat) + psd_sqrt(solution.S_hat)
    for i in range(dp.num_vertices):
        lmi = affine_cov_lmi(dp, i, roots)
        gamma = solution.gamma_backoff * (1 + 1e-6)
        theta = central_controller(lmi, gamma)
        plain = smallest_gamma(lambda g, t=theta, m=lmi: m.at(t, g), gamma, tolerance=1e-10, margin=1e-9)
        closed = threshold_gamma(lmi.at(theta, 0.0), lmi.gamma_rows)
        guess = {"exact": closed, "high": 1.5 * closed, "low": 0.5 * closed, "nan": float("nan"),
                 None: None}[estimate]
        fast = smallest_gamma(lambda g, t=theta, m=lmi: m.at(t, g), gamma, tolerance=1e-10, margin=1e-9,
                              estimate=guess)
        assert abs(fast - plain) <= 2e-10 * plain
        assert scaled_max_eigenvalue(lmi.at(theta, fast)) < -1e-9
        assert closed <= fast  # the scaled margin only raises the threshold


def test_pencil_threshold_of_a_rank_deficient_slope():
    """``L₀ − γG`` with G ⪰ 0 of rank 3 (and rounding on its kernel): the sign change of λ_max."""
    from lpvgen.synthesis.lyapunov import pencil_threshold

    rng = np.random.default_rng(5)
    for _ in range(20):
        size = int(rng.integers(5, 15))
        Q = np.linalg.qr(rng.standard_normal((size, size)))[0]
        G = Q[:, :3] @ np.diag(rng.uniform(0.1, 2.0, 3)) @ Q[:, :3].T
        G += 1e-13 * (lambda E: E + E.T)(rng.standard_normal((size, size)))
        kernel = Q[:, 3:]
        L0 = kernel @ (-np.diag(rng.uniform(0.5, 3.0, size - 3))) @ kernel.T
        cross = rng.standard_normal((size, size))
        L0 += Q[:, :3] @ Q[:, :3].T @ cross + (Q[:, :3] @ Q[:, :3].T @ cross).T
        gamma = pencil_threshold(L0, G)
        scale = max(abs(gamma), 1.0)
        assert largest(L0 - (gamma + 1e-6 * scale) * G) < 0 < largest(L0 - (gamma - 1e-6 * scale) * G)
    assert pencil_threshold(-np.eye(2), -np.eye(2)) is None  # a negative slope


def test_verified_gamma_is_the_same_with_or_without_the_estimate(pendulum_solution, monkeypatch):
    """The closed-form start changes γ only within the bisection's tolerance, with fewer checks."""
    from lpvgen.synthesis import lmi, lyapunov

    _, _, solution = pendulum_solution
    args = (solution.delta_plant, solution.R_hat, solution.S_hat, solution.gamma_opt)
    checks = []
    counted = lyapunov.scaled_max_eigenvalue
    monkeypatch.setattr(lyapunov, "scaled_max_eigenvalue", lambda m: checks.append(1) or counted(m))
    fast = lmi.verified_gamma(*args)
    fast_checks = len(checks)
    monkeypatch.setattr(lmi, "blocks_threshold", lambda *a: None)
    plain = lmi.verified_gamma(*args)
    assert abs(fast - plain) <= 2e-10 * plain
    assert 3 * fast_checks < len(checks) - fast_checks  # the estimate was used
