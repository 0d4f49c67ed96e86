"""The sampled-data loop under a varying sampling period (paper §V.E), for any plant and controller.

One run couples a continuous plant, integrated between samples, to a discrete controller that is
told each sampling interval. At sample ``k`` (time ``t_k``):

1. the profile gives ``h_k`` = the interval from sample ``k`` to sample ``k+1`` (the controller
   knows the interval up to the next sample, as in the paper);
2. the plant is measured, ``y_k = outputs(x(t_k))``, optionally quantised to encoder counts;
3. the controller input is ``v_k = [r(t_k); y_k]`` (references first, then measurements), and
   the controller runs ``set_period(h_k)``, ``u_k = output(v_k)``, ``update(v_k)``;
4. ``u_k`` is saturated at the actuator limits (if any), an optional input disturbance is added,
   and the sum is held over ``[t_k, t_k + h_k)`` while the plant is integrated.

The computation delay is zero: ``u_k`` acts from ``t_k``. The controller is duck-typed (any object
with ``set_period``, ``output`` and ``update``, and optionally ``reset``), so a C-backed controller
drops in for :class:`lpvgen.synthesis.controller.LPVController`.
"""

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lpvgen.analysis.profiles import PeriodProfile
from lpvgen.analysis.result import SimulationResult
from lpvgen.runtime.errors import SpecError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Quantisation:
    """Rounding of each measurement to its resolution (an encoder count).

    ``y_q = q·round(y/q)``: rounding to the nearest count, a zero-mean model of an incremental
    encoder. A resolution of 0 leaves that output exact.

    Attributes
    ----------
    resolution : ndarray, shape (ny,)
        One count of each output, in its unit.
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


Saturation = float | tuple[float, float] | Sequence[tuple[float, float] | None] | None


def saturation_bounds(saturation: Saturation, nu: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-input ``(low, high)`` arrays of an actuator saturation, or None for none.

    Parameters
    ----------
    saturation : float, (float, float), sequence of (float, float) or None, or None
        A symmetric limit ``|u_i| <= s`` on every input, one ``(low, high)`` pair for every input, or
        one pair (or None for an unlimited input) per input, as ``spec.signals.input_limits`` gives.
    nu : int
        Number of plant inputs.
    """
    if saturation is None:
        return None
    if np.ndim(saturation) == 0:
        limit = float(saturation)
        if not limit > 0.0:
            raise SpecError(f"saturation = {limit!r}: the symmetric limit must be > 0")
        return np.full(nu, -limit), np.full(nu, limit)
    items = list(saturation)
    if len(items) == 2 and all(item is not None and np.ndim(item) == 0 for item in items):
        items = [tuple(items)] * nu
    if len(items) != nu:
        raise SpecError(f"saturation: {len(items)} limits for {nu} plant inputs; give one (low, high) "
                        "or None per input")
    if all(item is None for item in items):
        return None
    low = np.array([-math.inf if item is None else float(item[0]) for item in items])
    high = np.array([math.inf if item is None else float(item[1]) for item in items])
    if not np.all(low < high):
        raise SpecError(f"saturation = {items!r}: need low < high for every input")
    return low, high


