"""The gain-scheduled controller K(h) = Σ α_i(h) Θ_i (eq. 36) and its reference step.

:class:`LPVController` holds the vertex matrices of a discrete controller
``x⁺ = A(α) x + B(α) v``, ``u = C(α) x + D(α) v``, the polytope that schedules them and the
actuator limits of u. The reference step (:meth:`set_period`, :meth:`output`, :meth:`update`) does
what the generated C does, with the same decisions: the same period clamping and snapping to the
ends of the range, the same status flags, the same clamping of u to its limits, the blend
accumulated from vertex 0 upwards, the state updated in increment form ``x ← x + ((A − I) x + B y)``.
It does **not** follow the C operation for operation, so in double precision the two agree to
rounding, not bit for bit: its tables are laid out ``[[A − I, B], [C, D]]`` where the C has
``[C D; A − I B]`` (the layout does not change the element-wise blend); α(h) comes from
:meth:`Polytope.coordinates`, which divides by δ_max and raises s to the powers s**k, where the C
multiplies by the literal 1/δ_max and keeps a running product; and the products ``C x + D y`` and
``(A − I) x + B y`` are numpy matrix products, whose summation order is the BLAS library's, where
the C sums each row left to right. The C equivalence tests (tests/codegen/test_codegen_closed_loop.py)
bound the difference in closed loop.
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lpvgen.synthesis.polytope import Polytope

if TYPE_CHECKING:  # python-control imports matplotlib: only where a frozen system is asked for
    import control

#: Status flags returned by :meth:`LPVController.set_period` and held in ``flags``; the generated C
#: defines the same values as ``LPV_FLAG_*``.
FLAG_OK = 0
FLAG_H_BELOW_RANGE = 1   # h < h_min: clamped to h_min
FLAG_H_ABOVE_RANGE = 2   # h > h_max (or +inf): clamped to h_max
FLAG_H_NOT_A_NUMBER = 4  # h is NaN: the last valid h is kept
FLAG_Y_NOT_FINITE = 8    # a measurement is NaN or ±inf: the state update is skipped
FLAG_STATE_OVERFLOW = 16  # the update would make the state non-finite (huge finite y): undone
FLAG_U_SATURATED = 32    # an output u was clamped to its actuator limits

#: A period within this fraction of h_max of an end of [h_min, h_max] is scheduled at that end
#: without a flag (an h computed as h_min + k·step lands a rounding error past h_max).
PERIOD_END_TOLERANCE = 1e-9
#: In single precision the end tolerance is at least this many float ulps of h_max: 1e-9·h_max is
#: below one float ulp, and a period measured or computed in float is a few roundings from its value.
SINGLE_END_ULPS = 8


def period_end_tolerance(h_max: float, precision: str = "double") -> float:
    """The distance (s) within which a period is scheduled at an end of the range, unflagged.

    Parameters
    ----------
    h_max : float
        The upper end of the period range (s).
    precision : str
        ``"double"`` or ``"single"``: the arithmetic of the controller's C.

    Returns
    -------
    float
        ``PERIOD_END_TOLERANCE·h_max``; in single precision at least ``SINGLE_END_ULPS`` float ulps
        of h_max.
    """
    tolerance = PERIOD_END_TOLERANCE * h_max
    if precision == "single":
        tolerance = max(tolerance, SINGLE_END_ULPS * float(np.spacing(np.float32(h_max))))
    return tolerance


@dataclass(frozen=True)
class VertexMatrices:
    """State-space matrices ``(A, B, C, D)`` of a controller at one vertex ω_i."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def stacked(self) -> np.ndarray:
        """Θ_i = [[A, B], [C, D]] as one matrix."""
        return np.block([[self.A, self.B], [self.C, self.D]])

    def increment_form(self) -> np.ndarray:
        """[[A − I, B], [C, D]]: the table the C runtime blends (state update ``x ← x + (A − I)x + By``)."""
        return np.block([[self.A - np.eye(self.A.shape[0]), self.B], [self.C, self.D]])


