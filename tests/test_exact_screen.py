"""The exact-plant proof's screen (lpvgen.exact_certificate, issue 14): a Lyapunov matrix whose γ-free
blocks are indefinite at a centre of the first partition, by direct evaluation, is not expanded. The
screened result must be the one the full proof gives, and a matrix that proves a γ must not be screened."""

import numpy as np
import pytest
from test_conic import fresh_sdp_inputs

from lpvgen import exact_certificate
from lpvgen.exact_certificate import prove_exact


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
