"""``[synthesis] lyapunov = "parameter_dependent"``: the grid design improved with P(h), and its proof.

From a certified common-Lyapunov grid design, alternate (docs/lyapunov.md):

1. the controllers fixed, the 𝒫_i (one per grid period) minimising γ over the grid pairs
   (:func:`lpvgen.certificate.pd_lyapunov.pd_lyapunov`);
2. the 𝒫_i fixed, each vertex controller minimising γ_i over its pairs
   (:func:`lpvgen.certificate.pd_lyapunov.pd_controllers`).

Each step can only lower the LMI's γ (the previous point is feasible). The result is proved on the
continuum of pairs (:func:`lpvgen.certificate.pd_lyapunov.prove_parameter_dependent`, with 𝒫_i from
the SDP at the grid periods and :data:`CERTIFICATE_POINTS` periods inside each interval); the
parameter-dependent design is kept only when its proved γ is below the common design's.
"""

import logging
import time
from dataclasses import dataclass

import numpy as np

from lpvgen.certificate.brl import CongruentBrl
from lpvgen.certificate.exact_certificate import ExactProof
from lpvgen.certificate.pd_lyapunov import (
    current_periods,
    pd_controllers,
    pd_lyapunov,
    prove_parameter_dependent,
)
from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.controller import VertexMatrices

log = logging.getLogger(__name__)

#: Alternations of the two steps (measured in docs/lyapunov.md).
ITERATIONS = 2
#: The alternation stops when a round lowers γ by less than this fraction.
STALL = 1e-3
#: Current periods inside every grid interval in the certificate's SDP: the blend of P and of K
#: between the grid periods needs room there (with one, the pendulum's proof ended well above the SDP's γ).
CERTIFICATE_POINTS = 3


@dataclass(frozen=True, eq=False)
class PdDesign:
    """A parameter-dependent grid design.

    Attributes
    ----------
    controllers : tuple of VertexMatrices
        The vertex controllers (synthesis coordinates, as ``Design.synthesis_controller``).
    matrices : tuple of ndarray or None
        The proved 𝒫_i (congruent coordinates of ``coordinates``), None if nothing was proved.
    coordinates : CongruentBrl
        The congruence the 𝒫_i are given in.
    gamma_lmi : float
        The γ of the last alternation step at the grid pairs (not proved).
    proof : ExactProof or None
        The proof on the continuum of pairs.
    history : tuple of float
        γ after each step (LMI values, not proved).
    seconds : float
        Wall time of the whole improvement.
    """

    controllers: tuple[VertexMatrices, ...]
    matrices: tuple[np.ndarray, ...] | None
    coordinates: CongruentBrl
    gamma_lmi: float
    proof: ExactProof | None
    history: tuple[float, ...]
    seconds: float

    @property
    def gamma(self) -> float:
        """The proved γ (``inf``: not proved)."""
        return float("inf") if self.proof is None else self.proof.gamma


def improve(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], coordinates: CongruentBrl,
            gamma_common: float, solver: str = "CLARABEL", iterations: int = ITERATIONS,
            max_rate: float | None = None) -> PdDesign:
    """The alternation from a common design's controllers and Lyapunov matrix, then its proof.

    Parameters
    ----------
    augmented : AugmentedPlant
        The grid design's augmented plant (its polytope the grid kept).
    raw : tuple of VertexMatrices
        The common design's vertex controllers.
    coordinates : CongruentBrl
        The common design's congruence and proved Lyapunov matrix (the fresh one when it proved γ).
    gamma_common : float
        Its certified γ (scales the w, z blocks).
    solver : str
        cvxpy solver of the SDPs.
    iterations : int
        Rounds of the alternation.
    max_rate : float, optional
        ``sampling.max_rate``: every step and the proof keep only the pairs of periods within it
        (:func:`lpvgen.certificate.pd_lyapunov.rate_band`); the certificate is the lower proved of the
        SDP on those pairs and the SDP on every pair. None: arbitrary switching.
    """
    start = time.perf_counter()
    controllers = raw
    history: list[float] = [gamma_common]
    gamma_lmi = float("inf")
    for _ in range(iterations):
        step = pd_lyapunov(augmented, controllers, coordinates, augmented.polytope.periods, gamma_common,
                           solver, max_rate=max_rate)
        if step.matrices is None:
            break
        found = pd_controllers(augmented, controllers, coordinates, step.matrices, gamma_common, solver,
                               max_rate)
        if found is None:
            break
        controllers, gammas = found[0], found[1]
        previous, gamma_lmi = gamma_lmi, max(gammas)
        history += [step.gamma, gamma_lmi]
        log.info("parameter-dependent alternation: γ %.6g (Lyapunov step %.6g)", gamma_lmi, step.gamma)
        if np.isfinite(previous) and gamma_lmi > (1 - STALL) * previous:
            break
    periods = current_periods(augmented, CERTIFICATE_POINTS)
    proof, matrices = None, None
    # with a rate bound the arbitrary-rate SDP's matrices are a candidate too (proved on the bands as
    # well): the SDP with fewer pairs can land on matrices whose proof on the continuum is worse
    for rate in (max_rate, None) if max_rate is not None else (None,):
        certificate = pd_lyapunov(augmented, controllers, coordinates, periods, gamma_common, solver,
                                  max_rate=rate)
        if certificate.matrices is None:
            continue
        candidate = prove_parameter_dependent(augmented, controllers, coordinates, certificate.matrices,
                                              gamma_common, max_rate)
        log.info("parameter-dependent certificate (SDP %s): γ proved %.6g", "on the rate's pairs"
                 if rate is not None else "on every pair", candidate.gamma)
        if proof is None or candidate.gamma < proof.gamma:
            proof = candidate
            matrices = certificate.matrices if np.isfinite(candidate.gamma) else None
    result = PdDesign(controllers, matrices, coordinates, gamma_lmi, proof, tuple(history),
                      time.perf_counter() - start)
    log.info("parameter-dependent design: γ proved %.6g (common %.6g), %.2f s", result.gamma, gamma_common,
             result.seconds)
    return result
