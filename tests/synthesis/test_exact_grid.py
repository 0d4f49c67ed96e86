"""γ of the synthesis LMIs on the exact plant at a grid of periods, and the warning when the polytope
costs more than 25 % against it (lpvgen/synthesis/exact_grid.py)."""

import importlib.util
import logging
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import cached_design, pendulum_spec_text

from lpvgen.certificate.lti_bound import frequency_lower_bound
from lpvgen.pipeline.design import design
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.exact_grid import GRID_PERIODS, WARN_RATIO, exact_grid_gamma

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("plant_library_runner", ROOT / "benchmarks" / "plant_library.py")
runner = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("plant_library_runner", runner)
_spec.loader.exec_module(runner)
PLANTS = {p.name: p for p in runner.load_library().library()}


def test_the_grid_gamma_is_above_every_frozen_periods_lti_lower_bound():
    """Each grid period alone is the LTI H∞ problem at that period, so the grid γ (a common pair for all)
    is at least the Parrott lower bound of the LTI optimum at every grid period (an independent frequency
    computation, lpvgen.certificate.lti_bound), and the pendulum's design pays about 1 % for its polytope."""
    result = cached_design(pendulum_spec_text())
    augmented = build_augmented_plant(result.spec)
    grid = exact_grid_gamma(augmented, "CLARABEL", result.solver.options["lyapunov_bound_used"])
    periods = np.linspace(augmented.polytope.h_min, augmented.polytope.h_max, GRID_PERIODS)
    lower = max(frequency_lower_bound(augmented.exact_at_period(float(h))) for h in periods)
    assert 0 < lower <= grid * (1 + 1e-6), (lower, grid)
    assert result.gamma.exact_grid == pytest.approx(grid, rel=1e-6)
    assert grid <= result.gamma.certified <= WARN_RATIO * grid


def test_a_lightly_damped_plant_is_told_what_the_polytope_costs(caplog):
    """flex00 (benchmarks/plants/library.py): γ_certified 0.297 against 0.1706 on the exact grid, the
    value an independent audit found with its own code (0.1709): the design warns in one line."""
    with caplog.at_level(logging.WARNING, logger="lpvgen"):
        result = design(parse_spec(PLANTS["flex00"].spec))
    assert result.gamma.exact_grid == pytest.approx(0.1709, rel=5e-3)
    ratio = result.gamma.certified / result.gamma.exact_grid
    assert ratio > WARN_RATIO
    warnings = [r.getMessage() for r in caplog.records if "the same LMIs reach on the exact plant" in r.getMessage()]
    assert len(warnings) == 1 and f"{ratio:.3g}×" in warnings[0], warnings