def run_loop(plant, controller, profile: PeriodProfile, duration: float,
             reference: Callable[[float], np.ndarray] | None, x0: np.ndarray | None = None,
             saturation: Saturation = None, quantisation: Quantisation | Sequence[float] | None = None,
             disturbance: Callable[[float], np.ndarray] | None = None,
             reference_labels: Sequence[str] | None = None, tracked: np.ndarray | None = None,
             tracked_labels: Sequence[str] | None = None, state_limit: float | None = 1e6,
             warn_on_divergence: bool = True) -> SimulationResult:
    """Simulate the sampled-data loop over ``duration`` seconds.

    Parameters
    ----------
    plant : LinearPlant, NonlinearPlant or RungeKuttaPlant
        Anything with ``nx``, ``nu``, ``measure(x, u_held)``, ``advance(x, u, h)`` and labels.
    controller : object
        Duck-typed: ``set_period(h) -> flags``, ``output(v) -> u``, ``update(v)``; ``reset()``
        is called first if it exists. ``v = [r; y]``, references first.
    profile : PeriodProfile
        Gives ``h_k`` (s) for sample ``k`` at ``t_k``; see :func:`~lpvgen.analysis.profiles.sample_schedule`.
    duration : float
        Samples are taken at every ``t_k < duration`` (s).
    reference : callable or None
        ``r(t) -> array`` of the references (e.g. :func:`~lpvgen.analysis.square_reference`); None for none.
    x0 : array_like, optional
        Initial plant state, default zero.
    saturation : see :func:`saturation_bounds`, optional
        Actuator limits on the controller output, in the inputs' units.
    quantisation : Quantisation or sequence of float, optional
        Resolution of each measurement.
    disturbance : callable, optional
        ``d(t) -> array`` (nu,): input disturbance added to the saturated ``u``, sampled at
        ``t_k`` and held like ``u``.
    reference_labels : sequence of str, optional
        Labels of the references. Default: the tracked labels when there is one per reference, else
        ``r0``, ``r1``, …
    tracked : ndarray, shape (n_tracked, nx), optional
        Rows ``M`` of the tracked signals ``M x``, recorded in the result.
    tracked_labels : sequence of str, optional
        Their labels; default ``e0``, ``e1``, …
    state_limit : float or None
        The run stops early (``diverged=True``) when ``max|x|`` exceeds this or the state is not
        finite. None disables the check.
    warn_on_divergence : bool
        Log a warning when the run stops early (False: the caller says it in its own words).

    Returns
    -------
    SimulationResult
    """
    if not (math.isfinite(duration) and duration > 0.0):
        raise SpecError(f"duration = {duration!r}: must be a finite time > 0 (s)")
    nx, nu = plant.nx, plant.nu
    bounds = saturation_bounds(saturation, nu)
    if quantisation is not None and not isinstance(quantisation, Quantisation):
        quantisation = Quantisation(np.asarray(quantisation, dtype=float))
    x = np.zeros(nx) if x0 is None else np.array(x0, dtype=float).reshape(nx)
    u_held = np.zeros(nu)
    if hasattr(controller, "reset"):
        controller.reset()
    no_reference = np.zeros(0)
    isfinite, concatenate, asarray = math.isfinite, np.concatenate, np.asarray

    times, periods, refs, meas, inputs, states, flag_list = [], [], [], [], [], [], []
    diverged = False
    t, k = 0.0, 0
    while t < duration:
        if state_limit is not None and not abs(x).max() <= state_limit:  # NaN fails <= too
            if warn_on_divergence:
                log.warning("the state left the bound |x| ≤ %g at t = %.4g s: stopping the simulation",
                            state_limit, t)
            diverged = True
            break
        h = float(profile.period(k, t))
        if not (isfinite(h) and h > 0.0):
            raise ValueError(f"profile gave h = {h!r} s at sample {k} (t = {t!r} s); need h > 0")
        y = plant.measure(x, u_held)
        if quantisation is not None:
            y = quantisation.apply(y)
        r = no_reference if reference is None else asarray(reference(t), dtype=float).reshape(-1)
        v = concatenate((r, y))
        flags = int(controller.set_period(h) or 0)
        u = asarray(controller.output(v), dtype=float).reshape(nu)
        flags |= int(controller.update(v) or 0)
        if bounds is not None:
            u = np.minimum(np.maximum(u, bounds[0]), bounds[1])
        applied = u if disturbance is None else u + asarray(disturbance(t), dtype=float).reshape(nu)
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
    count = len(times)
    M = np.zeros((0, nx)) if tracked is None else np.asarray(tracked, dtype=float).reshape(-1, nx)
    tracked_labels = tuple(f"e{i}" for i in range(M.shape[0])) if tracked_labels is None \
        else tuple(tracked_labels)
    if len(tracked_labels) != M.shape[0]:
        raise ValueError(f"{len(tracked_labels)} tracked labels for {M.shape[0]} tracked rows")
    if reference_labels is None:
        reference_labels = tracked_labels if len(tracked_labels) == n_r else \
            tuple(f"r{i}" for i in range(n_r))
    reference_labels = tuple(reference_labels)
    if len(reference_labels) != n_r:
        raise ValueError(f"{len(reference_labels)} reference labels for {n_r} references")
    x_all = np.array(states).reshape(count, nx)
    return SimulationResult(
        t=np.array(times), h=np.array(periods),
        r=np.array(refs).reshape(count, n_r), y=np.array(meas).reshape(count, len(plant.output_labels)),
        u=np.array(inputs).reshape(count, nu), x=x_all,
        flags=np.array(flag_list, dtype=int),
        reference_labels=reference_labels, output_labels=tuple(plant.output_labels),
        input_labels=tuple(plant.input_labels), state_labels=tuple(plant.state_labels),
        tracked=x_all @ M.T, tracked_labels=tracked_labels, diverged=diverged,
    )
