"""README.md's γ table and its reduced-vs-full line are what ``reproduce.py --table`` prints.

The README names the OpenBLAS kernel its table was made with. On that kernel, under the
constraints.txt versions, every printed digit must agree (the property: the README shows the script's
output). On another kernel the digits of this singular problem move with the rounding of the solver's
input (README.md: ±2e-4 on γ_opt between kernels, 5e-4 on γ_certified), so they must agree to 1e-3
relative, the documented kernel spread with margin. The solve times are not compared (a machine's load).
"""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
HEADER = "| polytope | N | vertices | γ_opt | Taylor vertices | γ_certified | paper γ_opt | solve (s) |"
#: Relative agreement of a γ on another BLAS kernel than the README's (its documented spread: 5e-4).
KERNEL_SPREAD = 1e-3


def _reproduce():
    spec = importlib.util.spec_from_file_location("reproduce_table", ROOT / "examples" / "t_pendulum" / "reproduce.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def readme_table() -> list[list[str]]:
    """The README γ table's rows, as cells."""
    lines = README.splitlines()
    start = lines.index(HEADER) + 2
    end = next(i for i in range(start, len(lines)) if not lines[i].startswith("|"))
    return [_cells(line) for line in lines[start:end]]


def blas_kernel() -> str | None:
    """The OpenBLAS kernel numpy runs on (threadpoolctl), or None."""
    from threadpoolctl import threadpool_info

    return next((info.get("architecture") for info in threadpool_info() if info.get("internal_api") == "openblas"),
                None)


def _agree(readme: str, printed: str, exact: bool) -> bool:
    return readme == printed if exact else float(readme) == pytest.approx(float(printed), rel=KERNEL_SPREAD)


@pytest.fixture(scope="module")
def rows():
    return _reproduce().variant_designs()[0]


def test_the_readme_gamma_table_is_the_scripts_output(rows):
    made_with = re.search(r"made with OpenBLAS's (\w+) kernel", README)
    assert made_with, "README.md must name the OpenBLAS kernel its γ table was made with"
    exact = blas_kernel() == made_with.group(1)
    printed = [_cells(line) for line in _reproduce().markdown_table(rows).splitlines()[2:]]
    table = readme_table()
    assert len(table) == len(printed)
    for mine, theirs in zip(printed, table, strict=True):
        assert mine[:3] == theirs[:3] and mine[6] == theirs[6], (mine, theirs)  # kind, N, vertices, paper
        for column in (3, 4, 5):  # γ_opt, Taylor vertices, γ_certified
            assert _agree(theirs[column], mine[column], exact), (HEADER.split("|")[column + 1], mine, theirs)


def test_the_readme_reduced_against_full_line_is_the_scripts_output(rows):
    line = re.search(r"Reduced vs full γ_opt: ([−+-]?[\d.]+) % at N = 2 and ([−+-]?[\d.]+) % at N = 4", README)
    assert line, "README.md's 'Reduced vs full γ_opt' line"
    exact = blas_kernel() == re.search(r"made with OpenBLAS's (\w+) kernel", README).group(1)
    ours = {(r["N"], r["polytope"]): r["gamma_opt"] for r in rows}
    for order, text in zip((2, 4), line.groups(), strict=True):
        change = 100 * (ours[(order, "reduced")] / ours[(order, "full")] - 1)
        readme = float(text.replace("−", "-"))
        if exact:
            assert f"{readme:+.3f}" == f"{change:+.3f}", order
        else:  # a difference of two γ_opt, each within the kernel spread
            assert readme == pytest.approx(change, abs=200 * KERNEL_SPREAD), order
