"""Reading ``design.json``: size cap, integrity hash, and a range check of every field where it is read.

A design file decides the C that ``lpvgen emit`` writes, so nothing in it is trusted:

* at most a fixed number of bytes is read, from a regular file (not ``/dev/zero``);
* JSON too deeply nested is refused (no RecursionError);
* the ``integrity`` sha256 (canonical JSON of everything else, :func:`lpvgen.pipeline.design.integrity_hash`)
  and the spec's sha256 must match: an edited file is refused;
* the polytope and the period range are rebuilt from the embedded spec, never from a copy;
* every count, matrix shape, number and name is checked against the spec's augmented plant;
* keys renamed since a file was written (``gamma.lti_lower_bound`` → ``gamma.frozen_loop_norm``, ...,
  the ``_RENAMED`` of :mod:`lpvgen.certificate.results`) are read under their new name, after the
  integrity check (the hash is over the file as written).

Each failure is one :class:`~lpvgen.runtime.errors.SpecError` naming the file and the field.
"""

import collections.abc
import dataclasses
import hashlib
import json
import math
import types
import typing
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from lpvgen.certificate.results import CertificateSummary, GammaResult, SolverRecord
from lpvgen.certificate.saturation_certificate import SaturationCheck
from lpvgen.certificate.verify import LyapunovData
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import MAX_TAYLOR_ORDER, parse_spec
from lpvgen.spec.limits import MAX_GRID_PERIODS, MIN_GRID_PERIODS
from lpvgen.synthesis.antiwindup import AntiWindup
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.controller import LPVController, VertexMatrices
from lpvgen.synthesis.polytope import Polytope

#: Longest name or version string accepted from a design file (they reach C comments).
MAX_TEXT_LENGTH = 256
#: Largest magnitude of a matrix entry or a γ: far above any design lpvgen makes (the pendulum's
#: largest entry is 3.5e4), and small enough that products of a few matrices stay finite in the
#: certificate (1e308 entries made verify overflow into a traceback).
MAX_MAGNITUDE = 1e15
#: Range of the δ scale of the Lyapunov pair (the certificate divides by it).
H_SCALE_RANGE = (1e-12, 1e6)
#: Largest condition number accepted for the similarity T and the Lyapunov pair R̂, Ŝ (the
#: pendulum's are ~1e3; the certificate inverts T and takes square roots of R̂ and Ŝ).
MAX_CONDITION = 1e12
_RERUN = "re-run `lpvgen design`"
#: ``lyapunov.plant_states`` of design.json: its transform maps the unit-free plant states
#: (:func:`lpvgen.synthesis.augment.unit_free`). A file without the key maps the user's states.
UNIT_FREE_STATES = "unit_free"


#: Version of the design.json format.
FORMAT_VERSION = 1


def integrity_hash(data: dict) -> str:
    """sha256 of everything in ``data`` but ``integrity``, as canonical JSON (sorted keys, no spaces)."""
    body = {key: value for key, value in data.items() if key != "integrity"}
    canonical = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=True, ensure_ascii=True)
    return hashlib.sha256(canonical.encode("ascii")).hexdigest()


def read_capped(path: Path, max_bytes: int, what: str) -> str:
    """The UTF-8 text of the regular file ``path``, refusing more than ``max_bytes`` bytes.

    Parameters
    ----------
    path : Path
        The file.
    max_bytes : int
        The cap; at most ``max_bytes + 1`` bytes are ever read.
    what : str
        What the file is (``"design"``, ``"spec"``), for the messages.

    Returns
    -------
    str
        The text.

    Raises
    ------
    SpecError
        If the file is missing, not a regular file, larger than the cap, unreadable or not UTF-8.

    """
    try:
        if not path.is_file():
            if not path.exists():
                raise SpecError(f"{path}: no such {what} file")
            raise SpecError(f"{path}: not a regular file; give the path of a {what} file")
        with path.open("rb") as handle:
            raw = handle.read(max_bytes + 1)
    except OSError as error:
        raise SpecError(f"{path}: cannot read the {what} ({error.strerror or error})") from None
    if len(raw) > max_bytes:
        raise SpecError(f"{path}: larger than {max_bytes} bytes, not a {what} file lpvgen wrote")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise SpecError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start}); "
                        f"give a {what} file") from None


