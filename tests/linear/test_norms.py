"""The L∞ norm (lpvgen.linear.norms) against independent computations, on badly scaled realisations.

References computed here, not by ab13dd: a dense frequency sweep refined by local maximisation (a
lower bound of the norm) and the Hamiltonian test of the Cayley-transformed system (γ above the norm
iff no imaginary eigenvalue).
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import slycot
from lti_reference import closed_loop_matrices
from scipy.linalg import block_diag, expm
from scipy.optimize import minimize_scalar

from lpvgen.linear import norms
from lpvgen.linear.balancing import diagonally_balanced
from lpvgen.linear.norms import largest_linf_norm, linf_norm_discrete, may_reach_level
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.controller import VertexMatrices

ROOT = Path(__file__).resolve().parents[2]


def _gain(A, B, C, D, theta):
    G = C @ np.linalg.solve(np.exp(1j * theta) * np.eye(A.shape[0]) - A, B) + D
    return np.linalg.svd(G, compute_uv=False)[0]


def refined_sweep(A, B, C, D, points=4000):
    """Largest gain on a grid plus the pole angles, each of the 10 best refined locally (a lower bound)."""
    angles = np.concatenate([np.linspace(0.0, np.pi, points), np.abs(np.angle(np.linalg.eigvals(A)))])
    gains = np.array([_gain(A, B, C, D, t) for t in angles])
    best = gains.max()
    for t in angles[np.argsort(gains)[-10:]]:
        width = 1e-2 * max(t, 1e-3)
        found = minimize_scalar(lambda x: -_gain(A, B, C, D, x), bounds=(max(0.0, t - width), min(np.pi, t + width)),
                                method="bounded", options={"xatol": 1e-13})
        best = max(best, -found.fun)
    return best


def hamiltonian_says_above(A, B, C, D, gamma):
    """True if γ > ‖G‖∞: the Hamiltonian of the Cayley transform has no eigenvalue on the imaginary axis."""
    n = A.shape[0]
    M = np.linalg.inv(np.eye(n) + A)
    Ac, Bc, Cc, Dc = (A - np.eye(n)) @ M, np.sqrt(2) * M @ B, np.sqrt(2) * C @ M, D - C @ M @ B
    R = gamma ** 2 * np.eye(D.shape[1]) - Dc.T @ Dc
    if np.linalg.eigvalsh(R)[0] <= 0:
        return False
    Ri = np.linalg.inv(R)
    F = Ac + Bc @ Ri @ Dc.T @ Cc
    H = np.block([[F, Bc @ Ri @ Bc.T], [-Cc.T @ (np.eye(Dc.shape[0]) + Dc @ Ri @ Dc.T) @ Cc, -F.T]])
    eig = np.linalg.eigvals(H)
    return bool(np.min(np.abs(eig.real) / np.maximum(np.abs(eig), 1.0)) > 1e-9)


def _flexible_in_other_units(seed, damping_scale=1.0):
    rng = np.random.default_rng(seed)
    modes = [np.array([[0.0, 1.0], [-w * w, -2 * damping_scale * z * w]])
             for w, z in zip(10 ** rng.uniform(-1, 2, 3), 10 ** rng.uniform(-3, -1, 3), strict=True)]
    Ac, Bc, C = block_diag(*modes), rng.standard_normal((6, 2)), rng.standard_normal((2, 6))
    D = 0.1 * rng.standard_normal((2, 2))
    A = expm(0.01 * Ac)
    B = np.linalg.solve(Ac, (A - np.eye(6)) @ Bc)
    T = np.diag(10 ** rng.uniform(-6, 6, 6))
    return (A, B, C, D), (np.linalg.solve(T, A @ T), np.linalg.solve(T, B), C @ T, D)


@pytest.mark.parametrize("seed", [1, 5, 8])
def test_the_norm_does_not_depend_on_the_units_of_the_states(seed):
    """Unbalanced, ab13dd returned up to 2.5e-5 below the norm on these (48 of 200 seeds)."""
    original, scaled = _flexible_in_other_units(seed)
    reference = refined_sweep(*original)
    norm = linf_norm_discrete(*scaled, 0.01)
    assert norm >= reference * (1 - 1e-9)
    assert norm == pytest.approx(linf_norm_discrete(*original, 0.01), rel=1e-8)
    assert hamiltonian_says_above(*original, norm * (1 + 1e-6))
    assert not hamiltonian_says_above(*original, norm * (1 - 1e-6))


def _units01_sb10dd_loop():
    """units01's sb10dd loop at γ = 11.96 (its raw coordinates, cond A = 1e19) and its period."""
    spec = importlib.util.spec_from_file_location("plant_library_data", ROOT / "benchmarks" / "plants" / "library.py")
    library = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(library)
    plant = next(p for p in library.library() if p.name == "units01")
    augmented = build_augmented_plant(parse_spec(plant.spec))
    h = augmented.polytope.h_min
    P = augmented.exact_at_period(h)
    n, mw, mu, pz, py = P.sizes
    B, C = np.hstack([P.Bw, P.Bu]), np.vstack([P.Cz, P.Cy])
    D = np.block([[P.Dzw, P.Dzu], [P.Dyw, P.Dyu]])
    K = slycot.sb10dd(n, mw + mu, pz + py, mu, py, 11.962790249769762, A=P.A, B=B, C=C, D=D)[1:5]
    return closed_loop_matrices(P, VertexMatrices(*K)), h


