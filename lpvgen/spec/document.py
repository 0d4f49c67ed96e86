"""Design specification: TOML → frozen dataclasses, every key checked.

Units: periods in s, frequencies in rad/s **at h = h_min** (they scale with f = 1/h), matrices in the
plant's own units. Unknown keys are errors. Every error is a :class:`SpecError` whose message starts
with the field path (``sampling.h_min``, ``weights.error.M_S``, ...). The full key reference with
defaults is in ``docs/spec.md``.
"""

import errno
import hashlib
import logging
import math
import os
import stat
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lpvgen.linear.statespace import GeneralizedPlant
from lpvgen.models import t_pendulum
from lpvgen.runtime.errors import SpecError
from lpvgen.spec import limits
from lpvgen.spec.builder import general_toml, tracking_toml
from lpvgen.spec.identifiers import is_c_identifier, prefix_problem  # noqa: F401  (is_c_identifier: one rule)
from lpvgen.spec.limits import FREQUENCY, PERIOD, POSITIVE_BOUND, Range, check_grid_periods
from lpvgen.spec.signals import Signal, Signals, signals_from_tables, take_signal_tables
from lpvgen.spec.switching import SwitchingClass
from lpvgen.spec.tables import Table

#: Upper bound on the Taylor order: beyond it δ_max^N underflows the LMI scaling and the full box
#: has over 10^6 vertices.
MAX_TAYLOR_ORDER = 20
#: The full box has 2^N vertices; above this order lpvgen refuses it, from the next one it warns.
MAX_FULL_BOX_ORDER = 10
FULL_BOX_WARNING_ORDER = 8
#: Default of ``synthesis.max_memory`` (GB): well below the RAM of a development machine.
DEFAULT_MAX_MEMORY_GB = 4.0

log = logging.getLogger(__name__)

#: Solvers lpvgen can drive through cvxpy (those not installed are reported when used).
KNOWN_SOLVERS = ("CLARABEL", "SCS", "CVXOPT", "SDPA", "MOSEK")

#: Ranges of the synthesis settings (docs/spec.md, Ranges).
TIME_LIMIT = Range(1e-6, 1e6, "s")
LYAPUNOV_BOUND = Range(10.0, 1e12)
MAX_MEMORY = Range(0.1, 1024.0, "GB")
MAX_CERTIFICATE_PERIODS = 100_000
#: Largest spec file read (a spec is a few kB; /dev/zero must not exhaust the memory).
MAX_SPEC_BYTES = 1 << 20

