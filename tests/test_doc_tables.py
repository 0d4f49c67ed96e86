"""The tables of README.md and docs/cosim.md are what the scripts print (γ table, claims, co-simulation).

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


def _module(path: Path):
    """The Python file at ``path``, imported."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _script(name: str):
    """examples/t_pendulum/<name>.py, imported."""
    return _module(ROOT / "examples" / "t_pendulum" / f"{name}.py")


def _reproduce():
    return _script("reproduce")


def _cells(line: str) -> list[str]:
    """A markdown table line's cells (an escaped ``\\|`` stays inside its cell)."""
    return [cell.strip() for cell in re.split(r"(?<!\\)\|", line.strip()[1:-1])]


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


def _claims_row(claim: str) -> list[float]:
    """The numbers of the README claims table's row that starts with ``claim``."""
    line = next(line for line in README.splitlines() if line.startswith(f"| {claim} |"))
    return [float(x) for x in re.findall(r"\d+\.\d+|\d+", _cells(line)[1])]


def test_the_readme_claims_table_is_the_committed_report_of_the_current_design():
    """The claims table is ``reproduce.py``'s examples/t_pendulum/figures/claims.json (rounded as printed),
    and that report is of the design the γ table shows (its summary.md names the same γ_certified)."""
    import json

    figures = ROOT / "examples" / "t_pendulum" / "figures"
    claims = json.loads((figures / "claims.json").read_text())["claims"]
    st, bw, sw, stab = claims["settling"], claims["bandwidth"], claims["switching"], claims["stability"]
    settling = _claims_row("settling time grows with h")
    assert settling == [round(st["at_h_min_s"], 2), 1, round(st["at_h_max_s"], 2), 3, round(st["ratio"], 2), 3,
                        round(st["linear_ratio"], 2)]
    bandwidth = _claims_row("S_e bandwidth ∝ 1/h")
    assert bandwidth[:5] == [round(bw["at_h_min_rad_s"], 3), 1, round(bw["at_h_max_rad_s"], 3), 3,
                             round(bw["ratio"], 2)]
    switching = _claims_row("no abrupt transient at 1 → 3 → 1 ms switches")
    assert switching[-2:] == [round(sw["max_du_at_switch"], 4), round(sw["max_du_elsewhere"], 4)]
    stable = _claims_row("stable for 60 s under sine / square / random periods")
    assert stable == [round(stab[p]["max_abs_tracked"], 3) for p in ("sine", "square", "random")] + [
        round(stab[p]["max_abs_u"], 2) for p in ("sine", "square", "random")]
    reduced_2 = next(row for row in readme_table() if row[:2] == ["reduced", "2"])
    assert f"γ_certified = {reduced_2[5]} " in (figures / "summary.md").read_text()


def _table_at(text: str, header: str) -> list[str]:
    """The markdown table of ``text`` whose header line is ``header``: its lines, header first."""
    lines = text.splitlines()
    start = lines.index(header)
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return lines[start:end]


def test_the_cosim_tables_are_the_committed_runs():
    """README.md's and docs/cosim.md's co-simulation tables are ``cosim_table.py``'s print of the committed
    metrics.json files (each an ``lpvgen cosim`` output byte for byte: ``cosim_table.py --run`` writes them)."""
    tables = _script("cosim_table")
    assert _table_at(README, tables.readme_table()[0]) == tables.readme_table()
    docs = (ROOT / "docs" / "cosim.md").read_text(encoding="utf-8")
    assert _table_at(docs, tables.docs_table()[0]) == tables.docs_table()
    for seed in tables.SEEDS:
        assert set(tables.controllers(seed)) == {"lpv", "fixed_hmin", "fixed_hmax"}


def _benchmark(name: str):
    """benchmarks/<name>.py, imported."""
    return _module(ROOT / "benchmarks" / f"{name}.py")


@pytest.mark.parametrize("record", ["unit_invariance.jsonl", "unit_invariance_grid.jsonl"])
def test_the_unit_invariance_tables_are_the_committed_runs(record):
    """docs/units.md's unit-invariance tables and their summary lines are ``unit_invariance.py --table``'s
    print of benchmarks/records/<record>, the JSON lines its run wrote (``--json``): each table is the
    first one after the command that prints it."""
    printed = _benchmark("unit_invariance").table(ROOT / "benchmarks" / "records" / record)
    table, _, summary = printed.partition("\n\n")
    docs = (ROOT / "docs" / "units.md").read_text(encoding="utf-8")
    after = docs[docs.index(f"--table benchmarks/records/{record}"):]
    lines = table.splitlines()
    assert _table_at(after, lines[0]) == lines
    assert summary.strip() in after


def test_the_rate_curve_table_is_the_committed_run():
    """docs/lyapunov.md's ν-curve table is ``pd_lyapunov.py --rate-table``'s print of
    benchmarks/records/pd_rates.jsonl, the JSON lines its ``--rates`` run wrote."""
    module = _benchmark("pd_lyapunov")
    printed = module.rate_table(module._records(ROOT / "benchmarks" / "records" / "pd_rates.jsonl")).splitlines()
    docs = (ROOT / "docs" / "lyapunov.md").read_text(encoding="utf-8")
    assert _table_at(docs, printed[0]) == printed
