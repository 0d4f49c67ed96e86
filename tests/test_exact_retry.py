"""The exact certificate's second fresh SDP with a tighter bound on X (issue 14, the library plant
mimo06: its first X, with eigenvalues to 1800, held on the SDP's grid but proved nothing; with
X ⪯ 10 I it proves γ 1.3354 against the synthesis P̂'s 1.4140)."""

from dataclasses import replace

import numpy as np
import pytest

from lpvgen import exact_lyapunov
from lpvgen.augment import build_augmented_plant
from lpvgen.brl import CongruentBrl
from lpvgen.exact_certificate import certify_exact


@pytest.fixture
def bounds(monkeypatch):
    """The bound on X of every fresh SDP solved, in order."""
    seen = []
    solve = exact_lyapunov.fresh_lyapunov

    def recorded(*args, bound, **kwargs):
        seen.append(bound)
        return solve(*args, bound=bound, **kwargs)

    monkeypatch.setattr(exact_lyapunov, "fresh_lyapunov", recorded)
    return seen


def test_a_fresh_matrix_no_better_than_the_synthesis_one_is_sought_again_with_a_tighter_bound(
        pendulum_design, bounds, monkeypatch):
    """With a first bound far too tight (X ⪯ 1e-3 I against 𝒫's eigenvalues up to 2) the first X
    proves no better than P̂; the second solve, at RETRY_BOUND·λ_max(𝒫), finds an X that does (the
    bound is active on the pendulum: 1.16815 against 1.16772 with X ⪯ 1e4 I)."""
    design = pendulum_design
    augmented = build_augmented_plant(design.spec)
    raw = design.synthesis_controller.vertices
    lyapunov = replace(design.lyapunov, exact=None)
    monkeypatch.setattr(exact_lyapunov, "BOUND", 1e-3)
    certificate = certify_exact(augmented, raw, lyapunov, design.gamma.taylor_vertices)
    calP = CongruentBrl.from_lyapunov(lyapunov, raw[0].A.shape[0]).calP
    assert bounds == [1e-3, pytest.approx(exact_lyapunov.RETRY_BOUND * np.linalg.eigvalsh(calP)[-1], rel=1e-12)]
    assert certificate.fresh_lyapunov is not None and certificate.gamma < certificate.synthesis.gamma
    assert design.gamma.certified < certificate.gamma < design.gamma.certified * (1 + 1e-3)
    assert np.linalg.eigvalsh(certificate.fresh_lyapunov)[-1] <= bounds[1] * (1 + 1e-6)


def test_the_pendulum_needs_no_second_solve(pendulum_design, bounds):
    """Its first fresh X already beats P̂: one solve, the documented γ_certified."""
    design = pendulum_design
    certificate = certify_exact(build_augmented_plant(design.spec), design.synthesis_controller.vertices,
                                replace(design.lyapunov, exact=None), design.gamma.taylor_vertices)
    assert bounds == [exact_lyapunov.BOUND]
    # 1.1677206808 with Clarabel's reconstruction and fresh SDP; the dense method's (lpvgen.dense_sdp)
    # controller and X give 1.1676426694 (docs/benchmarks.md §1.0i)
    assert certificate.gamma == pytest.approx(1.1676426694, rel=1e-9)