# ---------------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True, eq=False)
class PlantSpec:
    """Continuous plant ``ẋ = A x + B u, y = C x + D u`` (tracking kind).

    ``model`` names a built-in model (``"t_pendulum"``) whose linearisation gave A..D, with the
    parameter overrides in ``params``; otherwise ``model`` is None.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    model: str | None = None
    params: dict = field(default_factory=dict)


#: The continuous generalised plant of eq. 24 / Fig. 2 (general kind): the same value type as the
#: discrete one of the augmented plant.
GeneralPlantSpec = GeneralizedPlant


#: Kinds of ``sampling.polytope``: the paper's two polytopes of H, the grid of exact plants, and
#: ``"auto"`` (the lower certified γ of ``"reduced"`` and ``"grid"``).
POLYTOPE_KINDS = ("reduced", "full", "grid", "auto")
#: Default of ``sampling.grid_periods``.
DEFAULT_GRID_PERIODS = 5
#: Default of ``sampling.polytope`` ("reduced" when the spec sets ``taylor_order = "auto"`` or ``h0``).
DEFAULT_POLYTOPE = "grid"


@dataclass(frozen=True)
class SamplingSpec:
    """Period range (s), Taylor order and polytope kind (§II)."""

    h_min: float
    h_max: float
    taylor_order: int = 2
    polytope: str = "reduced"
    h0: float | None = None
    #: ``taylor_order = "auto"``: the design raises N from ``taylor_order`` (then 1) until the
    #: exact-plant certificate is within ``AUTO_TOLERANCE`` of the Taylor-vertex γ.
    auto_order: bool = False
    #: Frequency (Hz) of the timer that measures the period in ticks (``*_set_period_ticks`` of the
    #: fixed-point C, h = ticks / tick_hz); None when not given (the fixed-point emit then refuses).
    tick_hz: float | None = None
    #: Which period the C is given at sample k (``*_set_period``), and so which loop the certificate
    #: covers: ``"ahead"``, the interval that sample starts (h_k, the period the scheduler programs
    #: for the next release), or ``"behind"``, the measured interval that ended at it (h_(k−1)).
    schedule: str = "ahead"
    #: ``polytope = "grid"`` (and ``"auto"``): the number of grid periods the design starts from (it
    #: doubles the intervals while the exact-plant certificate's margin is thin).
    grid_periods: int = DEFAULT_GRID_PERIODS
    #: ``polytope = "auto"`` was given: the design replaces ``polytope`` by the kind it kept.
    auto_polytope: bool = False
    #: The spec names its polytope (without it, files written when the default was "reduced" read so).
    polytope_given: bool = True
    #: ``max_rate``: the largest change of h from one sample to the next (s per sample); None: any.
    max_rate: float | None = None
    #: ``dwell``: the samples h is held after each change; None: no dwell time.
    dwell: int | None = None

    @property
    def switching(self) -> SwitchingClass:
        """The switching class the design claims (arbitrary without ``max_rate`` and ``dwell``)."""
        return SwitchingClass(self.max_rate, self.dwell)

    @property
    def expansion_point(self) -> float:
        """h0, defaulting to h_min."""
        return self.h_min if self.h0 is None else self.h0


@dataclass(frozen=True)
class WeightSpec:
    """One weight: variable part (poles/zeros in rad/s at h_min) and constant continuous part."""

    gain: float = 1.0
    zeros: tuple = ()
    poles: tuple = ()
    zero_offsets: tuple = ()
    pole_offsets: tuple = ()
    constant_num: tuple | None = None
    constant_den: tuple | None = None
    field: str = "weight"


@dataclass(frozen=True)
class SensitivityWeightSpec:
    """W_e of eq. 45 (corrected): M_S, ε_S (absolute), ω_Smax (rad/s at h_min)."""

    M_S: float = 2.0
    eps_S: float = 0.01
    w_S_max: float = 1.5


@dataclass(frozen=True, eq=False)
class TrackingProblem:
    """Mixed-sensitivity tracking of Fig. 4 / eq. 43: w = [r; d_u], z = [W_e e; W_u u], e = r − M x."""

    tracked: np.ndarray
    input_disturbance: bool
    filter_bandwidth: float
    error_weights: tuple[SensitivityWeightSpec, ...]
    M_U: float
    #: ``"none"`` or ``"static"``: the anti-windup of the controller (docs/antiwindup.md).
    anti_windup: str = "none"
    #: With ``"static"``: None, E designed for the region alone; a number in [0, 1), E designed also
    #: to make the controller contractive, clamped or not, with this fraction of the largest decay
    #: the clamped controller can be given (docs/antiwindup.md, "Contractive anti-windup").
    anti_windup_decay: float | None = None


@dataclass(frozen=True, eq=False)
class GeneralProblem:
    """Fig. 2: a generalised plant with per-channel input and output weights."""

    plant: GeneralPlantSpec
    filter_bandwidth: float
    input_weights: tuple[WeightSpec, ...]
    output_weights: tuple[WeightSpec, ...]
    anti_windup: str = "none"


#: The values of ``problem.anti_windup``.
ANTI_WINDUP_KINDS = ("none", "static")

#: Default β of ``synthesis.backoff``: the back-off solve runs at (1 + β)·γ_opt. 0.1 %, not the 1 % of
#: LMI Lab's ``hinfgs``: on the benchmark library the 1 % back-off raised the coupling margin t (λ_min(R̂Ŝ)
#: = t²) only from 1.001 to 1.01 on 13 of 16 plants while costing 1 % of γ, and every plant certified at
#: 0.1 % (docs/synthesis.md, "β (back-off)"). A design whose reconstruction or certificate fails at a
#: smaller β is retried at :data:`RETRY_BACKOFF` (lpvgen.pipeline.design).
DEFAULT_BACKOFF = 0.001
#: β of the retry after a reconstruction or certificate failure at a smaller β.
RETRY_BACKOFF = 0.01


@dataclass(frozen=True)
class SynthesisSpec:
    """Solver and conditioning settings of the LMI synthesis."""

    solver: str = "CLARABEL"
    fallback_solvers: tuple[str, ...] = ("CVXOPT", "SCS")
    backoff: float = DEFAULT_BACKOFF
    time_limit: float = 300.0
    certificate_periods: int = 200
    lyapunov_bound: float = 1e5
    #: Largest estimated memory of one synthesis SDP (GB); above it the design is refused (exit 3).
    max_memory: float = DEFAULT_MAX_MEMORY_GB
    #: ``"common"`` or ``"parameter_dependent"`` (grid designs: also proved with P(h), docs/lyapunov.md).
    lyapunov: str = "common"


#: The values of ``synthesis.lyapunov``.
LYAPUNOV_KINDS = ("common", "parameter_dependent")


@dataclass(frozen=True, eq=False)
class Spec:
    """A whole design specification, with the verbatim TOML text it came from."""

    name: str
    kind: str
    plant: PlantSpec | None
    sampling: SamplingSpec
    problem: TrackingProblem | GeneralProblem
    synthesis: SynthesisSpec
    source: str = ""
    #: Names, units and actuator limits of u, y, the tracked rows (and w, z for the general kind).
    signals: Signals | None = None

    @property
    def sha256(self) -> str:
        """sha256 of the verbatim spec text."""
        return hashlib.sha256(self.source.encode("utf-8")).hexdigest()

    def to_toml(self) -> str:
        """The spec's TOML text, verbatim: saved and loaded again it gives the same spec and sha256."""
        return self.source

    @staticmethod
    def tracking(plant: Any, h: Any, tracked: Any, **options: Any) -> "Spec":
        """A tracking spec from Python objects (the keywords of :func:`lpvgen.spec.builder.tracking_toml`)."""
        return parse_spec(tracking_toml(plant, h, tracked, **options), "Spec.tracking")

    @staticmethod
    def general(plant: Any, h: Any, **options: Any) -> "Spec":
        """A general-kind spec from Python objects (keywords of :func:`~lpvgen.spec.builder.general_toml`)."""
        return parse_spec(general_toml(plant, h, **options), "Spec.general")


