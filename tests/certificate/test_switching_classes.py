"""The falsifier's rate-bounded and dwell-time sequences: admissible, and never above the γ claimed.

tests/switching_falsifier.py builds periodic period patterns inside a class (``|h_(k+1) − h_k| <= ν``,
h held >= D samples) and measures the gain the repeated pattern attains (lifting, frequency sweep,
power iteration), with no lpvgen certificate code. Every such gain is one a sequence of the class
attains, so a certified γ for that class must be above it.
"""

import numpy as np
import pytest
import switching_falsifier as sf
from conftest import cached_design, pendulum_spec_text

from lpvgen.spec.switching import SwitchingClass
from lpvgen.synthesis.augment import build_augmented_plant

H_MIN, H_MAX = 1e-3, 3e-3
CLASSES = [(2e-4, None), (None, 3), (2e-4, 3), (5e-4, 2)]


@pytest.mark.parametrize("max_rate, dwell", CLASSES)
def test_every_pattern_repeated_is_in_the_class(max_rate, dwell):
    """Checked on three repetitions by the class of the spec (a non-cyclic count of its own)."""
    patterns = sf.class_patterns(H_MIN, H_MAX, max_rate, dwell)
    assert len(patterns) > 10
    cls = SwitchingClass(max_rate, dwell)
    for pattern in patterns:
        assert cls.admits(list(pattern) * 3), pattern
        assert H_MIN <= min(pattern) and max(pattern) <= H_MAX
    if max_rate is not None:  # the ramps reach across the whole range
        assert any(min(p) == H_MIN and max(p) == H_MAX for p in patterns)


def test_patterns_outside_the_class_are_refused():
    assert not sf.admissible((1e-3, 3e-3), max_rate=1e-3)
    assert not sf.admissible((1e-3, 1e-3, 1.1e-3), dwell=2)     # the run of 1.1e-3 is 1 sample
    assert not sf.admissible((1e-3, 1.1e-3, 1.2e-3), max_rate=1e-4)  # the wrap-around step is 2e-4
    assert sf.admissible((1e-3,) * 2 + (1.1e-3,) * 2, max_rate=1e-4, dwell=2)


@pytest.fixture(scope="module")
def pendulum():
    design = cached_design(pendulum_spec_text())
    return design, build_augmented_plant(design.spec)


@pytest.mark.parametrize("max_rate, dwell", [(2e-4, None), (None, 3)])
def test_the_worst_sequence_of_the_class_stays_below_gamma_certified(pendulum, max_rate, dwell):
    """γ_certified (one common matrix) holds for arbitrary switching, so for every class; the worst
    pattern of the class is above the frozen-period norm of the loop (a constant period is in the class)."""
    design, augmented = pendulum
    witness = sf.class_search(design, augmented, max_rate, dwell)
    assert witness.spectral_radius < 1.0
    assert design.gamma.frozen_loop_norm * (1 - 1e-3) <= witness.gain <= design.gamma.certified, witness
    assert sf.admissible(witness.pattern, max_rate, dwell)
    assert np.isfinite(witness.gain)
