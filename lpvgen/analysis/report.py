"""``lpvgen report``: the report folder of a design (paper §V, Figs. 5-8, summary.md, claims.json).

Everything is written into a temporary folder beside the target, which is then renamed to it.
"""

import json
import logging
import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from .. import progress
from ..errors import SpecError
from .claims import measure_claims
from .closed_loop import require_tracking, untracked_outputs
from .figures import reference_text, response_figure, sensitivity_figure, taylor_error_figure
from .frequency import frequency_table
from .scenarios import Scenarios, run_scenarios
from .summary import summary_markdown

log = logging.getLogger(__name__)

#: The files :func:`write_report` writes; an existing output folder may hold nothing else.
REPORT_FILES = ("fig5_taylor_error.png", "fig6_sensitivities.png", "fig7_sine_period.png",
                "fig8_square_period.png", "summary.md", "claims.json")


def check_output_folder(outdir: Path, allowed: Sequence[str] = REPORT_FILES, what: str = "a report") -> None:
    """Raise SpecError unless ``outdir`` can hold ``allowed`` files (new, empty, or holding only those)."""
    outdir = Path(outdir)
    parent = outdir.parent if str(outdir.parent) else Path(".")
    if not parent.is_dir():
        raise SpecError(f"-o {outdir}: the parent folder {parent} does not exist; create it or "
                        "choose another -o")
    if outdir.exists():
        if not outdir.is_dir():
            raise SpecError(f"-o {outdir}: exists and is not a folder; choose another -o")
        foreign = sorted(entry.name for entry in outdir.iterdir() if entry.name not in allowed)
        if foreign:
            listed = ", ".join(foreign[:3]) + (", …" if len(foreign) > 3 else "")
            raise SpecError(f"-o {outdir}: holds files that are not part of {what} ({listed}); "
                            "choose a new or empty folder")


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def replace_folder(new: Path, outdir: Path) -> None:
    """Move ``new`` to ``outdir``; an existing report folder is swapped out, then removed."""
    if not outdir.exists():
        new.rename(outdir)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.old.", dir=outdir.parent))
    old.rmdir()
    outdir.rename(old)
    try:
        new.rename(outdir)
    except BaseException:
        old.rename(outdir)
        raise
    shutil.rmtree(old, ignore_errors=True)


def write_report(design, outdir: str | os.PathLike, scenarios: Scenarios | None = None,
                 claims: dict | None = None, dpi: int = 100, workers: int | None = None) -> dict:
    """Write the report folder: Figs. 5-8, ``summary.md`` and ``claims.json``, atomically.

    Everything is written into a temporary folder beside ``outdir``, which is then renamed to it.
    An existing ``outdir`` is replaced only if it holds nothing but report files.

    Parameters
    ----------
    design : Design
        A tracking design.
    outdir : path
        The report folder.
    scenarios : Scenarios, optional
        Runs from :func:`run_scenarios` (made here if not given).
    claims : dict, optional
        From :func:`measure_claims` on the same scenarios (made here if not given).
    dpi : int
        Resolution of the PNGs.
    workers : int, optional
        Processes for the simulations.

    Returns
    -------
    dict
        The measured claims.
    """
    from ..augment import build_augmented_plant

    require_tracking(design, "the report")
    outdir = Path(outdir)
    check_output_folder(outdir)
    start = time.perf_counter()
    scenarios = scenarios or run_scenarios(design, workers=workers)
    progress.stage_done("report simulations", time.perf_counter() - start)
    start = time.perf_counter()
    claims = claims or measure_claims(design, scenarios)
    progress.stage_done("report claims", time.perf_counter() - start)
    augmented = build_augmented_plant(design.spec)
    settings = scenarios.settings
    outputs = untracked_outputs(design)
    parent = outdir.parent if str(outdir.parent) else Path(".")
    temporary = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.", dir=parent))
    temporary.chmod(0o777 & ~_umask())  # mkdtemp makes it 0700; the report is an ordinary folder
    try:
        log.info("drawing the figures into %s", temporary)
        start = time.perf_counter()
        reference = reference_text(design, settings.amplitude)
        figures = {
            "fig5_taylor_error.png": taylor_error_figure(design),
            "fig6_sensitivities.png": sensitivity_figure(design, augmented=augmented),
            "fig7_sine_period.png": response_figure(
                scenarios.runs["sine"], f"Fig. 7 — {scenarios.plant_kind} plant, sinusoidal "
                f"period ({settings.sine_omega:g} rad/s), {reference}", outputs),
            "fig8_square_period.png": response_figure(
                scenarios.runs["square"], f"Fig. 8 — {scenarios.plant_kind} plant, square "
                f"period ({settings.square_period_s:g} s), {reference}", outputs),
        }
        for name, figure in figures.items():
            figure.savefig(temporary / name, format="png", dpi=dpi)
        progress.stage_done("report figures", time.perf_counter() - start)
        rows = frequency_table(design, augmented)
        (temporary / "summary.md").write_text(summary_markdown(design, claims, rows), encoding="utf-8")
        (temporary / "claims.json").write_text(json.dumps({"claims": claims, "frequency": rows}, indent=1)
                                               + "\n", encoding="utf-8")
        replace_folder(temporary, outdir)
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise
    return claims