# -------------------------------------------------------------------------------------- loaders
def _model_signals(model) -> Signals:
    """The named signals a built-in model declares (``INPUT_SIGNALS``, ``OUTPUT_SIGNALS``)."""
    return Signals(inputs=tuple(Signal(*s) for s in model.INPUT_SIGNALS),
                   outputs=tuple(Signal(*s) for s in model.OUTPUT_SIGNALS))



#: Narrowest period range other than a single period, relative to h_max: a range 1 ulp wide made α(h)
#: ill-conditioned ("α(h) polynomial expansion disagrees", an internal error); 1e-6 is 8 float ulps.
MIN_RELATIVE_RANGE = 1e-6


def _sampling(table: Table) -> SamplingSpec:
    h_min = table.number("h_min", positive=True, allowed=PERIOD)
    h_max = table.number("h_max", positive=True, allowed=PERIOD)
    if h_max < h_min:
        raise SpecError(f"sampling.h_max = {h_max!r} < h_min = {h_min!r}: h_max must be >= h_min")
    if 0.0 < h_max - h_min < MIN_RELATIVE_RANGE * h_max:
        raise SpecError(f"sampling: h_max - h_min = {h_max - h_min:.3g} s is narrower than "
                        f"{MIN_RELATIVE_RANGE:g} x h_max, below what α(h) and a float period resolve; "
                        "give h_max = h_min for a single period, or a wider range")
    given = table.data.get("taylor_order", 2)
    auto = given == "auto"
    if isinstance(given, str) and not auto:
        raise SpecError(f"sampling.taylor_order = {given!r}: expected an integer >= 1 or \"auto\"")
    order = 1 if auto else table.integer("taylor_order", 2)
    if auto:
        table.take("taylor_order")
    if order < 1:
        raise SpecError(f"sampling.taylor_order = {order}: must be >= 1")
    if order > MAX_TAYLOR_ORDER:
        raise SpecError(f"sampling.taylor_order = {order}: at most {MAX_TAYLOR_ORDER}; J_N is at "
                        "rounding level long before (see `lpvgen report`, Fig. 5)")
    given = "polytope" in table.data
    # the default designs on the exact plant, unless the spec chose a Taylor polytope's own settings
    default = "reduced" if auto or "h0" in table.data else DEFAULT_POLYTOPE
    polytope = table.string("polytope", default, POLYTOPE_KINDS)
    grid_periods = DEFAULT_GRID_PERIODS
    if "grid_periods" in table.data:
        if polytope not in ("grid", "auto"):
            raise SpecError(f"sampling.grid_periods: only used with polytope = \"grid\" or \"auto\" (here "
                            f"{polytope!r}); remove it or set polytope = \"grid\"")
        grid_periods = check_grid_periods(table.take("grid_periods"))
    if auto and polytope in ("grid", "auto"):
        raise SpecError(f"sampling.taylor_order = \"auto\": it chooses the order of a Taylor polytope, and "
                        f"polytope = {polytope!r} designs on the exact plant; give an integer taylor_order "
                        "or polytope = \"reduced\"")
    if polytope == "full" and FULL_BOX_WARNING_ORDER <= order <= MAX_FULL_BOX_ORDER:
        log.warning("sampling.taylor_order = %d with polytope = \"full\": 2^%d = %d vertices (LMIs, "
                    "reconstruction and the C tables grow as 2^N); polytope = \"reduced\" has %d",
                    order, order, 2**order, order + 1)
    if polytope == "full" and order > MAX_FULL_BOX_ORDER:
        raise SpecError(f"sampling.taylor_order = {order} with polytope = \"full\": 2^{order} vertices; "
                        f"use polytope = \"reduced\" ({order + 1} vertices) or N <= {MAX_FULL_BOX_ORDER}")
    h0 = None
    if "h0" in table.data:
        h0 = table.number("h0", positive=True, allowed=PERIOD)
        if not h_min <= h0 <= h_max:
            raise SpecError(f"sampling.h0 = {h0!r}: must lie in [h_min, h_max]")
        if polytope == "reduced" and h0 != h_min:
            raise SpecError(f"sampling.h0 = {h0!r}: the reduced polytope needs h0 = h_min; remove h0 or "
                            "use polytope = \"full\"")
        if polytope in ("grid", "auto") and h0 != h_min:
            raise SpecError(f"sampling.h0 = {h0!r}: polytope = {polytope!r} needs h0 = h_min (h0 is the "
                            "expansion point of a Taylor polytope); remove h0")
    tick_hz = _tick_rate(table, h_min, h_max) if "tick_hz" in table.data else None
    schedule = table.string("schedule", "ahead", SCHEDULES)
    table.asked.update(("max_rate", "dwell"))  # the candidates of a "did you mean" when misspelt
    max_rate = _max_rate(table, h_min, h_max) if "max_rate" in table.data else None
    dwell = _dwell(table, h_min, h_max) if "dwell" in table.data else None
    table.finish()
    return SamplingSpec(h_min, h_max, order, polytope, h0, auto, tick_hz, schedule, grid_periods,
                        polytope == "auto", given, max_rate, dwell)