class _Fields:
    """Typed, range-checked access to one JSON object of a design file."""

    def __init__(self, data: Any, path: str, origin: str):
        self.origin, self.path = origin, path
        if not isinstance(data, dict):
            raise self.error(path, f"expected a JSON object, got {type(data).__name__}")
        self.data = data

    def error(self, field: str, what: str) -> SpecError:
        return SpecError(f"{self.origin}: {field}: {what}; {_RERUN}")

    def field(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def get(self, key: str) -> Any:
        if key not in self.data:
            raise self.error(self.field(key), "missing")
        return self.data[key]

    def object(self, key: str) -> "_Fields":
        return _Fields(self.get(key), self.field(key), self.origin)

    def integer(self, key: str, low: int, high: int) -> int:
        value = self.get(key)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            raise self.error(self.field(key), f"{_short(value)} is not an integer in [{low}, {high}]")
        return value

    def number(self, key: str, positive: bool = False,
               bounds: tuple[float, float] = (-MAX_MAGNITUDE, MAX_MAGNITUDE)) -> float:
        return _number(self.get(key), self.field(key), self, positive, bounds)

    def text(self, key: str) -> str:
        value = self.get(key)
        if not isinstance(value, str) or len(value) > MAX_TEXT_LENGTH:
            raise self.error(self.field(key), f"{_short(value)} is not a string of at most "
                             f"{MAX_TEXT_LENGTH} characters")
        return value

    def texts(self, key: str, count: int) -> tuple[str, ...]:
        value = self.get(key)
        if not isinstance(value, list) or len(value) != count or not all(
                isinstance(v, str) and len(v) <= MAX_TEXT_LENGTH for v in value):
            raise self.error(self.field(key), f"must be a list of {count} names")
        return tuple(value)

    def matrix(self, key: str, shape: tuple[int, int]) -> np.ndarray:
        value, field = self.get(key), self.field(key)
        try:
            array = np.array(value)
        except (ValueError, TypeError):  # ragged nesting
            raise self.error(field, f"is not a {shape[0]}x{shape[1]} matrix") from None
        if array.shape != shape or array.dtype.kind not in "iuf":
            raise self.error(field, f"is not a {shape[0]}x{shape[1]} matrix of numbers "
                             f"(shape {array.shape}, {array.dtype.kind!r} entries)")
        array = array.astype(float)
        if not np.all(np.isfinite(array)):
            raise self.error(field, "has NaN or inf entries")
        if np.any(np.abs(array) > MAX_MAGNITUDE):
            raise self.error(field, f"has entries beyond ±{MAX_MAGNITUDE:g}, which no lpvgen design has")
        return array


def _well_conditioned(fields: _Fields, key: str, n: int, positive_definite: bool) -> np.ndarray:
    """An n x n matrix, invertible (or symmetric positive definite) within :data:`MAX_CONDITION`."""
    matrix, field = fields.matrix(key, (n, n)), fields.field(key)
    if positive_definite:
        if np.max(np.abs(matrix - matrix.T)) > 1e-9 * np.max(np.abs(matrix)):
            raise fields.error(field, "is not symmetric")
        eigenvalues = np.linalg.eigvalsh(matrix)
        if not eigenvalues[0] > eigenvalues[-1] / MAX_CONDITION:
            low, high = eigenvalues[0], eigenvalues[-1]
            raise fields.error(field, f"is not positive definite within a condition number of "
                               f"{MAX_CONDITION:g} (eigenvalues {low:.3g} to {high:.3g})")
    else:
        singular = np.linalg.svd(matrix, compute_uv=False)
        if not singular[-1] > singular[0] / MAX_CONDITION:
            raise fields.error(field, f"is singular or has a condition number above {MAX_CONDITION:g}")
    return matrix


def _parameter_dependent(lyapunov: _Fields, polytope, size: int) -> tuple | None:
    """``lyapunov.parameter_dependent``: one positive definite matrix per grid period, or None if absent."""
    if "parameter_dependent" not in lyapunov.data:
        return None
    field, matrices = lyapunov.field("parameter_dependent"), lyapunov.data["parameter_dependent"]
    count = polytope.num_vertices
    if polytope.kind != "grid":
        raise lyapunov.error(field, "is present, but the design is not a grid design")
    if not isinstance(matrices, list) or len(matrices) != count:
        raise lyapunov.error(field, f"expected a list of {count} matrices (one per grid period)")
    items = _Fields({str(i): m for i, m in enumerate(matrices)}, field, lyapunov.origin)
    return tuple(_well_conditioned(items, str(i), size, positive_definite=True) for i in range(count))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _number(value: Any, field: str, fields: _Fields, positive: bool = False,
            bounds: tuple[float, float] = (-MAX_MAGNITUDE, MAX_MAGNITUDE)) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
            or (positive and value <= 0):
        raise fields.error(field, f"{_short(value)} is not a finite{' positive' if positive else ''} number")
    if not bounds[0] <= value <= bounds[1]:
        raise fields.error(field, f"{_short(value)} is outside [{bounds[0]:g}, {bounds[1]:g}]")
    return float(value)


def _parse_json(text: str, origin: str) -> dict:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise SpecError(f"{origin}: not valid JSON ({error.msg} at line {error.lineno}); {_RERUN}") from None
    except RecursionError:
        raise SpecError(f"{origin}: JSON nested too deeply, not a design file; {_RERUN}") from None
    except ValueError as error:  # e.g. an integer of more digits than Python converts
        raise SpecError(f"{origin}: not valid JSON ({error}); {_RERUN}") from None
    if not isinstance(data, dict):
        raise SpecError(f"{origin}: not a design file (expected a JSON object)")
    return data


def _controller(fields: _Fields, key: str, polytope: Polytope, shape: tuple[int, int, int]) -> LPVController:
    block = fields.object(key)
    dims = {}
    for name, expected in zip(("nx", "ny", "nu"), shape, strict=True):
        dims[name] = block.integer(name, 1, 100_000)
        if dims[name] != expected:
            raise block.error(block.field(name), f"is {dims[name]}, but the spec's augmented plant needs "
                              f"{expected}")
    nx, ny, nu = shape
    vertices_value = block.get("vertices")
    if not isinstance(vertices_value, list) or len(vertices_value) != polytope.num_vertices:
        count = len(vertices_value) if isinstance(vertices_value, list) else _short(vertices_value)
        raise block.error(block.field("vertices"), f"has {count} vertices, the spec's polytope "
                          f"{polytope.num_vertices}")
    vertices = []
    for i, vertex in enumerate(vertices_value):
        matrices = _Fields(vertex, block.field(f"vertices[{i}]"), fields.origin)
        shapes = (("A", (nx, nx)), ("B", (nx, ny)), ("C", (nu, nx)), ("D", (nu, ny)))
        vertices.append(VertexMatrices(*(matrices.matrix(name, size) for name, size in shapes)))
    return LPVController(polytope, tuple(vertices), block.texts("inputs", ny), block.texts("outputs", nu))


def read_design(cls: type, text: str, origin: str):
    """The :class:`~lpvgen.pipeline.design.Design` in ``text`` (``cls`` is that class); see the module doc."""
    data = _parse_json(text, origin)
    version = data.get("format")
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise SpecError(f"{origin}: format {_short(version)} is not supported (this lpvgen reads format "
                        f"{FORMAT_VERSION}); re-run `lpvgen design` on its spec")
    stored = data.get("integrity")
    if not isinstance(stored, str):
        raise SpecError(f"{origin}: no integrity hash (written by an older lpvgen, or edited); {_RERUN}")
    if stored != integrity_hash(data):
        raise SpecError(f"{origin}: integrity hash does not match the content (the file was edited); "
                        f"{_RERUN}")
    top = _Fields(data, "", origin)
    source = top.get("spec")
    if not isinstance(source, str):
        raise top.error("spec", "is not the spec text")
    if hashlib.sha256(source.encode("utf-8")).hexdigest() != top.get("spec_sha256"):
        raise SpecError(f"{origin}: spec_sha256 does not match the embedded spec (the file was edited); "
                        f"{_RERUN}")
    spec = parse_spec(source, f"{origin}:spec")
    if spec.sampling.auto_order:  # taylor_order = "auto": the order the design chose
        order = top.integer("auto_taylor_order", 1, MAX_TAYLOR_ORDER)
        spec = replace(spec, sampling=replace(spec.sampling, taylor_order=order))
    if "polytope" not in data and not spec.sampling.polytope_given:
        # written when the default polytope was the reduced simplex, which it then is
        spec = replace(spec, sampling=replace(spec.sampling, polytope="reduced"))
    elif "polytope" in data or spec.sampling.polytope in ("grid", "auto"):  # the kind kept, its periods
        spec = _chosen_polytope(top, spec)
    _check_switching(top, spec)
    if top.text("name") != spec.name:
        raise top.error("name", f"{_short(data['name'])} differs from the spec's name {spec.name!r}")
    augmented = build_augmented_plant(spec)
    polytope = augmented.polytope
    n, ny, nu = augmented.order, len(augmented.y_names), len(augmented.u_names)
    controller = _controller(top, "controller", polytope, (n + augmented.input_filter.order, ny, nu))
    controller = controller.with_output_limits(spec.signals.input_limits)  # the spec's actuator limits
    synthesis = _controller(top, "synthesis_controller", polytope, (n, ny, nu))
    gamma = _gamma(top.object("gamma"))
    lyapunov = top.object("lyapunov")
    exact = None
    if lyapunov.data.get("exact") is not None:  # the fresh matrix of the exact-plant certificate
        exact = _well_conditioned(lyapunov, "exact", 2 * n, positive_definite=True)
    lyap = LyapunovData(lyapunov.number("h_scale", positive=True, bounds=H_SCALE_RANGE),
                        _unit_free_transform(lyapunov, augmented),
                        _well_conditioned(lyapunov, "R_hat", n, positive_definite=True),
                        _well_conditioned(lyapunov, "S_hat", n, positive_definite=True), exact,
                        _parameter_dependent(lyapunov, polytope, 2 * n))
    solver_fields = top.object("solver")
    solver_fields.text("name")  # it reaches the C comments: a bounded string
    solver = _result(solver_fields, SolverRecord)
    certificate = _result(top.object("certificate"), CertificateSummary)
    timings = top.object("timings") if "timings" in data else _Fields({}, "timings", origin)
    anti_windup, saturation = None, None
    if spec.problem.anti_windup == "static":
        anti_windup, saturation = _anti_windup(top.object("anti_windup"), spec.plant.A.shape[0],
                                               controller.nx, controller.nu)
        controller = controller.with_anti_windup(anti_windup.E)
    elif "anti_windup" in data:
        raise top.error("anti_windup", "is present, but the spec's problem.anti_windup is \"none\"")
    return cls(spec=spec, controller=controller, synthesis_controller=synthesis, gamma=gamma,
               lyapunov=lyap, solver=solver, certificate=certificate, timings=timings.data,
               lpvgen_version=top.text("lpvgen_version"), anti_windup=anti_windup, saturation=saturation)


def _anti_windup(fields: _Fields, n: int, nc: int, nu: int) -> tuple[AntiWindup, SaturationCheck | None]:
    """The ``anti_windup`` object: E, the region P, G, T and its check, shapes and ranges checked."""
    if fields.text("kind") != "static":
        raise fields.error(fields.field("kind"), "is not \"static\"")
    N = n + nc
    P = _well_conditioned(fields, "P", N, positive_definite=True)
    periods = fields.get("periods")
    if not isinstance(periods, list) or not 1 <= len(periods) <= 10_000:
        raise fields.error(fields.field("periods"), "is not a list of periods")
    aw = AntiWindup(E=fields.matrix("E", (nc, nu)), P=P, G=fields.matrix("G", (nu, N)),
                    T=_vector(fields, "T", nu, positive=True),
                    limits=_vector(fields, "limits", nu, positive=True),
                    direction=_vector(fields, "direction", N),
                    periods=np.array([_number(v, fields.field("periods"), fields, positive=True)
                                      for v in periods]), **_contraction(fields, nc))
    check = fields.get("check")
    if check is None:
        return aw, None
    c = _Fields(check, fields.field("check"), fields.origin)
    holds = c.get("holds")
    if not isinstance(holds, bool):
        raise c.error(c.field("holds"), "is not true or false")
    contraction_margin = c.number("contraction_margin") if "contraction_margin" in c.data else None
    return aw, SaturationCheck(holds, c.number("decrease_margin"), c.number("region_margin"),
                               c.integer("periods", 1, 10_000_000), c.number("radius", positive=True),
                               c.number("reference_step", positive=True), contraction_margin)


def _contraction(fields: _Fields, nc: int) -> dict:
    """``anti_windup.contraction`` (optional): the metric of the controller's contraction and its decay."""
    if "contraction" not in fields.data:
        return {}
    c = fields.object("contraction")
    return {"metric": _well_conditioned(c, "metric", nc, positive_definite=True),
            "decay": c.number("decay", bounds=(0.0, 1.0))}


def _vector(fields: _Fields, key: str, size: int, positive: bool = False) -> np.ndarray:
    """A list of ``size`` numbers (each > 0 if ``positive``)."""
    values = fields.get(key)
    if not isinstance(values, list) or len(values) != size:
        raise fields.error(fields.field(key), f"is not a list of {size} numbers")
    return np.array([_number(v, fields.field(key), fields, positive) for v in values])


def _unit_free_transform(lyapunov: "_Fields", augmented) -> np.ndarray:
    """The stored transform, mapping the unit-free plant states the synthesis now works in.

    A file written before the plant's states were made unit-free (no ``plant_states`` key) maps the
    user's states ``x_user = diag(d) x``: its transform is ``blkdiag(diag(1/d), I)`` times the
    stored one, in the same Lyapunov coordinates.
    """
    n = augmented.order
    transform = _well_conditioned(lyapunov, "transform", n, positive_definite=False)
    marker = lyapunov.data.get("plant_states")
    if marker == UNIT_FREE_STATES:
        return transform
    if marker is not None:
        raise lyapunov.error(lyapunov.field("plant_states"),
                             f"is {_short(marker)}; this lpvgen writes {UNIT_FREE_STATES!r}")
    d = augmented.state_scaling
    moved = transform.copy()
    moved[:d.size] /= d[:, None]
    return moved


def _check_switching(top: "_Fields", spec) -> None:
    """``switching`` must state the spec's class; a file without it (written before it) is arbitrary."""
    declared = spec.sampling.switching.to_dict()
    if "switching" not in top.data:
        if declared["kind"] != "arbitrary":
            raise top.error("switching", "missing, but the spec declares sampling.max_rate or dwell")
        return
    record = top.object("switching")
    stored = {key: record.get(key) for key in declared}
    if stored != declared or set(record.data) != set(declared):
        words = ", ".join(f"{key} = {_short(value)}" for key, value in stored.items())
        raise record.error("switching", f"{words} is not the class of the spec's sampling.max_rate and "
                           f"dwell ({spec.sampling.switching.describe()})")


def _chosen_polytope(top: "_Fields", spec):
    """The spec with the polytope its design kept (``polytope``: ``kind``, for a grid ``grid_periods``)."""
    block = top.object("polytope")
    allowed = ("reduced", "grid") if spec.sampling.polytope == "auto" else (spec.sampling.polytope,)
    kind = block.text("kind")
    if kind not in allowed:
        raise block.error(block.field("kind"), f"is {_short(kind)}; the spec's polytope = "
                          f"{spec.sampling.polytope!r} gives {' or '.join(map(repr, allowed))}")
    periods = spec.sampling.grid_periods
    if kind == "grid":
        periods = block.integer("grid_periods", MIN_GRID_PERIODS, MAX_GRID_PERIODS)
    return replace(spec, sampling=replace(spec.sampling, polytope=kind, grid_periods=periods))


def _renamed(fields: _Fields, cls: type) -> _Fields:
    """``fields`` with the keys of an older file under their new names (``cls._RENAMED``), in place.

    A file with both names of one key is refused (an edit, or a merge of two files).
    """
    renamed = {}
    for key, value in fields.data.items():
        new = cls._RENAMED.get(key, key)
        if new in renamed or (new != key and new in fields.data):
            raise fields.error(fields.field(new), f"given twice (also as {key!r}, its older name)")
        renamed[new] = value
    return _Fields(renamed, fields.path, fields.origin)


def _gamma(fields: _Fields) -> GammaResult:
    """``gamma``: every value a finite number (unknown keys too), ``backoff`` and ``certified`` positive."""
    fields = _renamed(fields, GammaResult)
    values = {str(key): _number(value, fields.field(str(key)), fields) for key, value in fields.data.items()}
    for key in ("backoff", "certified"):
        values[key] = fields.number(key, positive=True)
    known = GammaResult.known_keys()
    return GammaResult(**{key: value for key, value in values.items() if key in known},
                       extra={key: value for key, value in values.items() if key not in known})


def _result(fields: _Fields, cls: type) -> Any:
    """A result dataclass of :mod:`lpvgen.certificate.results` from its JSON object.

    Each known key is checked against its field's type; absent keys stay None; unknown keys are
    kept as read in ``extra``.
    """
    fields = _renamed(fields, cls)
    hints = typing.get_type_hints(cls)
    known, values, extra = cls.known_keys(), {}, {}
    for key, value in fields.data.items():
        if key in known and value is None and key not in cls._NULLABLE:
            # None stands for an absent key, which is not written again: a null is refused
            raise fields.error(fields.field(key), "is null")
        if key in known:
            values[key] = _typed(value, hints[key], fields.field(key), fields)
        else:
            extra[key] = value
    try:
        return cls(**values, extra=extra)
    except TypeError:  # a required key is absent
        missing = [key for key in known if key not in values]
        raise fields.error(fields.field(missing[0]), "missing") from None


def _typed(value: Any, hint: Any, field: str, fields: _Fields) -> Any:
    """``value`` read as the type ``hint`` of a result field (JSON lists become tuples)."""
    options = typing.get_args(hint) if typing.get_origin(hint) in (types.UnionType, typing.Union) else (hint,)
    kinds = [option for option in options if option is not type(None)]
    if value is None and len(kinds) < len(options):
        return None
    kind = kinds[0]
    if typing.get_origin(kind) is tuple:
        item = typing.get_args(kind)[0]
        if not isinstance(value, list):
            raise fields.error(field, f"{_short(value)} is not a list")
        return tuple(_typed(v, item, f"{field}[{i}]", fields) for i, v in enumerate(value))
    if typing.get_origin(kind) is collections.abc.Mapping:
        kind = dict
    if dataclasses.is_dataclass(kind):
        return _result(_Fields(value, field, fields.origin), kind)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise fields.error(field, f"{_short(value)} is not a number")
        return value  # an int stays an int, so that the file re-dumps byte-identically
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise fields.error(field, f"{_short(value)} is not {_KIND_NAMES[kind]}")
    return value


_KIND_NAMES = {bool: "true or false", int: "an integer", str: "a string", dict: "a JSON object"}
