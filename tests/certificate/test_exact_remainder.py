"""The remainder bound of the exact-plant proof (lpvgen.certificate.exact_certificate) on a plant whose B is huge.

The library plant units07 (states in mixed units) has, in the user's states and the proof's balanced coordinates,
‖A‖₂ = 100 but ‖B‖₂ = 3.45e6. The proof bounds the fourth derivative of ``Φ(h) = [I 0]e^{Zh}`` on
a cell ``|h − h_k| <= r``. It used ``‖Φ(h_k)‖_F e^{‖Z‖r}‖Z⁴‖₂``, which is e^{54} too large on its
first cells (r = (h_max − h_min)/32), so the proof held on no cell and units07 timed out. The bound is now
``e^{‖sym A‖r}·min(‖e^{Ah_k}‖_F‖W‖₂, ‖e^{Ah_k}‖₂‖W‖_F)``, ``W = [I 0]Z⁴`` (exact algebra: Z's last
rows are zero). Both are checked
here against the true supremum, sampled densely on the cell by expm (an independent evaluation):
the bound must lie above every sample and, on units07, within a factor 2 of their maximum.
"""

import importlib.util
from math import exp
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from lpvgen.certificate.exact_certificate import ORDER, balanced_generator, derivative_growth
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("plant_library_data", ROOT / "benchmarks" / "plants" / "library.py")
library = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(library)
PLANTS = {p.name: p for p in library.library()}


def _generator(name: str) -> tuple[np.ndarray, int, float, float]:
    """The proof's generator of the plant *in the user's states* (x_user = diag(d) x): the synthesis now
    works in unit-free states, where units07's B is no longer huge, but the bound must hold for any Z."""
    augmented = build_augmented_plant(parse_spec(PLANTS[name].spec))
    plant, d = augmented.continuous, augmented.state_scaling
    A, B = d[:, None] * plant.A / d[None, :], d[:, None] * np.hstack([plant.Bw, plant.Bu])
    Z, _ = balanced_generator(A, B)
    return Z, plant.A.shape[0], augmented.polytope.h_min, augmented.polytope.h_max


@pytest.mark.parametrize("name", ["units07", "units03", "flex01"])
def test_the_derivative_bound_holds_and_is_tight_where_the_old_one_was_e_to_the_54(name):
    Z, n, h_min, h_max = _generator(name)
    h_k, r = 0.5 * (h_min + h_max), (h_max - h_min) / 32    # a cell of the proof's first partition
    growth, (power_2, power_fro) = derivative_growth(Z, n)
    Zp = np.linalg.matrix_power(Z, ORDER + 1)
    state = expm(h_k * Z)[:n, :n]
    bound = min(np.linalg.norm(state) * power_2, np.linalg.norm(state, 2) * power_fro) * exp(growth * r)
    samples = [np.linalg.norm(expm(h * Z)[:n] @ Zp) for h in np.linspace(h_k - r, h_k + r, 41)]
    assert max(samples) <= bound * (1 + 1e-9)               # a bound
    old = np.linalg.norm(expm(h_k * Z)[:n]) * exp(np.linalg.norm(Z, 2) * r) * np.linalg.norm(Zp, 2)
    assert bound <= old * (1 + 1e-12)                        # never looser than the old one
    if name == "units07":
        assert bound <= 2.0 * max(samples)                   # and tight (the old one: e^{54} times)
        assert old > 1e20 * max(samples)