#: Largest ``sampling.dwell`` (samples).
MAX_DWELL = 1_000_000


def _max_rate(table: Table, h_min: float, h_max: float) -> float:
    """``sampling.max_rate`` (s per sample): > 0 and below h_max − h_min, or it bounds no step."""
    rate = table.number("max_rate", positive=True)
    if rate >= h_max - h_min:
        raise SpecError(f"sampling.max_rate = {rate!r}: not below h_max - h_min = {h_max - h_min:.6g} s, so "
                        "it bounds no change of h; remove it (arbitrary switching) or give a smaller rate "
                        "(s per sample)")
    return rate


def _dwell(table: Table, h_min: float, h_max: float) -> int:
    """``sampling.dwell`` (samples): an integer >= 2 (1 admits every sequence), with a period range."""
    dwell = table.integer("dwell", high=MAX_DWELL)
    if dwell < 2:
        raise SpecError(f"sampling.dwell = {dwell}: must be >= 2 (samples h is held after each change; 1 is "
                        "arbitrary switching); remove it or give 2 or more")
    if h_max == h_min:
        raise SpecError("sampling.dwell: a single period (h_max = h_min) never changes; remove it")
    return dwell


#: ``sampling.schedule``: the period passed to the C at sample k is the interval ahead of it or behind it.
SCHEDULES = ("ahead", "behind")


