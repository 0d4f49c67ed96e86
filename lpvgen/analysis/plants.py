"""Plants of the closed-loop runs: anything with ``nx``, ``nu``, ``measure(x, u_held)``, ``advance(x, u, h)``.

* :class:`LinearPlant` — ``ẋ = A x + B u``, ``y = C x + D u``, stepped by the exact ZOH of each h
  (:class:`ExactZoh`: one matrix exponential per grid point, not per sample);
* :class:`NonlinearPlant` — ``ẋ = f(x, u)``, ``y = g(x)``, one ``solve_ivp`` call per sample;
* :class:`RungeKuttaPlant` — the same model by fixed-step RK4 (ten times cheaper, for long runs);
* :func:`linear_plant` / :func:`nonlinear_plant` — the plant of a design, labelled from
  ``spec.signals``; a spec's ``plant.model`` supplies its nonlinear model through the model module's
  ``nonlinear_model(params)``.
"""

import importlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from lpvgen.runtime.errors import SpecError

#: Largest number of discretisations a :class:`LinearPlant` keeps per cache (distinct h, grid points).
ZOH_CACHE_SIZE = 4096

#: The plant kinds of :func:`plant_for` (and of ``lpvgen simulate --plant``).
PLANTS = ("linear", "nonlinear")


def default_labels(labels: Sequence[str] | None, prefix: str, count: int) -> tuple[str, ...]:
    """``labels`` as a tuple of ``count`` entries, or ``prefix0``, ``prefix1``, … when None."""
    if labels is None:
        return tuple(f"{prefix}{i}" for i in range(count))
    labels = tuple(labels)
    if len(labels) != count:
        raise ValueError(f"{len(labels)} labels for {count} {prefix} entries")
    return labels


