"""TEMPORARY stand-in for lpvgen.fixedpoint.bounds (engineer i17b), used only until it lands.

NOT A PROOF: frozen-vertex ℓ1 norms times a safety factor, not valid under switching. It exists so
that the arithmetic and the C can be developed; it must be deleted once bounds.py is merged.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..controller import VertexMatrices

SAFETY = 4.0
HORIZON = 200_000


@dataclass(frozen=True)
class SignalBounds:
    state: np.ndarray
    output: np.ndarray
    increment: np.ndarray
    method: str


@dataclass(frozen=True)
class ErrorBound:
    output: np.ndarray
    state: np.ndarray
    method: str


def _l1(vertex: VertexMatrices, y_max: np.ndarray, extra: np.ndarray | None = None) -> np.ndarray:
    nx = vertex.A.shape[0]
    B = vertex.B * y_max if extra is None else np.diag(extra)
    total = np.zeros(nx)
    power = np.eye(nx)
    for _ in range(HORIZON // 100):
        for _ in range(100):
            total += np.abs(power @ B).sum(axis=1)
            power = vertex.A @ power
        if np.abs(power).max() < 1e-14:
            break
    return total


def signal_bounds(vertices: Sequence[VertexMatrices], y_max: np.ndarray) -> SignalBounds:
    y_max = np.asarray(y_max, float)
    state = SAFETY * np.max([_l1(v, y_max) for v in vertices], axis=0)
    output = np.max([np.abs(v.C) @ state + np.abs(v.D) @ y_max for v in vertices], axis=0)
    increment = np.max([np.abs(v.A - np.eye(len(state))) @ state + np.abs(v.B) @ y_max for v in vertices], axis=0)
    return SignalBounds(state, output, increment, "TEMPORARY frozen-vertex l1 x4 (not a proof)")


def error_bound(vertices, quantised_vertices, y_max, state_rounding, output_rounding, alpha_error) -> ErrorBound:
    y_max = np.asarray(y_max, float)
    bounds = signal_bounds(vertices, y_max)
    z_max = np.concatenate([bounds.state, y_max])
    state = np.zeros(len(bounds.state))
    output = np.zeros(len(bounds.output))
    for v, q in zip(vertices, quantised_vertices, strict=True):
        dtheta = np.abs(np.block([[q.A - v.A, q.B - v.B], [q.C - v.C, q.D - v.D]]))
        theta = np.abs(np.block([[v.A, v.B], [v.C, v.D]]))
        forcing = dtheta @ z_max + len(vertices) * alpha_error * theta @ z_max
        nx = len(state)
        drive = forcing[:nx] + state_rounding
        e = _l1(q, np.ones(1), drive)
        state = np.maximum(state, SAFETY * e)
        output = np.maximum(output, np.abs(q.C) @ (SAFETY * e) + forcing[nx:] + output_rounding)
    return ErrorBound(output, state, "TEMPORARY (not a proof)")


@dataclass(frozen=True)
class QuantisedCertificate:
    gamma: float
    method: str


def quantised_certificate(design, quantised_vertices) -> QuantisedCertificate:
    """TEMPORARY: only the exact-plant spectral radius of the implemented loop on the grid (no γ)."""
    from ..augment import build_augmented_plant
    from ..errors import NotCertifiedError
    from ..verify import grid_spectral_radii

    augmented = build_augmented_plant(design.spec)
    _, implemented = grid_spectral_radii(augmented, design.synthesis_controller.vertices, tuple(quantised_vertices),
                                         design.spec.synthesis.certificate_periods)
    if not implemented < 1.0:
        raise NotCertifiedError(f"implemented loop unstable (spectral radius {implemented:.9g})")
    return QuantisedCertificate(float("nan"), f"TEMPORARY grid spectral radius {implemented:.9f} (no γ)")
