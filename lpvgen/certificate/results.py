"""The results a :class:`~lpvgen.pipeline.design.Design` carries, as frozen dataclasses.

They are the ``gamma``, ``solver`` and ``certificate`` objects of ``design.json`` (format 1), with
exactly the JSON form they had as plain dicts:

* a key keeps its place: :meth:`to_dict` writes the fields in their declared order, which is the
  order ``design()`` has always written them in, then any key this lpvgen does not know, in the
  file's order (:attr:`extra`), so a file written before these types existed re-dumps
  byte-identically, but for the keys renamed since (``_RENAMED``, old name → new): they are read under
  either name and written under the new one, in the old one's place;
* a field whose key an older format-1 file may lack is ``None`` when the key is absent, and it
  stays absent when the design is written again (``certificate.worst_channel`` is the one key
  whose ``null`` is a value, and it is always written).

Their JSON data (``options``, ``reports``, ``exact``, ``extra``) is made read-only too: JSON
objects become read-only mappings and lists tuples, so a result cannot be changed after the fact.
The values are checked where the file is read (:mod:`lpvgen.artifact.design_file`), not here.
"""

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any, ClassVar

__all__ = ["CertificateSummary", "GammaResult", "SolverRecord", "WorstChannel"]


def _json_value(value: Any) -> Any:
    """``value`` as plain JSON data (tuples become lists, mappings and nested results dicts)."""
    if isinstance(value, _JsonObject):
        return value.to_dict()
    if isinstance(value, Mapping):
        return {key: _json_value(item) for key, item in value.items()}
    if isinstance(value, tuple | list):
        return [_json_value(item) for item in value]
    return value


def _read_only(value: Any) -> Any:
    """JSON data made read-only: objects become read-only mappings, lists tuples (all the way down)."""
    if isinstance(value, Mapping):
        return MappingProxyType({key: _read_only(item) for key, item in value.items()})
    if isinstance(value, tuple | list):
        return tuple(_read_only(item) for item in value)
    return value


def _writable(value: Any) -> Any:
    """The inverse of :func:`_read_only` (nested results are left to their own pickling)."""
    if isinstance(value, MappingProxyType):
        return {key: _writable(item) for key, item in value.items()}
    if isinstance(value, tuple):
        return tuple(_writable(item) for item in value)
    return value


def _construct(cls: type, values: dict) -> Any:
    return cls(**values)


@dataclass(frozen=True, kw_only=True)
class _JsonObject:
    """Base of the result dataclasses: one JSON object each, ``None`` for an absent key.

    ``extra`` holds the keys this lpvgen does not know, kept as read (in the file's order).
    """

    #: Keys written even when their field is None (their ``null`` is a value, not an absence).
    _NULLABLE: ClassVar[frozenset[str]] = frozenset()
    #: Keys of older files under their new names (old → new), mapped where the file is read.
    _RENAMED: ClassVar[Mapping[str, str]] = MappingProxyType({})

    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for item in fields(self):
            object.__setattr__(self, item.name, _read_only(getattr(self, item.name)))

    def __reduce__(self) -> tuple:
        """Pickle (a design sent to a worker process) through the constructor.

        A read-only mapping does not pickle, so the values go as plain dicts and are made read-only again.
        """
        values = {item.name: _writable(getattr(self, item.name)) for item in fields(self)}
        return _construct, (type(self), values)

    def to_dict(self) -> dict:
        """The JSON object of ``design.json``: the known keys in order, then :attr:`extra`."""
        data = {}
        for item in fields(self):
            value = getattr(self, item.name)
            if item.name != "extra" and (value is not None or item.name in self._NULLABLE):
                data[item.name] = _json_value(value)
        data.update(_json_value(self.extra))
        return data

    @classmethod
    def known_keys(cls) -> tuple[str, ...]:
        """The JSON keys this lpvgen knows, in the order they are written."""
        return tuple(item.name for item in fields(cls) if item.name != "extra")


