"""Independent LTI references for the synthesis tests: slycot sb10dd bisection."""

import numpy as np
import slycot

from lpvgen.linear.norms import linf_norm_discrete
from lpvgen.synthesis.controller import VertexMatrices


def closed_loop_matrices(P, K):
    """Closed loop of a discrete generalised plant (D_yu = 0) with K, built here, not in lpvgen."""
    A = np.block([[P.A + P.Bu @ K.D @ P.Cy, P.Bu @ K.C], [K.B @ P.Cy, K.A]])
    B = np.vstack([P.Bw + P.Bu @ K.D @ P.Dyw, K.B @ P.Dyw])
    C = np.hstack([P.Cz + P.Dzu @ K.D @ P.Cy, P.Dzu @ K.C])
    D = P.Dzw + P.Dzu @ K.D @ P.Dyw
    return A, B, C, D


def sb10dd_optimal_gamma(P, h: float, gamma_high: float, relative_tolerance: float = 1e-6) -> float:
    """Bisect slycot ``sb10dd`` for the optimal discrete H∞ γ of the generalised plant P.

    A γ is accepted only when sb10dd returns a controller, the closed loop is stable, and its
    H∞ norm (ab13dd) is <= γ: sb10dd returns destabilising controllers without error.
    """
    n, mw, mu, pz, py = P.A.shape[0], P.Bw.shape[1], P.Bu.shape[1], P.Cz.shape[0], P.Cy.shape[0]
    B = np.hstack([P.Bw, P.Bu])
    C = np.vstack([P.Cz, P.Cy])
    D = np.block([[P.Dzw, P.Dzu], [P.Dyw, P.Dyu]])

    def achievable(gamma: float) -> bool:
        try:
            Ak, Bk, Ck, Dk = slycot.sb10dd(n, mw + mu, pz + py, mu, py, gamma, A=P.A, B=B, C=C, D=D)[1:5]
        except Exception:  # noqa: BLE001 - slycot signals "gamma too small" by raising
            return False
        cl = closed_loop_matrices(P, VertexMatrices(Ak, Bk, Ck, Dk))
        if np.max(np.abs(np.linalg.eigvals(cl[0]))) >= 1.0:
            return False
        return linf_norm_discrete(*cl, h) <= gamma * (1 + 1e-9)

    high = gamma_high
    for _ in range(8):
        if achievable(high):
            break
        high *= 2.0
    else:
        raise AssertionError("sb10dd found no admissible γ")
    low = 0.0
    while high - low > relative_tolerance * high:
        mid = 0.5 * (low + high)
        if achievable(mid):
            high = mid
        else:
            low = mid
    return high
