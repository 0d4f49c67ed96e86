"""The independent certificate of a design (docs/numerics.md §5).

It uses nothing from the solver but the Lyapunov pair R̂, Ŝ (with its δ scale and similarity) and
the matrices, and recomputes everything in numpy/scipy/slycot:

1. the closed-loop bounded-real LMI with the common Lyapunov matrix ``P̂`` at every **Taylor
   vertex**, in δ-form (:class:`~lpvgen.certificate.brl.CongruentBrl`), one Jacobi-scaled eigen-decomposition
   per
   vertex block; ``γ_taylor_vertices`` is the smallest γ for which it holds at all vertices. It
   bounds the L2 gain of the Taylor model under arbitrary variations of h, and checks the
   reconstruction;
2. the **exact-plant certificate** (:mod:`lpvgen.certificate.exact_certificate`): the same BRL for the exact
ZOH
   plant with K blended by α(h), proved on the continuum ``[h_min, h_max]`` with one common
   Lyapunov matrix (the synthesis's, or a fresh one from a small SDP on the exact loop, proved in
   numpy). ``γ_certified`` is the γ it proves: the L2 gain of the sampled loop under arbitrary
   switching of h is below it;
3. the closed-loop spectral radius at every vertex, and on a grid of h with the exact ZOH plant,
   both for the weighted loop and for the implemented loop (plant + K + filter);
4. the frozen-h closed-loop H∞ norm (weights included) on that grid with the exact plant, by slycot
   ``ab13dd``: its maximum is a lower bound of the switching gain (``frozen_loop_norm``), and the
   certificate is inconsistent if it exceeds ``γ_certified``. Only the maximum is kept, so
   :func:`lpvgen.linear.norms.largest_linf_norm` runs ab13dd only at periods a level test cannot put below
   the running maximum (the same maximum, period and tolerance as ab13dd at every period).
"""

from dataclasses import dataclass, field

import numpy as np

from lpvgen.certificate.brl import CongruentBrl, LyapunovData, closed_loop
from lpvgen.certificate.exact_certificate import certify_exact
from lpvgen.certificate.exact_failure import ExactFailure, classify_exact_failure, order_hint
from lpvgen.certificate.results import CertificateSummary, WorstChannel
from lpvgen.linear.norms import largest_linf_norm
from lpvgen.linear.statespace import block_matrix
from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.controller import VertexMatrices
from lpvgen.synthesis.lyapunov import scaled_max_eigenvalue, smallest_gamma
from lpvgen.synthesis.sampling import zoh, zoh_periods

__all__ = ["Certificate", "LyapunovData", "certify", "closed_loop"]

#: Margin on the Jacobi-scaled eigenvalues of the closed-loop LMI (rounding is ~1e-14).
LMI_MARGIN = 1e-10
#: The Taylor-model H∞ norm (implied by the LMI) is spot-checked on every n-th period of the grid.
TAYLOR_CHECK_STRIDE = 10


#: The exact-plant γ may exceed the Taylor-vertex γ by this fraction; beyond it the design fails
#: (for the measured cause of :mod:`lpvgen.certificate.exact_failure`).
EXACT_TOLERANCE = 0.10