def test_the_norm_of_a_badly_scaled_sb10dd_loop_matches_the_hamiltonian_bracket():
    """units01's sb10dd loop at γ = 11.96 (cond A = 1e19): ab13dd as given said 5.53, the norm is 6.2600."""
    loop, h = _units01_sb10dd_loop()
    norm = linf_norm_discrete(*loop, h)
    # the Hamiltonian test in the loop's balanced coordinates (raw, cond 1e19, it is meaningless too)
    balanced = (*diagonally_balanced(*loop[:3]), loop[3])
    assert hamiltonian_says_above(*balanced, norm * (1 + 1e-4))
    assert not hamiltonian_says_above(*balanced, norm * (1 - 1e-4))
    assert norm >= refined_sweep(*balanced) * (1 - 1e-9)


@pytest.mark.parametrize("seed", [1, 5, 8])
def test_the_level_test_never_misses_a_level_below_the_norm(seed):
    """may_reach_level must say True below the norm (that is what lets the grid skip ab13dd), and
    decides "below" as the independent Hamiltonian test does once the level is clearly above (at
    +0.1 % seed 1's pole 1.9e-5 inside the circle still keeps it undecided: a conservative True)."""
    original, scaled = _flexible_in_other_units(seed)
    norm = refined_sweep(*original)  # independent of ab13dd and of the pencil
    for below in (1e-2, 1e-6, 1e-9):
        assert may_reach_level(*scaled, norm * (1 - below)), below
        assert not hamiltonian_says_above(*original, norm * (1 - below)) or below == 1e-9
    for above in (1e-2, 1e-1):
        assert hamiltonian_says_above(*original, norm * (1 + above))
        assert not may_reach_level(*scaled, norm * (1 + above)), above


def test_the_level_test_on_the_badly_scaled_sb10dd_loop():
    loop, h = _units01_sb10dd_loop()
    norm = linf_norm_discrete(*loop, h)
    assert may_reach_level(*loop, norm * (1 - 1e-9))
    assert may_reach_level(*loop, norm * (1 - 1e-4))
    assert not may_reach_level(*loop, norm * (1 + 1e-3))


def _count_ab13dd_runs(monkeypatch):
    calls = []
    norm = norms._BalancedSystem.norm

    def counted(self, dt, tol):
        calls.append(dt)
        return norm(self, dt, tol)

    monkeypatch.setattr(norms._BalancedSystem, "norm", counted)
    return calls


@pytest.mark.parametrize("hide_bounds", [False, True])
@pytest.mark.parametrize("seed", [1, 5, 8])
def test_the_largest_norm_of_a_family_is_that_of_the_loop_of_norms(seed, hide_bounds, monkeypatch):
    """Twelve badly scaled systems, damping 0.8× to 1.35×: the value and the index are those of the
    loop of linf_norm_discrete (the same ab13dd call wins), bracketed by an independent sweep and the
    Hamiltonian test, with ab13dd run on fewer systems than the loop. With the sampled bounds hidden
    (all 0: the systems are visited in their shuffled order) only the pencil test prunes."""
    if hide_bounds:
        monkeypatch.setattr(norms._BalancedSystem, "sampled_bound", lambda self: 0.0)
    scales = 0.8 + 0.05 * np.arange(12)
    rng = np.random.default_rng(seed)
    order = rng.permutation(12)  # not sorted by norm
    family = [_flexible_in_other_units(seed, scales[k]) for k in order]
    periods = 0.01 * np.ones(len(family))
    loop = [linf_norm_discrete(*scaled, 0.01) for _, scaled in family]
    calls = _count_ab13dd_runs(monkeypatch)
    norm, index = largest_linf_norm([scaled for _, scaled in family], periods)
    assert norm == max(loop) and index == int(np.argmax(loop))
    assert len(calls) < len(family)
    original = family[index][0]
    assert norm >= refined_sweep(*original) * (1 - 1e-9)
    assert hamiltonian_says_above(*original, norm * (1 + 1e-6))
    assert not hamiltonian_says_above(*original, norm * (1 - 1e-6))