#: Timer frequencies ``sampling.tick_hz`` accepted (Hz).
TICK_RATE = Range(1.0, 1e10, "Hz")


def _tick_rate(table: Table, h_min: float, h_max: float) -> float:
    """``sampling.tick_hz``: h_max must be a uint32 tick count and [h_min, h_max] must hold a tick value."""
    tick_hz = table.number("tick_hz", positive=True, allowed=TICK_RATE)
    if h_max * tick_hz >= 2.0**32:
        raise SpecError(f"sampling.tick_hz = {tick_hz!r}: h_max = {h_max!r} s is {h_max * tick_hz:.6g} "
                        "ticks, more than a uint32 holds; give a slower timer (tick_hz < 2^32 / h_max)")
    if math.floor(h_max * tick_hz) < math.ceil(h_min * tick_hz):
        raise SpecError(f"sampling.tick_hz = {tick_hz!r}: no whole number of ticks lies in [h_min, h_max] = "
                        f"[{h_min!r}, {h_max!r}] s; give a faster timer")
    return tick_hz


def _plant(table: Table) -> PlantSpec:
    model = table.take("model", None)
    if model is not None:
        if model != "t_pendulum":
            raise SpecError(f"plant.model = {model!r}: the built-in models are 't_pendulum'; or give "
                            "matrices A, B, C (D optional)")
        for key in ("A", "B", "C", "D"):
            if key in table.data:
                raise SpecError(f"plant.{key}: give either model = 't_pendulum' or matrices, not both")
        params = table.take("params", {})
        if not isinstance(params, dict):
            raise SpecError("plant.params: expected a table of parameter overrides")
        for key, value in params.items():
            if isinstance(value, int | float) and not isinstance(value, bool):
                limits.magnitude(limits.finite_number(value, f"plant.params.{key}"), f"plant.params.{key}")
        table.finish()
        A, B, C, D = t_pendulum.linearise(t_pendulum.TPendulumParameters.from_overrides(params))
        return PlantSpec(A, B, C, D, model=model, params=dict(params))
    A = table.square_matrix("A")
    B = table.matrix("B", rows=A.shape[0])
    C = table.matrix("C", cols=A.shape[0])
    D = table.matrix_or_zeros("D", C.shape[0], B.shape[1])
    if "params" in table.data:
        raise SpecError("plant.params: only used with model = 't_pendulum'")
    table.finish()
    return PlantSpec(A, B, C, D)


def _general_plant(table: Table) -> GeneralPlantSpec:
    A = table.square_matrix("A")
    n = A.shape[0]
    Bw, Bu = table.matrix("Bw", rows=n), table.matrix("Bu", rows=n)
    Cz, Cy = table.matrix("Cz", cols=n), table.matrix("Cy", cols=n)
    mw, mu, pz, py = Bw.shape[1], Bu.shape[1], Cz.shape[0], Cy.shape[0]
    Dzw, Dzu = table.matrix_or_zeros("Dzw", pz, mw), table.matrix_or_zeros("Dzu", pz, mu)
    Dyw, Dyu = table.matrix_or_zeros("Dyw", py, mw), table.matrix_or_zeros("Dyu", py, mu)
    table.finish()
    return GeneralPlantSpec(A, Bw, Bu, Cz, Dzw, Dzu, Cy, Dyw, Dyu)


def _weight_list(value: Any, path: str, count: int) -> tuple[WeightSpec, ...]:
    if value is None:
        return tuple(WeightSpec(field=f"{path}[{i}]") for i in range(count))
    if not isinstance(value, list):
        raise SpecError(f"{path}: expected an array of tables [[{path}]], one per channel")
    if len(value) != count:
        raise SpecError(f"{path}: {len(value)} weights for {count} channels; give one per channel")
    weights = []
    for i, item in enumerate(value):
        t = Table(item, f"{path}[{i}]")
        gain = limits.magnitude(t.number("gain", 1.0), t.field("gain"), allow_zero=False)

        def number_list(key: str, t: Table = t) -> tuple:
            items = t.take(key, [])
            if not isinstance(items, list):
                raise SpecError(f"{t.field(key)}: expected a list")
            return tuple(items)

        spec = WeightSpec(gain=gain, zeros=number_list("zeros"), poles=number_list("poles"),
                          zero_offsets=number_list("zero_offsets"), pole_offsets=number_list("pole_offsets"),
                          constant_num=number_list("constant_num") or None,
                          constant_den=number_list("constant_den") or None, field=t.path)
        t.finish()
        weights.append(spec)
    return tuple(weights)