@dataclass(frozen=True, kw_only=True)
class GammaResult(_JsonObject):
    """The γ values of a design (``design.json``'s ``gamma``).

    Attributes
    ----------
    backoff : float
        The γ the vertex controllers are reconstructed for (γ_opt raised by the back-off).
    certified : float
        The guarantee: the L2 gain of the exact sampled loop under arbitrary switching of the
        period is below it.
    optimal : float or None
        γ_opt as the solver reported it.
    optimal_verified : float or None
        γ_opt re-checked in numpy.
    taylor_vertices : float or None
        The γ of the bounded-real LMI at the Taylor vertices.
    frozen_loop_norm : float or None
        The largest frozen-period H∞ norm of the designed loop (exact plant, K blended at h) over the
        certificate's period grid: no certificate of this controller can be below it. It is not the
        LTI optimum (``lti_optimum``). Files before it was renamed call it ``lti_lower_bound``.
    frozen_loop_gap : float or None
        ``certified / frozen_loop_norm − 1`` (formerly ``conservatism_gap``).
    exact_grid : float or None
        γ of the same synthesis LMIs on the exact sampled plant at a grid of periods
        (:func:`lpvgen.synthesis.exact_grid.exact_grid_gamma`): what the Taylor polytope costs is
        ``certified / exact_grid``. None when not computed (older files) or not verified.
    lti_optimum : float or None
        γ*_LTI, the best LTI controller at the worst period: the largest, over a grid of periods of
        [h_min, h_max], of an H∞ norm that an LTI controller achieves on the exact plant frozen at that
        period (:func:`lpvgen.certificate.lti_optimum.lti_optimum`). An upper bound of the grid's
        largest LTI optimum, so ``certified / lti_optimum`` understates what the common Lyapunov
        function and the polytope cost. None when not computed (older files, a solver failure, the
        time cap).
    lti_optimum_lower : float or None
        A proved lower bound of the same maximum (the frequency-wise Parrott bound at the worst
        period), hence of the γ of any controller, LPV or LTI. None when not computed.
    lti_optimum_period : float or None
        The grid period (s) where ``lti_optimum`` is reached.
    certified_reduced, certified_grid : float or None
        With ``polytope = "auto"``: the certified γ of the reduced-simplex design and of the grid design
        (the lower one is ``certified``); None when that design failed, or for the other kinds.
    parameter_dependent : float or None
        With ``synthesis.lyapunov = "parameter_dependent"``: the γ proved for the same controllers on the
        exact sampled plant under arbitrary switching with P(h) the hat blend of one matrix per grid
        period (``lyapunov.parameter_dependent``, docs/lyapunov.md); ``certified`` stays the common
        matrix's. None when not asked for or not proved below ``certified``.

    Keys this lpvgen does not know are all numbers, kept as read in ``extra``.
    """

    _RENAMED: ClassVar[Mapping[str, str]] = MappingProxyType(
        {"lti_lower_bound": "frozen_loop_norm", "conservatism_gap": "frozen_loop_gap"})

    optimal: float | None = None
    optimal_verified: float | None = None
    backoff: float
    taylor_vertices: float | None = None
    certified: float
    frozen_loop_norm: float | None = None
    frozen_loop_gap: float | None = None
    exact_grid: float | None = None
    lti_optimum: float | None = None
    lti_optimum_lower: float | None = None
    lti_optimum_period: float | None = None
    certified_reduced: float | None = None
    certified_grid: float | None = None
    parameter_dependent: float | None = None


@dataclass(frozen=True, kw_only=True)
class SolverRecord(_JsonObject):
    """Which solver made a design, with what options and what it said (``design.json``'s ``solver``).

    Attributes
    ----------
    name : str
        The solver whose controller was certified.
    fallback_used : bool or None
        True if that is not ``synthesis.solver`` but one of its fallbacks.
    options : mapping or None
        ``lyapunov_bound``, ``lyapunov_bound_used``, ``presolve_bound``, ``backoff``, ``margin``.
    coupling_margin : float or None
        Smallest eigenvalue of the coupling ``[[R, I], [I, S]]`` at the solution.
    vertex_gammas : tuple of float or None
        The γ of each reconstructed vertex controller.
    reconstruction : tuple of str or None
        How each vertex controller was reconstructed (``"sdp"``, ``"explicit"``).
    reports : tuple of mapping or None
        One record per solve (:meth:`lpvgen.synthesis.lmi.SolverReport.as_dict`: ``stage``, ``solver``,
        ``status``, ``objective``, ``iterations``, ``solve_time``, ``setup_time``, ``wall_time``,
        ``residuals``), as JSON data.
    """

    name: str
    fallback_used: bool | None = None
    options: Mapping[str, Any] | None = None
    coupling_margin: float | None = None
    vertex_gammas: tuple[float, ...] | None = None
    reconstruction: tuple[str, ...] | None = None
    reports: tuple[Mapping[str, Any], ...] | None = None


