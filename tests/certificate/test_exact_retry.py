"""The exact certificate's second fresh SDP with a tighter bound on X (the library plant
mimo06: its first X, with eigenvalues to 1800, held on the SDP's grid but proved nothing; with
X ⪯ 10 I it proves γ 1.3354 against the synthesis P̂'s 1.4140)."""

from dataclasses import replace

import numpy as np
import pytest

from lpvgen.certificate import exact_lyapunov
from lpvgen.certificate.brl import CongruentBrl
from lpvgen.certificate.exact_certificate import certify_exact
from lpvgen.synthesis.augment import build_augmented_plant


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
    """When the first fresh X proves no better than P̂ (here forced: the first SDP's answer is replaced by
    the synthesis's own matrix, which proves exactly P̂'s γ), the SDP runs once more at
    RETRY_BOUND·λ_max(𝒫), and that X proves a smaller γ. (Forcing it through X ⪯ 1e-3 I depended on
    the controller: with one BLAS kernel's reconstruction that tight X already beat P̂.)"""
    design = pendulum_design
    augmented = build_augmented_plant(design.spec)
    raw = design.synthesis_controller.vertices
    lyapunov = replace(design.lyapunov, exact=None)
    recorder = exact_lyapunov.fresh_lyapunov  # the fixture's: it appends each bound to ``bounds``

    def first_no_better(*args, **kwargs):
        found = recorder(*args, **kwargs)
        return replace(found, coordinates=args[2]) if len(bounds) == 1 else found

    monkeypatch.setattr(exact_lyapunov, "fresh_lyapunov", first_no_better)
    certificate = certify_exact(augmented, raw, lyapunov, design.gamma.taylor_vertices)
    calP = CongruentBrl.from_lyapunov(lyapunov, raw[0].A.shape[0]).calP
    assert bounds == [exact_lyapunov.BOUND,
                      pytest.approx(exact_lyapunov.RETRY_BOUND * np.linalg.eigvalsh(calP)[-1], rel=1e-12)]
    assert certificate.fresh_lyapunov is not None and certificate.gamma < certificate.synthesis.gamma
    assert design.gamma.frozen_loop_norm <= certificate.gamma
    assert np.linalg.eigvalsh(certificate.fresh_lyapunov)[-1] <= bounds[1] * (1 + 1e-6)


def test_the_pendulum_needs_no_second_solve(pendulum_design, bounds):
    """Its first fresh X already beats P̂: one solve, the documented γ_certified."""
    design = pendulum_design
    certificate = certify_exact(build_augmented_plant(design.spec), design.synthesis_controller.vertices,
                                replace(design.lyapunov, exact=None), design.gamma.taylor_vertices)
    assert bounds == [exact_lyapunov.BOUND]
    # the certificate of the design, computed again from scratch in this process: the same fresh SDP
    # and proof, so the same γ to rounding (its digits depend on the BLAS kernel, not on this path)
    assert certificate.gamma == pytest.approx(design.gamma.certified, rel=1e-9)
    assert design.gamma.frozen_loop_norm <= certificate.gamma < certificate.synthesis.gamma
