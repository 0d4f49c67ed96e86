"""The plant between the events of a co-simulation, and the error on a fixed evaluation grid.

:class:`PlantClock` holds the plant state, the held input and the time; :meth:`PlantClock.advance_to`
integrates up to an event (a sample or an actuation), recording the tracked error on a fixed grid
``k·step`` on the way. Matrix plants step by the exact ZOH (:class:`lpvgen.analysis.plants.ExactZoh`,
the simulator's, cached per period); the
nonlinear model of ``plant.model`` by ``solve_ivp`` (DOP853, rtol 1e-9, atol 1e-12), one call per
interval between events, so the integrator never crosses a jump of the input.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from lpvgen.analysis.plants import ExactZoh


@dataclass(frozen=True, eq=False)
class ZohPlant:
    """``ẋ = A x + B u``, ``y = C x + D u``, advanced exactly with the input held."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    _zoh: ExactZoh = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_zoh", ExactZoh(self.A, self.B))

    @property
    def nx(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    def measure(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """y = C x + D u."""
        return self.C @ x + self.D @ u

    def advance(self, x: np.ndarray, u: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The states at ``times`` (offsets > 0 from now, increasing, s) with ``u`` held."""
        states, previous = [], 0.0
        for t in times:
            A_d, B_d = self._zoh(float(t - previous))
            x = A_d @ x + B_d @ u
            states.append(x)
            previous = t
        return np.array(states)

    def lost(self, x: np.ndarray) -> bool:
        """A linear plant is lost only by leaving the state limit."""
        return False


@dataclass(frozen=True, eq=False)
class OdePlant:
    """A nonlinear model ``ẋ = f(x, u)``, ``y = g(x)`` integrated by ``solve_ivp``.

    ``model`` is a :class:`lpvgen.analysis.plants.NonlinearPlant` (its dynamics, outputs and
    tolerances); ``lost(x)`` is the model's own test of a lost plant (its module's ``lost``), if any.
    """

    model: object
    is_lost: Callable[[np.ndarray], bool] | None = None

    @property
    def nx(self) -> int:
        """Number of states."""
        return self.model.nx

    def measure(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """y = g(x)."""
        return np.atleast_1d(np.asarray(self.model.outputs(x), dtype=float))

    def advance(self, x: np.ndarray, u: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The states at ``times`` (offsets > 0 from now, increasing, s) with ``u`` held."""
        dynamics = self.model.dynamics

        def rhs(_t: float, state: np.ndarray) -> np.ndarray:
            return dynamics(state, u)

        solution = solve_ivp(rhs, (0.0, float(times[-1])), x, method=self.model.method, rtol=self.model.rtol,
                             atol=self.model.atol, t_eval=times)
        if not solution.success:
            raise RuntimeError(f"solve_ivp failed over {times[-1]!r} s: {solution.message}")
        return solution.y.T

    def lost(self, x: np.ndarray) -> bool:
        """The model's own test, if it has one."""
        return bool(self.is_lost(x)) if self.is_lost is not None else False


@dataclass(frozen=True)
class LossTest:
    """When a co-simulated plant counts as lost, in the signals' own units.

    Attributes
    ----------
    tracked_names : tuple of str
        The tracked signals' names (with unit) for the message.
    tracked_bounds : ndarray, shape (k,)
        A tracked signal is lost when it is farther than this from its reference.
    output_names : tuple of str
        Names (with unit) of the measured outputs that have a range.
    output_ranges : tuple of (int, float, float)
        ``(output index, low, high)``: lost when that output leaves ``[low, high]``.
    state_limit : float or None
        With a scenario's ``state_limit``: lost when ``max|x|`` exceeds it (plant units).
    why : str
        How the bounds were set (for the message), e.g. "100 x the reference amplitude".
    """

    tracked_names: tuple[str, ...]
    tracked_bounds: np.ndarray
    output_names: tuple[str, ...] = ()
    output_ranges: tuple[tuple[int, float, float], ...] = ()
    state_limit: float | None = None
    why: str = ""

    def reason(self, x: np.ndarray, error: np.ndarray, y: np.ndarray | None) -> str | None:
        """Why the plant is lost at state ``x`` (tracking ``error``, outputs ``y``), or None."""
        if not np.all(np.isfinite(x)):
            return "the plant state is not finite"
        if self.state_limit is not None and np.max(np.abs(x), initial=0.0) > self.state_limit:
            i = int(np.argmax(np.abs(x)))
            return f"|x[{i}]| = {abs(float(x[i])):.4g} exceeds state_limit = {self.state_limit:g}"
        far = np.abs(error) > self.tracked_bounds
        if np.any(far):
            i = int(np.argmax(far))
            return (f"{self.tracked_names[i]} is {abs(float(error[i])):.4g} from its reference, beyond "
                    f"{float(self.tracked_bounds[i]):.4g} ({self.why})")
        if y is not None:
            for name, (i, low, high) in zip(self.output_names, self.output_ranges, strict=True):
                if not low <= y[i] <= high:
                    return f"{name} = {float(y[i]):.4g} left [{low:.4g}, {high:.4g}] ({self.why})"
        return None


@dataclass(eq=False)
class PlantClock:
    """The plant of one run: state, held input and time, plus the tracked error on a fixed grid.

    Attributes
    ----------
    plant : ZohPlant or OdePlant
        The plant model.
    tracked : ndarray, shape (k, nx)
        Rows that select the tracked signals from the state.
    reference : callable
        ``r(t) -> array (k,)``.
    step : float
        Spacing of the evaluation grid (s).
    loss : LossTest or float
        When the plant counts as lost (:class:`LossTest`), besides the model's own test; a float is
        a ``state_limit`` alone (``max|x|`` in plant units).
    """

    plant: ZohPlant | OdePlant
    tracked: np.ndarray
    reference: Callable[[float], np.ndarray]
    step: float
    loss: "LossTest | float"
    nu: int
    t: float = 0.0
    x: np.ndarray = None
    u: np.ndarray = None
    lost_at: float | None = None
    lost_reason: str | None = None
    grid_t: list = field(default_factory=list)
    grid_error: list = field(default_factory=list)
    grid_tracked: list = field(default_factory=list)
    iu2: float = 0.0
    _next_grid: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.loss, LossTest):
            self.loss = LossTest((), np.zeros(0), state_limit=float(self.loss))
        self.x = np.zeros(self.plant.nx) if self.x is None else np.asarray(self.x, dtype=float)
        self.u = np.zeros(self.nu) if self.u is None else self.u
        self._record(0.0, self.x)
        self._next_grid = 1

    def _record(self, t: float, x: np.ndarray) -> None:
        value = self.tracked @ x
        self.grid_t.append(t)
        self.grid_tracked.append(value)
        self.grid_error.append(np.asarray(self.reference(t), dtype=float) - value)

    def _check(self, t: float, x: np.ndarray) -> bool:
        error = np.asarray(self.reference(t), dtype=float) - self.tracked @ x
        y = np.atleast_1d(self.plant.measure(x, self.u)) if self.loss.output_ranges else None
        reason = self.loss.reason(x, error, y)
        if reason is None and self.plant.lost(x):
            reason = "the model's own test of a lost plant"
        if reason is not None:
            self.lost_at, self.lost_reason = t, reason
            return False
        return True

    def advance_to(self, t_end: float) -> None:
        """Integrate with the held input up to ``t_end`` (s); nothing once the plant is lost."""
        if self.lost_at is not None or t_end <= self.t:
            return
        grid = []
        while self._next_grid * self.step < t_end:
            grid.append(self._next_grid * self.step)
            self._next_grid += 1
        times = np.array(grid + [t_end]) - self.t
        states = self.plant.advance(self.x, self.u, times)
        for g, state in zip(grid, states[:-1], strict=False):
            self._record(g, state)
            if not self._check(g, state):
                self.iu2 += float(self.u @ self.u) * (g - self.t)
                self.t, self.x = g, state
                return
        self.iu2 += float(self.u @ self.u) * (t_end - self.t)
        self.t, self.x = t_end, states[-1]
        self._check(t_end, self.x)

    def measure(self) -> np.ndarray:
        """The measured outputs now."""
        return np.atleast_1d(self.plant.measure(self.x, self.u))

    def actuate(self, u: np.ndarray) -> None:
        """Hold ``u`` from now on."""
        self.u = np.asarray(u, dtype=float).reshape(self.nu)
