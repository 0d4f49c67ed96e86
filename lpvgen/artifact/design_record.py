"""The design artifact: :class:`Design` and its file ``design.json`` (without the pipeline).

Kept apart from :mod:`lpvgen.pipeline.design` (the pipeline that makes one) so that the commands
that only read a design (emit, simulate, report) do not import the synthesis (emit's import time).
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

from lpvgen.artifact.design_file import (
    FORMAT_VERSION,
    UNIT_FREE_STATES,
    integrity_hash,
    read_capped,
    read_design,
)
from lpvgen.certificate.results import CertificateSummary, GammaResult, SolverRecord
from lpvgen.certificate.saturation_certificate import SaturationCheck
from lpvgen.certificate.verify import LyapunovData
from lpvgen.runtime.outputs import write_text_atomic
from lpvgen.runtime.version import __version__
from lpvgen.spec.document import Spec
from lpvgen.synthesis.antiwindup import AntiWindup
from lpvgen.synthesis.controller import LPVController
from lpvgen.synthesis.polytope import Polytope

#: Largest design.json read (a full box of order 10 with a 20-state controller is ~40 MB).
MAX_DESIGN_BYTES = 128 * 1024 * 1024


@dataclass(frozen=True, eq=False)
class Design:
    """A certified design: the artifact that is saved, verified, simulated and emitted.

    Attributes
    ----------
    spec : Spec
        The specification, with its verbatim text.
    controller : LPVController
        The implemented controller (K followed by the input filter): ``[r; y] → u``.
    synthesis_controller : LPVController
        The raw vertex controllers K_i of the synthesis.
    gamma : GammaResult
        ``optimal`` (solver), ``optimal_verified``, ``backoff``, ``taylor_vertices`` (the LMI at the
        Taylor vertices), ``certified`` (the exact sampled plant under arbitrary switching, the
        guarantee), ``frozen_loop_norm`` (the largest frozen-period H∞ norm of the designed loop: no
        certificate of this controller can be below it), ``frozen_loop_gap``
        (``certified / frozen_loop_norm − 1``), ``exact_grid`` and ``lti_optimum`` (the best LTI
        controller at the worst period; see :class:`~lpvgen.certificate.results.GammaResult`).
    lyapunov : LyapunovData
        The Lyapunov pair the certificate uses.
    solver : SolverRecord
        Solver name, options and one report per solve.
    certificate : CertificateSummary
        The certificate summary (:meth:`Certificate.summary`).
    timings : dict
        Wall time per stage (s); ``solver`` is the sum of the solve times the solver itself reported
        for the SDPs of the certified attempt (the exact certificate's fresh-Lyapunov SDP included),
        ``total`` the wall time of the whole ``design()``.
    lpvgen_version : str
        Version that made the design.
    anti_windup : AntiWindup or None
        With ``problem.anti_windup = "static"``: the gain E (also in ``controller``) and the region ℰ
        it is proved with (docs/antiwindup.md).
    saturation : SaturationCheck or None
        The numpy re-check of that region, with what it certifies.
    """

    spec: Spec
    controller: LPVController
    synthesis_controller: LPVController
    gamma: GammaResult
    lyapunov: LyapunovData
    solver: SolverRecord
    certificate: CertificateSummary
    timings: dict = field(default_factory=dict)
    lpvgen_version: str = __version__
    anti_windup: AntiWindup | None = None
    saturation: SaturationCheck | None = None

    @property
    def name(self) -> str:
        """The design name (C prefix)."""
        return self.spec.name

    @property
    def polytope(self) -> Polytope:
        """The parameter polytope."""
        return self.controller.polytope

    # ------------------------------------------------------------------------------ artifact
    def to_dict(self) -> dict:
        """The JSON-ready content of ``design.json``, with its ``integrity`` hash last.

        The period range, Taylor order and polytope are not stored: they are read from the
        embedded spec, their one source (:meth:`loads` rebuilds the polytope from it); only with
        ``taylor_order = "auto"`` is the order chosen stored, as ``auto_taylor_order``, and with
        ``polytope = "grid"`` or ``"auto"`` the kind kept and the grid's periods (it may have been
        refined), as ``polytope = {"kind": …, "grid_periods": …}``. ``switching`` states the class of
        period sequences the guarantee is for (:class:`~lpvgen.spec.switching.SwitchingClass`, from the
        spec's ``max_rate`` and ``dwell``).
        """
        data = {
            "format": FORMAT_VERSION,
            "lpvgen_version": self.lpvgen_version,
            "name": self.name,
            "spec": self.spec.source,
            "spec_sha256": self.spec.sha256,
            "controller": _controller_dict(self.controller),
            "synthesis_controller": _controller_dict(self.synthesis_controller),
            "gamma": self.gamma.to_dict(),
            "lyapunov": {"h_scale": self.lyapunov.h_scale, "transform": self.lyapunov.transform.tolist(),
                         "R_hat": self.lyapunov.R_hat.tolist(), "S_hat": self.lyapunov.S_hat.tolist(),
                         "exact": None if self.lyapunov.exact is None else self.lyapunov.exact.tolist(),
                         "plant_states": UNIT_FREE_STATES},
            "solver": self.solver.to_dict(),
            "certificate": self.certificate.to_dict(),
            "timings": self.timings,
        }
        if self.lyapunov.parameter_dependent is not None:  # absent otherwise: those files are as before
            data["lyapunov"]["parameter_dependent"] = [X.tolist() for X in self.lyapunov.parameter_dependent]
        if self.spec.sampling.auto_order:  # taylor_order = "auto" in the spec: the N it chose
            data["auto_taylor_order"] = self.polytope.order
        if self.anti_windup is not None:  # absent without anti-windup: those files are as before
            data["anti_windup"] = {**self.anti_windup.to_dict(),
                                   "check": None if self.saturation is None else self.saturation.to_dict()}
        sampling = self.spec.sampling
        # the kind "auto" kept, the grid's (refined) periods; a reduced simplex of a spec that names no
        # polytope is written without it, as before the default was the grid (and read so)
        if sampling.auto_polytope or self.polytope.kind == "grid":
            data["polytope"] = {"kind": self.polytope.kind}
            if self.polytope.kind == "grid":
                data["polytope"]["grid_periods"] = self.polytope.num_vertices
        # the switching class the guarantee is for (the spec's max_rate, dwell); a file without it is
        # one written before the class could be declared: arbitrary switching
        data["switching"] = self.spec.sampling.switching.to_dict()
        data["integrity"] = integrity_hash(json.loads(json.dumps(data, allow_nan=True)))
        return data

    def dumps(self) -> str:
        """``design.json`` as text: floats by ``repr``, key order fixed, so it is deterministic."""
        return json.dumps(self.to_dict(), indent=1, allow_nan=True) + "\n"

    def save(self, path: str | Path) -> Path:
        """Write ``design.json`` atomically (see :func:`~lpvgen.runtime.outputs.write_text_atomic`)."""
        return write_text_atomic(path, self.dumps())

    @classmethod
    def loads(cls, text: str, origin: str = "design.json") -> "Design":
        """Read a design from its JSON text, checking every field where it is read.

        The integrity hash and the spec's sha256 must match (an edited file is refused), the
        polytope and period range come from the embedded spec, and every number, shape and name
        is range-checked against the spec's augmented plant, so that a hand-made file gives one
        :class:`SpecError` naming the field, never a traceback.

        Raises
        ------
        SpecError
            On anything that is not a design file this lpvgen wrote.
        """
        return read_design(cls, text, origin)

    @classmethod
    def load(cls, path: str | Path) -> "Design":
        """Read ``design.json`` from ``path`` (at most :data:`MAX_DESIGN_BYTES`, a regular file)."""
        return cls.loads(read_capped(Path(path), MAX_DESIGN_BYTES, "design"), str(path))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Design) and self.dumps() == other.dumps()

    __hash__ = None  # type: ignore[assignment]


def _controller_dict(controller: LPVController) -> dict:
    return {
        "inputs": list(controller.input_names), "outputs": list(controller.output_names),
        "nx": controller.nx, "ny": controller.ny, "nu": controller.nu,
        "vertices": [{name: getattr(v, name).tolist() for name in ("A", "B", "C", "D")}
                     for v in controller.vertices],
    }
