"""The ECP Model 505 "T" inverted pendulum (paper §V.A, eqs. 41-42, corrected by docs/numerics.md §1).

The nonlinear model is eq. 41 with the dissipative friction ``+f_vz·ż`` and the mass matrix
``[[m1, m1·l0], [m1·l0, J0(z)]]``, ``J0(z) = J̄ + m1·z²``, solved for the accelerations in closed
form. Solving keeps the friction coupling term ``+l0·f_vz·ż`` in θ̈ that the printed eq. 42 drops.
:func:`linearise` is the analytic Jacobian of that model at the origin, so the linear and the
nonlinear models agree by construction.

State ``x = [z (m), ż (m/s), θ (rad), θ̇ (rad/s)]``, input ``u`` = force on the sliding rod (N),
outputs ``y = [z (m), θ (rad)]``.
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from functools import partial
from numbers import Real

import numpy as np

from lpvgen.runtime.errors import SpecError

#: Labels ``name (unit)`` of the state, input and output entries, in order (as ``Signal.label()``).
STATE_LABELS = ("z (m)", "z_dot (m/s)", "theta (rad)", "theta_dot (rad/s)")
INPUT_LABELS = ("force (N)",)
OUTPUT_LABELS = ("z (m)", "theta (rad)")

#: ECP Model 505 encoder resolutions (product page) of ``y = [z, θ]``: 12 800 counts/m on z and
#: 16 000 counts/rev on θ (m, rad per count); a ``lpvgen.analysis.Quantisation`` of the measurements.
ECP505_RESOLUTION = (1.0 / 12800.0, 2.0 * math.pi / 16000.0)

#: Reference levels of the report's closed-loop runs (rad of θ). ±0.05 rad: each half period of the
#: 20 s square reference is about twice the slowest settling time measured (≈4.5 s at 3 ms), so every
#: step settles before the next. ±0.1 rad is too large for the nonlinear pendulum at the slow end of
#: the range: with ``examples/t_pendulum/design.toml`` θ overshoots to 0.6 rad at 2 ms and the
#: pendulum falls at 2.5 and 3 ms (±0.07 rad stays bounded at every h). The loop linearised about the
#: tilted equilibrium θ0 = 0.15 rad is already unstable at 2-3 ms (measured), plausibly because θ/u
#: has a RHP zero (5.45 rad/s) close to the RHP pole (4.96 rad/s), which leaves the slow loop little
#: margin. The report keeps a ±0.1 rad run at h_max as information instead of hiding it.
SCENARIO_SETTINGS = {"amplitude": 0.05, "large_amplitude": 0.1}

#: The paper's Fig. 6 figures of merit, printed under the report's frequency table.
REPORT_NOTE = ("Paper (§V.D): S_e below −46 dB at low frequency, bandwidth 0.4 → 1.2 rad/s (ratio 3), "
               "S_u·K1 peak 1.2 → 10.8 dB. Our plant parameters and filter differ (docs/numerics.md §1, §6).")

#: Index of θ in the state and in the outputs.
THETA_STATE_INDEX = 2
THETA_OUTPUT_INDEX = 1

_DEFAULT_DELTA = 0.025  # Δ = J̄ − m1·l0² (kg·m²), docs/numerics.md §1


@dataclass(frozen=True)
class TPendulumParameters:
    """Physical parameters of the T-pendulum (eq. 41).

    The defaults are the representative set of docs/numerics.md §1; the real ECP 505 values are not
    published. They put the unstable pole at 4.96 rad/s (0.79 Hz), inside the 0.4-1.2 Hz band of
    the ECP product page.

    Attributes
    ----------
    m1 : float
        Mass of the horizontal sliding rod (kg). Default 0.2.
    m2 : float
        Mass of the pendulum body, vertical rod and its counterweight (kg). Default 1.0.
    l0 : float
        Height of the sliding rod's axis above the pivot (m). Default 0.33.
    lc : float
        Height of the pendulum body's centre of mass above the pivot (m). Default 0.05.
    J_bar : float
        Moment of inertia J̄ about the pivot with the sliding rod centred, ``z = 0`` (kg·m²). It
        includes the rod's ``m1·l0²``. Default ``0.025 + m1·l0² = 0.046780``.
    f_vz : float
        Viscous friction coefficient of the sliding rod (N·s/m). Default 1.0.
    g : float
        Gravitational acceleration (m/s²). Default 9.81.

    Raises
    ------
    SpecError
        If a value is not finite, a mass is not positive, ``f_vz`` or ``g`` is negative, or
        ``Δ = J_bar − m1·l0² <= 0``. The message names ``plant.params.<name>``.

    """

    m1: float = 0.2
    m2: float = 1.0
    l0: float = 0.33
    lc: float = 0.05
    J_bar: float = _DEFAULT_DELTA + 0.2 * 0.33**2
    f_vz: float = 1.0
    g: float = 9.81

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
                raise SpecError(f"plant.params.{item.name} = {value!r}: must be a finite number")
        for name, unit in (("m1", "kg"), ("m2", "kg"), ("J_bar", "kg·m²")):
            if getattr(self, name) <= 0.0:
                raise SpecError(f"plant.params.{name} = {getattr(self, name)!r}: must be positive "
                                f"({unit}); set plant.params.{name} > 0")
        for name, unit in (("f_vz", "N·s/m"), ("g", "m/s²")):
            if getattr(self, name) < 0.0:
                raise SpecError(f"plant.params.{name} = {getattr(self, name)!r}: must be >= 0 "
                                f"({unit}); set plant.params.{name} >= 0")
        if self.delta <= 0.0:
            raise SpecError(
                f"plant.params.J_bar = {self.J_bar!r}: Δ = J_bar − m1·l0² = {self.delta:.6g} kg·m² "
                "must be > 0 (J_bar is the inertia about the pivot and includes the sliding rod's "
                f"m1·l0²); set plant.params.J_bar > m1·l0² = {self.m1 * self.l0**2:.6g} kg·m²"
            )

    @property
    def delta(self) -> float:
        """Δ = J̄ − m1·l0² (kg·m²): the inertia without the sliding rod's share."""
        return self.J_bar - self.m1 * self.l0**2

    @classmethod
    def from_overrides(cls, overrides: Mapping[str, object] | None = None) -> "TPendulumParameters":
        """The defaults with the entries of a spec's ``[plant.params]`` table replaced.

        Parameters
        ----------
        overrides : mapping of str to float, optional
            Field name to value, in the units of the attributes. ``None`` or empty gives the
            defaults.

        Raises
        ------
        SpecError
            On an unknown key (the message lists the known ones) or an invalid value.

        """
        overrides = dict(overrides or {})
        known = [item.name for item in fields(cls)]
        for key in overrides:
            if key not in known:
                raise SpecError(f"plant.params.{key}: unknown parameter of the t_pendulum model; "
                                f"use one of {', '.join(known)}")
        values = {}
        for key, value in overrides.items():
            if isinstance(value, bool) or not isinstance(value, Real):
                raise SpecError(f"plant.params.{key} = {value!r}: must be a number")
            values[key] = float(value)
        return replace(cls(), **values)