@dataclass(frozen=True, eq=False)
class LPVController:
    """A polytopic discrete controller scheduled by the sampling period.

    Attributes
    ----------
    polytope : Polytope
        Vertices ω_i and the explicit coordinates α(h).
    vertices : tuple of VertexMatrices
        One controller per vertex, in the order of ``polytope.vertices``.
    input_names, output_names : tuple of str
        Names of the controller inputs (references first, then measurements) and outputs.
    output_limits : tuple of (float, float) or None
        Per output u, the actuator limits ``(min, max)`` it is clamped to, or None; empty for no
        limits at all.
    precision : str
        The arithmetic of the C this is the reference of, ``"double"`` or ``"single"``: it sets the
        period end tolerance (:func:`period_end_tolerance`); the arithmetic here is always double.
    anti_windup : ndarray, shape (nx, nu), or None
        The static anti-windup gain E: the state update adds ``E (sat(u) − u)`` with ``u = C x``
        (lpvgen.synthesis.antiwindup); None: no anti-windup.
    """

    polytope: Polytope
    vertices: tuple[VertexMatrices, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    output_limits: tuple[tuple[float, float] | None, ...] = ()
    precision: str = "double"
    anti_windup: np.ndarray | None = None
    _state: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.precision not in ("double", "single"):
            raise ValueError(f"precision {self.precision!r}: use 'double' or 'single'")
        if len(self.vertices) != self.polytope.num_vertices:
            raise ValueError(f"{len(self.vertices)} vertex controllers for "
                             f"{self.polytope.num_vertices} polytope vertices")
        if self.output_limits and len(self.output_limits) != self.nu:
            raise ValueError(f"{len(self.output_limits)} output limits for {self.nu} outputs")
        if self.anti_windup is not None:
            if np.shape(self.anti_windup) != (self.nx, self.nu):
                raise ValueError(f"anti-windup gain of shape {np.shape(self.anti_windup)}, not "
                                 f"({self.nx}, {self.nu})")
            if not has_one_output_map(self.vertices):
                raise ValueError("anti-windup needs one output map u = C x (D = 0) at every vertex")
        self.reset()

    def with_output_limits(self, output_limits: tuple[tuple[float, float] | None, ...]) -> "LPVController":
        """The same controller with other actuator limits (a fresh state)."""
        return LPVController(self.polytope, self.vertices, self.input_names, self.output_names,
                             tuple(output_limits), self.precision, self.anti_windup)

    def for_precision(self, precision: str) -> "LPVController":
        """The same controller as the reference of a C in ``precision`` (a fresh state)."""
        return LPVController(self.polytope, self.vertices, self.input_names, self.output_names,
                             self.output_limits, precision, self.anti_windup)

    def with_anti_windup(self, E: np.ndarray | None) -> "LPVController":
        """The same controller with the static anti-windup gain ``E`` (None: none), a fresh state."""
        return LPVController(self.polytope, self.vertices, self.input_names, self.output_names,
                             self.output_limits, self.precision,
                             None if E is None else np.array(E, dtype=float))

    @property
    def nx(self) -> int:
        """Controller order n_K."""
        return self.vertices[0].A.shape[0]

    @property
    def ny(self) -> int:
        """Number of controller inputs (references, then measurements)."""
        return self.vertices[0].B.shape[1]

    @property
    def nu(self) -> int:
        """Number of controller outputs (plant inputs)."""
        return self.vertices[0].C.shape[0]

    def blend(self, alpha: np.ndarray, increment: bool = False) -> np.ndarray:
        """Θ(α) = Σ α_i Θ_i, accumulated from vertex 0 upwards as the C runtime does.

        With ``increment=True`` the state block is ``A − I`` (the tables of the generated C).
        """
        if increment:
            tables = self._state.get("increment_tables")
            if tables is None:
                tables = [v.increment_form() for v in self.vertices]
                self._state["increment_tables"] = tables
        else:
            tables = [v.stacked() for v in self.vertices]
        theta = alpha[0] * tables[0]
        for a, table in zip(alpha[1:], tables[1:], strict=True):
            theta = theta + a * table
        return theta

    def matrices_at(self, h: float) -> VertexMatrices:
        """The frozen controller matrices at period ``h`` (s), ``h`` in [h_min, h_max]."""
        theta = self.blend(self.polytope.coordinates(h))
        nx = self.nx
        return VertexMatrices(theta[:nx, :nx], theta[:nx, nx:], theta[nx:, :nx], theta[nx:, nx:])

    def at(self, h: float) -> "control.StateSpace":
        """The frozen controller at period ``h`` as a discrete ``control.StateSpace(dt=h)``."""
        import control

        m = self.matrices_at(h)

        return control.StateSpace(m.A, m.B, m.C, m.D, h)

    # ----------------------------------------------------------------- reference step (C mirror)
    def reset(self) -> None:
        """Zero the state and schedule at h_min, as ``p_init`` does."""
        self._state["x"] = np.zeros(self.nx)
        self._state["h"] = self.polytope.h_min
        self._state["flags"] = FLAG_OK
        self._state["end_tolerance"] = period_end_tolerance(self.polytope.h_max, self.precision)
        self._state["theta"] = self.blend(self.polytope.coordinates(self.polytope.h_min), increment=True)
        self._state["y_last"] = None

    @property
    def state(self) -> np.ndarray:
        """The controller state x_K (a copy)."""
        return self._state["x"].copy()

    @property
    def flags(self) -> int:
        """The flags held: those of the last :meth:`set_period`, OR-ed with later update and clamp flags."""
        return self._state["flags"]

    @property
    def period(self) -> float:
        """The period (s) the controller is currently scheduled at."""
        return self._state["h"]

    def set_period(self, h: float) -> int:
        """Clamp ``h`` into [h_min, h_max], compute α(h) and blend; return the status flags.

        An ``h`` within :func:`period_end_tolerance` of an end is scheduled at that end, unflagged.
        """
        flags = FLAG_OK
        h_min, h_max = self.polytope.h_min, self.polytope.h_max
        tolerance = self._state["end_tolerance"]
        if math.isnan(h):
            h = self._state["h"]
            flags |= FLAG_H_NOT_A_NUMBER
        elif h < h_min - tolerance:
            h = h_min
            flags |= FLAG_H_BELOW_RANGE
        elif h > h_max + tolerance:
            h = h_max
            flags |= FLAG_H_ABOVE_RANGE
        elif h <= h_min + tolerance:
            h = h_min
        elif h >= h_max - tolerance:
            h = h_max
        if float(h) != self._state["h"] or "theta" not in self._state:
            self._state["theta"] = self.blend(self.polytope.coordinates(h), increment=True)
        self._state["h"] = float(h)
        self._state["flags"] = flags
        return flags

    def output(self, y: np.ndarray) -> np.ndarray:
        """u = C x + D y with the current blended matrices (non-finite y entries count as 0).

        Each u with limits is clamped to them; a clamp sets ``FLAG_U_SATURATED``. Without
        ``anti_windup`` the state update does not see the clamp.
        """
        y = np.asarray(y, dtype=float)
        y_used = y if np.isfinite(y).all() else np.where(np.isfinite(y), y, 0.0)
        theta, nx = self._state["theta"], self.nx
        u = theta[nx:, :nx] @ self._state["x"] + theta[nx:, nx:] @ y_used
        u, saturated = self._saturate(u)
        if saturated:
            self._state["flags"] |= FLAG_U_SATURATED
        return u

    def output_unclamped(self, y: np.ndarray) -> np.ndarray:
        """u = C x + D y as :meth:`output` computes it, before the clamp (no flags set)."""
        y = np.asarray(y, dtype=float)
        y_used = y if np.isfinite(y).all() else np.where(np.isfinite(y), y, 0.0)
        theta, nx = self._state["theta"], self.nx
        return theta[nx:, :nx] @ self._state["x"] + theta[nx:, nx:] @ y_used

    def _saturate(self, u: np.ndarray) -> tuple[np.ndarray, bool]:
        """u clamped to the output limits, and whether one was clamped."""
        saturated = False
        for i, limits in enumerate(self.output_limits):
            if limits is None:
                continue
            if u[i] < limits[0]:
                u[i] = limits[0]
                saturated = True
            elif u[i] > limits[1]:
                u[i] = limits[1]
                saturated = True
        return u, saturated

    def update(self, y: np.ndarray) -> int:
        """x ← x + ((A − I) x + B y) [+ E (sat(u) − u)]; skipped if any y is NaN or ±inf. Returns the flags.

        The state is unchanged when skipped. With ``anti_windup`` the output u = C x of the state
        before the update (the u of this sample: D = 0) is computed again and clamped, and
        ``E (sat(u) − u)`` is added after the increment, as the C does.
        """
        y = np.asarray(y, dtype=float)
        if not np.isfinite(y).all():
            self._state["flags"] |= FLAG_Y_NOT_FINITE
            return self._state["flags"]
        theta, nx = self._state["theta"], self.nx
        x = self._state["x"]
        with np.errstate(over="ignore", invalid="ignore"):
            x_new = x + (theta[:nx, :nx] @ x + theta[:nx, nx:] @ y)
            if self.anti_windup is not None:
                u = theta[nx:, :nx] @ x
                excess = self._saturate(u.copy())[0] - u
                x_new = x_new + self.anti_windup @ excess
        if not np.isfinite(x_new).all():
            self._state["flags"] |= FLAG_STATE_OVERFLOW
            return self._state["flags"]
        self._state["x"] = x_new
        return self._state["flags"]

    def step(self, y: np.ndarray, h: float) -> np.ndarray:
        """Schedule at ``h``, then output and update: one sampling instant. Returns u."""
        self.set_period(h)
        u = self.output(y)
        self.update(y)
        return u

    def step_behind(self, y: np.ndarray, h_last: float) -> np.ndarray:
        """One sampling instant given the interval behind it (``sampling.schedule = "behind"``). Returns u.

        ``h_last`` is the measured length (s) of the interval that has just ended (ignored at the
        first call after :meth:`reset`). The state update of the previous sample runs now, over that
        interval: :meth:`set_period` ``(h_last)``, then :meth:`update` with the y kept from then;
        then :meth:`output` ``(y)``, and y is kept. The output map of lpvgen's controllers is the
        input filter's (C the same at every vertex, D = 0: :func:`has_one_output_map`), so u needs no
        period, and the loop is, sample for sample, the loop with the interval ahead that the
        certificate proves. The order of ``p_step_behind`` in the C.
        """
        if self._state["y_last"] is not None:
            self.set_period(h_last)
            self.update(self._state["y_last"])
        u = self.output(y)
        self._state["y_last"] = np.array(y, dtype=float)
        return u


def has_one_output_map(vertices: Sequence[VertexMatrices]) -> bool:
    """Whether every vertex has the same C and D = 0, so that ``u = C x`` does not depend on the period.

    True of every controller lpvgen implements (the output is the input filter's state); the
    ``"behind"`` schedule (:meth:`LPVController.step_behind`) relies on it.
    """
    first = vertices[0]
    return all(np.array_equal(v.C, first.C) and not np.any(v.D) for v in vertices)
