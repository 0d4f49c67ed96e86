"""Synthesis LMIs against independent references."""

import numpy as np
import pytest
from conftest import pendulum_closed_form
from lti_reference import sb10dd_optimal_gamma

from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.lmi import LmiOptions, delta_form, lmi_margin, synthesise


def matrix_toml(name, M):
    rows = ", ".join("[" + ", ".join(repr(float(x)) for x in row) + "]" for row in np.atleast_2d(M))
    return f"{name} = [{rows}]"


def general_spec(A, Bw, Bu, Cz, Dzu, Cy, Dyw, h, bandwidth, Dzw=None):
    lines = ['name = "lti"', "[plant]", matrix_toml("A", A), matrix_toml("Bw", Bw), matrix_toml("Bu", Bu),
             matrix_toml("Cz", Cz), matrix_toml("Dzu", Dzu), matrix_toml("Cy", Cy), matrix_toml("Dyw", Dyw)]
    if Dzw is not None:
        lines.append(matrix_toml("Dzw", Dzw))
    lines += ["[sampling]", f"h_min = {h!r}", f"h_max = {h!r}", "[problem]", 'kind = "general"',
              "[problem.input_filter]", f"bandwidth = {bandwidth!r}"]
    return parse_spec("\n".join(lines) + "\n")


def servo(h):
    return general_spec([[0.0, 1.0], [0.0, -1.0]], [[0.0, 0.0], [1.0, 0.0]], [[0.0], [1.0]],
                        [[1.0, 0.0], [0.0, 0.0]], [[0.0], [0.3]], [[1.0, 0.0]], [[0.0, 0.1]], h, 50.0)


def random_mimo(h):
    rng = np.random.default_rng(7)
    A = rng.standard_normal((3, 3)) - 2.0 * np.eye(3)
    Bw = np.hstack([rng.standard_normal((3, 1)), np.zeros((3, 2))])
    Bu = rng.standard_normal((3, 2))
    Cz = np.vstack([rng.standard_normal((1, 3)), np.zeros((2, 3))])
    Dzu = np.vstack([np.zeros((1, 2)), 0.5 * np.eye(2)])
    Cy = rng.standard_normal((2, 3))
    Dyw = np.hstack([np.zeros((2, 1)), 0.2 * np.eye(2)])
    return general_spec(A, Bw, Bu, Cz, Dzu, Cy, Dyw, h, 40.0)


def noisy_pendulum(h):
    """The unstable pendulum with sensor noise (D21 full row rank, so sb10dd applies)."""
    A, B, C = pendulum_closed_form()
    Bw = np.hstack([B, np.zeros((4, 2))])
    Cz = np.vstack([[0.0, 0.0, 1.0, 0.0], np.zeros((1, 4))])
    Dzu = np.array([[0.0], [0.2]])
    Dyw = np.hstack([np.zeros((2, 1)), 0.01 * np.eye(2)])
    return general_spec(A, Bw, B, Cz, Dzu, C, Dyw, h, 100.0)


LTI_CASES = [("servo 50 ms", servo, 0.05), ("servo 1 ms", servo, 1e-3),
             ("random MIMO 10 ms", random_mimo, 0.01), ("unstable pendulum 1 ms", noisy_pendulum, 1e-3)]
#: Relative distance to sb10dd allowed. The noisy pendulum's pair at ρ = 1e5 sits at the edge of the
#: eigenvalue check (docs/synthesis.md: ρ = 1e5 → +0.025 %, ρ = 1e4 → +0.21 %, ρ = 1e6 fails the check).
#: Through cvxpy it passed; with the direct conic data (the same matrix to 1e-13) Clarabel's
#: ρ = 1e5 pair checks at 1.043 instead, so the design steps down to ρ = 1e4 and lands at +0.21 %.
LTI_TOLERANCE = {"unstable pendulum 1 ms": 2.5e-3}


@pytest.mark.parametrize("name, builder, h", LTI_CASES, ids=[c[0] for c in LTI_CASES])
def test_single_vertex_gamma_equals_sb10dd_optimum(name, builder, h):
    aug = build_augmented_plant(builder(h))
    assert aug.polytope.num_vertices == 1
    solution = synthesise(aug, options=LmiOptions(backoff=0.0))
    reference = sb10dd_optimal_gamma(aug.vertices[0], h, 2.0 * solution.gamma_opt)
    tolerance = LTI_TOLERANCE.get(name, 1e-3)
    assert abs(solution.gamma_opt - reference) <= tolerance * reference, (solution.gamma_opt, reference)
    # The pair the solver returned really achieves (about) γ_opt: checked by eigenvalues.
    assert abs(solution.gamma_opt_verified - reference) <= tolerance * reference


def test_returned_pair_satisfies_every_vertex_lmi_at_backoff_gamma():
    aug = build_augmented_plant(servo(0.01))
    solution = synthesise(aug)
    assert lmi_margin(solution.delta_plant, solution.R_hat, solution.S_hat, solution.gamma_backoff) < 0
    # and fails clearly below γ_opt: the LMIs are not vacuous
    assert lmi_margin(solution.delta_plant, solution.R_hat, solution.S_hat, 0.9 * solution.gamma_opt) > 0


