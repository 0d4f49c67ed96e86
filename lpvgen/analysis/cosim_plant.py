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

from .plants import ExactZoh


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
    state_limit : float
        The plant is lost when ``max|x|`` exceeds this or the state is not finite.
    """

    plant: ZohPlant | OdePlant
    tracked: np.ndarray
    reference: Callable[[float], np.ndarray]
    step: float
    state_limit: float
    nu: int
    t: float = 0.0
    x: np.ndarray = None
    u: np.ndarray = None
    lost_at: float | None = None
    grid_t: list = field(default_factory=list)
    grid_error: list = field(default_factory=list)
    grid_tracked: list = field(default_factory=list)
    iu2: float = 0.0
    _next_grid: int = 0

    def __post_init__(self) -> None:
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
        if not (np.all(np.isfinite(x)) and np.max(np.abs(x)) <= self.state_limit) or self.plant.lost(x):
            self.lost_at = t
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
