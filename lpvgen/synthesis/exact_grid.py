"""The synthesis LMIs on the exact sampled plant at a grid of periods: what the Taylor polytope costs.

Every reduced simplex contains the vertex (δ_max, 0, …, 0), a first-order extrapolation of e^{Ah}
that is not on the curve H(h) = (δ, …, δ^N); for a lightly damped mode that vertex plant has unstable,
weakly actuated modes that the polytopic controller must also stabilise. The same projected LMIs
(33)-(35), with one common Lyapunov pair, imposed instead on the exact ZOH plant at
:data:`GRID_PERIODS` periods of [h_min, h_max], measure that cost: their γ is what a common
Lyapunov function could reach if the plant were only those periods (a relaxation of the continuum,
at the same Lyapunov bound). ``lpvgen design`` reports it beside γ_certified and warns when the
design is more than :data:`WARN_RATIO` times above it or above the best LTI controller at the worst
period (:func:`lpvgen.certificate.lti_optimum.gap_warning`, one line for both).
"""

import logging
from dataclasses import replace

import numpy as np

from lpvgen.runtime.errors import InfeasibleError
from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.lmi import LmiOptions, synthesise

log = logging.getLogger(__name__)

#: Periods of the exact-plant grid (uniform in [h_min, h_max]); 5 and 9 agree to 1e-5 on the
#: pendulum and flex00-flex03 of benchmarks/plants/library.py.
GRID_PERIODS = 9
#: ``lpvgen design`` warns when γ_certified exceeds the exact-grid γ (or γ*_LTI) by this factor.
WARN_RATIO = 1.25


def exact_grid_gamma(augmented: AugmentedPlant, solver: str, bound: float,
                     num_periods: int = GRID_PERIODS, time_limit: float | None = None) -> float | None:
    """γ of the synthesis LMIs with the exact ZOH plant at ``num_periods`` periods as the vertices.

    Parameters
    ----------
    augmented : AugmentedPlant
        The design's augmented plant (its exact plant and weights; its polytope only gives the range).
    solver : str
        The SDP solver (the design's).
    bound : float
        The Lyapunov bound ρ of the γ minimisation (the design's).
    num_periods : int
        Grid size.
    time_limit : float, optional
        Seconds the solves may take.

    Returns
    -------
    float or None
        The verified γ (eigenvalue check of the returned pair, :func:`lpvgen.synthesis.lmi.verified_gamma`),
        or
        None when no solver result verified.
    """
    polytope = augmented.polytope
    periods = np.linspace(polytope.h_min, polytope.h_max, num_periods)
    exact = replace(augmented, vertices=tuple(augmented.exact_at_period(float(h)) for h in periods))
    try:
        solution = synthesise(exact, (solver,), LmiOptions(bound=bound, backoff=0.0), time_limit)
    except InfeasibleError as error:
        log.info("exact-plant grid: no verified γ (%s)", error)
        return None
    return float(solution.gamma_opt_verified)