class ExactZoh:
    """The exact ZOH ``(A_d, B_d)`` of ``(A, B)`` at any period, without one ``expm`` per period.

    With ``M = [[A, B], [0, 0]]``, ``e^{Mh} = [[A_d, B_d], [0, I]]`` (eq. 4). The period is split as
    ``h = g·Δ + δ`` with ``g`` an integer and ``|δ| <= Δ/2``: ``e^{Mh} = e^{M g Δ} · e^{M δ}``. The
    first factor is one ``expm`` per grid point ``g`` (cached); the second is the Taylor polynomial
    of degree 6. ``Δ = 2τ/‖M‖₁`` with τ = :attr:`THETA`, so ``‖M δ‖₁ <= τ`` and the
    truncation error is below ``τ^7/7!·e^τ ≈ 2e-18``: exact to rounding. ``tests/analysis/test_simulate.py``
    compares it with :func:`lpvgen.synthesis.sampling.zoh` at random periods.
    """

    #: Bound τ on ‖M δ‖₁ of the remainder step.
    THETA = 0.01

    def __init__(self, A: np.ndarray, B: np.ndarray):
        n, m = B.shape
        self.n = n
        self.M = np.zeros((n + m, n + m))
        self.M[:n, :n] = A
        self.M[:n, n:] = B
        norm = float(np.linalg.norm(self.M, 1))
        self.step = 2.0 * self.THETA / norm if norm > 0.0 else math.inf
        self._eye = np.eye(n + m)
        self._sixth = self._eye / 6.0
        self._grid: dict[int, np.ndarray] = {}

    def __call__(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """``(A_d, B_d)`` at period ``h`` (s)."""
        g = int(round(h / self.step)) if math.isfinite(self.step) else 0
        base = self._grid.get(g)
        if base is None:
            if len(self._grid) >= ZOH_CACHE_SIZE:
                self._grid.clear()
            base = expm(self.M * (g * self.step)) if g else self._eye
            self._grid[g] = base
        X = self.M * (h - g * self.step if g else h)
        X2 = X @ X
        X3 = X2 @ X
        # Degree-6 Taylor polynomial of e^X with three products (Paterson-Stockmeyer):
        # I + X + X²/2 + X³·(I/6 + X/24 + X²/120 + X³/720).
        factor = self._eye + X + 0.5 * X2 + X3 @ (self._sixth + X / 24.0 + X2 / 120.0 + X3 / 720.0)
        top = base[:self.n] @ factor
        return top[:, :self.n], top[:, self.n:]


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """A continuous LTI plant ``ẋ = A x + B u``, ``y = C x + D u``, stepped by exact ZOH.

    The discretisation at each distinct ``h`` is cached (and computed by :class:`ExactZoh`). The
    measurement at ``t_k`` sees the input held just before ``t_k`` (zero at ``k = 0``), so a
    non-zero ``D`` creates no algebraic loop with the controller.

    Attributes
    ----------
    A, B, C, D : ndarray
        Continuous matrices; ``D`` defaults to zero.
    state_labels, input_labels, output_labels : tuple of str
        Label of each entry (``"name (unit)"``); default ``x0``, ``u0``, ``y0``, …
    nx, nu, ny : int
        Numbers of states, inputs and outputs (set from the matrices).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray | None = None
    state_labels: tuple[str, ...] | None = None
    input_labels: tuple[str, ...] | None = None
    output_labels: tuple[str, ...] | None = None
    nx: int = field(init=False)
    nu: int = field(init=False)
    ny: int = field(init=False)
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
        for name, value in (("A", A), ("B", B), ("C", C), ("D", D), ("nx", nx), ("nu", B.shape[1]),
                            ("ny", C.shape[0])):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "state_labels", default_labels(self.state_labels, "x", nx))
        object.__setattr__(self, "input_labels", default_labels(self.input_labels, "u", B.shape[1]))
        object.__setattr__(self, "output_labels", default_labels(self.output_labels, "y", C.shape[0]))
        object.__setattr__(self, "_zoh", ExactZoh(A, B))

    @classmethod
    def from_statespace(cls, system, **labels) -> "LinearPlant":
        """A plant from a continuous ``control.StateSpace`` (``dt = 0``)."""
        if system.dt not in (0, None):
            raise ValueError(f"need a continuous system, got dt = {system.dt!r}")
        return cls(system.A, system.B, system.C, system.D, **labels)

    def discrete(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """The exact ZOH matrices ``(A_d, B_d)`` at period ``h`` (s), cached."""
        key = float(h)
        cached = self._cache.get(key)
        if cached is None:
            if len(self._cache) >= ZOH_CACHE_SIZE:
                self._cache.clear()
            cached = self._zoh(key)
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
        Label of each entry; default ``x0``, ``u0``, ``y0``, …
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

    def __post_init__(self) -> None:
        ny = np.atleast_1d(self.outputs(np.zeros(self.nx))).shape[0]
        object.__setattr__(self, "state_labels", default_labels(self.state_labels, "x", self.nx))
        object.__setattr__(self, "input_labels", default_labels(self.input_labels, "u", self.nu))
        object.__setattr__(self, "output_labels", default_labels(self.output_labels, "y", ny))

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return len(self.output_labels)

    def measure(self, x: np.ndarray, u_held: np.ndarray) -> np.ndarray:
        """``y = outputs(x)``; the held input is ignored."""
        return np.atleast_1d(np.asarray(self.outputs(x), dtype=float))

    def advance(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """The state after holding ``u`` for ``h`` seconds."""
        from scipy.integrate import solve_ivp  # lazy: 0.3 s of import, only this (slow) plant needs it

        u = np.array(u, dtype=float)
        solution = solve_ivp(lambda _t, state: self.dynamics(state, u), (0.0, float(h)), x,
                             method=self.method, rtol=self.rtol, atol=self.atol)
        if not solution.success:
            raise RuntimeError(f"solve_ivp failed over an interval of {h!r} s: {solution.message}")
        return solution.y[:, -1]


@dataclass(frozen=True, eq=False)
class RungeKuttaPlant:
    """A nonlinear plant integrated by classical fixed-step RK4, ``ceil(h/max_step)`` steps per sample.

    The same ``measure``/``advance`` interface (and labels) as the :class:`NonlinearPlant` it wraps,
    whose ``solve_ivp`` call per sample costs ~0.2 ms; this costs ~0.02 ms, which makes the 60 s runs
    of the report affordable. The local error is ~(λ·max_step)^5/120 per step for a mode λ (3e-14
    relative for a 5 rad/s mode at 1 ms); ``tests/analysis/test_report.py`` compares it with the
    ``solve_ivp`` plant.

    Attributes
    ----------
    reference : NonlinearPlant
        The plant whose ``dynamics``, ``outputs`` and labels are used.
    max_step : float
        Largest integration step (s).
    """

    reference: NonlinearPlant
    max_step: float = 1e-3

    def __getattr__(self, name: str):
        """The sizes and labels are the reference plant's."""
        if name in ("nx", "nu", "ny", "state_labels", "input_labels", "output_labels"):
            return getattr(self.reference, name)
        raise AttributeError(name)

    def measure(self, x: np.ndarray, u_held: np.ndarray) -> np.ndarray:
        """``y = outputs(x)``."""
        return self.reference.measure(x, u_held)

    def advance(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """The state after holding ``u`` for ``h`` seconds (RK4)."""
        f = self.reference.dynamics
        u = np.array(u, dtype=float)
        steps = max(1, int(math.ceil(h / self.max_step - 1e-9)))
        dt = h / steps
        x = np.array(x, dtype=float)
        for _ in range(steps):
            k1 = f(x, u)
            k2 = f(x + 0.5 * dt * k1, u)
            k3 = f(x + 0.5 * dt * k2, u)
            k4 = f(x + dt * k3, u)
            x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x


# --------------------------------------------------------------------------- the plant of a design
def _signal_labels(spec) -> dict[str, tuple[str, ...]]:
    signals = spec.signals
    return {"input_labels": tuple(s.label() for s in signals.inputs),
            "output_labels": tuple(s.label() for s in signals.outputs)}


def model_module(spec):
    """The module of ``spec.plant.model`` (``lpvgen.models.<name>``), or None for a matrix plant."""
    name = spec.plant.model if spec.plant is not None else None
    return importlib.import_module(f"lpvgen.models.{name}") if name else None


def _require_plant(design) -> None:
    if design.spec.plant is None:
        raise SpecError(f"problem.kind = {design.spec.kind!r}: a closed-loop simulation needs the plant of "
                        "a tracking problem (Fig. 4); use problem.kind = \"tracking\"")


def linear_plant(design) -> LinearPlant:
    """The design's continuous plant ``(A, B, C, D)`` as a :class:`LinearPlant`, labelled by ``spec.signals``.

    A named model (``plant.model``) labels the states too (its ``STATE_LABELS``).
    """
    _require_plant(design)
    plant, module = design.spec.plant, model_module(design.spec)
    states = getattr(module, "STATE_LABELS", None) if module is not None else None
    return LinearPlant(plant.A, plant.B, plant.C, plant.D, state_labels=states, **_signal_labels(design.spec))


def nonlinear_plant(design, fast: bool = True) -> "RungeKuttaPlant | NonlinearPlant":
    """The nonlinear model of the design's ``plant.model``, labelled from ``spec.signals``.

    Parameters
    ----------
    design : Design
        A design whose spec names a model (``plant.model``) with a nonlinear form.
    fast : bool
        Integrate by :class:`RungeKuttaPlant` (True) or by ``solve_ivp`` (:class:`NonlinearPlant`).

    Raises
    ------
    SpecError
        The spec's plant is given by matrices (no nonlinear model exists).
    """
    _require_plant(design)
    module = model_module(design.spec)
    if module is None or not hasattr(module, "nonlinear_model"):
        raise SpecError("--plant nonlinear: the spec's plant is given by matrices, so only the linear "
                        "plant exists; use --plant linear or a plant.model with a nonlinear form")
    dynamics, outputs, state_labels = module.nonlinear_model(design.spec.plant.params)
    plant = design.spec.plant
    exact = NonlinearPlant(dynamics, outputs, nx=plant.A.shape[0], nu=plant.B.shape[1],
                           state_labels=state_labels, **_signal_labels(design.spec))
    return RungeKuttaPlant(exact) if fast else exact


def default_plant_kind(design) -> str:
    """``"nonlinear"`` if the spec's model has a nonlinear form, else ``"linear"``."""
    module = model_module(design.spec) if design.spec.plant is not None else None
    return "nonlinear" if module is not None and hasattr(module, "nonlinear_model") else "linear"


def plant_for(design, kind: str | None = None, fast: bool = True):
    """The plant of the design's loop, ``kind`` ``"linear"`` or ``"nonlinear"`` (default nonlinear if any)."""
    kind = kind or default_plant_kind(design)
    if kind not in PLANTS:
        raise SpecError(f"--plant {kind!r}: use one of {', '.join(PLANTS)}")
    return linear_plant(design) if kind == "linear" else nonlinear_plant(design, fast)


def model_plant(name: str, overrides: Mapping[str, object] | None = None, linear: bool = False):
    """A built-in model (``lpvgen.models.<name>``) as a simulation plant, labelled by the model.

    Parameters
    ----------
    name : str
        The model's name, as in ``plant.model``.
    overrides : mapping, optional
        Parameter overrides, as in ``[plant.params]``.
    linear : bool
        The :class:`LinearPlant` of the model's linearisation (``linear_model``) instead of the
        :class:`NonlinearPlant` of its ``nonlinear_model`` (``solve_ivp``).
    """
    module = importlib.import_module(f"lpvgen.models.{name}")
    A, B, C, D = module.linear_model(overrides)
    labels = dict(state_labels=module.STATE_LABELS, input_labels=module.INPUT_LABELS,
                  output_labels=module.OUTPUT_LABELS)
    if linear:
        return LinearPlant(A, B, C, D, **labels)
    dynamics, outputs, _ = module.nonlinear_model(overrides)
    return NonlinearPlant(dynamics, outputs, nx=A.shape[0], nu=B.shape[1], **labels)
