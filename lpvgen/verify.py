"""The independent certificate of a design (issue 4, NUMERICS §5).

It uses nothing from the solver but the Lyapunov pair R̂, Ŝ (with its δ scale and similarity) and
the matrices, and recomputes everything in numpy/scipy/slycot:

1. the closed-loop bounded-real LMI with the common Lyapunov matrix ``P̂`` at every vertex, in δ-form
   ``[[Â_clᵀP̂ + P̂Â_cl + hÂ_clᵀP̂Â_cl, (I + hÂ_cl)ᵀP̂B̂_cl, C_clᵀ], [·, hB̂_clᵀP̂B̂_cl − γI, D_clᵀ],
   [C_cl, D_cl, −γI]] ≺ 0``, checked by (Jacobi-scaled) eigenvalues; ``γ_certified`` is the smallest
   γ for which it holds at all vertices. With ``P̂`` common, it bounds the L2 gain for arbitrarily
   fast variations of h on the Taylor polytope;
2. the closed-loop spectral radius at every vertex, and on a grid of h with the **exact** ZOH plant,
   both for the weighted loop and for the implemented loop (plant + K + filter);
3. the frozen-h closed-loop H∞ norm (weights included) on that grid with the exact plant, by slycot
   ``ab13dd``, against ``γ_certified``; the excess caused by the Taylor error is reported.
"""

from dataclasses import dataclass, field

import numpy as np

from .augment import AugmentedPlant, GeneralizedPlant
from .controller import VertexMatrices
from .lyapunov import lyapunov_congruence, scaled_max_eigenvalue, smallest_gamma
from .norms import linf_norm_discrete
from .sampling import zoh

#: Margin on the Jacobi-scaled eigenvalues of the closed-loop LMI (rounding is ~1e-14).
LMI_MARGIN = 1e-10
#: The Taylor-model H∞ norm (implied by the LMI) is spot-checked on every n-th period of the grid.
TAYLOR_CHECK_STRIDE = 10


@dataclass(frozen=True, eq=False)
class LyapunovData:
    """The Lyapunov pair in the coordinates the controllers were built in.

    ``R = h_scale·T R̂ Tᵀ`` and ``S = T⁻ᵀ Ŝ T⁻¹ / h_scale`` are the pair of eqs. 33-35 in the
    coordinates of P'.
    """

    h_scale: float
    transform: np.ndarray
    R_hat: np.ndarray
    S_hat: np.ndarray


@dataclass(frozen=True)
class Certificate:
    """What the certificate found. ``passed`` is False if any check failed (see ``failures``)."""

    gamma_certified: float
    gamma_claimed: float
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
    failures: tuple[str, ...] = field(default_factory=tuple)

    @property
    def passed(self) -> bool:
        """True if every check passed."""
        return not self.failures

    def as_dict(self) -> dict:
        """A JSON-ready dict."""
        return {
            "passed": self.passed, "failures": list(self.failures),
            "gamma_certified": self.gamma_certified, "gamma_claimed": self.gamma_claimed,
            "vertex_lmi_margins": list(self.vertex_lmi_margins),
            "lyapunov_min_eigenvalue": self.lyapunov_min_eigenvalue,
            "vertex_spectral_radii": list(self.vertex_spectral_radii),
            "grid_spectral_radius": self.grid_spectral_radius,
            "implemented_spectral_radius": self.implemented_spectral_radius,
            "hinf_exact_max": self.hinf_exact_max, "hinf_exact_worst_period": self.hinf_exact_worst_period,
            "hinf_taylor_max": self.hinf_taylor_max, "excess": self.excess,
            "num_periods": self.num_periods,
        }


def closed_loop(P: GeneralizedPlant, K: VertexMatrices) -> tuple[np.ndarray, ...]:
    """Closed loop of the generalised plant with K (``D'_yu = 0``): ``(A, B, C, D)`` from w to z."""
    A = np.block([[P.A + P.Bu @ K.D @ P.Cy, P.Bu @ K.C], [K.B @ P.Cy, K.A]])
    B = np.vstack([P.Bw + P.Bu @ K.D @ P.Dyw, K.B @ P.Dyw])
    C = np.hstack([P.Cz + P.Dzu @ K.D @ P.Cy, P.Dzu @ K.C])
    D = P.Dzw + P.Dzu @ K.D @ P.Dyw
    return A, B, C, D