def _error_weights(weights: Table, count: int) -> tuple[SensitivityWeightSpec, ...]:
    raw = weights.take("error", {})
    items = raw if isinstance(raw, list) else [raw] * count
    if isinstance(raw, list) and len(raw) != count:
        raise SpecError(f"weights.error: {len(raw)} weights for {count} tracked signals; give one "
                        "[weights.error] for all, or one [[weights.error]] per tracked row")
    result = []
    for i, item in enumerate(items):
        t = Table(item, "weights.error" if not isinstance(raw, list) else f"weights.error[{i}]")
        result.append(SensitivityWeightSpec(t.number("M_S", 2.0, positive=True, allowed=POSITIVE_BOUND),
                                            t.number("eps_S", 0.01, positive=True, allowed=POSITIVE_BOUND),
                                            t.number("w_S_max", 1.5, positive=True, allowed=FREQUENCY)))
        t.finish()
    return tuple(result)


def _input_filter(problem: Table) -> float:
    filt = problem.table("input_filter")
    bandwidth = filt.number("bandwidth", 100.0, positive=True, allowed=FREQUENCY)
    filt.finish()
    return bandwidth


def _solver_name(name: str, field: str) -> str:
    """A solver name exactly as :data:`KNOWN_SOLVERS` spells it (upper case), else a SpecError."""
    if name in KNOWN_SOLVERS:
        return name
    if name.upper() in KNOWN_SOLVERS:
        raise SpecError(f"{field} = {name!r}: solver names are upper case; write {name.upper()!r} "
                        f"(one of {', '.join(KNOWN_SOLVERS)})")
    raise SpecError(f"{field} = {name!r}: use one of {', '.join(KNOWN_SOLVERS)}")


def _synthesis(table: Table) -> SynthesisSpec:
    solver = _solver_name(table.string("solver", "CLARABEL"), "synthesis.solver")
    fallback = table.take("fallback_solvers", ["CVXOPT", "SCS"])
    if not isinstance(fallback, list) or not all(isinstance(s, str) for s in fallback):
        raise SpecError("synthesis.fallback_solvers: expected a list of solver names")
    fallback = tuple(_solver_name(s, f"synthesis.fallback_solvers[{i}]") for i, s in enumerate(fallback))
    backoff = table.number("backoff", DEFAULT_BACKOFF)
    if not 0.0 <= backoff <= 1.0:
        raise SpecError(f"synthesis.backoff = {backoff!r}: must be in [0, 1] (a fraction of γ_opt)")
    time_limit = table.number("time_limit", 300.0, positive=True, allowed=TIME_LIMIT)
    periods = table.integer("certificate_periods", 200, high=MAX_CERTIFICATE_PERIODS)
    if periods < 2:
        raise SpecError(f"synthesis.certificate_periods = {periods}: must be >= 2")
    bound = table.number("lyapunov_bound", 1e5, positive=True)
    if bound < 10.0:
        raise SpecError(f"synthesis.lyapunov_bound = {bound!r}: must be >= 10 (it bounds R̂ and Ŝ, "
                        "see docs/synthesis.md)")
    limits.in_range(bound, "synthesis.lyapunov_bound", LYAPUNOV_BOUND)
    max_memory = table.number("max_memory", DEFAULT_MAX_MEMORY_GB, positive=True, allowed=MAX_MEMORY)
    lyapunov = table.string("lyapunov", "common")
    if lyapunov not in LYAPUNOV_KINDS:
        raise SpecError(f"synthesis.lyapunov = {lyapunov!r}: use one of "
                        + ", ".join(f'"{kind}"' for kind in LYAPUNOV_KINDS))
    table.finish()
    return SynthesisSpec(solver, fallback, backoff, time_limit, periods, bound, max_memory, lyapunov)


