"""Sampling-frequency-dependent weighting functions (paper §III.A, eqs. 20-23, 45).

A weight is a constant LTI part times a variable part ``V(s) = β Π_i (s − b_i f)/(s − a_i f)`` with
``f = 1/h`` (eq. 20). Each factor is realised in the observable canonical form (eq. 21), the factors
in series (eq. 22). Because every pole and zero is *proportional* to f, the ZOH discretisation
``e^{A_v f h}``, ``(A_v f)^{-1}(e^{A_v f h} − I) B_v f`` loses its dependence on h (eq. 23).

Poles and zeros are given in rad/s at ``h = h_min``: a pole ``p`` means ``a = p·h_min``, so the pole
is ``a·f`` at any other period. docs/numerics.md §3: eq. 23 fails for an affine ``a·f + c`` with ``c ≠ 0``,
and for another realisation of V (``tf2ss`` form); both are rejected or avoided here.
"""

from dataclasses import dataclass

import numpy as np

from lpvgen.linear.statespace import StateSpaceMatrices
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.limits import MAX_FREQUENCY, MIN_FREQUENCY, finite_number
from lpvgen.synthesis.sampling import zoh


def _as_real(value: object, field: str) -> float:
    """A real number from a float, int, ``[re, im]`` pair or ``"a+bj"`` string; complex is an error."""
    if isinstance(value, bool):
        raise SpecError(f"{field} = {value!r}: expected a real number (rad/s)")
    if isinstance(value, int | float):
        number = complex(finite_number(value, field, "rad/s"))
    elif isinstance(value, complex):
        number = value
    elif isinstance(value, list | tuple) and len(value) == 2:
        number = complex(finite_number(value[0], f"{field}[0]", "rad/s"),
                         finite_number(value[1], f"{field}[1]", "rad/s"))
    elif isinstance(value, str):
        try:
            number = complex(value.replace(" ", ""))
        except ValueError:
            raise SpecError(f"{field} = {value!r}: not a number; give a real value in rad/s") from None
    else:
        raise SpecError(f"{field} = {value!r}: expected a real number (rad/s)")
    if number.imag != 0.0:
        raise SpecError(
            f"{field} = {value!r} is complex: the variable part needs real poles and zeros "
            "(§III.A); put a complex pair in the constant part (constant_num/constant_den)"
        )
    if not np.isfinite(number.real):
        raise SpecError(f"{field} = {value!r}: must be finite")
    if abs(number.real) > MAX_FREQUENCY:
        raise SpecError(f"{field} = {number.real!r}: outside the supported range (|value| <= "
                        f"{MAX_FREQUENCY:g} rad/s at h_min); see docs/spec.md (Ranges)")
    return number.real


@dataclass(frozen=True)
class VariableWeight:
    """``V(s) = β Π_i (s − b_i f)/(s − a_i f)`` (eq. 20), with dimensionless a_i, b_i.

    Attributes
    ----------
    gain : float
        β.
    zeros : tuple of float
        b_i: the i-th zero is at ``b_i·f`` rad/s.
    poles : tuple of float
        a_i ≠ 0: the i-th pole is at ``a_i·f`` rad/s.
    """

    gain: float
    zeros: tuple[float, ...] = ()
    poles: tuple[float, ...] = ()

    @classmethod
    def from_rad_per_s(cls, h_min: float, gain: float, zeros: list, poles: list,
                       zero_offsets: list | None = None, pole_offsets: list | None = None,
                       field: str = "weight") -> "VariableWeight":
        """Build from poles and zeros in rad/s at ``h = h_min`` (they scale with f = 1/h).

        Parameters
        ----------
        h_min : float
            Reference period (s).
        gain : float
            β.
        zeros, poles : list
            Values at h_min (rad/s); real. Equal counts (first-order factors, eq. 20).
        zero_offsets, pole_offsets : list, optional
            The f-independent part ``c`` of an affine ``a·f + c``; any non-zero entry is rejected.
        field : str
            Spec path used in error messages.
        """
        zeros_rad = [_as_real(z, f"{field}.zeros[{i}]") for i, z in enumerate(zeros)]
        poles_rad = [_as_real(p, f"{field}.poles[{i}]") for i, p in enumerate(poles)]
        for name, offsets in (("zero_offsets", zero_offsets), ("pole_offsets", pole_offsets)):
            for i, c in enumerate(offsets or []):
                if _as_real(c, f"{field}.{name}[{i}]") != 0.0:
                    raise SpecError(
                        f"{field}.{name}[{i}] = {c!r} rad/s: a pole or zero of the variable part must "
                        "be proportional to f = 1/h (eq. 23 holds only then, docs/numerics.md §3); put "
                        "h-independent dynamics in the constant part (constant_num/constant_den)"
                    )
        if len(zeros_rad) != len(poles_rad):
            raise SpecError(f"{field}: {len(zeros_rad)} zeros and {len(poles_rad)} poles; the variable "
                            "part is a product of first-order factors (eq. 20): give as many of each")
        for i, p in enumerate(poles_rad):
            if p == 0.0:
                raise SpecError(f"{field}.poles[{i}] = 0: a pole at 0 is an integrator, which no "
                                "controller can stabilise (A3) and eq. 23 cannot discretise; use a "
                                "small negative pole instead")
            if p > 0.0:
                raise SpecError(f"{field}.poles[{i}] = {p!r} rad/s: an unstable weight pole cannot be "
                                "stabilised (A3); use a negative value")
        if not np.isfinite(gain) or gain == 0.0:
            raise SpecError(f"{field}.gain = {gain!r}: must be finite and non-zero")
        return cls(float(gain), tuple(z * h_min for z in zeros_rad), tuple(p * h_min for p in poles_rad))

    @property
    def order(self) -> int:
        """Number of first-order factors."""
        return len(self.poles)

    def continuous_unit(self) -> StateSpaceMatrices:
        """``(A_v, B_v, C_v, D_v)`` of eq. 22 with f factored out: the system is ``(f A_v, f B_v, C_v, D_v)``.

        Factor i of eq. 21 is ``ẋ_i = a_i f x_i + f (a_i − b_i) u_i``, ``y_i = x_i + u_i``; in series
        ``u_i = y_{i−1} = Σ_{k<i} x_k + u``. The gain β multiplies the output.
        """
        n = self.order
        A = np.zeros((n, n))
        B = np.zeros((n, 1))
        for i, (a, b) in enumerate(zip(self.poles, self.zeros, strict=True)):
            A[i, i] = a
            A[i, :i] = a - b
            B[i, 0] = a - b
        C = self.gain * np.ones((1, n))
        D = np.array([[self.gain]])
        return StateSpaceMatrices(A, B, C, D)

    def continuous(self, f: float) -> StateSpaceMatrices:
        """The continuous realisation at sampling frequency ``f = 1/h`` (Hz)."""
        unit = self.continuous_unit()
        return StateSpaceMatrices(f * unit.A, f * unit.B, unit.C, unit.D)

    def discrete(self) -> StateSpaceMatrices:
        """The h-independent discrete realisation of eq. 23.

        ``A_vd = e^{A_v}`` and ``B_vd = A_v^{-1}(e^{A_v} − I) B_v``, computed as the ZOH of
        ``(A_v, B_v)`` over unit time (the same thing, since ``f·h = 1``, without forming A_v^{-1}).
        """
        unit = self.continuous_unit()
        if self.order == 0:
            return unit
        A_d, B_d = zoh(unit.A, unit.B, 1.0)
        return StateSpaceMatrices(A_d, B_d, unit.C, unit.D)