def test_the_column_by_column_factor_bounds_the_map_and_beats_sigma_g_when_columns_differ_by_decades():
    """``‖Σ_ab Φ⁗_ab G_ab‖₂ <= ‖e^{Ah_k}‖₂ e^{‖sym A‖r} Σ_b σ_b‖W_b‖`` on units07's Z with a map G whose
    most sensitive column is a small one of Φ (as the proof's is: σ_b 6.7e16 where ‖W_b‖ = 1e8), checked
    against the map applied to Φ⁗ sampled on the cell; σ_G·‖Φ⁗‖_F is 1e6 times looser there."""
    from lpvgen.certificate.exact_certificate import SymmetricStack, column_sensitivity, sensitivities

    Z, n, h_min, h_max = _generator("units07")
    columns = Z.shape[0]
    rng = np.random.default_rng(4)
    d = 6
    W = np.linalg.matrix_power(Z, ORDER + 1)[:n]
    weights = 1.0 / np.maximum(np.linalg.norm(W, axis=0), 1.0) ** 1.5     # small columns weigh most
    G = rng.normal(size=(n, columns, d, d)) * weights[None, :, None, None]
    G = (G + np.swapaxes(G, 2, 3)).reshape(n * columns, d, d)
    h_k, r = 0.5 * (h_min + h_max), (h_max - h_min) / 32
    growth, _ = derivative_growth(Z, n)
    sigmas = sensitivities(SymmetricStack.of(G), n)[1]
    bound = np.linalg.norm(expm(h_k * Z)[:n, :n], 2) * exp(growth * r) * column_sensitivity(sigmas, Z, n)
    Zp = np.linalg.matrix_power(Z, ORDER + 1)
    applied = [np.linalg.norm(np.tensordot((expm(h * Z)[:n] @ Zp).reshape(-1), G, axes=1), 2)
               for h in np.linspace(h_k - r, h_k + r, 21)]
    assert max(applied) <= bound * (1 + 1e-9)
    sigma_G = np.linalg.svd(G.reshape(G.shape[0], -1), compute_uv=False)[0]
    whole = sigma_G * np.linalg.norm(expm(h_k * Z)[:n, :n]) * np.linalg.norm(Zp[:n], 2) * exp(growth * r)
    assert bound * 1e6 < whole


@pytest.mark.parametrize("decades", [0, 12])
def test_the_gram_sensitivities_bound_the_svd_and_match_it_to_rounding(decades):
    """σ_G and the σ_b of each column of Φ, computed from one Gram matrix (BLAS-3) instead of SVDs,
    against numpy's SVD of the same maps: never below, and within 1e-9 relative, also when the rows
    of G differ by 12 decades (units07's σ_b span 8e5 to 6.7e16)."""
    from lpvgen.certificate.exact_certificate import SymmetricStack, sensitivities

    rng = np.random.default_rng(7)
    n, columns, d = 5, 7, 9
    sizes = 10.0 ** rng.uniform(-decades / 2, decades / 2, size=(n, columns))
    G = rng.normal(size=(n, columns, d, d)) * sizes[:, :, None, None]
    G = (G + np.swapaxes(G, 2, 3)).reshape(n * columns, d, d)
    sigma_G, sigmas = sensitivities(SymmetricStack.of(G), n)
    exact_G = np.linalg.svd(G.reshape(n * columns, -1), compute_uv=False)[0]
    per_column = G.reshape(n, columns, -1)
    exact = np.array([np.linalg.svd(per_column[:, b], compute_uv=False)[0] for b in range(columns)])
    assert exact_G <= sigma_G <= exact_G * (1 + 1e-9)
    assert np.all(exact <= sigmas) and np.all(sigmas <= exact * (1 + 1e-9))


def test_combinations_of_the_kept_triangles_are_those_of_the_full_symmetric_matrices():
    """The proof's F̃ and its derivatives, ``Σ_i c_i G_i`` on the upper triangles mirrored, against the
    same combination of the full matrices (entries 10 decades apart)."""
    from lpvgen.certificate.exact_certificate import SymmetricStack

    rng = np.random.default_rng(8)
    G = rng.normal(size=(30, 8, 8)) * 10.0 ** rng.uniform(-5, 5, size=(30, 1, 1))
    G = G + np.swapaxes(G, 1, 2)
    coefficients = rng.normal(size=(6, 30))
    combined = SymmetricStack.of(G).combine(coefficients)
    full = np.tensordot(coefficients, G, axes=1)
    assert np.allclose(combined, full, rtol=0, atol=1e-13 * np.abs(full).max())
    assert np.array_equal(combined, np.swapaxes(combined, 1, 2))