#: Largest Re(λ)·h_max of a plant mode: e^50 ≈ 5e21 growth per sample is beyond any controller, and
#: far beyond it the exact ZOH overflows (a mode at 1e9 rad/s raised a LinAlgError).
MAX_GROWTH_EXPONENT = 50.0


def _check_growth(A: np.ndarray, h_max: float) -> None:
    """Refuse a plant whose fastest unstable mode grows beyond ``e^MAX_GROWTH_EXPONENT`` in h_max."""
    growth = float(np.max(np.linalg.eigvals(A).real)) * h_max
    if growth > MAX_GROWTH_EXPONENT:
        raise SpecError(f"plant.A: an unstable mode with Re(λ)·h_max = {growth:.3g} grows by e^{growth:.3g} "
                        f"per sample (at most e^{MAX_GROWTH_EXPONENT:g}); sample faster (lower "
                        "sampling.h_max) or check the units of A")


def load_toml(text: str, origin: str, what: str = "spec", reference: str = "docs/spec.md") -> dict:
    """``tomllib.loads(text)``, every failure one :class:`SpecError` naming ``origin``.

    Besides bad syntax and deep nesting, an integer of more than 4300 digits (Python's limit of
    integer-string conversion) was a ValueError behind "internal error".
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise SpecError(f"{origin}: not valid TOML ({error}); fix the syntax") from None
    except RecursionError:
        raise SpecError(f"{origin}: arrays or tables nested too deep for a {what}; a {what} nests at most "
                        f"a few levels (see {reference})") from None
    except ValueError as error:
        if "integer string conversion" not in str(error):
            raise
        raise SpecError(f"{origin}: a number has more than {sys.get_int_max_str_digits()} digits; "
                        f"no value needs that many (see {reference})") from None


def parse_spec(text: str, origin: str = "<spec>") -> Spec:
    """Parse and validate a TOML spec.

    Parameters
    ----------
    text : str
        The TOML text (kept verbatim in the result).
    origin : str
        File name for messages.

    Returns
    -------
    Spec
    """
    data = load_toml(text, origin)
    top = Table(data, "")
    name = top.string("name")
    if (problem := prefix_problem(name)) is not None:
        raise SpecError(f"name = {name!r}: {problem}; it prefixes the generated C")
    sampling = _sampling(top.table("sampling", required=True))
    problem_table = top.table("problem", required=True)
    kind = problem_table.string("kind", "tracking", ("tracking", "general"))
    weights = top.table("weights")
    plant_table = top.table("plant", required=True)
    signal_tables = take_signal_tables(plant_table, problem_table)
    if kind == "tracking":
        plant = _plant(plant_table)
        n = plant.A.shape[0]
        tracked = problem_table.matrix("tracked", cols=None)
        if tracked.shape[1] != n:
            raise SpecError(f"problem.tracked: rows have {tracked.shape[1]} entries, but the plant has "
                            f"{n} states; each row selects a tracked signal from x (eq. 44)")
        disturbance = problem_table.boolean("input_disturbance", True)
        bandwidth = _input_filter(problem_table)
        anti_windup = problem_table.string("anti_windup", "none", ANTI_WINDUP_KINDS)
        decay = _anti_windup_decay(problem_table, anti_windup)
        problem_table.finish()
        error_weights = _error_weights(weights, tracked.shape[0])
        control = weights.table("control")
        M_U = control.number("M_U", 5.0, positive=True, allowed=POSITIVE_BOUND)
        control.finish()
        weights.finish()
        problem: TrackingProblem | GeneralProblem = TrackingProblem(
            tracked, disturbance, bandwidth, error_weights, M_U, anti_windup, decay)
    else:
        general = _general_plant(plant_table)
        bandwidth = _input_filter(problem_table)
        if problem_table.string("anti_windup", "none") != "none":
            raise SpecError("problem.anti_windup: only \"none\" with kind = \"general\" (the region of "
                            "the static anti-windup is maximised along the reference step of kind = "
                            "\"tracking\"); remove the key")
        problem_table.finish()
        inputs = _weight_list(weights.take("input", None), "weights.input", general.Bw.shape[1])
        outputs = _weight_list(weights.take("output", None), "weights.output", general.Cz.shape[0])
        weights.finish()
        plant = None
        problem = GeneralProblem(general, bandwidth, inputs, outputs)
    synthesis = _synthesis(top.table("synthesis"))
    if synthesis.lyapunov == "parameter_dependent" and sampling.polytope != "grid":
        raise SpecError(f'synthesis.lyapunov = "parameter_dependent": only with polytope = "grid" (here '
                        f'{sampling.polytope!r}); set sampling.polytope = "grid" or remove the key')
    top.finish()
    _check_growth(plant.A if kind == "tracking" else general.A, sampling.h_max)
    if kind == "tracking":
        model_signals = _model_signals(t_pendulum) if plant.model == "t_pendulum" else None
        signals = signals_from_tables(signal_tables, kind, plant.B.shape[1], plant.C.shape[0],
                                      tracked=problem.tracked, output_matrix=plant.C,
                                      model_signals=model_signals)
    else:
        signals = signals_from_tables(signal_tables, kind, general.Bu.shape[1], general.Cy.shape[0],
                                      num_w=general.Bw.shape[1], num_z=general.Cz.shape[0])
    if problem.anti_windup == "static":
        _check_anti_windup_limits(signals.input_limits)
    return Spec(name, kind, plant, sampling, problem, synthesis, text, signals)


def _anti_windup_decay(problem_table, anti_windup: str) -> float | None:
    """``problem.anti_windup_decay``: in [0, 1), only with ``anti_windup = "static"`` (None: absent)."""
    if "anti_windup_decay" not in problem_table.data:
        return None
    if anti_windup != "static":
        raise SpecError("problem.anti_windup_decay: only with anti_windup = \"static\"; remove the key")
    value = problem_table.number("anti_windup_decay")
    if not 0.0 <= value < 1.0:
        raise SpecError(f"problem.anti_windup_decay = {value!r}: must be in [0, 1) (the fraction of the "
                        "largest decay of the clamped controller; docs/antiwindup.md)")
    return value


def _check_anti_windup_limits(input_limits: tuple[tuple[float, float] | None, ...]) -> None:
    """Static anti-windup needs every input limited, with 0 strictly inside its limits."""
    for i, pair in enumerate(input_limits):
        if pair is None or not pair[0] < 0.0 < pair[1]:
            raise SpecError(f"problem.anti_windup = \"static\": plant input {i} needs actuator limits with "
                            "min < 0 < max; set min and max in its [[plant.inputs]] table")


def _read_regular_file(path: Path, limit: int) -> bytes:
    """At most ``limit`` bytes of the regular file ``path``; SpecError for anything else.

    The type is checked before the file is opened for reading (a FIFO would block the open), and
    again on the open file (opened without blocking), so a path swapped in between is refused too.
    """
    status = os.stat(path)
    if stat.S_ISDIR(status.st_mode):
        raise IsADirectoryError(errno.EISDIR, "is a folder", str(path))
    if not stat.S_ISREG(status.st_mode):
        raise SpecError(f"{path}: not a regular file; give the spec file (.toml)")
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    with os.fdopen(fd, "rb") as handle:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise SpecError(f"{path}: not a regular file; give the spec file (.toml)")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return handle.read(limit)


def load_spec(path: str | Path) -> Spec:
    """Read and validate the TOML spec at ``path``.

    Parameters
    ----------
    path : str or Path
        The spec file.

    Returns
    -------
    Spec
    """
    path = Path(path)
    try:
        raw = _read_regular_file(path, MAX_SPEC_BYTES + 1)
    except FileNotFoundError:
        raise SpecError(f"{path}: no such spec file") from None
    except IsADirectoryError:
        raise SpecError(f"{path}: is a folder; give the spec file (.toml)") from None
    except OSError as error:
        raise SpecError(f"{path}: cannot read the spec ({error.strerror or error})") from None
    if len(raw) > MAX_SPEC_BYTES:
        raise SpecError(f"{path}: larger than {MAX_SPEC_BYTES} bytes; a spec is a small TOML file "
                        "(is this the right file?)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise SpecError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start}); save the spec "
                        "as UTF-8") from None
    return parse_spec(text, str(path))
