"""The closed loop of a design: its controller, its plant, a profile and a reference, named from the spec.

:func:`simulate` is the one call from a design (or a design.json) to a :class:`SimulationResult`:
``lpvgen.analysis.simulate(design, profile="sine", duration=60.0)``. Labels, the tracked signals
and the actuator limits come from ``design.spec.signals``.
"""

import math
import os

import numpy as np

from lpvgen.analysis.loop import Quantisation, run_loop
from lpvgen.analysis.plants import plant_for
from lpvgen.analysis.profiles import PeriodProfile, profile_by_name
from lpvgen.analysis.references import square_reference
from lpvgen.analysis.result import SimulationResult
from lpvgen.analysis.settings import ScenarioSettings
from lpvgen.runtime.errors import SpecError


def require_tracking(design, what: str) -> None:
    """Raise SpecError unless the design is of the tracking kind (Fig. 4), which ``what`` needs."""
    if design.spec.kind != "tracking" or design.spec.plant is None:
        raise SpecError(f"problem.kind = {design.spec.kind!r}: {what} needs a tracking problem (Fig. 4); "
                        "use problem.kind = \"tracking\"")


class ScheduleOnChange:
    """Forwards to an LPVController (:mod:`lpvgen.synthesis.controller`), calling ``set_period`` on a change.

    ``set_period`` is a pure function of h (α(h), then the blend), so skipping a repeat leaves the
    controller bit-for-bit as calling it would. A non-zero flag from either call disables the skip
    for the next sample. This removes the blend from every sample of a constant or piecewise-constant
    profile.
    """

    def __init__(self, controller):
        self.controller = controller
        self._last_h: float | None = None

    def reset(self) -> None:
        """Reset the controller."""
        self.controller.reset()
        self._last_h = None

    def set_period(self, h: float) -> int:
        """Schedule at ``h`` unless the last call had the same ``h`` and no flags."""
        if h == self._last_h:
            return 0
        flags = self.controller.set_period(h)
        self._last_h = h if flags == 0 else None
        return flags

    def output(self, v: np.ndarray) -> np.ndarray:
        """``u = C x + D v``."""
        return self.controller.output(v)

    def update(self, v: np.ndarray) -> int:
        """``x ← A x + B v``."""
        flags = self.controller.update(v)
        if flags:
            self._last_h = None
        return flags


def _load(design):
    if isinstance(design, str | os.PathLike):
        from lpvgen.pipeline.design import Design

        return Design.load(design)
    return design


def simulate(design, profile: str | PeriodProfile = "sine", duration: float = 60.0, plant=None,
             reference=None, amplitude: float | None = None, reference_period_s: float | None = None,
             period: float | None = None, seed: int | None = None, x0=None,
             quantisation: Quantisation | None = None, disturbance=None, saturate: bool = True,
             fast: bool = True, state_limit: float | None = 1e6,
             warn_on_divergence: bool = True) -> SimulationResult:
    """One closed loop of ``design.controller`` on the design's plant.

    Parameters
    ----------
    design : Design or path
        A tracking design, or the path of its design.json.
    profile : str or PeriodProfile
        A profile (e.g. :func:`~lpvgen.analysis.sine_period`) or a name of
        :func:`~lpvgen.analysis.profiles.profile_by_name` over the design's [h_min, h_max]
        (default ``"sine"``, Fig. 7).
    duration : float
        Length of the run (s).
    plant : {"linear", "nonlinear"} or plant, optional
        A plant object (:func:`~lpvgen.analysis.linear_plant`, …) or its kind; default the nonlinear
        model if the spec names one, else the linear plant.
    reference : callable, optional
        ``r(t)``, one entry per tracked signal; default a square reference of ``amplitude`` and
        ``reference_period_s`` on every tracked signal.
    amplitude, reference_period_s : float, optional
        The default reference; default :meth:`ScenarioSettings.for_design`.
    period, seed : optional
        Of a named profile (see :func:`~lpvgen.analysis.profiles.profile_by_name`).
    x0 : array_like, optional
        Initial plant state.
    quantisation : Quantisation, optional
        Measurement resolution.
    disturbance : callable, optional
        Input disturbance ``d(t)``.
    saturate : bool
        Saturate u at the actuator limits of ``spec.signals.inputs`` (when given).
    fast : bool
        RK4 for a nonlinear plant given by kind and :class:`ScheduleOnChange` around the controller
        (both exact to rounding; ``tests/analysis/test_report.py``); False uses ``solve_ivp`` and the bare
        controller.
    state_limit : float or None
        The run stops early (``diverged``) when ``max|x|`` exceeds it.
    warn_on_divergence : bool
        Log a warning when the run stops early.

    Returns
    -------
    SimulationResult
    """
    design = _load(design)
    require_tracking(design, "a closed-loop simulation")
    settings = ScenarioSettings.for_design(design)
    if isinstance(profile, str):
        p = design.polytope
        profile = profile_by_name(profile, p.h_min, p.h_max, period=period,
                                  seed=settings.random_seed if seed is None else seed,
                                  sine_omega=settings.sine_omega, square_period_s=settings.square_period_s,
                                  random_hold_s=settings.random_hold_s)
    if not (math.isfinite(duration) and duration > 0.0):
        raise SpecError(f"duration = {duration!r}: must be a finite time > 0 (s)")
    if plant is None or isinstance(plant, str):
        plant = plant_for(design, plant, fast)
    signals = design.spec.signals
    tracked = design.spec.problem.tracked
    if reference is None:
        amplitude = settings.amplitude if amplitude is None else amplitude
        reference_period_s = settings.reference_period_s if reference_period_s is None else reference_period_s
        if not (math.isfinite(amplitude) and amplitude > 0.0):
            raise SpecError(f"amplitude = {amplitude!r}: must be a finite level > 0")
        if not (math.isfinite(reference_period_s) and reference_period_s > 0.0):
            raise SpecError(f"reference_period_s = {reference_period_s!r}: must be a finite time > 0 (s)")
        reference = square_reference(amplitude, reference_period_s, tracked.shape[0])
    controller = ScheduleOnChange(design.controller) if fast else design.controller
    return run_loop(plant, controller, profile, duration, reference, x0=x0,
                    saturation=signals.input_limits if saturate else None, quantisation=quantisation,
                    disturbance=disturbance, tracked=tracked,
                    tracked_labels=tuple(s.label() for s in signals.tracked),
                    state_limit=state_limit, warn_on_divergence=warn_on_divergence)


def tracked_outputs(design) -> tuple[int, ...]:
    """Indices of the outputs that are a tracked signal (row of C equal to a row of M, row of D zero)."""
    plant, M = design.spec.plant, design.spec.problem.tracked
    return tuple(i for i, row in enumerate(plant.C)
                 if not np.any(plant.D[i]) and any(np.array_equal(row, m) for m in M))


def untracked_outputs(design) -> tuple[int, ...]:
    """Indices of the outputs that are not a tracked signal: the ones a response figure draws on their own."""
    tracked = tracked_outputs(design)
    return tuple(i for i in range(design.spec.plant.C.shape[0]) if i not in tracked)
