"""Closed-loop sampled-data simulation under a varying sampling period (paper §V.E).

One run couples a continuous plant, integrated exactly between samples, to a discrete
controller that is told each sampling interval. At sample ``k`` (time ``t_k``):

1. the profile gives ``h_k`` = the interval from sample ``k`` to sample ``k+1`` (the controller
   knows the interval up to the next sample, as in the paper);
2. the plant is measured, ``y_k = outputs(x(t_k))``, optionally quantised to encoder counts;
3. the controller input is ``v_k = [r(t_k); y_k]`` (references first, then measurements), and
   the controller runs ``set_period(h_k)``, ``u_k = output(v_k)``, ``update(v_k)``;
4. ``u_k`` is optionally saturated, an optional input disturbance is added, and the sum is held
   over ``[t_k, t_k + h_k)`` while the plant is integrated.

The computation delay is zero: ``u_k`` acts from ``t_k``. The controller is duck-typed (any object
with ``set_period``, ``output`` and ``update``, and optionally ``reset``), so a C-backed controller
drops in for :class:`lpvgen.controller.LPVController`.
"""

import csv
import logging
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Protocol

import numpy as np
from scipy.integrate import solve_ivp

from .errors import SpecError
from .models import t_pendulum
from .sampling import zoh

log = logging.getLogger(__name__)

#: ECP Model 505 encoder resolutions (product page): 16000 counts/rev on θ, 12 800 counts/m on z.
ECP505_Z_RESOLUTION = 1.0 / 12800.0           # m per count
ECP505_THETA_RESOLUTION = 2.0 * math.pi / 16000.0  # rad per count

#: Largest number of exact discretisations a :class:`LinearPlant` keeps (one per distinct h).
ZOH_CACHE_SIZE = 4096


# --------------------------------------------------------------------------- period profiles
class PeriodProfile(Protocol):
    """A sampling-period profile: the period ``h_k`` (s) of sample ``k`` taken at time ``t_k``."""

    @property
    def h_min(self) -> float:
        """Smallest period the profile can give (s)."""

    @property
    def h_max(self) -> float:
        """Largest period the profile can give (s)."""

    def period(self, k: int, t: float) -> float:
        """The interval (s) from sample ``k``, taken at ``t`` (s), to sample ``k + 1``."""