@dataclass(frozen=True)
class Certificate:
    """What the certificate found. ``passed`` is False if any check failed (see ``failures``).

    ``gamma_certified`` is the exact-plant γ (the guarantee); ``gamma_taylor_vertices`` the γ of the
    Taylor-vertex LMI; ``hinf_exact_max`` (= ``frozen_loop_norm``) the largest frozen-h H∞ norm of
    this loop on the grid, a lower bound of its switching gain; ``worst_channel`` the output z with the
    largest frozen gain (its index, gain and period; only computed when ``gamma_certified > 1``).
    """

    gamma_certified: float
    gamma_claimed: float
    gamma_taylor_vertices: float
    vertex_lmi_margins: tuple[float, ...]
    lyapunov_min_eigenvalue: float
    vertex_spectral_radii: tuple[float, ...]
    grid_spectral_radius: float
    implemented_spectral_radius: float
    hinf_exact_max: float
    hinf_exact_worst_period: float
    hinf_taylor_max: float
    excess: float
    num_periods: int
    exact: dict = field(default_factory=dict)
    exact_lyapunov: np.ndarray | None = None
    worst_channel: tuple[int, float, float] | None = None
    failures: tuple[str, ...] = field(default_factory=tuple)
    #: The exact-plant failure and its measured cause, if that is all that failed
    #: (:mod:`lpvgen.certificate.exact_failure`).
    exact_failure: ExactFailure | None = None

    @property
    def passed(self) -> bool:
        """True if every check passed."""
        return not self.failures

    @property
    def frozen_loop_norm(self) -> float:
        """The largest frozen-period H∞ norm of this loop on the grid: no certificate of it can prove less."""
        return self.hinf_exact_max

    @property
    def frozen_loop_gap(self) -> float:
        """``γ_certified / frozen_loop_norm − 1``."""
        if not (np.isfinite(self.gamma_certified) and self.hinf_exact_max > 0):
            return float("inf")
        return self.gamma_certified / self.hinf_exact_max - 1.0

    def summary(self) -> CertificateSummary:
        """What ``design.json`` keeps of the certificate (its ``certificate`` object)."""
        worst = None if self.worst_channel is None else WorstChannel(
            index=self.worst_channel[0], gain=self.worst_channel[1], period=self.worst_channel[2])
        return CertificateSummary(
            passed=self.passed, failures=self.failures,
            gamma_certified=self.gamma_certified, gamma_claimed=self.gamma_claimed,
            gamma_taylor_vertices=self.gamma_taylor_vertices, vertex_lmi_margins=self.vertex_lmi_margins,
            lyapunov_min_eigenvalue=self.lyapunov_min_eigenvalue,
            vertex_spectral_radii=self.vertex_spectral_radii, grid_spectral_radius=self.grid_spectral_radius,
            implemented_spectral_radius=self.implemented_spectral_radius,
            hinf_exact_max=self.hinf_exact_max, hinf_exact_worst_period=self.hinf_exact_worst_period,
            frozen_loop_norm=self.frozen_loop_norm, frozen_loop_gap=self.frozen_loop_gap,
            hinf_taylor_max=self.hinf_taylor_max, excess=self.excess,
            num_periods=self.num_periods, exact=self.exact, worst_channel=worst)


def _spectral_radius(A: np.ndarray) -> float:
    """The spectral radius of A, or the largest of a stack of matrices (one batched eigvals)."""
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def _implemented_loop(augmented: AugmentedPlant, K: VertexMatrices, A_d: np.ndarray,
                      Bu_d: np.ndarray) -> np.ndarray:
    """State matrix of the exact-ZOH plant (constant weight parts included) with the implemented K."""
    plant = augmented.continuous
    return block_matrix([[A_d + Bu_d @ K.D @ plant.Cy, Bu_d @ K.C],
                         [K.B @ plant.Cy, K.A + K.B @ plant.Dyu @ K.C]])


def certificate_periods(augmented: AugmentedPlant, num_periods: int) -> np.ndarray:
    """The grid of h of the exact-plant checks: ``num_periods`` (>= 2) points over [h_min, h_max]."""
    return np.linspace(augmented.polytope.h_min, augmented.polytope.h_max, max(num_periods, 2))


def _exact_loops(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
                 implemented: tuple[VertexMatrices, ...], h: float,
                 discretised: tuple[np.ndarray, np.ndarray] | None = None,
                 blended: tuple[VertexMatrices, VertexMatrices] | None = None):
    """At period h: K(α(h)), the weighted loop with the exact ZOH plant, the implemented loop's A.

    ``discretised`` is the plant's exact ZOH ``(A_d, [Bw_d Bu_d])`` at h when already computed, and
    ``blended`` the pair ``(K(α(h)), implemented K(α(h)))``.
    """
    if blended is None:
        alpha = augmented.polytope.coordinates(h)
        blended = (_blend(raw, alpha), _blend(implemented, alpha))
    K, K_implemented = blended
    plant = augmented.continuous
    if discretised is None:
        discretised = zoh(plant.A, np.hstack([plant.Bw, plant.Bu]), h)  # once per period, for both loops
    A_d, B_d = discretised
    exact = closed_loop(augmented.interconnect_discrete(A_d, B_d), K)
    impl_loop = _implemented_loop(augmented, K_implemented, A_d, B_d[:, plant.Bw.shape[1]:])
    return K, exact, impl_loop


