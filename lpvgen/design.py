"""The design pipeline and its artifact ``design.json`` (ARCHITECTURE.md).

spec → augmented plant → LMIs (γ_opt, back-off) → vertex controllers → certificate → :class:`Design`.
A design that fails its certificate is never returned: :class:`NotCertifiedError` is raised instead.
"""

import functools
import hashlib
import json
import logging
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .augment import AugmentedPlant, build_augmented_plant
from .conditioning import data_conditioning
from .controller import LPVController, VertexMatrices
from .errors import InfeasibleError, NotCertifiedError, SpecError
from .failure import synthesis_failure
from .gamma_bisection import synthesise_or_bisect
from .lmi import LmiOptions
from .lti_bound import gamma_bracket
from .polytope import Polytope
from .reconstruct import balanced_realisation, implemented_controller, reconstruct
from .spec import Spec, parse_spec
from .verify import Certificate, LyapunovData, certify

log = logging.getLogger(__name__)

#: Version of the design.json format.
FORMAT_VERSION = 1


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
    gamma : dict
        ``optimal`` (solver), ``optimal_verified``, ``backoff`` and ``certified``.
    lyapunov : LyapunovData
        The Lyapunov pair the certificate uses.
    solver : dict
        Solver name, options and one report per solve.
    certificate : dict
        The certificate summary (:meth:`Certificate.as_dict`).
    timings : dict
        Wall time per stage (s).
    lpvgen_version : str
        Version that made the design.
    """

    spec: Spec
    controller: LPVController
    synthesis_controller: LPVController
    gamma: dict
    lyapunov: LyapunovData
    solver: dict
    certificate: dict
    timings: dict = field(default_factory=dict)
    lpvgen_version: str = __version__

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
        """The JSON-ready content of ``design.json``."""
        poly = self.polytope
        return {
            "format": FORMAT_VERSION,
            "lpvgen_version": self.lpvgen_version,
            "name": self.name,
            "spec": self.spec.source,
            "spec_sha256": self.spec.sha256,
            "sampling": {"h_min": poly.h_min, "h_max": poly.h_max, "h0": poly.h0,
                         "taylor_order": poly.order, "polytope": poly.kind},
            "vertices": poly.vertices.tolist(),
            "controller": _controller_dict(self.controller),
            "synthesis_controller": _controller_dict(self.synthesis_controller),
            "gamma": dict(self.gamma),
            "lyapunov": {"h_scale": self.lyapunov.h_scale, "transform": self.lyapunov.transform.tolist(),
                         "R_hat": self.lyapunov.R_hat.tolist(), "S_hat": self.lyapunov.S_hat.tolist()},
            "solver": self.solver,
            "certificate": self.certificate,
            "timings": self.timings,
        }

    def dumps(self) -> str:
        """``design.json`` as text: floats by ``repr``, key order fixed, so it is deterministic."""
        return json.dumps(self.to_dict(), indent=1, allow_nan=True) + "\n"

    def save(self, path: str | Path) -> Path:
        """Write ``design.json`` atomically (temporary file, then rename)."""
        return write_atomically(Path(path), self.dumps())

    @classmethod
    def loads(cls, text: str, origin: str = "design.json") -> "Design":
        """Read a design from its JSON text, checking the format, the spec and its hash."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise SpecError(f"{origin}: not valid JSON ({error.msg} at line {error.lineno}); "
                            "re-run `lpvgen design`") from None
        if not isinstance(data, dict):
            raise SpecError(f"{origin}: not a design file (expected a JSON object)")
        version = data.get("format")
        if version != FORMAT_VERSION:
            raise SpecError(f"{origin}: format {version!r} is not supported (this lpvgen reads format "
                            f"{FORMAT_VERSION}); re-run `lpvgen design` on its spec")
        try:
            source = data["spec"]
            digest = hashlib.sha256(source.encode("utf-8")).hexdigest()
            if digest != data["spec_sha256"]:
                raise SpecError(f"{origin}: spec_sha256 does not match the embedded spec (the file was "
                                "edited); re-run `lpvgen design`")
            spec = parse_spec(source, f"{origin}:spec")
            sampling = data["sampling"]
            polytope = Polytope.build(sampling["polytope"], int(sampling["taylor_order"]),
                                      float(sampling["h_min"]), float(sampling["h_max"]),
                                      float(sampling["h0"]))
            if not np.array_equal(polytope.vertices, np.array(data["vertices"], dtype=float)):
                raise SpecError(f"{origin}: vertices do not match the sampling section")
            lyap = data["lyapunov"]
            return cls(
                spec=spec,
                controller=_controller_from(data["controller"], polytope, origin, "controller"),
                synthesis_controller=_controller_from(data["synthesis_controller"], polytope, origin,
                                                      "synthesis_controller"),
                gamma={k: float(v) for k, v in data["gamma"].items()},
                lyapunov=LyapunovData(float(lyap["h_scale"]), np.array(lyap["transform"], dtype=float),
                                      np.array(lyap["R_hat"], dtype=float),
                                      np.array(lyap["S_hat"], dtype=float)),
                solver=data["solver"], certificate=data["certificate"],
                timings=data.get("timings", {}), lpvgen_version=data.get("lpvgen_version", "?"),
            )
        except SpecError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            raise SpecError(f"{origin}: corrupt design file ({type(error).__name__}: {error}); "
                            "re-run `lpvgen design`") from None

    @classmethod
    def load(cls, path: str | Path) -> "Design":
        """Read ``design.json`` from ``path``."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise SpecError(f"{path}: no such design file") from None
        except (OSError, UnicodeDecodeError) as error:
            raise SpecError(f"{path}: cannot read the design ({error})") from None
        return cls.loads(text, str(path))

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


def _controller_from(data: dict, polytope: Polytope, origin: str, key: str) -> LPVController:
    nx, ny, nu = int(data["nx"]), int(data["ny"]), int(data["nu"])
    vertices = []
    for i, v in enumerate(data["vertices"]):
        mats = [np.array(v[name], dtype=float).reshape(shape) for name, shape in
                (("A", (nx, nx)), ("B", (nx, ny)), ("C", (nu, nx)), ("D", (nu, ny)))]
        if not all(np.all(np.isfinite(m)) for m in mats):
            raise SpecError(f"{origin}: {key}.vertices[{i}] has NaN or inf entries; re-run `lpvgen design`")
        vertices.append(VertexMatrices(*mats))
    if len(vertices) != polytope.num_vertices:
        raise SpecError(f"{origin}: {key} has {len(vertices)} vertices, the polytope {polytope.num_vertices}")
    return LPVController(polytope, tuple(vertices), tuple(data["inputs"]), tuple(data["outputs"]))


def write_atomically(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise SpecError(f"{path}: the folder {folder} does not exist; create it or choose another -o")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as error:
        raise SpecError(f"{path}: cannot write here ({error.strerror}); choose another -o") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except OSError as error:
        Path(tmp).unlink(missing_ok=True)
        raise SpecError(f"{path}: cannot write ({error.strerror}); choose another -o") from None
    return path


def _solver_order(spec: Spec) -> tuple[str, ...]:
    order = [spec.synthesis.solver]
    for name in spec.synthesis.fallback_solvers:
        if name not in order:
            order.append(name)
    return tuple(order)


def design(spec: Spec, augmented: AugmentedPlant | None = None) -> Design:
    """Run the whole pipeline on a spec and return the certified design.

    Each solver (``synthesis.solver``, then ``synthesis.fallback_solvers``) is tried in turn; the
    first whose controller passes the certificate is used (a fallback is logged).

    Parameters
    ----------
    spec : Spec
        A validated specification.
    augmented : AugmentedPlant, optional
        A prebuilt augmented plant of this spec.

    Raises
    ------
    InfeasibleError
        No solver found a solution.
    NotCertifiedError
        Controllers were found but none passed the certificate.
    """
    timings: dict[str, float] = {}
    start = time.perf_counter()
    augmented = augmented or build_augmented_plant(spec)
    timings["augment"] = time.perf_counter() - start
    bracket = functools.cache(lambda: gamma_bracket(augmented))  # LTI anchors, computed only if needed
    problems = []
    not_certified = None
    bound = spec.synthesis.lyapunov_bound
    # Each solver, at the spec's bound ρ, then 10ρ and ρ/10 if the reconstruction or the certificate
    # fails (a bound can be too tight for the reconstruction or too loose for the solver).
    attempts = [(solver, factor) for solver in _solver_order(spec) for factor in (1.0, 10.0, 0.1)]
    attempt = -1
    while attempt + 1 < len(attempts):
        attempt += 1
        solver, factor = attempts[attempt]
        options = LmiOptions(bound=bound * factor, backoff=spec.synthesis.backoff)
        try:
            t0 = time.perf_counter()
            solution = synthesise_or_bisect(augmented, (solver,), options, spec.synthesis.time_limit,
                                            lambda: bracket().lower)
            t1 = time.perf_counter()
            recon = reconstruct(solution, time_limit=spec.synthesis.time_limit)
            t2 = time.perf_counter()
        except InfeasibleError as error:
            problems.append(str(error))
            log.info("%s (bound ×%g): %s", solver, factor, error)
            if "no verified solution" in str(error):
                # the LMIs themselves failed: another bound will not help this solver
                attempts[attempt + 1:] = [a for a in attempts[attempt + 1:] if a[0] != solver]
            continue
        implemented, _ = balanced_realisation(implemented_controller(recon.vertex_controllers, augmented))
        lyapunov = LyapunovData(solution.delta_plant.h_scale, solution.delta_plant.transform,
                                solution.R_hat, solution.S_hat)
        cert: Certificate = certify(augmented, recon.vertex_controllers, implemented, lyapunov,
                                    max(recon.vertex_gammas), spec.synthesis.certificate_periods)
        t3 = time.perf_counter()
        if not cert.passed:
            not_certified = f"{solver}: {cert.failures[0]}"
            problems.append(not_certified)
            log.info("design with %s not certified: %s", solver, "; ".join(cert.failures))
            continue
        if solver != spec.synthesis.solver:
            log.warning("primary solver %s failed; fallback %s certified", spec.synthesis.solver, solver)
        elif factor != 1.0:
            log.warning("certified with the Lyapunov bound %.3g instead of %.3g", options.bound, bound)
        stage_time = {r.stage: r.wall_time for r in solution.reports}
        timings.update({"lmi": stage_time.get("presolve", 0.0) + stage_time.get("gamma", 0.0),
                        "backoff": stage_time.get("backoff", 0.0),
                        "synthesis_total": t1 - t0, "reconstruct": t2 - t1, "certificate": t3 - t2})
        return Design(
            spec=spec,
            controller=LPVController(augmented.polytope, implemented, augmented.y_names, augmented.u_names),
            synthesis_controller=LPVController(
                augmented.polytope, recon.vertex_controllers, augmented.y_names,
                tuple(f"{u}_cmd" for u in augmented.u_names)),
            gamma={"optimal": solution.gamma_opt, "optimal_verified": solution.gamma_opt_verified,
                   "backoff": solution.gamma_backoff, "certified": cert.gamma_certified},
            lyapunov=lyapunov,
            solver={"name": solver, "fallback_used": solver != spec.synthesis.solver,
                    "options": {"lyapunov_bound": options.bound, "lyapunov_bound_used": solution.bound,
                                "presolve_bound": options.presolve_bound,
                                "backoff": options.backoff, "margin": options.margin},
                    "coupling_margin": solution.coupling_margin,
                    "vertex_gammas": list(recon.vertex_gammas),
                    "reports": [r.as_dict() for r in solution.reports + recon.reports]},
            certificate=cert.as_dict(), timings=timings,
        )
    if not_certified is not None:
        raise NotCertifiedError(f"no certified controller ({not_certified}); raise sampling.taylor_order "
                                "or narrow the period range")
    raise synthesis_failure(problems, bracket(), data_conditioning(augmented), _solver_order(spec),
                            tuple(bound * f for f in (10.0, 1.0, 0.1, 0.01, 0.001)))
