"""Polytopes of the Taylor parameter vector H = (δ, δ², ..., δ^N) (paper §II.B-C, eqs. 13-19, 38-40).

Two polytopes contain the curve ``{H(δ) : δ_min <= δ <= δ_max}``:

* the **full box** (2^N vertices, eq. 14), vertices in the order of Fig. 1 (the first coordinate
  varies fastest), with the multilinear coordinates ``α = Π_j (s_j or 1 - s_j)``;
* the **reduced simplex** (N+1 vertices, eq. 19), valid only for ``h0 = h_min``, with the explicit
  coordinates of docs/numerics.md §2: ``α_1 = 1 - s, α_n = s^(n-1) - s^n, α_(N+1) = s^N``, ``s = δ/δ_max``.
  (The printed eq. 40 drops the powers and is wrong.)

A third kind is not a polytope of H but a **grid** of periods: ``h_0 < … < h_m``, uniform in
[h_min, h_max], whose vertex plants are the exact ZOH plant at those periods (not the Taylor model).
Its coordinates are the hat functions of the grid: with ``s = (h − h_min)/(h_max − h_min)·m``,
``i = min(floor(s), m − 1)`` and ``t = s − i``, ``α_i = 1 − t``, ``α_(i+1) = t``, the others 0. K(h)
is then the same vertex blend ``Σ α_i K_i``, piecewise linear in h between grid neighbours. Its
``vertices`` are the curve points ``H(h_i)`` (for the tables' comments); ``Σ α_i ω_i`` is the chord,
not ``H(h)``.
"""

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from lpvgen.runtime.errors import SpecError
from lpvgen.spec.limits import check_grid_periods

PolytopeKind = Literal["full", "reduced", "grid"]

#: Relative slack on the period range, to absorb rounding in callers' grids.
PERIOD_TOLERANCE = 1e-12