def dynamics(x: np.ndarray, u: float | np.ndarray, params: TPendulumParameters) -> np.ndarray:
    """The state derivative of the nonlinear model, eq. 41 (corrected) solved for z̈ and θ̈.

    With ``D(z) = J0(z) − m1·l0² = Δ + m1·z²``::

        θ̈ = [g(m1·z·cosθ + m2·lc·sinθ) − m1·(l0·θ̇ + 2ż)·z·θ̇ − l0·u + l0·f_vz·ż] / D(z)
        z̈ = −l0·θ̈ + z·θ̇² + g·sinθ − (f_vz/m1)·ż + u/m1

    Parameters
    ----------
    x : array_like, shape (4,)
        State ``[z (m), ż (m/s), θ (rad), θ̇ (rad/s)]``.
    u : float or array_like of size 1
        Force on the sliding rod (N).
    params : TPendulumParameters
        Physical parameters.

    Returns
    -------
    ndarray, shape (4,)
        ``[ż, z̈, θ̇, θ̈]`` (m/s, m/s², rad/s, rad/s²).

    """
    z, z_dot, theta, theta_dot = (float(v) for v in np.asarray(x, dtype=float).reshape(4))
    force = float(np.asarray(u, dtype=float).reshape(-1)[0])
    p = params
    sin_theta, cos_theta = math.sin(theta), math.cos(theta)
    inertia = p.delta + p.m1 * z * z  # J0(z) − m1·l0²
    theta_ddot = (p.g * (p.m1 * z * cos_theta + p.m2 * p.lc * sin_theta)
                  - p.m1 * (p.l0 * theta_dot + 2.0 * z_dot) * z * theta_dot
                  - p.l0 * force + p.l0 * p.f_vz * z_dot) / inertia
    z_ddot = (-p.l0 * theta_ddot + z * theta_dot**2 + p.g * sin_theta
              - p.f_vz / p.m1 * z_dot + force / p.m1)
    return np.array([z_dot, z_ddot, theta_dot, theta_ddot])


def outputs(x: np.ndarray) -> np.ndarray:
    """The measured outputs ``y = [z (m), θ (rad)]`` of the state ``x``."""
    x = np.asarray(x, dtype=float)
    return np.array([x[0], x[THETA_STATE_INDEX]])


def nonlinear_model(overrides: Mapping[str, object] | None = None):
    """The nonlinear model for a closed-loop simulation: ``(dynamics(x, u), outputs(x), STATE_LABELS)``.

    Parameters
    ----------
    overrides : mapping, optional
        The spec's ``[plant.params]`` (see :meth:`TPendulumParameters.from_overrides`).
    """
    return partial(_dynamics_of, params=TPendulumParameters.from_overrides(overrides)), outputs, STATE_LABELS


