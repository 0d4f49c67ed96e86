"""Why the exact-plant certificate failed, decided from what was measured.

The Taylor-vertex LMI proves γ_taylor for every plant in the polytope, the Taylor model of every period
included. The exact ZOH plant at a period differs from that Taylor model by the Taylor remainder
alone. So when the exact-plant proof of :mod:`lpvgen.certificate.exact_certificate` claims more than
``(1 + tolerance)·γ_taylor``, or nothing, one of three things happened, and they are told apart by
two measurements:

* ``grid``: the smallest γ the exact loop needs at the cell centres of the proof (evaluated directly,
  no remainder bound), over the Lyapunov matrices tried (the synthesis's and the fresh one);
* ``remainder``: the relative Taylor remainder ``max_h ‖Φ(h) − Φ_N(h)‖₂ / ‖Φ(h)‖₂`` of the plant's
  ``Φ = [A_d, B_d]`` on a grid of the period range (:func:`taylor_remainder`).

Then:

``taylor_remainder``
    ``grid`` exceeds the accepted γ and the remainder is above rounding level
    (:data:`NEGLIGIBLE_REMAINDER`): the exact plant itself, at the grid periods, needs more than the
    Taylor model, whose BRL holds there at γ_taylor with the same Lyapunov matrix (a convex combination
    of the vertices), so the remainder is larger than that matrix's margin. Raising the Taylor order
    (a smaller remainder) is the fix, or a larger ``synthesis.backoff`` (more margin); it is the only
    cause for which raising N is.
``lyapunov_margin``
    ``grid`` exceeds the accepted γ although the remainder is at rounding level: the Lyapunov matrix
    has no margin to absorb differences that small; a higher order would not change the model. The
    fix is more margin: a larger ``synthesis.backoff``, another ``synthesis.lyapunov_bound`` or solver.
``proof_not_closed``
    ``grid`` is within the accepted γ, but the proof on the continuum between the grid periods did not
    close within its cell budget: the bounded-real LMI is too close to singular for the derivative
    bounds (conditioning). Same fix as ``lyapunov_margin``.

``grid_too_coarse``
    (``polytope = "grid"``) ``grid`` exceeds the accepted γ: the vertex LMI holds at the grid periods
    themselves (their plants are exact), so the periods between them, with the controller interpolated
    linearly, need more than the grid's margin. More periods (``sampling.grid_periods``) are the fix,
    as raising N is for the Taylor polytopes.

Only ``taylor_remainder`` (``grid_too_coarse``) makes ``taylor_order = "auto"`` go on to the next N (the
grid to more periods), and only it stops the design's other Lyapunov bounds and solvers from being tried.
"""

from dataclasses import dataclass

import numpy as np

from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.sampling import taylor_remainder as remainder_at
from lpvgen.synthesis.sampling import zoh_periods

#: A relative Taylor remainder below this is rounding level: it is ROUNDING_MARGIN of the exact-plant
#: proof (the allowance on the Jacobi-scaled BRL matrix, whose diagonal is ~1), so a model difference
#: that small cannot be told from rounding, and raising N cannot make it smaller in any way that counts.
NEGLIGIBLE_REMAINDER = 1e-9
#: Periods of :func:`taylor_remainder`.
REMAINDER_PERIODS = 21

#: The causes, in the words of the module docstring.
CAUSES = ("taylor_remainder", "lyapunov_margin", "proof_not_closed", "grid_too_coarse")


@dataclass(frozen=True)
class ExactFailure:
    """A failed exact-plant certificate: its measured cause and the one-line message.

    Attributes
    ----------
    cause : str
        One of :data:`CAUSES`.
    message : str
        The line for the user: the cause, the numbers behind it and the fix.
    grid_gamma : float
        The smallest γ the exact loop needs at the proof's grid periods (``inf``: not stable there).
    remainder : float
        The relative Taylor remainder (:func:`taylor_remainder`).
    """

    cause: str
    message: str
    grid_gamma: float
    remainder: float

    @property
    def order_too_low(self) -> bool:
        """True when a finer model is the fix: a higher Taylor order, or more grid periods."""
        return self.cause in ("taylor_remainder", "grid_too_coarse")


def taylor_remainder(augmented: AugmentedPlant, num_periods: int = REMAINDER_PERIODS) -> float:
    """``max_h ‖Φ(h) − Φ_N(h)‖₂ / ‖Φ(h)‖₂`` on ``num_periods`` periods of the range, ``Φ = [A_d, B_d]``.

    Φ is the exact ZOH of the plant (disturbance and control inputs), Φ_N its Taylor model of order N
    (the one the polytope is built from); the difference is summed without cancellation
    (:func:`lpvgen.synthesis.sampling.taylor_remainder`).
    """
    plant, polytope = augmented.continuous, augmented.polytope
    B = np.hstack([plant.Bw, plant.Bu])
    periods = np.linspace(polytope.h_min, polytope.h_max, num_periods)
    A_e, B_e = zoh_periods(plant.A, B, periods)
    worst = 0.0
    for k, h in enumerate(periods):
        gap = np.linalg.norm(np.hstack(remainder_at(plant.A, B, augmented.taylor, float(h))), 2)
        size = np.linalg.norm(np.hstack([A_e[k], B_e[k]]), 2)
        worst = max(worst, float(gap / max(size, np.finfo(float).tiny)))
    return worst


