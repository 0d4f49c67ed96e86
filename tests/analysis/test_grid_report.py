"""A grid design (``polytope = "grid"``) in the report and the emitted header: named as a grid of periods.

A grid design has no Taylor model: its vertex plants are the exact sampled plant at the grid periods, so
summary.md, Fig. 5 and the C header must not present the spec's ``taylor_order`` as the design's. One
pendulum grid design per module (a few seconds).
"""

import types

import numpy as np
import pytest
from conftest import cached_design, pendulum_spec_text

from lpvgen.analysis.figures import taylor_error_figure
from lpvgen.analysis.summary import structure_lines
from lpvgen.codegen import emit_c
from lpvgen.synthesis.polytope import Polytope


@pytest.fixture(scope="module")
def grid_design():
    design = cached_design(pendulum_spec_text(polytope="grid"))
    assert design.polytope.kind == "grid"
    return design


def test_summary_lists_the_grid_periods_not_a_taylor_order(grid_design):
    poly = grid_design.polytope
    text = "\n".join(structure_lines(poly))
    assert "Taylor order" not in text and "ω_i" not in text
    assert f"Grid: {poly.num_vertices} periods" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
    periods = [float(row.split("|")[2].replace("ms", "")) * 1e-3 for row in rows]
    np.testing.assert_allclose(periods, np.linspace(poly.h_min, poly.h_max, poly.num_vertices), rtol=1e-3)


def test_summary_of_a_taylor_polytope_keeps_its_order_and_vertices(grid_design):
    poly = Polytope.build("reduced", 2, grid_design.polytope.h_min, grid_design.polytope.h_max)
    text = "\n".join(structure_lines(poly))
    assert "Taylor order N = 2, 3 vertices" in text and text.count("\n| ") == 4  # header + 3 vertices


def _labels(figure) -> list[str]:
    return figure.axes[0].get_legend_handles_labels()[1]


def test_fig5_marks_no_taylor_order_as_the_grid_designs(grid_design):
    labels = _labels(taylor_error_figure(grid_design, orders=(1, 2, 3), num_periods=5))
    assert labels == ["N = 1", "N = 2", "N = 3"]
    reduced = types.SimpleNamespace(spec=grid_design.spec, polytope=Polytope.build(
        "reduced", 2, grid_design.polytope.h_min, grid_design.polytope.h_max))
    assert "N = 2 (design)" in _labels(taylor_error_figure(reduced, orders=(1, 2, 3), num_periods=5))


def test_header_says_the_taylor_order_macro_is_unused_by_a_grid(grid_design, tmp_path):
    emit_c(grid_design.controller, tmp_path, prefix="t_pendulum", signals=grid_design.spec.signals)
    define = next(line for line in (tmp_path / "t_pendulum.h").read_text().splitlines()
                  if "_TAYLOR_ORDER" in line and line.startswith("#define"))
    assert "unused: a grid has no Taylor model" in define