@dataclass(frozen=True, kw_only=True)
class WorstChannel(_JsonObject):
    """The output z with the largest frozen-period gain.

    Its ``index`` in z, that ``gain`` (the largest frozen-period H∞ gain on the certificate grid)
    and the ``period`` (s) where it peaks.
    """

    index: int
    gain: float
    period: float


@dataclass(frozen=True, kw_only=True)
class CertificateSummary(_JsonObject):
    """What the certificate of a design found (``design.json``'s ``certificate``).

    It is :meth:`lpvgen.certificate.verify.Certificate.summary`; see
    :class:`lpvgen.certificate.verify.Certificate` for
    the meaning of each check. Every field is None when an older file lacks its key, but
    :attr:`worst_channel`, which is None when no channel was computed (γ_certified <= 1).

    Attributes
    ----------
    passed : bool or None
        True if every check passed.
    failures : tuple of str or None
        What failed, one line each.
    gamma_certified, gamma_claimed, gamma_taylor_vertices : float or None
        The exact-plant γ, the γ the synthesis claimed, the Taylor-vertex γ.
    vertex_lmi_margins : tuple of float or None
        The smallest scaled eigenvalue of the LMI at each vertex.
    lyapunov_min_eigenvalue : float or None
        The smallest eigenvalue of the common Lyapunov matrix.
    vertex_spectral_radii : tuple of float or None
        The closed-loop spectral radius at each vertex.
    grid_spectral_radius, implemented_spectral_radius : float or None
        The largest exact-ZOH closed-loop spectral radius on the grid, weighted and implemented loop.
    hinf_exact_max, hinf_exact_worst_period : float or None
        The largest frozen-period H∞ norm on the grid and its period (s).
    frozen_loop_norm, frozen_loop_gap : float or None
        ``hinf_exact_max`` (the designed loop's, not an LTI optimum) and
        ``gamma_certified / frozen_loop_norm − 1`` (formerly ``lti_lower_bound``, ``conservatism_gap``).
    hinf_taylor_max, excess : float or None
        The Taylor-model H∞ spot check and its excess over the claimed γ.
    num_periods : int or None
        The number of periods of the grid.
    exact : mapping or None
        The exact-plant proof (:meth:`lpvgen.certificate.exact_certificate.ExactCertificate.as_dict`), as
        JSON data.
    schedule : mapping or None
        Only in files of earlier versions with ``sampling.schedule = "behind"``: their proof for the
        controller blended at the interval behind, kept as read. No design needs it now: the C's
        ``step_behind`` runs the loop this certificate proves.
    worst_channel : WorstChannel or None
        The output with the largest frozen gain.
    """

    _NULLABLE: ClassVar[frozenset[str]] = frozenset({"worst_channel"})
    _RENAMED: ClassVar[Mapping[str, str]] = GammaResult._RENAMED

    passed: bool | None = None
    failures: tuple[str, ...] | None = None
    gamma_certified: float | None = None
    gamma_claimed: float | None = None
    gamma_taylor_vertices: float | None = None
    vertex_lmi_margins: tuple[float, ...] | None = None
    lyapunov_min_eigenvalue: float | None = None
    vertex_spectral_radii: tuple[float, ...] | None = None
    grid_spectral_radius: float | None = None
    implemented_spectral_radius: float | None = None
    hinf_exact_max: float | None = None
    hinf_exact_worst_period: float | None = None
    frozen_loop_norm: float | None = None
    frozen_loop_gap: float | None = None
    hinf_taylor_max: float | None = None
    excess: float | None = None
    num_periods: int | None = None
    exact: Mapping[str, Any] | None = None
    worst_channel: WorstChannel | None = None
    schedule: Mapping[str, Any] | None = None
