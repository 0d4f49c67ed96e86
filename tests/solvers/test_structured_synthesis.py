"""The synthesis SDPs on CVXOPT's structured normal equations (lpvgen.solvers.structured_synthesis):
the recorded LMIs against the independent numpy LMIs of lpvgen.synthesis.lyapunov, the block-diagonal normal
matrix against Gᵀ(WᵀW)⁻¹G formed column by column, the optimum against Clarabel's, and the chain."""

import numpy as np
import pytest
from conftest import pendulum_spec_text, servo_spec_text
from test_exact_congruence_sdp import assert_normal_matrix_by_columns
from test_plant_library import PLANTS

from lpvgen.solvers.congruence_sdp import CongruenceLmi, _Operator
from lpvgen.solvers.structured_synthesis import CongruenceBuilder
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis import lmi
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.lyapunov import balancing_similarity, projected_lmis
from lpvgen.synthesis.solver_chain import solver_order


def _pendulum_delta_plant():
    augmented = build_augmented_plant(parse_spec(pendulum_spec_text()))
    dp = lmi.delta_form(augmented)
    dp = dp.transformed(lmi.balancing_transform(dp))
    _, R0, S0, _ = lmi.minimise_gamma(dp.vertex_subset([0]), 1e3, 1e-8, "CLARABEL", "presolve", None)
    return dp.transformed(balancing_similarity(R0, S0)[0])


def _random_symmetric(rng, n, shift=0.0):
    M = rng.standard_normal((n, n))
    return M + M.T + shift * np.eye(n)


def _value(lmi_: CongruenceLmi, X: np.ndarray, scalars: np.ndarray) -> np.ndarray:
    return lmi_.constant + lmi_.apply(X) + np.tensordot(scalars, lmi_.scalars, axes=1)


def test_recorded_lmis_are_the_vertex_lmis_coupling_and_bounds():
    dp = _pendulum_delta_plant()
    rng = np.random.default_rng(5)
    R, S = _random_symmetric(rng, dp.n, 5.0), _random_symmetric(rng, dp.n, 5.0)
    gamma, bound = 1.3, 1e5
    builder = CongruenceBuilder()
    lmi.gamma_conic(dp, bound, 0.0, None, builder)
    lmis, blocks = builder.lmis()
    assert blocks == (dp.n, dp.n)
    X = np.zeros((2 * dp.n, 2 * dp.n))
    X[:dp.n, :dp.n], X[dp.n:, dp.n:] = R, S
    values = [_value(m, X, np.array([gamma])) for m in lmis]
    expected = projected_lmis(dp, R, S, gamma)
    eye = np.eye(dp.n)
    expected += [-np.block([[R, eye], [eye, S]]), R - bound * eye, S - bound * eye]
    assert len(values) == len(expected)
    for got, want in zip(values, expected, strict=True):
        # the builder scales each LMI by a positive number (constants of entries <= 1): the same LMI
        scale = np.sum(got * want) / np.sum(want * want)
        assert 0.0 < scale <= 1.0 + 1e-12
        assert np.allclose(got / scale, want, atol=1e-9 * max(1.0, np.abs(want).max()))
    assert np.sum(values[-1] * expected[-1]) / np.sum(expected[-1] ** 2) == pytest.approx(1.0 / bound)


def test_block_diagonal_normal_matrix_is_g_transpose_scaled_g_column_by_column():
    rng = np.random.default_rng(6)
    blocks, d = (3, 2), 5
    n = sum(blocks)
    lmis = []
    for _ in range(3):
        factors = rng.standard_normal((3, n, d))
        C = rng.standard_normal((d, d))
        scalars = rng.standard_normal((1, d, d))
        lmis.append(CongruenceLmi(C + C.T, factors, np.array([0.5, -0.5, 1.0]), scalars + np.swapaxes(scalars, 1, 2)))
    operator = _Operator(lmis, n, 1, np.array([0]), blocks)
    assert operator.num_x == 3 * 4 // 2 + 2 * 3 // 2
    assert_normal_matrix_by_columns(operator, rng, d, np.array([1.5]))
    # the unknowns are the blocks' upper triangles only: no entry couples the two blocks
    block_of = np.repeat(np.arange(len(blocks)), blocks)
    assert np.array_equal(block_of[operator.rows], block_of[operator.cols])


def test_gamma_minimisation_matches_clarabel_and_verifies_within_the_bound():
    """On the pendulum δ-plant CVXOPT-NE's γ is at most Clarabel's (Clarabel stops short of the bound
    on this singular problem: 1.15596 against 1.15543), its pair verifies by eigenvalues, and it
    respects R̂, Ŝ ⪯ ρI."""
    dp = _pendulum_delta_plant()
    bound = 1e5
    g_c, R_c, S_c, _ = lmi.minimise_gamma(dp, bound, 1e-8, "CLARABEL", "gamma", None)
    g_s, R_s, S_s, report = lmi.minimise_gamma(dp, bound, 1e-8, lmi.STRUCTURED_SOLVER, "gamma", None)
    assert report.solver == lmi.STRUCTURED_SOLVER and report.iterations > 0
    assert g_s <= g_c * (1 + 1e-4)
    assert g_s >= 0.99 * g_c
    assert lmi.verified_gamma(dp, R_s, S_s, g_s) <= g_s * (1 + lmi.VERIFY_TOLERANCE)
    for M in (R_s, S_s):
        assert np.linalg.eigvalsh(M).max() <= bound * (1 + 1e-6)
        assert np.linalg.eigvalsh(M).min() > 0