def linear_model(overrides: Mapping[str, object] | None = None):
    """The linearisation at the upright equilibrium with the spec's ``[plant.params]``: ``(A, B, C, D)``."""
    return linearise(TPendulumParameters.from_overrides(overrides))


def _dynamics_of(x: np.ndarray, u: np.ndarray, params: TPendulumParameters) -> np.ndarray:
    return dynamics(x, u, params)


def linearise(params: TPendulumParameters | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Jacobian ``(A, B, C, D)`` of :func:`dynamics` at ``x = 0, u = 0`` (docs/numerics.md §1).

    With ``Δ = J̄ − m1·l0²``::

        A = [ 0            1                      0                  0
              −g·l0·m1/Δ   −f_vz(1/m1 + l0²/Δ)    g − g·l0·m2·lc/Δ   0
              0            0                      0                  1
              g·m1/Δ       f_vz·l0/Δ              g·m2·lc/Δ          0 ]
        B = [0; 1/m1 + l0²/Δ; 0; −l0/Δ],   C = [[1,0,0,0],[0,0,1,0]],   D = 0

    Parameters
    ----------
    params : TPendulumParameters, optional
        Physical parameters, default the docs/numerics.md §1 set.

    Returns
    -------
    A : ndarray, shape (4, 4)
        State matrix (units of ``x`` per s).
    B : ndarray, shape (4, 1)
        Input matrix (per N).
    C : ndarray, shape (2, 4)
        Output matrix selecting ``[z, θ]``.
    D : ndarray, shape (2, 1)
        Zero feedthrough.

    """
    p = TPendulumParameters() if params is None else params
    delta = p.delta
    A = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-p.g * p.l0 * p.m1 / delta, -p.f_vz * (1.0 / p.m1 + p.l0**2 / delta),
         p.g - p.g * p.l0 * p.m2 * p.lc / delta, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [p.g * p.m1 / delta, p.f_vz * p.l0 / delta, p.g * p.m2 * p.lc / delta, 0.0],
    ])
    B = np.array([[0.0], [1.0 / p.m1 + p.l0**2 / delta], [0.0], [-p.l0 / delta]])
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    D = np.zeros((2, 1))
    return A, B, C, D


def poles(params: TPendulumParameters | None = None) -> np.ndarray:
    """Eigenvalues of the linearised model (rad/s), sorted by decreasing real part."""
    A = linearise(params)[0]
    eigenvalues = np.linalg.eigvals(A)
    return eigenvalues[np.argsort(-eigenvalues.real, kind="stable")]


def mechanical_energy(x: np.ndarray, params: TPendulumParameters) -> float:
    """Kinetic plus potential energy (J) of the Lagrangian behind eq. 41.

    ``T = ½·m1·ż² + m1·l0·ż·θ̇ + ½·J0(z)·θ̇²`` and
    ``V = g·((m1·l0 + m2·lc)·cosθ − m1·z·sinθ)``. Along :func:`dynamics`,
    ``dE/dt = u·ż − f_vz·ż²``: the force does work and the friction only dissipates.
    """
    z, z_dot, theta, theta_dot = (float(v) for v in np.asarray(x, dtype=float).reshape(4))
    p = params
    j0 = p.J_bar + p.m1 * z * z
    kinetic = 0.5 * p.m1 * z_dot**2 + p.m1 * p.l0 * z_dot * theta_dot + 0.5 * j0 * theta_dot**2
    potential = p.g * ((p.m1 * p.l0 + p.m2 * p.lc) * math.cos(theta) - p.m1 * z * math.sin(theta))
    return kinetic + potential


#: Actuator limit of the force on the sliding rod (N), |u| <= FORCE_LIMIT. ECP does not publish the
#: force range of the Model 505 drive, so this is a representative value, like the parameters: about
#: 3x the largest force of the paper's ±0.05 rad runs (0.31 N, docs/spec.md "signals"), so that those
#: runs never saturate.
FORCE_LIMIT = 1.0


#: The named signals of the model as (name, unit, min, max): the force (N) with its limits; the
#: measured z (m) and θ (rad). A tracked row equal to a row of C takes that output's name.
INPUT_SIGNALS = (("force", "N", -FORCE_LIMIT, FORCE_LIMIT),)
OUTPUT_SIGNALS = (("z", "m", None, None), ("theta", "rad", None, None))


def lost(x: np.ndarray) -> bool:
    """Whether the pendulum has fallen, |θ| >= π/2 (``lpvgen cosim`` stops that controller's run)."""
    return abs(float(np.asarray(x, dtype=float)[THETA_STATE_INDEX])) >= 0.5 * math.pi