def _congruent_brl(A_cl, B_cl, C_cl, D_cl, Pi1: np.ndarray, Pi2: np.ndarray, h: float):
    """The closed-loop δ-BRL with ``P̂ = Π₂Π₁⁻¹``, after the congruence by ``Π₁`` (a function of γ).

    ``𝒜 = Π₂ᵀÂ_clΠ₁``, ``ℬ = Π₂ᵀB̂_cl``, ``𝒞 = C_clΠ₁``, ``𝒫 = Π₁ᵀΠ₂ = Π₁ᵀP̂Π₁``; the matrix is
    ``[[𝒜 + 𝒜ᵀ, ℬ, 𝒞ᵀ, √h𝒜ᵀ], [ℬᵀ, −γI, 𝒟ᵀ, √hℬᵀ], [𝒞, 𝒟, −γI, 0], [√h𝒜, √hℬ, 0, −𝒫]]``, the Schur
    form of ``Πᵀ(X + h VᵀP̂V)Π`` with ``V = [Â_cl, B̂_cl, 0]``. Sylvester's law makes it negative
    definite exactly when the BRL with P̂ is, and P̂ itself (condition ~1e8) is never formed.
    """
    calA = Pi2.T @ A_cl @ Pi1
    calB = Pi2.T @ B_cl
    calC = C_cl @ Pi1
    calP = Pi1.T @ Pi2
    calP = (calP + calP.T) / 2
    m, p, n2 = B_cl.shape[1], C_cl.shape[0], calA.shape[0]
    r = np.sqrt(h)

    def lmi(gamma: float) -> np.ndarray:
        return np.block([
            [calA + calA.T, calB, calC.T, r * calA.T],
            [calB.T, -gamma * np.eye(m), D_cl.T, r * calB.T],
            [calC, D_cl, -gamma * np.eye(p), np.zeros((p, n2))],
            [r * calA, r * calB, np.zeros((n2, p)), -calP],
        ])
    return lmi, calP