def grid_spectral_radii(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
                        implemented: tuple[VertexMatrices, ...],
                        num_periods: int = 200) -> tuple[float, float]:
    """The cheap part of the certificate: closed-loop spectral radii with the exact ZOH plant.

    The exact ZOH of all periods is one batched matrix exponential and the eigenvalues of all
    closed loops one batched ``numpy.linalg.eigvals`` (the re-check of ``lpvgen emit``).

    Parameters
    ----------
    augmented : AugmentedPlant
        The polytopic augmented plant (its polytope gives the period range).
    raw, implemented : tuple of VertexMatrices
        The synthesis controllers K_i and the implemented controllers (K then the input filter).
    num_periods : int
        Size of the grid of h (:func:`certificate_periods`).

    Returns
    -------
    weighted, implemented : float
        Largest spectral radius over the grid of the weighted loop with K and of the implemented
        loop (plant + K + filter); both must be < 1.
    """
    loops = _grid_loops(augmented, raw, implemented, certificate_periods(augmented, num_periods))
    weighted = np.stack([exact[0] for _, exact, _ in loops])
    implemented_loops = np.stack([impl_loop for _, _, impl_loop in loops])
    return _spectral_radius(weighted), _spectral_radius(implemented_loops)


def certify(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
            implemented: tuple[VertexMatrices, ...], lyapunov: LyapunovData, gamma_claimed: float,
            num_periods: int = 200, excess_tolerance: float = 1e-3, solver: str = "CLARABEL",
            exact_tolerance: float = EXACT_TOLERANCE) -> Certificate:
    """Check a design independently of the solver.

    Parameters
    ----------
    augmented : AugmentedPlant
        The polytopic augmented plant.
    raw : tuple of VertexMatrices
        The synthesis controllers K_i (they map the measurement vector of P' to u).
    implemented : tuple of VertexMatrices
        The implemented controllers (K followed by the input filter).
    lyapunov : LyapunovData
        The pair R̂, Ŝ in the coordinates the controllers were built in (and, optionally, the
        fresh exact-plant matrix of an earlier run).
    gamma_claimed : float
        The γ the synthesis reached (only reported and compared).
    num_periods : int
        Size of the grid of h for the frozen-period checks (>= 2).
    excess_tolerance : float
        Largest accepted relative excess of the frozen exact-plant H∞ norm over ``γ_certified``.
    solver : str
        cvxpy solver of the fresh Lyapunov SDP of the exact-plant certificate.
    exact_tolerance : float
        Largest accepted relative excess of the exact-plant γ over the Taylor-vertex γ.
    """
    failures = []
    brl = CongruentBrl.from_lyapunov(lyapunov, raw[0].A.shape[0])
    lmis, radii = [], []
    for vertex, K in zip(augmented.vertices, raw, strict=True):
        loop = closed_loop(vertex, K)
        radii.append(_spectral_radius(loop[0]))
        lmis.append(brl.lmi(*loop))
    # 𝒫 = Π₁ᵀP̂Π₁ is the same at every vertex: P̂ ≻ 0 exactly when 𝒫 ≻ 0.
    lyap_min = -scaled_max_eigenvalue(-brl.lyapunov_block)
    if lyap_min <= 0:
        failures.append(f"the closed-loop Lyapunov matrix is not positive definite (λ_min = {lyap_min:.3g})")
    if max(radii) >= 1.0:
        failures.append(f"closed loop unstable at a vertex (spectral radius {max(radii):.9g})")
    gamma_taylor = float("inf")
    if lyap_min > 0:
        # one Jacobi-scaled eigen-decomposition per vertex block (not of the block-diagonal matrix)
        gamma_taylor = smallest_gamma(lambda g: [lmi(g) for lmi in lmis], max(gamma_claimed, 1e-6),
                                      tolerance=1e-9, margin=LMI_MARGIN)
    margins = tuple(scaled_max_eigenvalue(lmi(gamma_taylor)) if np.isfinite(gamma_taylor) else float("inf")
                    for lmi in lmis)
    if not np.isfinite(gamma_taylor):
        failures.append("the closed-loop LMI with the common Lyapunov matrix holds for no γ")
    elif gamma_taylor > gamma_claimed * 1.05:
        failures.append(f"γ_certified = {gamma_taylor:.6g} is more than 5 % above the synthesis γ "
                        f"{gamma_claimed:.6g}: the reconstruction lost accuracy")
    exact = certify_exact(augmented, raw, lyapunov, gamma_taylor, solver)
    gamma_cert = exact.gamma
    polytope = augmented.polytope
    vertex_failures = len(failures)
    cause = None
    if np.isfinite(gamma_taylor):
        cause = classify_exact_failure(augmented, exact, gamma_taylor, exact_tolerance)
    elif not np.isfinite(gamma_cert):
        finer = ("raise sampling.grid_periods" if polytope.kind == "grid" else
                 "raise sampling.taylor_order (or set it to \"auto\")")
        failures.append(f"{order_hint(polytope)}: no common quadratic certificate of the exact sampled "
                        f"loop under switching was found; {finer}")
    if cause is not None:
        failures.append(cause.message)
    exact_failure = cause if cause is not None and not vertex_failures else None
    periods = certificate_periods(augmented, num_periods)
    loops = _grid_loops(augmented, raw, implemented, periods)
    grid_radii = [_spectral_radius(loop[0]) for _, loop, _ in loops]
    grid_radius = max(grid_radii)
    impl_radius = max(_spectral_radius(impl_loop) for _, _, impl_loop in loops)
    stable = [k for k, radius in enumerate(grid_radii) if radius < 1.0]
    hinf_exact, worst = largest_linf_norm([loops[k][1] for k in stable], periods[stable])
    worst_period = float(periods[stable[worst]]) if worst >= 0 and hinf_exact > 0 else float(periods[0])
    spots = [k for k in range(len(periods)) if k % TAYLOR_CHECK_STRIDE == 0 or k == len(periods) - 1]
    worst_channel = None
    if np.isfinite(gamma_cert) and gamma_cert > 1.0:
        stable_spots = [k for k in spots if grid_radii[k] < 1.0]
        worst_channel = _worst_channel([loops[k][1] for k in stable_spots], periods[stable_spots],
                                       augmented.vertices[0].Cz.shape[0], float(periods[0]))
    # covered by the LMI: a spot check (the grid kind's LMI covers its vertex plants, the exact plant at
    # the grid periods, and nothing between them)
    if polytope.kind == "grid":
        taylor = [closed_loop(vertex, K) for vertex, K in zip(augmented.vertices, raw, strict=True)]
        taylor_periods = polytope.periods if polytope.num_vertices > 1 else np.array([polytope.h_min])
    else:
        taylor = [closed_loop(augmented.taylor_at_period(periods[k]), loops[k][0]) for k in spots]
        taylor_periods = periods[spots]
    stable_taylor = [j for j, loop in enumerate(taylor) if _spectral_radius(loop[0]) < 1.0]
    hinf_taylor = max(0.0, largest_linf_norm([taylor[j] for j in stable_taylor],
                                             taylor_periods[stable_taylor])[0])
    if grid_radius >= 1.0:
        failures.append(f"closed loop with the exact ZOH plant unstable on the grid (ρ = {grid_radius:.9g})")
    if impl_radius >= 1.0:
        failures.append(f"implemented loop (plant + K + filter) unstable on the grid (ρ = {impl_radius:.9g})")
    excess = hinf_exact / gamma_cert - 1.0 if np.isfinite(gamma_cert) and gamma_cert > 0 else float("inf")
    if np.isfinite(gamma_cert) and excess > excess_tolerance:
        failures.append(f"frozen-h H∞ norm with the exact plant {hinf_exact:.6g} exceeds γ_certified "
                        f"{gamma_cert:.6g} by {100 * excess:.3g} % (at h = {worst_period:.6g} s): the "
                        "exact-plant certificate is inconsistent")
    if np.isfinite(gamma_taylor) and hinf_taylor > gamma_taylor * (1 + 1e-6):
        failures.append(f"frozen-h H∞ norm of the Taylor model {hinf_taylor:.6g} exceeds the Taylor-vertex γ "
                        f"{gamma_taylor:.6g}: the LMI certificate is inconsistent")
    return Certificate(
        gamma_certified=float(gamma_cert), gamma_claimed=float(gamma_claimed),
        gamma_taylor_vertices=float(gamma_taylor),
        vertex_lmi_margins=margins, lyapunov_min_eigenvalue=lyap_min,
        vertex_spectral_radii=tuple(radii), grid_spectral_radius=grid_radius,
        implemented_spectral_radius=impl_radius, hinf_exact_max=hinf_exact,
        hinf_exact_worst_period=worst_period, hinf_taylor_max=hinf_taylor, excess=float(excess),
        num_periods=len(periods), exact=exact.as_dict(), exact_lyapunov=exact.fresh_lyapunov,
        worst_channel=worst_channel, failures=tuple(failures), exact_failure=exact_failure,
    )