def sensitivity_weight(h_min: float, M_S: float, eps_S: float, w_S_max: float,
                       field: str = "weights.error") -> VariableWeight:
    """The error weight of eq. 45 in its corrected form (docs/numerics.md §3).

    ``W_e = (p/M_S + ω_S(f)) / (p + ω_S(f)·ε_S)`` with ``ω_S(f) = h_min·ω_Smax·f``, i.e.
    ``β = 1/M_S``, a zero at ``−M_S·ω_S`` and a pole at ``−ε_S·ω_S``. High-frequency gain 1/M_S,
    DC gain 1/ε_S.

    Parameters
    ----------
    h_min : float
        Smallest period (s).
    M_S : float
        Bound on the sensitivity peak (absolute), > 0.
    eps_S : float
        Steady-state error bound (absolute), > 0.
    w_S_max : float
        Bandwidth ω_S at h = h_min (rad/s), > 0.
    field : str
        Spec path for messages.
    """
    for name, value in (("M_S", M_S), ("eps_S", eps_S), ("w_S_max", w_S_max)):
        if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value) \
                or value <= 0:
            raise SpecError(f"{field}.{name} = {value!r}: must be a finite number > 0")
    for name, corner in (("M_S", M_S * w_S_max), ("eps_S", eps_S * w_S_max)):
        if not MIN_FREQUENCY <= corner <= MAX_FREQUENCY:
            raise SpecError(f"{field}: {name}·w_S_max = {corner:.3g} rad/s (a corner of W_e) is outside "
                            f"[{MIN_FREQUENCY:g}, {MAX_FREQUENCY:g}] rad/s; lower {name} or w_S_max")
    return VariableWeight.from_rad_per_s(h_min, 1.0 / M_S, [-M_S * w_S_max], [-eps_S * w_S_max],
                                         field=field)


def constant_weight(num: list | None, den: list | None, field: str) -> StateSpaceMatrices:
    """The constant (h-independent) continuous part of a weight from a SISO transfer function.

    Parameters
    ----------
    num, den : list of float or None
        Polynomial coefficients in s, highest power first; ``None`` means 1.
    field : str
        Spec path for messages.
    """
    from scipy.signal import tf2ss

    if num is None and den is None:
        return StateSpaceMatrices.gain([[1.0]])
    num = [1.0] if num is None else num
    den = [1.0] if den is None else den
    try:
        num_a = np.asarray(num, dtype=float)
        den_a = np.asarray(den, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(f"{field}: constant_num/constant_den must be lists of numbers") from None
    if not (np.all(np.isfinite(num_a)) and np.all(np.isfinite(den_a))) or den_a.size == 0 or den_a[0] == 0:
        raise SpecError(f"{field}: constant_den must have a non-zero leading coefficient and finite entries")
    if np.trim_zeros(num_a, "f").size > den_a.size:
        raise SpecError(f"{field}: the constant part is improper (deg num > deg den); add poles")
    if den_a.size > 1 and np.any(np.roots(den_a).real >= 0):
        raise SpecError(f"{field}.constant_den: poles must be stable (negative real part) for A3")
    A, B, C, D = tf2ss(num_a, den_a)
    return StateSpaceMatrices(np.atleast_2d(A).reshape(den_a.size - 1, den_a.size - 1),
                              B.reshape(den_a.size - 1, 1), C.reshape(1, den_a.size - 1),
                              np.atleast_2d(D).reshape(1, 1))


@dataclass(frozen=True, eq=False)
class Weight:
    """A full weight: constant continuous part (merged with the plant) and variable part."""

    constant: StateSpaceMatrices
    variable: VariableWeight

    @classmethod
    def identity(cls) -> "Weight":
        """The unit weight."""
        return cls(StateSpaceMatrices.gain([[1.0]]), VariableWeight(1.0))
