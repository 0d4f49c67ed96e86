"""The exact-plant proof's screen (lpvgen.certificate.exact_certificate): a Lyapunov matrix whose γ-free
blocks are indefinite at a centre of the first partition, by direct evaluation, is not expanded. The
screened result must be the one the full proof gives, and a matrix that proves a γ must not be screened."""

import numpy as np
import pytest
from test_conic import fresh_sdp_inputs

from lpvgen.certificate import exact_certificate
from lpvgen.certificate.exact_certificate import prove_exact


def _both(augmented, raw, brl, gamma_scale, monkeypatch):
    screened = prove_exact(augmented, raw, brl, gamma_scale)
    with monkeypatch.context() as patch:
        patch.setattr(exact_certificate, "SCREEN_LEVEL", np.inf)   # the screen never fires: the full proof
        full = prove_exact(augmented, raw, brl, gamma_scale)
    return screened, full


def _record(proof):
    return {k: v for k, v in proof.as_dict().items() if k != "seconds"}


@pytest.mark.parametrize("size", [1e-3, 1e4])
def test_a_matrix_that_proves_nothing_gives_the_full_proofs_record_without_the_expansion(pendulum_design,
                                                                                        monkeypatch, size):
    augmented, raw, brl, _, _, _, gamma_scale = fresh_sdp_inputs(pendulum_design)
    bad = brl.with_lyapunov(size * np.eye(brl.calP.shape[0]))            # positive definite, but no BRL
    calls = []
    original = exact_certificate._expand
    monkeypatch.setattr(exact_certificate, "_expand", lambda *a: calls.append(1) or original(*a))
    screened, full = _both(augmented, raw, bad, gamma_scale, monkeypatch)
    assert not np.isfinite(full.gamma)
    assert _record(screened) == _record(full)
    assert len(calls) == 1                                               # only the full proof expanded


def test_the_synthesis_matrix_that_proves_a_gamma_is_not_screened(pendulum_design, monkeypatch):
    augmented, raw, brl, _, _, _, gamma_scale = fresh_sdp_inputs(pendulum_design)
    screened, full = _both(augmented, raw, brl, gamma_scale, monkeypatch)
    assert np.isfinite(full.gamma)
    assert _record(screened) == _record(full)


def test_the_cell_test_that_stops_at_a_sum_of_one_decides_every_cell_as_the_full_sum():
    """_cells_hold evaluates the derivative terms only on cells whose sum is still below 1; against
    the full sum of every term on cells failing at each term, passing, and with M not definite."""
    from math import factorial
    from types import SimpleNamespace

    rng = np.random.default_rng(3)
    k, d = 60, 7
    Q = rng.normal(size=(k, d, d))
    F = -(Q @ np.swapaxes(Q, 1, 2)) - 0.05 * np.eye(d)
    F[:5] += 3.0 * np.eye(d)                                             # M not positive definite
    derivatives = rng.normal(size=(3, k, d, d)) * np.array([1.0, 5.0, 30.0])[:, None, None, None]
    derivatives = derivatives + np.swapaxes(derivatives, 2, 3)
    radii = 10.0 ** rng.uniform(-3, -0.5, k)
    remainder = 10.0 ** rng.uniform(-4, -1, k)
    ex = SimpleNamespace(K=np.array([5, 6]), c2=0.5)
    holds = exact_certificate._cells_hold(ex, F.copy(), derivatives, remainder, radii, 2.0)
    M = -F
    M[:, ex.K, ex.K] += 2.0 * ex.c2
    expected = []
    for j in range(k):
        w, V = np.linalg.eigh(M[j])
        if w[0] <= 0:
            expected.append(False)
            continue
        W = V @ np.diag(w ** -0.5) @ V.T
        total = remainder[j] / w[0] + sum(radii[j] ** p / factorial(p) * np.linalg.norm(W @ D[j] @ W, 2)
                                          for p, D in enumerate(derivatives, start=1))
        expected.append(total < 1.0)
    assert 5 < sum(expected) < k - 10                                    # both outcomes, often
    assert holds.tolist() == expected