def order_hint(polytope) -> str:
    """"Taylor order N = 1 is too low for [1, 20] ms" (a grid: "a grid of 5 periods is too coarse ...")."""
    if polytope.kind == "grid":
        return f"a grid of {polytope.num_vertices} periods is too coarse for {_range(polytope)}"
    return (f"Taylor order N = {polytope.order} is too low for [{1e3 * polytope.h_min:.6g}, "
            f"{1e3 * polytope.h_max:.6g}] ms")


def _range(polytope) -> str:
    return f"[{1e3 * polytope.h_min:.6g}, {1e3 * polytope.h_max:.6g}] ms"


def classify_exact_failure(augmented: AugmentedPlant, exact, gamma_taylor: float,
                           tolerance: float, remainder: float | None = None) -> ExactFailure | None:
    """The cause of a failed exact-plant certificate, or None if it did not fail.

    Parameters
    ----------
    augmented : AugmentedPlant
        The augmented plant (its polytope gives N and the range).
    exact : ExactCertificate
        :func:`lpvgen.certificate.exact_certificate.certify_exact`'s result.
    gamma_taylor : float
        The Taylor-vertex γ (finite).
    tolerance : float
        Accepted relative excess of the exact-plant γ over ``gamma_taylor``.
    remainder : float, optional
        The relative Taylor remainder, if already measured (default: :func:`taylor_remainder`).
    """
    accepted = gamma_taylor * (1 + tolerance)
    if np.isfinite(exact.gamma) and exact.gamma <= accepted:
        return None
    polytope = augmented.polytope
    proofs = [p for p in (exact.synthesis, exact.fresh) if p is not None]
    best = min(proofs, key=lambda p: p.gamma_grid)
    grid, period = best.gamma_grid, best.worst_period
    if polytope.kind == "grid" and grid > accepted:
        need = "is not stable" if not np.isfinite(grid) else f"needs γ = {grid:.4g}"
        message = (f"{order_hint(polytope)}: between its periods the exact sampled loop {need} at h = "
                   f"{1e3 * period:.6g} ms with K(h) interpolated (grid periods: γ = {gamma_taylor:.4g}; "
                   f"accepted: +{100 * tolerance:.3g} %); raise sampling.grid_periods or synthesis.backoff")
        return ExactFailure("grid_too_coarse", message, grid, 0.0)
    remainder = taylor_remainder(augmented) if remainder is None else remainder
    fix = ("raise synthesis.backoff (more LMI margin) or try another synthesis.lyapunov_bound or "
           "synthesis.solver")
    where = f"Taylor remainder ‖Φ − Φ_N‖/‖Φ‖ = {remainder:.2g}"
    order_fix, fresh = "raise sampling.taylor_order (or set it to \"auto\") or synthesis.backoff", ""
    if exact.fresh is None and exact.fresh_method is not None:  # the solver failed: no matrix to prove
        fresh = f" (the fresh Lyapunov SDP on the exact loop, {exact.fresh_method}, returned no matrix)"
        order_fix += " or try another synthesis.solver"
    if grid > accepted and remainder > NEGLIGIBLE_REMAINDER:
        if not np.isfinite(exact.gamma):
            message = (f"{order_hint(polytope)} ({where}): no common quadratic certificate of the exact "
                       f"sampled loop under switching was found{fresh}; {order_fix}")
        else:
            message = (f"{order_hint(polytope)} ({where}): the exact sampled plant is certified only for "
                       f"γ = {exact.gamma:.4g} under switching (Taylor vertices: {gamma_taylor:.4g}; "
                       f"accepted: +{100 * tolerance:.3g} %){fresh}; {order_fix}")
        return ExactFailure("taylor_remainder", message, grid, remainder)
    need = "is not stable" if not np.isfinite(grid) else f"needs γ = {grid:.4g}"
    span = _range(polytope)
    if grid > accepted:
        message = (f"exact-plant certificate: the exact sampled loop {need} at h = {1e3 * period:.6g} ms "
                   f"with the Lyapunov matrices tried (Taylor vertices: γ = {gamma_taylor:.4g}), although "
                   f"the {where} over {span} is at rounding level (<= {NEGLIGIBLE_REMAINDER:g}), so "
                   f"N = {polytope.order} is not the cause: the Lyapunov matrix has no margin{fresh}; {fix}")
        return ExactFailure("lyapunov_margin", message, grid, remainder)
    proved = "no γ" if not np.isfinite(exact.gamma) else f"only γ = {exact.gamma:.4g}"
    message = (f"exact-plant certificate: the exact sampled loop needs γ = {grid:.4g} at its grid periods "
               f"over {span} (Taylor vertices: {gamma_taylor:.4g}; {where}), but the proof on the continuum "
               f"between them reached {proved} within its cell budget ({best.num_evaluations} cell "
               "evaluations): the bounded-real LMI is too close to singular for its derivative bounds "
               f"(conditioning), not the Taylor order{fresh}; {fix}")
    return ExactFailure("proof_not_closed", message, grid, remainder)