def _check_period_value(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise SpecError(f"profile.{name} = {value!r}: must be a finite period > 0 (s)")
    return value


def _check_period_range(h_min: float, h_max: float) -> None:
    _check_period_value("h_min", h_min)
    _check_period_value("h_max", h_max)
    if h_min > h_max:
        raise SpecError(f"profile: h_min = {h_min!r} s > h_max = {h_max!r} s; swap them")


@dataclass(frozen=True)
class ConstantPeriod:
    """A constant period ``h`` (s)."""

    h: float

    def __post_init__(self) -> None:
        _check_period_value("h", self.h)

    @property
    def h_min(self) -> float:
        """Smallest period (s)."""
        return self.h

    @property
    def h_max(self) -> float:
        """Largest period (s)."""
        return self.h

    def period(self, k: int, t: float) -> float:
        """The constant period (s)."""
        return self.h


@dataclass(frozen=True)
class SinePeriod:
    """``h(t) = mid + amp·sin(ω·t)``, with ``mid, amp`` the centre and half-width of the range.

    It starts at the middle of the range, rising, so with the paper's ω = 0.15 rad/s the period
    is largest near t = 10.5 s and smallest near t = 31.4 s, as the text about Fig. 7 describes.

    Attributes
    ----------
    h_min, h_max : float
        Period range (s).
    omega : float
        Angular frequency of the variation (rad/s). Default 0.15 (paper §V.E).

    """

    h_min: float
    h_max: float
    omega: float = 0.15

    def __post_init__(self) -> None:
        _check_period_range(self.h_min, self.h_max)
        if not (math.isfinite(self.omega) and self.omega >= 0.0):
            raise SpecError(f"profile.omega = {self.omega!r}: must be a finite frequency >= 0 (rad/s)")

    def period(self, k: int, t: float) -> float:
        """The period (s) at time ``t`` (s), clipped into [h_min, h_max] against rounding."""
        mid = 0.5 * (self.h_min + self.h_max)
        amp = 0.5 * (self.h_max - self.h_min)
        return min(max(mid + amp * math.sin(self.omega * t), self.h_min), self.h_max)


@dataclass(frozen=True)
class SquarePeriod:
    """A square wave: ``h_low`` for the first half of each ``period_s``, then ``h_high``.

    Attributes
    ----------
    h_low, h_high : float
        The two periods (s); the profile goes h_low → h_high → h_low → ...
    period_s : float
        Period of the square wave (s).

    """

    h_low: float
    h_high: float
    period_s: float

    def __post_init__(self) -> None:
        _check_period_value("h_low", self.h_low)
        _check_period_value("h_high", self.h_high)
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise SpecError(f"profile.period_s = {self.period_s!r}: must be a finite duration > 0 (s)")

    @property
    def h_min(self) -> float:
        """Smallest period (s)."""
        return min(self.h_low, self.h_high)

    @property
    def h_max(self) -> float:
        """Largest period (s)."""
        return max(self.h_low, self.h_high)

    def period(self, k: int, t: float) -> float:
        """``h_low`` if ``t mod period_s < period_s/2``, else ``h_high`` (s)."""
        return self.h_low if math.fmod(t, self.period_s) < 0.5 * self.period_s else self.h_high


@dataclass(frozen=True)
class RandomPeriod:
    """Piecewise-constant random levels, uniform in [h_min, h_max], a new one every ``hold_s``.

    The level of block ``j = floor(t / hold_s)`` is drawn from a generator seeded with
    ``(seed, j)``, so the profile is a pure function of ``t``.

    Attributes
    ----------
    h_min, h_max : float
        Period range (s).
    seed : int
        Non-negative seed.
    hold_s : float
        Duration of each level (s). Default 0.5.

    """

    h_min: float
    h_max: float
    seed: int = 0
    hold_s: float = 0.5

    def __post_init__(self) -> None:
        _check_period_range(self.h_min, self.h_max)
        if not (math.isfinite(self.hold_s) and self.hold_s > 0.0):
            raise SpecError(f"profile.hold_s = {self.hold_s!r}: must be a finite duration > 0 (s)")
        if self.seed < 0:
            raise SpecError(f"profile.seed = {self.seed!r}: must be >= 0")

    def period(self, k: int, t: float) -> float:
        """The level (s) of the block that contains ``t`` (s)."""
        block = int(math.floor(t / self.hold_s))
        rng = np.random.default_rng((self.seed, max(block, 0)))
        return float(rng.uniform(self.h_min, self.h_max))


@dataclass(frozen=True)
class JitterPeriod:
    """I.i.d. jitter: ``h_k`` uniform in ``[h_nominal − spread, h_nominal + spread]`` per sample.

    The draw of sample ``k`` comes from a generator seeded with ``(seed, k)``.

    Attributes
    ----------
    h_nominal : float
        Nominal period (s).
    spread : float
        Half-width of the jitter (s), ``0 <= spread < h_nominal``.
    seed : int
        Non-negative seed.

    """

    h_nominal: float
    spread: float
    seed: int = 0

    def __post_init__(self) -> None:
        _check_period_value("h_nominal", self.h_nominal)
        if not (math.isfinite(self.spread) and 0.0 <= self.spread < self.h_nominal):
            raise SpecError(f"profile.spread = {self.spread!r}: must lie in [0, h_nominal) = "
                            f"[0, {self.h_nominal!r}) s")
        if self.seed < 0:
            raise SpecError(f"profile.seed = {self.seed!r}: must be >= 0")

    @property
    def h_min(self) -> float:
        """Smallest period (s)."""
        return self.h_nominal - self.spread

    @property
    def h_max(self) -> float:
        """Largest period (s)."""
        return self.h_nominal + self.spread

    def period(self, k: int, t: float) -> float:
        """The period (s) of sample ``k``, independent of ``t``."""
        rng = np.random.default_rng((self.seed, int(k)))
        return float(rng.uniform(self.h_min, self.h_max))


def constant(h: float) -> ConstantPeriod:
    """A constant period ``h`` (s)."""
    return ConstantPeriod(h)


def sine(h_min: float, h_max: float, omega: float = 0.15) -> SinePeriod:
    """The paper's sinusoidal period between ``h_min`` and ``h_max`` (s) at ``omega`` (rad/s)."""
    return SinePeriod(h_min, h_max, omega)


def square(h_low: float, h_high: float, period_s: float) -> SquarePeriod:
    """The paper's square period: ``h_low`` then ``h_high`` (s), repeating every ``period_s`` (s)."""
    return SquarePeriod(h_low, h_high, period_s)


def random(h_min: float, h_max: float, seed: int = 0, hold_s: float = 0.5) -> RandomPeriod:
    """Random levels in [h_min, h_max] (s), a new one every ``hold_s`` (s)."""
    return RandomPeriod(h_min, h_max, seed, hold_s)


def jitter(h_nominal: float, spread: float, seed: int = 0) -> JitterPeriod:
    """I.i.d. per-sample jitter of ±``spread`` (s) around ``h_nominal`` (s)."""
    return JitterPeriod(h_nominal, spread, seed)


def sample_schedule(profile: PeriodProfile, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """The sampling instants ``t_k`` and intervals ``h_k`` (s) of a profile over ``duration`` (s).

    ``t_0 = 0``, ``h_k = profile.period(k, t_k)``, ``t_{k+1} = t_k + h_k``, for every ``t_k <
    duration``; the last interval may end after ``duration``.
    """
    times, periods = [], []
    t, k = 0.0, 0
    while t < duration:
        h = float(profile.period(k, t))
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"profile gave h = {h!r} s at sample {k} (t = {t!r} s); need h > 0")
        times.append(t)
        periods.append(h)
        t += h
        k += 1
    return np.array(times), np.array(periods)


# --------------------------------------------------------------------------- references
@dataclass(frozen=True)
class SquareReference:
    """A square reference: ``+amplitude`` for the first half of each period, then ``−amplitude``.

    Attributes
    ----------
    amplitude : float
        Level (units of the tracked signal, rad for θ).
    period_s : float
        Period (s).
    gains : tuple of float
        One entry per reference channel; channel ``i`` is ``gains[i]`` times the square wave.

    """

    amplitude: float
    period_s: float
    gains: tuple[float, ...] = (1.0,)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise SpecError(f"reference.period_s = {self.period_s!r}: must be a finite duration > 0 (s)")

    def __call__(self, t: float) -> np.ndarray:
        """The reference vector at time ``t`` (s)."""
        level = self.amplitude if math.fmod(t, self.period_s) < 0.5 * self.period_s else -self.amplitude
        return level * np.asarray(self.gains, dtype=float)


def square_reference(amplitude_rad: float, period_s: float,
                     channels: int | Sequence[float] = 1) -> SquareReference:
    """A square θ reference of ±``amplitude_rad`` (rad) with period ``period_s`` (s).

    Parameters
    ----------
    amplitude_rad : float
        Level (rad); the wave starts at ``+amplitude_rad``.
    period_s : float
        Period (s).
    channels : int or sequence of float
        Number of reference channels that all carry the wave, or one gain per channel (e.g.
        ``(0.0, 1.0)`` for a controller that takes ``[r_z; r_θ]``).

    """
    gains = (1.0,) * channels if isinstance(channels, int) else tuple(float(g) for g in channels)
    return SquareReference(float(amplitude_rad), float(period_s), gains)


# --------------------------------------------------------------------------- plants
def _labels(labels: Sequence[str] | None, prefix: str, count: int) -> tuple[str, ...]:
    if labels is None:
        return tuple(f"{prefix}{i} [-]" for i in range(count))
    labels = tuple(labels)
    if len(labels) != count:
        raise ValueError(f"{len(labels)} labels for {count} {prefix} entries")
    return labels


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """A continuous LTI plant ``ẋ = A x + B u``, ``y = C x + D u``, stepped by exact ZOH.

    The discretisation :func:`lpvgen.sampling.zoh` at each distinct ``h`` is cached. The
    measurement at ``t_k`` sees the input held just before ``t_k`` (zero at ``k = 0``), so a
    non-zero ``D`` creates no algebraic loop with the controller.

    Attributes
    ----------
    A, B, C, D : ndarray
        Continuous matrices; ``D`` defaults to zero.
    state_labels, input_labels, output_labels : tuple of str
        ``"name [unit]"`` of each entry; default ``"x0 [-]"`` etc.
    tracked_output : int or None
        Index of the output the (single) reference tracks, used to label the reference.

    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray | None = None
    state_labels: tuple[str, ...] | None = None
    input_labels: tuple[str, ...] | None = None
    output_labels: tuple[str, ...] | None = None
    tracked_output: int | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        A = np.asarray(self.A, dtype=float)
        nx = A.shape[0]
        if A.shape != (nx, nx):
            raise ValueError(f"A must be square, got shape {A.shape}")
        B = np.asarray(self.B, dtype=float).reshape(nx, -1)
        C = np.asarray(self.C, dtype=float).reshape(-1, nx)
        D = np.zeros((C.shape[0], B.shape[1])) if self.D is None else \
            np.asarray(self.D, dtype=float).reshape(C.shape[0], B.shape[1])
        for name, value in (("A", A), ("B", B), ("C", C), ("D", D)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "state_labels", _labels(self.state_labels, "x", nx))
        object.__setattr__(self, "input_labels", _labels(self.input_labels, "u", B.shape[1]))
        object.__setattr__(self, "output_labels", _labels(self.output_labels, "y", C.shape[0]))

    @classmethod
    def from_statespace(cls, system, **labels) -> "LinearPlant":
        """A plant from a continuous ``control.StateSpace`` (``dt = 0``)."""
        if system.dt not in (0, None):
            raise ValueError(f"need a continuous system, got dt = {system.dt!r}")
        return cls(system.A, system.B, system.C, system.D, **labels)

    @property
    def nx(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return self.C.shape[0]

    def discrete(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """The exact ZOH matrices ``(A_d, B_d)`` at period ``h`` (s), cached."""
        key = float(h)
        cached = self._cache.get(key)
        if cached is None:
            if len(self._cache) >= ZOH_CACHE_SIZE:
                self._cache.clear()
            cached = zoh(self.A, self.B, key)
            self._cache[key] = cached
        return cached

    def measure(self, x: np.ndarray, u_held: np.ndarray) -> np.ndarray:
        """``y = C x + D u_held``."""
        return self.C @ x + self.D @ u_held

    def advance(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """The state after holding ``u`` for ``h`` seconds (exact)."""
        A_d, B_d = self.discrete(h)
        return A_d @ x + B_d @ u


@dataclass(frozen=True, eq=False)
class NonlinearPlant:
    """A continuous nonlinear plant ``ẋ = f(x, u)``, ``y = g(x)``, integrated by ``solve_ivp``.

    The input is held constant over each interval, and each interval is one ``solve_ivp`` call,
    so the integrator never steps across a discontinuity of ``u``.

    Attributes
    ----------
    dynamics : callable
        ``dynamics(x, u) -> ẋ`` with ``x`` of shape (nx,) and ``u`` of shape (nu,).
    outputs : callable
        ``outputs(x) -> y``.
    nx : int
        Number of states.
    nu : int
        Number of inputs. Default 1.
    method : str
        ``solve_ivp`` method. Default ``"DOP853"``.
    rtol, atol : float
        Integration tolerances. Default 1e-9 and 1e-12.
    state_labels, input_labels, output_labels : tuple of str
        ``"name [unit]"`` of each entry.
    tracked_output : int or None
        Index of the output the (single) reference tracks.

    """

    dynamics: Callable[[np.ndarray, np.ndarray], np.ndarray]
    outputs: Callable[[np.ndarray], np.ndarray]
    nx: int
    nu: int = 1
    method: str = "DOP853"
    rtol: float = 1e-9
    atol: float = 1e-12
    state_labels: tuple[str, ...] | None = None
    input_labels: tuple[str, ...] | None = None
    output_labels: tuple[str, ...] | None = None
    tracked_output: int | None = None

    def __post_init__(self) -> None:
        ny = np.atleast_1d(self.outputs(np.zeros(self.nx))).shape[0]
        object.__setattr__(self, "state_labels", _labels(self.state_labels, "x", self.nx))
        object.__setattr__(self, "input_labels", _labels(self.input_labels, "u", self.nu))
        object.__setattr__(self, "output_labels", _labels(self.output_labels, "y", ny))

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return len(self.output_labels)

    def measure(self, x: np.ndarray, u_held: np.ndarray) -> np.ndarray:
        """``y = outputs(x)``; the held input is ignored."""
        return np.atleast_1d(np.asarray(self.outputs(x), dtype=float))

    def advance(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """The state after holding ``u`` for ``h`` seconds."""
        u = np.array(u, dtype=float)
        solution = solve_ivp(lambda _t, state: self.dynamics(state, u), (0.0, float(h)), x,
                             method=self.method, rtol=self.rtol, atol=self.atol)
        if not solution.success:
            raise RuntimeError(f"solve_ivp failed over an interval of {h!r} s: {solution.message}")
        return solution.y[:, -1]


def t_pendulum_plant(params: t_pendulum.TPendulumParameters | None = None,
                     linear: bool = False) -> LinearPlant | NonlinearPlant:
    """The T-pendulum as a plant: nonlinear (eq. 41 corrected) or its linearisation at 0.

    Parameters
    ----------
    params : TPendulumParameters, optional
        Physical parameters, default docs/numerics.md §1.
    linear : bool
        Return the :class:`LinearPlant` of :func:`lpvgen.models.t_pendulum.linearise` instead.

    """
    params = t_pendulum.TPendulumParameters() if params is None else params
    labels = dict(state_labels=t_pendulum.STATE_LABELS, input_labels=t_pendulum.INPUT_LABELS,
                  output_labels=t_pendulum.OUTPUT_LABELS,
                  tracked_output=t_pendulum.THETA_OUTPUT_INDEX)
    if linear:
        return LinearPlant(*t_pendulum.linearise(params), **labels)
    return NonlinearPlant(partial(_pendulum_dynamics, params=params), t_pendulum.outputs, nx=4, nu=1,
                          **labels)


def _pendulum_dynamics(x: np.ndarray, u: np.ndarray, params: t_pendulum.TPendulumParameters) -> np.ndarray:
    return t_pendulum.dynamics(x, u, params)


# --------------------------------------------------------------------------- measurement, actuation
@dataclass(frozen=True)
class Quantisation:
    """Rounding of each measurement to its resolution (an encoder count).

    ``y_q = q·round(y/q)``: rounding to the nearest count, a zero-mean model of an incremental
    encoder. A resolution of 0 leaves that output exact.

    Attributes
    ----------
    resolution : ndarray, shape (ny,)
        One count of each output, in its units (m, rad, ...).

    """

    resolution: np.ndarray

    def __post_init__(self) -> None:
        resolution = np.atleast_1d(np.asarray(self.resolution, dtype=float))
        if np.any(~np.isfinite(resolution)) or np.any(resolution < 0.0):
            raise SpecError(f"quantisation.resolution = {resolution.tolist()!r}: must be finite and >= 0")
        object.__setattr__(self, "resolution", resolution)

    def apply(self, y: np.ndarray) -> np.ndarray:
        """The quantised measurement."""
        q = self.resolution
        safe = np.where(q > 0.0, q, 1.0)
        return np.where(q > 0.0, np.round(y / safe) * safe, y) + 0.0  # + 0.0: no negative zeros


def ecp505_quantisation() -> Quantisation:
    """The ECP 505 encoders for ``y = [z, θ]``: 1/12 800 m on z and 2π/16 000 rad on θ."""
    return Quantisation(np.array([ECP505_Z_RESOLUTION, ECP505_THETA_RESOLUTION]))


def _saturation_bounds(saturation: float | tuple[float, float] | None) -> tuple[float, float] | None:
    if saturation is None:
        return None
    if np.ndim(saturation) == 0:
        limit = float(saturation)
        if not limit > 0.0:
            raise SpecError(f"saturation = {limit!r}: the symmetric limit must be > 0 (N)")
        return -limit, limit
    low, high = (float(v) for v in saturation)
    if not low < high:
        raise SpecError(f"saturation = ({low!r}, {high!r}): need low < high (N)")
    return low, high


# --------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A closed-loop run, one row per sampling instant ``t_k``.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sampling instants (s).
    h : ndarray, shape (K,)
        Interval from ``t_k`` to ``t_{k+1}`` given to the controller and to the plant (s).
    r : ndarray, shape (K, n_r)
        References at ``t_k``.
    y : ndarray, shape (K, ny)
        Measurements at ``t_k`` as the controller saw them (after quantisation).
    u : ndarray, shape (K, nu)
        Controller output after saturation, held over ``[t_k, t_{k+1})`` (N for the pendulum).
    x : ndarray, shape (K, nx)
        Plant state at ``t_k``.
    flags : ndarray of int, shape (K,)
        Controller status flags (``set_period`` or-ed with ``update``).
    reference_labels, output_labels, input_labels, state_labels : tuple of str
        ``"name [unit]"`` of each column. A reference labelled like an output tracks it.
    diverged : bool
        True if the run stopped early because the state left the limit.

    """

    t: np.ndarray
    h: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    x: np.ndarray
    flags: np.ndarray
    reference_labels: tuple[str, ...]
    output_labels: tuple[str, ...]
    input_labels: tuple[str, ...]
    state_labels: tuple[str, ...]
    diverged: bool = False

    def _columns(self) -> list[tuple[str, np.ndarray]]:
        columns = [("t [s]", self.t), ("h [s]", self.h)]
        for prefix, labels, values in (("r", self.reference_labels, self.r),
                                       ("y", self.output_labels, self.y),
                                       ("u", self.input_labels, self.u),
                                       ("x", self.state_labels, self.x)):
            columns += [(f"{prefix}:{label}", values[:, i]) for i, label in enumerate(labels)]
        return columns

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write the run as CSV, one header row of ``name [unit]``, atomically.

        Columns: ``t [s]``, ``h [s]``, then ``r:``, ``y:``, ``u:``, ``x:`` columns with their
        labels, then ``flags [-]``. Floats are written with ``repr`` (shortest round-trip form), so
        :meth:`from_csv` gives the arrays back exactly.
        """
        columns = self._columns()
        header = [name for name, _ in columns] + ["flags [-]"]
        data = np.column_stack([values for _, values in columns]) if len(self.t) else \
            np.empty((0, len(columns)))

        def write(handle) -> None:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(header)
            for row, flag in zip(data, self.flags, strict=True):
                writer.writerow([repr(float(v)) for v in row] + [str(int(flag))])

        _write_atomically(Path(path), write, text=True)

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> "SimulationResult":
        """Read a file written by :meth:`to_csv` (``diverged`` is not stored and reads False)."""
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
        header, body = rows[0], rows[1:]
        data = np.array([[float(v) for v in row] for row in body]).reshape(len(body), len(header))
        groups: dict[str, list[int]] = {"r": [], "y": [], "u": [], "x": []}
        labels: dict[str, list[str]] = {"r": [], "y": [], "u": [], "x": []}
        for j, name in enumerate(header[2:-1], start=2):
            prefix, label = name.split(":", 1)
            groups[prefix].append(j)
            labels[prefix].append(label)
        return cls(t=data[:, 0], h=data[:, 1],
                   r=data[:, groups["r"]], y=data[:, groups["y"]], u=data[:, groups["u"]],
                   x=data[:, groups["x"]], flags=data[:, -1].astype(int),
                   reference_labels=tuple(labels["r"]), output_labels=tuple(labels["y"]),
                   input_labels=tuple(labels["u"]), state_labels=tuple(labels["x"]))

    def plot(self, path: str | os.PathLike) -> None:
        """Draw the outputs (each with the references labelled like it), u and h to a PNG.

        The tracked output comes first (θ and its reference for the pendulum), then the other
        outputs, the inputs, and h (ms). Uses the Agg canvas without pyplot, so no global
        backend state is touched. The file is written atomically.
        """
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        tracked = [i for i, label in enumerate(self.output_labels) if label in self.reference_labels]
        order = tracked + [i for i in range(len(self.output_labels)) if i not in tracked]
        unmatched = [j for j, label in enumerate(self.reference_labels) if label not in self.output_labels]
        panels = len(order) + (1 if unmatched else 0) + 2
        figure = Figure(figsize=(9.0, 2.0 * panels), constrained_layout=True)
        FigureCanvasAgg(figure)
        axes = figure.subplots(panels, 1, sharex=True)
        row = 0
        for i in order:
            axis = axes[row]
            label = self.output_labels[i]
            axis.plot(self.t, self.y[:, i], label=label)
            for j, ref_label in enumerate(self.reference_labels):
                if ref_label == label:
                    axis.plot(self.t, self.r[:, j], "--", label=f"reference {ref_label}")
            axis.set_ylabel(label)
            axis.legend(loc="upper right", fontsize="small")
            row += 1
        if unmatched:
            for j in unmatched:
                axes[row].plot(self.t, self.r[:, j], label=self.reference_labels[j])
            axes[row].set_ylabel("references")
            axes[row].legend(loc="upper right", fontsize="small")
            row += 1
        for i, label in enumerate(self.input_labels):
            axes[row].step(self.t, self.u[:, i], where="post", label=label)
        axes[row].set_ylabel(", ".join(self.input_labels))
        row += 1
        axes[row].step(self.t, 1e3 * self.h, where="post")
        axes[row].set_ylabel("h [ms]")
        axes[row].set_xlabel("t [s]")
        if self.diverged:
            figure.suptitle("diverged: run stopped early")
        _write_atomically(Path(path), lambda handle: figure.savefig(handle, format="png", dpi=100),
                          text=False)


def _write_atomically(path: Path, write: Callable, text: bool) -> None:
    """Write through a temporary file in the target folder, then ``os.replace`` it."""
    folder = path.parent if str(path.parent) else Path(".")
    handle = tempfile.NamedTemporaryFile(
        mode="w" if text else "wb", dir=folder, prefix=f".{path.name}.", suffix=".tmp", delete=False,
        **({"encoding": "utf-8", "newline": ""} if text else {}))
    try:
        with handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(handle.name, path)
    except BaseException:
        Path(handle.name).unlink(missing_ok=True)
        raise


# --------------------------------------------------------------------------- closed loop
def simulate(plant: LinearPlant | NonlinearPlant, controller, profile: PeriodProfile, duration: float,
             reference: Callable[[float], np.ndarray] | None, x0: np.ndarray | None = None,
             saturation: float | tuple[float, float] | None = None,
             quantisation: Quantisation | Sequence[float] | None = None,
             disturbance: Callable[[float], np.ndarray] | None = None,
             reference_labels: Sequence[str] | None = None,
             state_limit: float | None = 1e6) -> SimulationResult:
    """Simulate the sampled-data loop over ``duration`` seconds.

    Parameters
    ----------
    plant : LinearPlant or NonlinearPlant
        Anything with ``nx``, ``nu``, ``measure(x, u_held)``, ``advance(x, u, h)`` and labels.
    controller : object
        Duck-typed: ``set_period(h) -> flags``, ``output(v) -> u``, ``update(v)``; ``reset()``
        is called first if it exists. ``v = [r; y]``, references first.
    profile : PeriodProfile
        Gives ``h_k`` (s) for sample ``k`` at ``t_k``; see :func:`sample_schedule`.
    duration : float
        Samples are taken at every ``t_k < duration`` (s).
    reference : callable or None
        ``r(t) -> array`` of the references (e.g. :func:`square_reference`); None for none.
    x0 : array_like, optional
        Initial plant state, default zero.
    saturation : float or (float, float), optional
        Symmetric limit ``|u| <= saturation`` or bounds ``(low, high)`` on the controller output,
        in the input's units (N for the pendulum).
    quantisation : Quantisation or sequence of float, optional
        Resolution of each measurement, e.g. :func:`ecp505_quantisation`.
    disturbance : callable, optional
        ``d(t) -> array`` (nu,): input disturbance added to the saturated ``u``, sampled at
        ``t_k`` and held like ``u``.
    reference_labels : sequence of str, optional
        Labels of the references. Default: the tracked output's label if the plant has one and
        there is one reference, else ``"r0 [-]"``, ...
    state_limit : float or None
        The run stops early (``diverged=True``, a warning logged) when ``max|x|`` exceeds this or
        the state is not finite. None disables the check.

    Returns
    -------
    SimulationResult

    """
    if not (math.isfinite(duration) and duration > 0.0):
        raise SpecError(f"duration = {duration!r}: must be a finite time > 0 (s)")
    bounds = _saturation_bounds(saturation)
    if quantisation is not None and not isinstance(quantisation, Quantisation):
        quantisation = Quantisation(np.asarray(quantisation, dtype=float))
    x = np.zeros(plant.nx) if x0 is None else np.array(x0, dtype=float).reshape(plant.nx)
    u_held = np.zeros(plant.nu)
    if hasattr(controller, "reset"):
        controller.reset()

    times, periods, refs, meas, inputs, states, flag_list = [], [], [], [], [], [], []
    diverged = False
    t, k = 0.0, 0
    while t < duration:
        if state_limit is not None and not (np.all(np.isfinite(x)) and np.max(np.abs(x)) <= state_limit):
            log.warning("state left |x| <= %g at t = %.6g s: stopping the simulation", state_limit, t)
            diverged = True
            break
        h = float(profile.period(k, t))
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"profile gave h = {h!r} s at sample {k} (t = {t!r} s); need h > 0")
        y = plant.measure(x, u_held)
        if quantisation is not None:
            y = quantisation.apply(y)
        r = np.zeros(0) if reference is None else np.atleast_1d(np.asarray(reference(t), dtype=float))
        v = np.concatenate([r, y])
        flags = int(controller.set_period(h) or 0)
        u = np.atleast_1d(np.asarray(controller.output(v), dtype=float)).reshape(plant.nu)
        flags |= int(controller.update(v) or 0)
        if bounds is not None:
            u = np.clip(u, bounds[0], bounds[1])
        applied = u if disturbance is None else \
            u + np.atleast_1d(np.asarray(disturbance(t), dtype=float)).reshape(plant.nu)
        times.append(t)
        periods.append(h)
        refs.append(r)
        meas.append(y)
        inputs.append(u)
        states.append(x)
        flag_list.append(flags)
        x = plant.advance(x, applied, h)
        u_held = applied
        t += h
        k += 1

    n_r = refs[0].shape[0] if refs else (0 if reference is None else
                                         np.atleast_1d(reference(0.0)).shape[0])
    if reference_labels is None:
        tracked = getattr(plant, "tracked_output", None)
        if tracked is not None and n_r == 1:
            reference_labels = (plant.output_labels[tracked],)
        else:
            reference_labels = tuple(f"r{i} [-]" for i in range(n_r))
    reference_labels = tuple(reference_labels)
    if len(reference_labels) != n_r:
        raise ValueError(f"{len(reference_labels)} reference labels for {n_r} references")
    ny, nu, nx = len(plant.output_labels), plant.nu, plant.nx
    return SimulationResult(
        t=np.array(times), h=np.array(periods),
        r=np.array(refs).reshape(len(times), n_r), y=np.array(meas).reshape(len(times), ny),
        u=np.array(inputs).reshape(len(times), nu), x=np.array(states).reshape(len(times), nx),
        flags=np.array(flag_list, dtype=int),
        reference_labels=reference_labels, output_labels=tuple(plant.output_labels),
        input_labels=tuple(plant.input_labels), state_labels=tuple(plant.state_labels),
        diverged=diverged,
    )


# --------------------------------------------------------------------------- evaluation
def settling_time(t: np.ndarray, signal: np.ndarray, target: float, band: float = 0.05) -> float:
    """Time (s) after ``t[0]`` from which ``signal`` stays within the band around ``target``.

    The band is ``±band·|target − signal[0]|`` (5 % of the step by default); for a zero step it
    is ``±band·|target|``. Returns 0 if the signal is always inside, ``inf`` if the last sample
    is outside.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Times (s), starting at the step.
    signal : ndarray, shape (K,)
        The response.
    target : float
        Final value of the step.
    band : float
        Relative half-width of the band.

    """
    t = np.asarray(t, dtype=float)
    signal = np.asarray(signal, dtype=float)
    step = abs(target - signal[0])
    tolerance = band * (step if step > 0.0 else abs(target))
    outside = np.flatnonzero(np.abs(signal - target) > tolerance)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == len(t) - 1:
        return math.inf
    return float(t[last + 1] - t[0])


def max_control_increment(u: np.ndarray) -> float:
    """The largest ``|u_{k+1} − u_k|`` over consecutive samples and all inputs (input units)."""
    u = np.asarray(u, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    if u.shape[0] < 2:
        return 0.0
    return float(np.max(np.abs(np.diff(u, axis=0))))


def is_bounded(x: np.ndarray, limit: float) -> bool:
    """True if every state entry is finite and ``|x| <= limit`` (a bounded-state stability check)."""
    x = np.asarray(x, dtype=float)
    return bool(np.all(np.isfinite(x)) and np.max(np.abs(x), initial=0.0) <= limit)
