"""The exact-plant certificate re-run on the quantised controller.

The emitted controller is K followed by the input filter F, in balanced coordinates
``x = T⁻¹(x_K; x_F)``, with ``u_p = Cx`` (no feedthrough). The certificate
(:func:`lpvgen.certificate.exact_certificate.certify_exact`) closes the augmented plant P' — which contains
the
filter, driven by the *commanded* u (the ``W_u`` channel weighs u, not u_p) — with a controller
``y ↦ u``. A quantised emitted controller ``(Ã, B̃, C̃, 0)`` is exactly such a controller once u is
defined as the command that makes the filter reproduce its output: with ``x_F = C̃x``,
``x_F⁺ = A_F x_F + B_F u`` holds for

``K_q = (Ã, B̃, B_F⁻¹(C̃Ã − A_F C̃), B_F⁻¹C̃B̃)``

(the filter is ``A_F = aI``, ``B_F = (1 − a)I``, ``C_F = I``). The loop of P' with K_q has the
filter twice (in P' and inside x); their difference ``ε = x_F − C̃x`` obeys ``ε⁺ = A_F ε`` whatever
the quantisation, and starts at 0: the loop of the physical plant with the quantised controller is
this loop on ``ε = 0``, so the certificate of the bigger loop covers it.

Coordinates: ``ζ = (p, x_K, ε)`` with ``(x_K; x_F − ε) = Tx``. The subspace ``ε = 0`` is invariant,
so the loop restricted to it is given by a rectangular similarity in the synthesis's coordinates
``(p, x_K)`` (:func:`restricted_coordinates`): for the unquantised controller it is the design's
loop itself, and the design's Lyapunov matrix proves the design's γ again. A quantised controller
perturbs that loop; if the design's matrix then needs more than ``(1 + 1e-3)·γ_taylor``,
:func:`certify_exact` computes a fresh common matrix (and proves it), as for any design.

What this covers: the coefficients of the quantised tables, with α(h) exact. The rounding of α(h),
of the products and of the state are not a change of the matrices; their effect is bounded by
:func:`lpvgen.codegen.fixedpoint.bounds.error_bound`.
"""

import logging
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from lpvgen.certificate.brl import CongruentBrl, closed_loop
from lpvgen.certificate.exact_certificate import ExactCertificate, certify_exact
from lpvgen.linear.norms import linf_norm_discrete
from lpvgen.synthesis.augment import AugmentedPlant, build_augmented_plant
from lpvgen.synthesis.controller import VertexMatrices
from lpvgen.synthesis.realisation import balanced_realisation, implemented_controller

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class QuantisedCertificate:
    """The exact-plant certificate of the quantised controller.

    The same proof as the design's exact-plant certificate, run on the controller that the
    fixed-point tables realise (coefficients rounded to their words), not on the design's.

    Attributes
    ----------
    gamma : float
        γ proved for the exact sampled plant with the quantised controller under arbitrary
        switching (``inf``: no common quadratic certificate, not even closed-loop stability).
    frozen_gamma : float
        The largest frozen-period H∞ norm of that loop on a grid of h (a lower bound of γ: the
        proof is checked against it; ``inf`` if a frozen loop is unstable).
    design_gamma : float
        The design's ``γ_certified``.
    tolerance : float
        Accepted relative increase of γ.
    exact : ExactCertificate
        The proof itself (cells, Lyapunov matrix used).
    failure : str or None
        Why the quantised controller is refused (None: it keeps the certificate).
    """

    gamma: float
    frozen_gamma: float
    design_gamma: float
    tolerance: float
    exact: ExactCertificate
    failure: str | None

    @property
    def passed(self) -> bool:
        """True when the quantised controller keeps the certificate."""
        return self.failure is None


def _filter_command(augmented: AugmentedPlant) -> tuple[np.ndarray, np.ndarray]:
    """``(A_F, B_F⁻¹)`` of the input filter, which must have ``C_F = I`` and an invertible ``B_F``."""
    F = augmented.input_filter
    if not np.array_equal(F.C, np.eye(F.C.shape[0])) or F.C.shape[0] != F.A.shape[0]:
        raise ValueError("quantised certificate: the input filter must have C_F = I")
    return F.A, np.linalg.inv(F.B)


def commanded_controller(quantised: VertexMatrices, filter_A: np.ndarray,
                         filter_B_inverse: np.ndarray) -> VertexMatrices:
    """``K_q``: the quantised emitted controller as a map ``y ↦ u`` (the command the filter needs)."""
    if np.any(quantised.D):
        raise ValueError("quantised certificate: the emitted controller has D = 0 (u_p = C x); a quantised "
                         "D must stay 0")
    A, B, C = quantised.A, quantised.B, quantised.C
    return VertexMatrices(A, B, filter_B_inverse @ (C @ A - filter_A @ C), filter_B_inverse @ (C @ B))