def test_systems_within_the_level_margin_are_all_computed(monkeypatch):
    """Norms 1e-8 apart (inside LEVEL_MARGIN): none is skipped, and the first index of the maximum wins."""
    _, scaled = _flexible_in_other_units(5)
    A, B, C, D = scaled
    family = [(A, B, C * (1 + f), D * (1 + f)) for f in (0.0, 1e-8, 1e-8, -1e-8)]
    loop = [linf_norm_discrete(*system, 0.01) for system in family]
    calls = _count_ab13dd_runs(monkeypatch)
    norm, index = largest_linf_norm(family, [0.01] * 4)
    assert len(calls) == 4
    assert (norm, index) == (max(loop), 1)


def test_the_largest_norm_of_nothing_and_of_static_systems():
    assert largest_linf_norm([], []) == (0.0, -1)
    static = [(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[3.0, 4.0]]))]
    assert largest_linf_norm(static, [0.01]) == (5.0, 0)


def test_the_batched_frequency_gain_is_the_angle_by_angle_one():
    """One batched solve and SVD give the same gains as one solve per angle, and inf at a pole on
    the circle (the angle-by-angle fallback)."""
    _, (A, B, C, D) = _flexible_in_other_units(8)
    angles = np.concatenate([[0.0, np.pi], np.linspace(0.0, np.pi, 50), np.abs(np.angle(np.linalg.eigvals(A)))])
    batched = norms.frequency_gain(A, B, C, D, angles)
    np.testing.assert_allclose(batched, norms._frequency_gain_each(A, B, C, D, angles), rtol=1e-13, atol=0)
    np.testing.assert_allclose(batched[:2], [_gain(A, B, C, D, 0.0), _gain(A, B, C, D, np.pi)], rtol=1e-12)
    integrator = np.diag([1.0, 0.5])
    gains = norms.frequency_gain(integrator, np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)), np.array([0.0, 1.0]))
    assert gains[0] == np.inf and np.isfinite(gains[1])


def test_a_pole_on_the_circle_makes_the_largest_norm_infinite_as_the_loop_does():
    """The loop of linf_norm_discrete gives inf for a pole at z = 1; largest_linf_norm crashed on
    the next system (a level test at an infinite level) before it computed the rest in full."""
    B, C, D = np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1))
    family = [(np.diag([0.9, 0.5]), B, C, D), (np.diag([1.0, 0.5]), B, C, D), (np.diag([0.45, 0.25]), B, C, D)]
    loop = [linf_norm_discrete(*system, 0.01) for system in family]
    assert loop[1] == np.inf
    assert largest_linf_norm(family, [0.01] * 3) == (np.inf, 1)
    assert may_reach_level(*family[0], np.inf) and may_reach_level(*family[0], np.nan)  # no conclusion


@pytest.mark.parametrize("seed", [0, 1])
def test_the_sampled_bound_at_each_distinct_pole_angle_is_the_one_at_every_pole(seed):
    """The lower bound of largest_linf_norm samples each distinct |arg λ| once (a complex pair, and
    real poles of one sign, share one): the same largest gain as sampling at every pole, on a badly
    scaled loop with complex pairs and real poles of both signs."""
    rng = np.random.default_rng(seed)
    blocks = [np.array([[0.9, 0.3], [-0.3, 0.9]]), np.array([[0.2, 0.7], [-0.7, 0.2]]), np.diag([0.5, 0.3, -0.4])]
    T = rng.normal(size=(7, 7)) @ np.diag(10.0 ** rng.uniform(-4, 4, 7))
    A = T @ block_diag(*blocks) @ np.linalg.inv(T)
    B, C, D = T @ rng.normal(size=(7, 2)), rng.normal(size=(2, 7)) @ np.linalg.inv(T), rng.normal(size=(2, 2))
    system = norms._BalancedSystem.of(A, B, C, D)
    every = np.abs(np.angle(np.linalg.eigvals(system.A)))
    assert len(system.pole_angles) < len(every)
    gains = norms.frequency_gain(system.A, system.B, system.C, system.D, np.concatenate([[0.0, np.pi], every]))
    assert system.sampled == np.max(gains)