def _power_bounds(delta_min: float, delta_max: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest value of δ^j over [δ_min, δ_max] for j = 1..N."""
    lower, upper = [], []
    for j in range(1, order + 1):
        ends = (delta_min**j, delta_max**j)
        low, high = min(ends), max(ends)
        if j % 2 == 0 and delta_min < 0.0 < delta_max:
            low = 0.0
        lower.append(low)
        upper.append(high)
    return np.array(lower), np.array(upper)


@dataclass(frozen=True)
class Polytope:
    """A polytope of H with its vertices ω_i and explicit coordinates α(h).

    Attributes
    ----------
    kind : {"full", "reduced", "grid"}
        Box (2^N vertices), simplex (N+1 vertices) or grid of periods (``grid_periods`` vertices).
    order : int
        Taylor order N.
    h_min, h_max, h0 : float
        Period range and expansion point (s).
    vertices : ndarray, shape (r, N)
        The vertices ω_i, one per row.

    """

    kind: PolytopeKind
    order: int
    h_min: float
    h_max: float
    h0: float
    vertices: np.ndarray

    @classmethod
    def build(cls, kind: PolytopeKind, order: int, h_min: float, h_max: float,
              h0: float | None = None, grid_periods: int | None = None) -> "Polytope":
        """Build the polytope of the given kind.

        Parameters
        ----------
        kind : {"full", "reduced"}
            Polytope kind.
        order : int
            Taylor order N >= 1.
        h_min, h_max : float
            Period range (s), ``0 < h_min <= h_max``.
        h0 : float, optional
            Expansion point, default ``h_min``. The reduced polytope requires ``h0 = h_min``.
        grid_periods : int, optional
            Number of periods of the ``"grid"`` kind (required for it, ignored otherwise).

        """
        h0 = h_min if h0 is None else float(h0)
        if order < 1:
            raise SpecError(f"sampling.taylor_order = {order}: must be >= 1")
        if not 0.0 < h_min <= h_max:
            raise SpecError(f"sampling: need 0 < h_min <= h_max, got h_min={h_min!r}, h_max={h_max!r}")
        if not h_min <= h0 <= h_max:
            raise SpecError(f"sampling.h0 = {h0!r}: must lie in [h_min, h_max]")
        if kind not in ("full", "reduced", "grid"):
            raise SpecError(f"sampling.polytope = {kind!r}: use \"reduced\", \"full\" or \"grid\"")
        if kind == "reduced" and h0 != h_min:
            raise SpecError(
                f"sampling.h0 = {h0!r}: the reduced polytope needs h0 = h_min = {h_min!r} "
                "(δ_min = 0, eq. 17); "
                "set h0 = h_min or use polytope = \"full\""
            )
        if kind == "grid":
            check_grid_periods(grid_periods)
        if h_max == h_min:
            vertices = np.zeros((1, order))
        elif kind == "grid":
            periods = np.linspace(h_min, h_max, int(grid_periods))
            vertices = (periods[:, None] - h0) ** np.arange(1, order + 1)[None, :]
        elif kind == "reduced":
            delta_max = h_max - h_min
            powers = delta_max ** np.arange(1, order + 1)
            vertices = np.zeros((order + 1, order))
            for k in range(1, order + 1):
                vertices[k, :k] = powers[:k]
        else:
            lower, upper = _power_bounds(h_min - h0, h_max - h0, order)
            index = np.arange(2**order)
            bits = (index[:, None] >> np.arange(order)[None, :]) & 1
            vertices = np.where(bits == 1, upper[None, :], lower[None, :])
        return cls(kind=kind, order=order, h_min=float(h_min), h_max=float(h_max), h0=h0,
                   vertices=vertices)

    @property
    def power_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest value of δ^j over the period range, j = 1..N (the box of eq. 14).

        Returns
        -------
        lower, upper : ndarray, shape (N,)
            With ``δ = h - h0``; ``lower[j-1] = 0`` for even j when ``h0`` is inside the range.
        """
        return _power_bounds(self.h_min - self.h0, self.h_max - self.h0, self.order)

    @property
    def periods(self) -> np.ndarray:
        """The grid periods ``h_0 < … < h_m`` (s) of the ``"grid"`` kind (``np.linspace``)."""
        if self.kind != "grid":
            raise ValueError(f"the {self.kind} polytope has no grid periods")
        return np.linspace(self.h_min, self.h_max, self.num_vertices)

    @property
    def num_vertices(self) -> int:
        """Number of vertices r."""
        return self.vertices.shape[0]

    def parameters(self, h: float) -> np.ndarray:
        """The point ``H(h) = (δ, ..., δ^N)`` of the curve."""
        return (h - self.h0) ** np.arange(1, self.order + 1)

    def _check_period(self, h: float) -> float:
        slack = PERIOD_TOLERANCE * self.h_max
        if not math.isfinite(h) or h < self.h_min - slack or h > self.h_max + slack:
            raise ValueError(
                f"h = {h!r} s is outside [h_min, h_max] = [{self.h_min!r}, {self.h_max!r}] s; "
                "the Python reference rejects it (the generated C clamps and flags it)"
            )
        return min(max(h, self.h_min), self.h_max)

    def coordinates(self, h: float) -> np.ndarray:
        """Explicit polytopic coordinates α(h) (eqs. 37-40, corrected).

        Parameters
        ----------
        h : float
            Sampling period (s) in [h_min, h_max].

        Returns
        -------
        ndarray, shape (r,)
            ``α_i >= 0``, ``Σ α_i = 1`` and ``Σ α_i ω_i = H(h)`` (the grid kind: the hat functions,
            at most two non-zero, ``Σ α_i h_i = h``).

        """
        h = self._check_period(float(h))
        if self.num_vertices == 1:
            return np.ones(1)
        if self.kind == "grid":
            return grid_coordinates(h, self.h_min, self.h_max, self.num_vertices)
        if self.kind == "reduced":
            s = (h - self.h_min) / (self.h_max - self.h_min)
            powers = s ** np.arange(self.order + 1)  # s^0 .. s^N
            alpha = np.empty(self.order + 1)
            alpha[:-1] = powers[:-1] - powers[1:]
            alpha[-1] = powers[-1]
            return alpha
        lower, upper = self.power_bounds
        H = self.parameters(h)
        span = upper - lower
        s = np.where(span > 0.0, (H - lower) / np.where(span > 0.0, span, 1.0), 0.0)
        s = np.clip(s, 0.0, 1.0)
        bits = (np.arange(self.num_vertices)[:, None] >> np.arange(self.order)[None, :]) & 1
        factors = np.where(bits == 1, s[None, :], 1.0 - s[None, :])
        return np.prod(factors, axis=1)


def grid_interval(h: float, h_min: float, h_max: float, num_periods: int) -> tuple[int, float]:
    """``(i, t)`` of the grid kind: h lies in ``[h_i, h_(i+1)]`` at the fraction t (see the module doc).

    ``s = (h − h_min)/(h_max − h_min)·m`` clamped to [0, m], ``i = min(floor(s), m − 1)``, ``t = s − i``
    (exact: s and i are within a factor 2 of each other).
    """
    m = num_periods - 1
    s = min(max((h - h_min) / (h_max - h_min), 0.0), 1.0) * m
    i = min(int(s), m - 1)
    return i, s - i


def grid_coordinates(h: float, h_min: float, h_max: float, num_periods: int) -> np.ndarray:
    """The hat-function coordinates α(h) of a uniform grid of ``num_periods`` periods (module doc)."""
    i, t = grid_interval(h, h_min, h_max, num_periods)
    alpha = np.zeros(num_periods)
    alpha[i], alpha[i + 1] = 1.0 - t, t
    return alpha
