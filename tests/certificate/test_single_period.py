"""h_min = h_max: the exact-plant proof is the BRL at that one period, evaluated directly.

A single-period design used the affine expansion of the BRL in Φ(h) too, and ended in an internal error
whenever its self-check disagreed with the direct route by more than EXPANSION_TOLERANCE (reported on a
10-state flexible plant: "the affine expansion is off by 1.79e-06"). At radius 0 no expansion is needed.
"""

import numpy as np
from conftest import pendulum_spec_text

from lpvgen.certificate import exact_certificate
from lpvgen.certificate.brl import closed_loop
from lpvgen.linear.norms import largest_linf_norm
from lpvgen.pipeline.design import design
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant


def _single_period_text(h: float = 0.002) -> str:
    return pendulum_spec_text().replace("h_min = 0.001", f"h_min = {h!r}").replace("h_max = 0.003", f"h_max = {h!r}")


def test_a_single_period_design_does_not_rest_on_the_expansion(monkeypatch):
    """Any disagreement of the expansion is refused (tolerance 0): the single-period proof still holds."""
    monkeypatch.setattr(exact_certificate, "EXPANSION_TOLERANCE", 0.0)
    result = design(parse_spec(_single_period_text()))
    assert result.certificate.passed
    # independent: the frozen loop's H∞ norm (ab13dd) at that period is a lower bound of any γ proved,
    # and the proof at one period is that of the LMI the synthesis solved, so it is close to it
    augmented = build_augmented_plant(result.spec)
    K = result.synthesis_controller.vertices[0]
    frozen, _ = largest_linf_norm([closed_loop(augmented.exact_at_period(0.002), K)], np.array([0.002]))
    assert frozen <= result.gamma.certified * (1 + 1e-9)
    assert result.gamma.certified <= result.gamma.taylor_vertices * (1 + 1e-3)