def test_backoff_maximises_the_coupling_margin_at_the_target():
    dp = _pendulum_delta_plant()
    gamma, R, S, _ = lmi.minimise_gamma(dp, 1e5, 1e-8, lmi.STRUCTURED_SOLVER, "gamma", None)
    target = 1.01 * gamma
    R_b, S_b, t, _ = lmi.backoff_solve(dp, target, 1e5, 1e-8, lmi.STRUCTURED_SOLVER, None)
    assert t > 1.5
    # t² = λ_min(R̂Ŝ) at the optimum (coordinate-free), and the pair holds at the target
    assert np.sqrt(np.min(np.linalg.eigvals(R_b @ S_b).real)) == pytest.approx(t, rel=1e-3)
    assert lmi.verified_gamma(dp, R_b, S_b, target) <= target * (1 + lmi.VERIFY_TOLERANCE)


def test_the_chain_puts_cvxopt_ne_first_only_for_large_default_designs():
    spec = parse_spec(servo_spec_text("h_min = 0.01\nh_max = 0.02"))
    assert solver_order(spec.synthesis, 13)[0] == "CLARABEL"      # 13·14 = 182 unknowns
    assert solver_order(spec.synthesis, 14)[:2] == (lmi.STRUCTURED_SOLVER, "CLARABEL")
    other = parse_spec(servo_spec_text("h_min = 0.01\nh_max = 0.02", '[synthesis]\nsolver = "SCS"\n'))
    assert lmi.STRUCTURED_SOLVER not in solver_order(other.synthesis, 30)


def _library_delta_plant(name: str):
    dp = lmi.delta_form(build_augmented_plant(parse_spec(PLANTS[name].spec)))
    dp = dp.transformed(lmi.balancing_transform(dp))
    _, R0, S0, _ = lmi.minimise_gamma(dp.vertex_subset([0]), 1e3, 1e-8, lmi.STRUCTURED_SOLVER, "presolve", None)
    return dp.transformed(balancing_similarity(R0, S0)[0])


def test_bounds_do_not_swamp_cvxopts_feasibility_test():
    """Library plant mimo04 (augmented order 19): with the bound LMIs R̂, Ŝ ⪯ 1e5·I unscaled, CVXOPT's
    relative feasibility test let the coupling [[R̂, I], [I, Ŝ]] ⪰ 0 come back violated by 1.2e-4
    (Jacobi-scaled), so no pair verified. Each LMI is now scaled to constants of entries <= 1."""
    dp = _library_delta_plant("mimo04")
    gamma, R, S, _ = lmi.minimise_gamma(dp, 1e5, 1e-8, lmi.STRUCTURED_SOLVER, "gamma", None)
    checked = lmi.verified_gamma(dp, R, S, gamma)
    assert np.isfinite(checked) and checked <= gamma * (1 + lmi.VERIFY_TOLERANCE)


def test_an_unknown_stop_with_a_small_gap_gives_its_point_to_the_eigenvalue_check():
    """Library plant mimo02: CVXOPT stops with ``unknown`` (primal residual 8e-4, relative gap 2e-6).
    Its point was dropped (γ = nan, a numerical failure, then Clarabel in 4 s more); it verifies."""
    dp = _library_delta_plant("mimo02")
    gamma, R, S, report = lmi.minimise_gamma(dp, 1e5, 1e-8, lmi.STRUCTURED_SOLVER, "gamma", None)
    assert R is not None, report.status
    checked = lmi.verified_gamma(dp, R, S, gamma)
    assert np.isfinite(checked) and checked <= gamma * (1 + lmi.VERIFY_TOLERANCE)
    g_c, _, _, _ = lmi.minimise_gamma(dp, 1e5, 1e-8, "CLARABEL", "gamma", None)
    assert checked <= g_c * (1 + 1e-3)


def test_a_cvxopt_ne_design_is_certified_and_verifies_from_its_file(tmp_path, monkeypatch):
    """Library plant unst07 (augmented order 16): the chain's first solver is CVXOPT-NE, the design is
    certified with it, and ``lpvgen verify`` (which re-runs the certificate with Clarabel) passes.

    CVXOPT-NE's γ minimisation on unst07 ends "unknown" in some coordinates (a rounding-level change of
    the unit-free states flipped it), and the design then also asks Clarabel and keeps the lower
    certified γ (tests/synthesis/test_solver_second_opinion.py): that second opinion is switched off here, so that the file is
    CVXOPT-NE's whatever its status."""
    import subprocess
    import sys

    from lpvgen.pipeline import design as pipeline_design

    monkeypatch.setattr(pipeline_design, "_second_opinion", lambda solution, chain, solver: None)
    plant = PLANTS["unst07"]
    result = pipeline_design.design(parse_spec(plant.spec))
    assert result.solver.name == lmi.STRUCTURED_SOLVER and not result.solver.fallback_used
    assert result.gamma.optimal_verified <= result.gamma.certified
    saved = tmp_path / "unst07.json"
    result.save(saved)
    run = subprocess.run([sys.executable, "-m", "lpvgen", "verify", str(saved)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