def _spectral_radius(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def _implemented_loop(augmented: AugmentedPlant, K: VertexMatrices, A_d: np.ndarray,
                      Bu_d: np.ndarray) -> np.ndarray:
    """State matrix of the exact-ZOH plant (constant weight parts included) with the implemented K."""
    plant = augmented.continuous
    return np.block([[A_d + Bu_d @ K.D @ plant.Cy, Bu_d @ K.C],
                     [K.B @ plant.Cy, K.A + K.B @ plant.Dyu @ K.C]])


def certificate_periods(augmented: AugmentedPlant, num_periods: int) -> np.ndarray:
    """The grid of h of the exact-plant checks: ``num_periods`` (>= 2) points over [h_min, h_max]."""
    return np.linspace(augmented.polytope.h_min, augmented.polytope.h_max, max(num_periods, 2))


def _exact_loops(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
                 implemented: tuple[VertexMatrices, ...], h: float):
    """At period h: K(α(h)), the weighted loop with the exact ZOH plant, the implemented loop's A."""
    alpha = augmented.polytope.coordinates(h)
    K = _blend(raw, alpha)
    plant = augmented.continuous
    A_d, B_d = zoh(plant.A, np.hstack([plant.Bw, plant.Bu]), h)  # once per period, for both loops
    exact = closed_loop(augmented.interconnect_discrete(A_d, B_d), K)
    impl_loop = _implemented_loop(augmented, _blend(implemented, alpha), A_d, B_d[:, plant.Bw.shape[1]:])
    return K, exact, impl_loop


def grid_spectral_radii(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
                        implemented: tuple[VertexMatrices, ...],
                        num_periods: int = 200) -> tuple[float, float]:
    """The cheap part of the certificate: closed-loop spectral radii with the exact ZOH plant.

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
    weighted = implemented_radius = 0.0
    for h in certificate_periods(augmented, num_periods):
        _, exact, impl_loop = _exact_loops(augmented, raw, implemented, h)
        weighted = max(weighted, _spectral_radius(exact[0]))
        implemented_radius = max(implemented_radius, _spectral_radius(impl_loop))
    return weighted, implemented_radius


def certify(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
            implemented: tuple[VertexMatrices, ...], lyapunov: LyapunovData, gamma_claimed: float,
            num_periods: int = 200, excess_tolerance: float = 1e-3) -> Certificate:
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
        The pair R̂, Ŝ in the coordinates the controllers were built in.
    gamma_claimed : float
        The γ the synthesis reached (only reported and compared).
    num_periods : int
        Size of the grid of h for the exact-plant checks (>= 2).
    excess_tolerance : float
        Largest accepted relative excess of the exact-plant H∞ norm over ``γ_certified``.
    """
    failures = []
    h_s, T = lyapunov.h_scale, lyapunov.transform
    T_inv = np.linalg.inv(T)
    Pi1, Pi2 = lyapunov_congruence(lyapunov.R_hat, lyapunov.S_hat)
    lmis, radii = [], []
    for vertex, K in zip(augmented.vertices, raw, strict=True):
        A, B, C, D = closed_loop(vertex, K)
        radii.append(_spectral_radius(A))
        nK = K.A.shape[0]
        S_in = np.block([[T_inv, np.zeros((T.shape[0], nK))], [np.zeros((nK, T.shape[0])), np.eye(nK)]])
        S_out = np.block([[T, np.zeros((T.shape[0], nK))], [np.zeros((nK, T.shape[0])), np.eye(nK)]])
        A_delta = (S_in @ A @ S_out - np.eye(A.shape[0])) / h_s
        lmi, calP = _congruent_brl(A_delta, S_in @ B / h_s, C @ S_out, D, Pi1, Pi2, h_s)
        lmis.append(lmi)
    # 𝒫 = Π₁ᵀP̂Π₁ is the same at every vertex: P̂ ≻ 0 exactly when 𝒫 ≻ 0.
    lyap_min = -scaled_max_eigenvalue(-calP)
    if lyap_min <= 0:
        failures.append(f"the closed-loop Lyapunov matrix is not positive definite (λ_min = {lyap_min:.3g})")
    if max(radii) >= 1.0:
        failures.append(f"closed loop unstable at a vertex (spectral radius {max(radii):.9g})")
    gamma_cert = float("inf")
    if lyap_min > 0:
        gamma_cert = smallest_gamma(lambda g: _stack(lmis, g), max(gamma_claimed, 1e-6), tolerance=1e-9,
                                    margin=LMI_MARGIN)
    margins = tuple(scaled_max_eigenvalue(lmi(gamma_cert)) if np.isfinite(gamma_cert) else float("inf")
                    for lmi in lmis)
    if not np.isfinite(gamma_cert):
        failures.append("the closed-loop LMI with the common Lyapunov matrix holds for no γ")
    elif gamma_cert > gamma_claimed * 1.05:
        failures.append(f"γ_certified = {gamma_cert:.6g} is more than 5 % above the synthesis γ "
                        f"{gamma_claimed:.6g}: the reconstruction lost accuracy")
    periods = certificate_periods(augmented, num_periods)
    grid_radius = impl_radius = hinf_exact = hinf_taylor = 0.0
    worst_period = float(periods[0])
    for k, h in enumerate(periods):
        K, exact, impl_loop = _exact_loops(augmented, raw, implemented, h)
        grid_radius = max(grid_radius, _spectral_radius(exact[0]))
        impl_radius = max(impl_radius, _spectral_radius(impl_loop))
        if _spectral_radius(exact[0]) < 1.0:
            norm = linf_norm_discrete(*exact, h)
            if norm > hinf_exact:
                hinf_exact, worst_period = norm, float(h)
        if k % TAYLOR_CHECK_STRIDE == 0 or k == len(periods) - 1:  # covered by the LMI: a spot check
            taylor = closed_loop(augmented.taylor_at_period(h), K)
            if _spectral_radius(taylor[0]) < 1.0:
                hinf_taylor = max(hinf_taylor, linf_norm_discrete(*taylor, h))
    if grid_radius >= 1.0:
        failures.append(f"closed loop with the exact ZOH plant unstable on the grid (ρ = {grid_radius:.9g})")
    if impl_radius >= 1.0:
        failures.append(f"implemented loop (plant + K + filter) unstable on the grid (ρ = {impl_radius:.9g})")
    excess = hinf_exact / gamma_cert - 1.0 if np.isfinite(gamma_cert) and gamma_cert > 0 else float("inf")
    if excess > excess_tolerance:
        failures.append(f"frozen-h H∞ norm with the exact plant {hinf_exact:.6g} exceeds γ_certified "
                        f"{gamma_cert:.6g} by {100 * excess:.3g} % (at h = {worst_period:.6g} s)")
    if np.isfinite(gamma_cert) and hinf_taylor > gamma_cert * (1 + 1e-6):
        failures.append(f"frozen-h H∞ norm of the Taylor model {hinf_taylor:.6g} exceeds γ_certified "
                        f"{gamma_cert:.6g}: the LMI certificate is inconsistent")
    return Certificate(
        gamma_certified=float(gamma_cert), gamma_claimed=float(gamma_claimed),
        vertex_lmi_margins=margins, lyapunov_min_eigenvalue=lyap_min,
        vertex_spectral_radii=tuple(radii), grid_spectral_radius=grid_radius,
        implemented_spectral_radius=impl_radius, hinf_exact_max=hinf_exact,
        hinf_exact_worst_period=worst_period, hinf_taylor_max=hinf_taylor, excess=float(excess),
        num_periods=len(periods), failures=tuple(failures),
    )


def _stack(lmis, gamma: float) -> np.ndarray:
    from scipy.linalg import block_diag

    return block_diag(*[lmi(gamma) for lmi in lmis])


def _blend(vertices: tuple[VertexMatrices, ...], alpha: np.ndarray) -> VertexMatrices:
    return VertexMatrices(*(sum(a * getattr(v, name) for a, v in zip(alpha, vertices, strict=True))
                            for name in ("A", "B", "C", "D")))