def _grid_loops(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
                implemented: tuple[VertexMatrices, ...], periods: np.ndarray) -> list:
    """:func:`_exact_loops` at every period, the exact ZOH of all periods one batched expm."""
    plant = augmented.continuous
    A_d, B_d = zoh_periods(plant.A, np.hstack([plant.Bw, plant.Bu]), periods)
    alphas = np.array([augmented.polytope.coordinates(float(h)) for h in periods])
    K, K_implemented = _blend_periods(raw, alphas), _blend_periods(implemented, alphas)
    return [_exact_loops(augmented, raw, implemented, float(h), (A_d[k], B_d[k]), (K[k], K_implemented[k]))
            for k, h in enumerate(periods)]


def _worst_channel(loops: list, periods: np.ndarray, outputs: int,
                   first_period: float) -> tuple[int, float, float]:
    """The output z_i with the largest frozen H∞ norm over ``loops``, that norm and its period.

    A channel with no stable loop (or zero gain) keeps gain 0 at ``first_period``.
    """
    gains = np.zeros(outputs)
    where = np.full(outputs, first_period)
    for i in range(len(gains)):
        norm, k = largest_linf_norm([(A, B, C[i:i + 1], D[i:i + 1]) for A, B, C, D in loops], periods)
        if norm > 0:
            gains[i], where[i] = norm, float(periods[k])
    i = int(np.argmax(gains))
    return i, float(gains[i]), float(where[i])


def _blend(vertices: tuple[VertexMatrices, ...], alpha: np.ndarray) -> VertexMatrices:
    return VertexMatrices(*(sum(a * getattr(v, name) for a, v in zip(alpha, vertices, strict=True))
                            for name in ("A", "B", "C", "D")))


def _blend_periods(vertices: tuple[VertexMatrices, ...], alphas: np.ndarray) -> list[VertexMatrices]:
    """:func:`_blend` at every row of ``alphas`` (shape (k, r)), with the same sums in the same order.

    The loop runs over the r vertices on (k, ·, ·) stacks instead of over k·r matrices: each entry
    is still ``((α₀M₀ + α₁M₁) + α₂M₂) + …``, so the result is bit-identical to :func:`_blend`'s.
    """
    stacks = []
    for name in ("A", "B", "C", "D"):
        total = 0
        for i, v in enumerate(vertices):
            total = total + alphas[:, i, None, None] * getattr(v, name)[None]
        stacks.append(total)
    return [VertexMatrices(*(stack[k] for stack in stacks)) for k in range(alphas.shape[0])]