def common_output_map(vertices: Sequence[VertexMatrices]) -> np.ndarray:
    """The emitted output map ``C̃``, which must be the same at every vertex (``u_p = x_F = C̃x``).

    The construction of :func:`commanded_controller` needs it: with a ``C̃`` that varied with α the
    blended ``K_q(α)`` would not be ``Σ α_i K_q,i`` and ``ε⁺ = A_F ε`` would not hold.
    """
    C = vertices[0].C
    for i, vertex in enumerate(vertices[1:], start=1):
        if not np.array_equal(vertex.C, C):
            raise ValueError(f"quantised certificate: the emitted output map C of vertex {i} differs from "
                             "vertex 0's (it is the input filter's, the same at every vertex)")
    return C


#: The design's emitted vertices must be rebuilt from its synthesis controllers to this relative accuracy.
REBUILD_TOLERANCE = 1e-9


def _balanced_transform(design, augmented: AugmentedPlant) -> np.ndarray:
    """T of the emitted coordinates ``x = T⁻¹(x_K; x_F)``, rebuilt and checked against the design."""
    rebuilt, T = balanced_realisation(implemented_controller(design.synthesis_controller.vertices, augmented))
    for ours, theirs in zip(rebuilt, design.controller.vertices, strict=True):
        gap = np.max(np.abs(ours.stacked() - theirs.stacked()))
        if not gap <= REBUILD_TOLERANCE * max(1.0, np.max(np.abs(theirs.stacked()))):
            raise ValueError(f"quantised certificate: the emitted vertices differ from the ones rebuilt "
                             f"from the synthesis controllers by {gap:.3g}")
    n = rebuilt[0].A.shape[0]
    return np.eye(n) if T is None else T


def restricted_coordinates(design, augmented: AugmentedPlant, T: np.ndarray,
                           output_map: np.ndarray | None = None) -> CongruentBrl:
    """The congruence for loops with K_q restricted to ``ε = 0``, in the synthesis's coordinates.

    ``(p, x_e) = Mζ`` with ``ζ = (p, x_K, ε)`` and ``x_e = N⁻¹((x_K; E_F p) − (0; ε))``, ``N = [[I 0]T;
    C̃]`` (``C̃`` the emitted output map ``output_map``, the same at every vertex), so that ``ε = E_F p −
    C̃x_e`` and ``[I 0]T x_e = x_K`` hold exactly. The subspace ``ε = 0`` is invariant (``ε⁺ = A_F ε``),
    so the loop on it is ``[I 0]M⁻¹ A M[I; 0]``: the rectangular similarity ``S_in = S_in^syn [I 0]
    M⁻¹``, ``S_out = M [I; 0] S_out^syn`` gives it in the synthesis's coordinates ``(p, x_K)``, where
    the design's Lyapunov matrix (its fresh one if it has one) applies unchanged. For the unquantised
    controller ``C̃ = [0 I]T`` and ``N = T``; a quantised ``C̃`` differs from ``[0 I]T`` by its rounding,
    and only ``N`` keeps the image of ``S_out`` inside the invariant subspace (with ``T`` the proof
    would be of a compression of the loop, not of the loop). T itself only places the Lyapunov
    matrix: any invertible T gives a proof of the loop, a T far from the design's a poorer γ.
    """
    nK = design.synthesis_controller.nx
    base = CongruentBrl.from_lyapunov(design.lyapunov, nK)
    if design.lyapunov.exact is not None:
        base = base.with_lyapunov(design.lyapunov.exact)
    n_p = augmented.order
    nF = augmented.input_filter.A.shape[0]
    C_emitted = T[nK:, :] if output_map is None else output_map
    T_inv = np.linalg.inv(np.vstack([T[:nK, :], C_emitted]))
    select_filter = np.zeros((nF, n_p))
    select_filter[:, n_p - nF:] = np.eye(nF)            # the filter is the last block of P'
    M = np.block([
        [np.eye(n_p), np.zeros((n_p, nK)), np.zeros((n_p, nF))],
        [T_inv @ np.vstack([np.zeros((nK, n_p)), select_filter]),
         T_inv @ np.vstack([np.eye(nK), np.zeros((nF, nK))]),
         T_inv @ np.vstack([np.zeros((nK, nF)), -np.eye(nF)])],
    ])
    rest = n_p + nK
    return CongruentBrl(base.h_scale, base.Pi1, base.left, base.calP,
                        base.S_in @ np.linalg.inv(M)[:rest, :], M[:, :rest] @ base.S_out)