def test_delta_form_is_an_exact_rewriting_of_the_discrete_lmi():
    """(33) evaluated plainly in the discrete coordinates agrees with the δ-form up to congruence."""
    from scipy.linalg import null_space

    aug = build_augmented_plant(servo(0.01))
    dp = delta_form(aug)
    rng = np.random.default_rng(1)
    n = dp.n
    Q = rng.standard_normal((n, n))
    R_hat = Q @ Q.T + n * np.eye(n)
    gamma = 3.0
    from lpvgen.synthesis.lyapunov import projected_lmis

    delta_lmi = projected_lmis(dp, R_hat, np.eye(n), gamma)[0]
    h = dp.h_scale
    v = aug.vertices[0]
    R = h * R_hat
    L1 = np.block([
        [v.A @ R @ v.A.T - R, v.A @ R @ v.Cz.T, v.Bw],
        [v.Cz @ R @ v.A.T, -gamma * np.eye(v.Cz.shape[0]) + v.Cz @ R @ v.Cz.T, v.Dzw],
        [v.Bw.T, v.Dzw.T, -gamma * np.eye(v.Bw.shape[1])],
    ])
    N = null_space(np.hstack([v.Bu.T, v.Dzu.T]))
    Pi = np.block([[N, np.zeros((N.shape[0], v.Bw.shape[1]))], [np.zeros((v.Bw.shape[1], N.shape[1])),
                                                                 np.eye(v.Bw.shape[1])]])
    plain = Pi.T @ L1 @ Pi
    # Same inertia (Sylvester): both describe the same LMI through an invertible congruence.
    assert np.sum(np.linalg.eigvalsh(plain) < 0) == np.sum(np.linalg.eigvalsh(delta_lmi) < 0)


def test_failed_lmis_try_the_other_bounds_then_bisect_once_per_solver_by_type(monkeypatch):
    """The design loop recognises an LMI failure by its type, not its text.

    Each interior-point solver is tried at ρ, 10ρ and ρ/10 and the fixed-γ bisection runs once, after
    its last bound: on the library plant flex02 the LMIs fail at ρ and verify at ρ/10, so an
    LMI failure does not make the other bounds useless. SCS (first order) is tried at ρ only. The
    message here does not contain "no verified solution": the bisection is entered on the type.
    """
    import importlib

    from lpvgen.runtime.errors import InfeasibleError, LmiFailedError
    from lpvgen.synthesis.solver_chain import INTERIOR_POINT, solver_order

    design_module = importlib.import_module("lpvgen.pipeline.design")
    calls, bisections = [], []

    def failing(augmented, solvers, options, time_limit):
        calls.append((solvers, options.bound))
        raise LmiFailedError(f"{solvers[0]} gave up")

    def bisection_fails(first, augmented, solvers, options, *args, **kwargs):  # fails too
        bisections.append((solvers, options.bound))
        raise first

    monkeypatch.setattr(design_module, "synthesise", failing)
    monkeypatch.setattr(design_module, "bisect_after_failure", bisection_fails)
    spec = servo(0.01)
    with pytest.raises(InfeasibleError, match="CLARABEL gave up"):
        design_module.design(spec)
    order = solver_order(spec.synthesis)  # a 2-state servo: no CVXOPT-NE
    rho = spec.synthesis.lyapunov_bound
    interior = [s for s in order if s in INTERIOR_POINT]
    assert calls == [((s,), rho * f) for s in order for f in ((1.0, 10.0, 0.1) if s in interior else (1.0,))]
    assert bisections == [((s,), rho) for s in order]  # bisect_after_failure itself skips SCS
    assert issubclass(LmiFailedError, InfeasibleError)


def test_design_timings_hold_the_solver_time_and_the_total():
    """``timings.solver`` is the sum of the solve times in the design's own solver reports and of the
    exact certificate's fresh SDP."""
    from dataclasses import replace

    from lpvgen.pipeline.design import design

    # Clarabel alone: its γ stage ends inexact on this servo, and the design would then keep CVXOPT's
    # lower γ, whose solve times cvxpy does not report (None), so the sum would be 0
    spec = servo(0.01)
    result = design(replace(spec, synthesis=replace(spec.synthesis, fallback_solvers=())))
    assert result.solver.name == "CLARABEL"
    timings = result.timings
    reported = sum(r["solve_time"] or 0.0 for r in result.solver.reports)
    reported += result.certificate.exact.get("solver_time", 0.0)  # the exact certificate's fresh SDP
    assert timings["solver"] == pytest.approx(reported, rel=1e-12)
    assert 0.0 < timings["solver"] < timings["total"]
    assert timings["total"] >= timings["synthesis_total"] + timings["reconstruct"] + timings["certificate"]
    assert result.solver.reconstruction == ("sdp",)  # the default (docs/benchmarks.md, 1.6)
