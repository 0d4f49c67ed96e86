"""``lpvgen report``: the report folder of a design (paper §V, Figs. 5-8, summary.md, claims.json).

The files are written by :func:`lpvgen.runtime.outputs.write_folder`, under the rule of every lpvgen
output folder: lpvgen replaces only the files its manifest says it wrote (and that are
unchanged), refuses a folder with other files unless ``force`` (and even then touches none of
them), and never deletes anything.
"""

import io
import json
import logging
import os
import time
from pathlib import Path

from lpvgen.analysis.claims import measure_claims
from lpvgen.analysis.closed_loop import require_tracking, untracked_outputs
from lpvgen.analysis.figures import reference_text, response_figure, sensitivity_figure, taylor_error_figure
from lpvgen.analysis.frequency import frequency_table
from lpvgen.analysis.scenarios import Scenarios, run_scenarios
from lpvgen.analysis.summary import summary_markdown
from lpvgen.runtime import progress
from lpvgen.runtime.outputs import check_output_folder as check_folder
from lpvgen.runtime.outputs import write_folder

log = logging.getLogger(__name__)

#: The files :func:`write_report` writes (beside the folder's manifest).
REPORT_FILES = ("fig5_taylor_error.png", "fig6_sensitivities.png", "fig7_sine_period.png",
                "fig8_square_period.png", "summary.md", "claims.json")


def check_output_folder(outdir: str | os.PathLike, force: bool = False) -> Path:
    """Raise SpecError unless a report can be written into ``outdir`` (checked before the runs).

    See :func:`lpvgen.runtime.outputs.check_output_folder`.
    """
    return check_folder(outdir, REPORT_FILES, force=force)


def _png(figure, dpi: int) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def write_report(design, outdir: str | os.PathLike, scenarios: Scenarios | None = None,
                 claims: dict | None = None, dpi: int = 100, workers: int | None = None,
                 force: bool = False) -> dict:
    """Write the report folder: Figs. 5-8, ``summary.md`` and ``claims.json``, atomically.

    Through :func:`lpvgen.runtime.outputs.write_folder`: the folder is checked before the runs and
    written once everything is drawn; files that are not lpvgen's are never touched.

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
    force : bool, default False
        Also write into a folder that holds other files and no manifest (they are left alone).

    Returns
    -------
    dict
        The measured claims.
    """
    from lpvgen.synthesis.augment import build_augmented_plant

    require_tracking(design, "the report")
    outdir = Path(outdir)
    check_output_folder(outdir, force)
    start = time.perf_counter()
    scenarios = scenarios or run_scenarios(design, workers=workers)
    progress.stage_done("report simulations", time.perf_counter() - start)
    start = time.perf_counter()
    claims = claims or measure_claims(design, scenarios)
    progress.stage_done("report claims", time.perf_counter() - start)
    augmented = build_augmented_plant(design.spec)
    settings = scenarios.settings
    outputs = untracked_outputs(design)
    log.info("drawing the figures")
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
    files = {name: _png(figure, dpi) for name, figure in figures.items()}
    progress.stage_done("report figures", time.perf_counter() - start)
    rows = frequency_table(design, augmented)
    files["summary.md"] = summary_markdown(design, claims, rows).encode("utf-8")
    claims_text = json.dumps({"claims": claims, "frequency": rows}, indent=1) + "\n"
    files["claims.json"] = claims_text.encode("utf-8")
    write_folder(files, outdir, force=force)
    return claims