#: The quantised controller keeps its certificate when its γ is at most (1 + this) times the design's.
GAMMA_TOLERANCE = 0.01
#: The frozen-h H∞ norm may exceed the proved γ by this fraction (ab13dd's tolerance) before the
#: proof counts as inconsistent.
FROZEN_EXCESS = 1e-3


def quantised_certificate(design, quantised_vertices: Sequence[VertexMatrices],
                          tolerance: float = GAMMA_TOLERANCE) -> QuantisedCertificate:
    """The exact-plant certificate re-run with the emitted vertex matrices replaced by quantised ones.

    Parameters
    ----------
    design : Design
        The certified design (its spec, synthesis controllers, Lyapunov data and γ's).
    quantised_vertices : sequence of VertexMatrices
        The exact float64 values of the fixed-point tables, in the emitted coordinates (the
        realisation of ``design.controller``), one per vertex; ``D`` must be 0 as emitted.
    tolerance : float
        The quantised controller keeps the certificate if its γ is at most ``(1 + tolerance)``
        times the design's ``γ_certified``.

    Returns
    -------
    QuantisedCertificate
        γ on the exact sampled plant under arbitrary switching; ``failure`` says why not, and the
        caller turns it into exit 3 (:class:`lpvgen.runtime.errors.NotCertifiedError`).
    """
    augmented = build_augmented_plant(design.spec)
    filter_A, filter_B_inverse = _filter_command(augmented)
    if len(quantised_vertices) != len(design.controller.vertices):
        raise ValueError(f"quantised certificate: {len(quantised_vertices)} vertices for "
                         f"{len(design.controller.vertices)}")
    controllers = tuple(commanded_controller(q, filter_A, filter_B_inverse) for q in quantised_vertices)
    T = _balanced_transform(design, augmented)
    coordinates = restricted_coordinates(design, augmented, T, common_output_map(quantised_vertices))
    gamma_taylor = design.gamma.taylor_vertices or design.gamma.certified
    exact = certify_exact(augmented, controllers, replace(design.lyapunov, exact=None), gamma_taylor,
                          design.solver.name or design.spec.synthesis.solver, coordinates=coordinates)
    design_gamma = float(design.gamma.certified)
    frozen = frozen_gamma(augmented, controllers)
    if np.isfinite(exact.gamma) and frozen > exact.gamma * (1.0 + FROZEN_EXCESS):
        raise RuntimeError(f"quantised certificate: the frozen-period H∞ norm {frozen:.9g} exceeds the "
                           f"proved γ = {exact.gamma:.9g}: the proof is inconsistent")
    failure = None
    if not np.isfinite(exact.gamma):
        failure = ("the quantised controller has no common quadratic certificate on the exact sampled plant "
                   "(closed-loop stability under switching is not proved); use more fractional bits")
    elif exact.gamma > design_gamma * (1.0 + tolerance):
        failure = (f"the quantised controller is certified only for γ = {exact.gamma:.6g} on the exact "
                   f"sampled plant (design: {design_gamma:.6g}, accepted +{100 * tolerance:.3g} %); use "
                   "more fractional bits")
    log.info("quantised certificate: γ = %.9g (frozen-period %.9g, design %.9g)", exact.gamma, frozen,
             design_gamma)
    return QuantisedCertificate(float(exact.gamma), float(frozen), design_gamma, tolerance, exact, failure)


#: Periods of the frozen-h H∞ check of a proved γ (a lower bound of the switching gain).
FROZEN_PERIODS = 9


def frozen_gamma(augmented: AugmentedPlant, controllers: Sequence[VertexMatrices],
                 num_periods: int = FROZEN_PERIODS) -> float:
    """``max_h ‖T_zw(h)‖_∞`` of the exact loop with K(α(h)) frozen at ``num_periods`` periods (slycot ab13dd).

    ``inf`` if a frozen loop is not stable. Every γ proved under switching must be above it.
    """
    polytope = augmented.polytope
    worst = 0.0
    for h in np.linspace(polytope.h_min, polytope.h_max, num_periods):
        alpha = polytope.coordinates(float(h))
        K = VertexMatrices(*(sum(a * getattr(c, k) for a, c in zip(alpha, controllers, strict=True))
                             for k in "ABCD"))
        loop = closed_loop(augmented.exact_at_period(float(h)), K)
        if np.max(np.abs(np.linalg.eigvals(loop[0]))) >= 1.0:
            return float("inf")
        worst = max(worst, linf_norm_discrete(*loop, float(h)))
    return worst
