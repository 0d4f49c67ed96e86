"""Parameter-dependent Lyapunov matrices for the grid kind: P(h) the hat blend of 𝒫_i at the grid periods.

Arbitrary switching of h with ``V_k = x_kᵀP̂(h_k)x_k``: the step from h_k to h_(k+1) needs the BRL of
:class:`~lpvgen.certificate.brl.PairBrl`, ``F(h_k; 𝒫(h_k), 𝒬 = 𝒫(h_(k+1))) − γE ≺ 0``. F is affine in
𝒬 and 𝒫(h) is affine on each grid interval, so the condition for every h_(k+1) holds when it holds
with 𝒬 = 𝒫_j at every grid period j: the continuum of pairs reduces to ``(h_k on the continuum) ×
(j on the grid)``. The controller still depends on the current period alone (K(h_k), the same
vertex tables and hat weights). Everything here is in the congruent δ coordinates of
:class:`~lpvgen.certificate.brl.CongruentBrl`, where the synthesis's matrix is well conditioned.

Three pieces:

- :func:`pd_lyapunov` — with the controllers fixed, the SDP in ``(𝒫_0, …, 𝒫_m, γ)`` at a set of
  current periods (each with its hat weights) against every grid period j (the non-Schur form of
  :mod:`lpvgen.certificate.exact_lyapunov`, with ``(𝒫_j − 𝒫(h_k))/h`` added to its first block);
- :func:`pd_controllers` — with the 𝒫_i fixed, the SDP in the controller of each grid vertex i
  (the Schur form, affine in K), against every j: it decouples by vertex;
- :func:`prove_parameter_dependent` — the exact-plant proof on the continuum of h_k for every j
  (:func:`~lpvgen.certificate.exact_certificate.prove_exact` with a PairBrl); its γ is the largest.

Rate-bounded switching (``sampling.max_rate`` ν, ``|h_(k+1) − h_k| <= ν``): for a current period h_k
the periods ahead lie in ``[h_k − ν, h_k + ν]``, and 𝒫(h_(k+1)) there is a convex combination of the
𝒫_j whose hat support (``(h_(j−1), h_(j+1))``, the ends included at the ends of the range) meets that
window, so those j alone are needed. Turned around, 𝒫_j is needed for the current periods of
:func:`rate_band` ``= [h_(j−1) − ν, h_(j+1) + ν] ∩ [h_min, h_max]`` only: the proof for each j runs on
that band (:func:`~lpvgen.certificate.exact_certificate.prove_exact`'s ``band``), the SDPs keep the
pairs inside it. Without ν the band is the whole range (arbitrary switching). A dwell time alone
needs nothing of this: every sequence with a dwell time is a sequence, which the arbitrary-rate proof
covers (a dwell time is not used to lower γ).

Nothing a solver returns is trusted: only the proof's γ is claimed.
"""

import logging
import time
import warnings
from dataclasses import dataclass

import numpy as np

from lpvgen.certificate.brl import CongruentBrl, PairBrl, closed_loop
from lpvgen.certificate.exact_certificate import ExactProof, prove_exact
from lpvgen.certificate.exact_lyapunov import delta_brl
from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.controller import VertexMatrices
from lpvgen.synthesis.polytope import grid_coordinates

log = logging.getLogger(__name__)

#: Bounds ``LOWER·I ⪯ 𝒫_i ⪯ UPPER·I`` (the synthesis's 𝒫 has eigenvalues in (0, 2)).
LOWER, UPPER = 1e-6, 1e4
#: Strictness margin of the scaled LMIs.
MARGIN = 1e-7
#: Back-offs of the margin solve above the smallest γ of :func:`pd_lyapunov`.
BACKOFFS = (1e-3, 1e-2)


def rate_band(periods: np.ndarray, j: int, max_rate: float | None) -> tuple[float, float]:
    """The current periods from which a step of at most ``max_rate`` can reach the hat support of 𝒫_j.

    ``[h_(j−1) − ν, h_(j+1) + ν] ∩ [h_min, h_max]`` (h_(−1) = h_0 and h_(m+1) = h_m: the hat of an end
    period reaches no further); the whole range when ``max_rate`` is None. A closed band holds the
    open one that is needed, so proving it is enough.
    """
    periods = np.asarray(periods, dtype=float)
    h_min, h_max = float(periods[0]), float(periods[-1])
    if max_rate is None:
        return h_min, h_max
    last = len(periods) - 1
    return (max(h_min, float(periods[max(j - 1, 0)]) - max_rate),
            min(h_max, float(periods[min(j + 1, last)]) + max_rate))


def _in_band(period: float, band: tuple[float, float]) -> bool:
    return band[0] <= period <= band[1]


def _blend(raw: tuple[VertexMatrices, ...], alpha: np.ndarray) -> VertexMatrices:
    return VertexMatrices(*(sum(a * getattr(v, k) for a, v in zip(alpha, raw, strict=True)) for k in "ABCD"))


def current_periods(augmented: AugmentedPlant, per_interval: int = 1) -> np.ndarray:
    """The grid periods and ``per_interval`` equally spaced periods inside every interval."""
    periods = augmented.polytope.periods
    parts = [periods[:1]]
    for a, b in zip(periods[:-1], periods[1:], strict=True):
        parts.append(np.linspace(a, b, per_interval + 2)[1:])
    return np.concatenate(parts)


def _congruent(brl: CongruentBrl, loop: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """``(Ã, B̃, C̃, D)``: the closed loop in δ-form and the congruent coordinates ξ = Π₁⁻¹x."""
    A, B, C, D = loop
    h = brl.h_scale
    Pi1_inv = np.linalg.inv(brl.Pi1)
    A_delta = (brl.S_in @ A @ brl.S_out - np.eye(brl.S_in.shape[0])) / h
    return Pi1_inv @ A_delta @ brl.Pi1, Pi1_inv @ brl.S_in @ B / h, C @ brl.S_out @ brl.Pi1, D


@dataclass(frozen=True)
class PdLyapunov:
    """The 𝒫_i of :func:`pd_lyapunov` (congruent coordinates) and the γ of its last solve (a hint)."""

    matrices: tuple[np.ndarray, ...] | None
    gamma: float
    seconds: float


def _solve(problem, solver: str) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            problem.solve(solver=solver)
        except Exception as error:  # noqa: BLE001 - a solver failure is a result, not a crash
            return f"solver_error: {error}"
    return str(problem.status)


def pd_lyapunov(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
                periods: np.ndarray, gamma_scale: float, solver: str = "CLARABEL",
                target: float | None = None, max_rate: float | None = None) -> PdLyapunov:
    """The 𝒫_i (one per grid period) of the loop with the controllers ``raw`` fixed.

    Parameters
    ----------
    augmented : AugmentedPlant
        A grid design's augmented plant.
    raw : tuple of VertexMatrices
        The vertex controllers, blended by the hat weights.
    brl : CongruentBrl
        The coordinates (Π₁, the δ scale, the state similarity).
    periods : ndarray
        The current periods h_k of the LMIs (each against every grid period j).
    gamma_scale : float
        A γ of the right size: it scales the w, z blocks.
    solver : str
        cvxpy solver.
    target : float, optional
        Without it: the smallest γ, then the widest margin at ``(1 + b)`` times it (b in BACKOFFS).
        With it: the widest margin at ``target`` only.
    max_rate : float, optional
        ``sampling.max_rate``: only the pairs (h_k, j) with h_k in :func:`rate_band` of j; the ends
        of the bands join ``periods``.

    Returns
    -------
    PdLyapunov
        ``matrices`` None when no solve gave positive definite matrices with a margin.
    """
    import cvxpy as cp

    start = time.perf_counter()
    polytope = augmented.polytope
    r = polytope.num_vertices
    h = brl.h_scale
    bands = [rate_band(polytope.periods, j, max_rate) for j in range(r)]
    if max_rate is not None:  # the ends of each band too: the proof needs the pairs up to them
        periods = np.unique(np.concatenate([np.asarray(periods, dtype=float), np.ravel(bands)]))
    loops = []
    for period in periods:
        alpha = grid_coordinates(float(period), polytope.h_min, polytope.h_max, r)
        loops.append((alpha, _congruent(brl, closed_loop(augmented.exact_at_period(float(period)),
                                                          _blend(raw, alpha)))))
    n2, m, p = loops[0][1][0].shape[0], loops[0][1][1].shape[1], loops[0][1][2].shape[0]
    size = n2 + m + p
    # the diagonal scaling: Jacobi of the common form at 𝒫 = 𝒫_common, 1/√γ_scale on w and z
    d = np.concatenate([np.ones(n2), np.full(m + p, 1.0 / np.sqrt(gamma_scale))])
    At, _, _, _ = loops[len(loops) // 2][1]
    diag = np.abs(np.diag(At.T @ brl.calP + brl.calP @ At))
    d[:n2] = 1.0 / np.sqrt(np.maximum(diag, 1e-12 * max(diag.max(), 1e-300)))
    outer = np.outer(d, d)
    mask = np.diag(np.concatenate([np.zeros(n2), np.ones(m + p)]) * d**2)
    # each 𝒫_i = Σ_b x_ib E_b (E_b the symmetric unit matrices); every LMI is one matrix product in x
    rows, cols = np.triu_indices(n2)
    basis = np.zeros((len(rows), n2, n2))
    basis[np.arange(len(rows)), rows, cols] = 1.0
    basis[np.arange(len(rows)), cols, rows] = 1.0
    jump = np.zeros((len(rows), size, size))
    jump[:, :n2, :n2] = basis / h
    jump = (jump * outer[None]).reshape(len(rows), -1).T                # E_b/h in the first block
    x = [cp.Variable(len(rows)) for _ in range(r)]
    X = [cp.reshape(basis.reshape(len(rows), -1).T @ xi, (n2, n2), order="C") for xi in x]
    gamma, t = cp.Variable(), cp.Variable()
    eye = np.eye(n2)
    lmis = []
    for period, (alpha, (At, Bt, Ct, Dd)) in zip(periods, loops, strict=True):
        constant = delta_brl(np.zeros((n2, n2)), At, Bt, Ct, Dd, h) * outer
        linear = np.array([delta_brl(E, At, Bt, Ct, Dd, h) for E in basis]) * outer[None] - constant[None]
        linear = linear.reshape(len(rows), -1).T
        current = sum(a * xi for a, xi in zip(alpha, x, strict=True) if a != 0.0)
        for xn, band in zip(x, bands, strict=True):   # the period ahead at each grid period
            if not _in_band(float(period), band):
                continue
            form = constant + cp.reshape(linear @ xn + jump @ (xn - current), (size, size), order="C")
            lmis.append(form - gamma * mask)
    bounds = [c for Xi in X for c in (Xi >> LOWER * eye, Xi << UPPER * eye)]

    def margin_at(level: float):
        cons = [L << -t * np.eye(L.shape[0]) for L in lmis]
        problem = cp.Problem(cp.Maximize(t), cons + bounds + [gamma == level, t <= 1.0])
        status = _solve(problem, solver)
        log.info("parameter-dependent Lyapunov SDP: margin at γ = %.9g: %s (%s)", level, status, t.value)
        if t.value is None or not status.startswith("optimal") or t.value <= MARGIN:
            return None
        return tuple(np.tensordot(np.array(xi.value), basis, axes=1) for xi in x)

    # the widest margin at the common design's γ first (the γ minimisation alone can fail where it
    # succeeds: Clarabel on a servo), then the smallest γ and the margin just above it
    level = (1 + BACKOFFS[0]) * gamma_scale if target is None else target
    found = margin_at(level)
    if target is None:
        cons = [L << -MARGIN * np.eye(L.shape[0]) for L in lmis]
        problem = cp.Problem(cp.Minimize(gamma), cons + bounds)
        status = _solve(problem, solver)
        log.info("parameter-dependent Lyapunov SDP: γ minimisation %s (γ = %s)", status, gamma.value)
        if gamma.value is not None and status.startswith("optimal"):
            gamma_min = float(gamma.value)
            for backoff in BACKOFFS:
                if (1 + backoff) * gamma_min >= level:
                    break
                lower = margin_at((1 + backoff) * gamma_min)
                if lower is not None:
                    found, level = lower, (1 + backoff) * gamma_min
                    break
    if found is None:
        level = float("nan")
    seconds = time.perf_counter() - start
    log.info("parameter-dependent Lyapunov SDP: γ = %.9g on %d × %d pairs (%s, %.2f s)", level,
             len(loops), r, "found" if found is not None else "none", seconds)
    return PdLyapunov(found, float(level), seconds)


def _controller_basis(plant, K0: VertexMatrices, h: float) -> list[VertexMatrices]:
    """Unit changes of K (δ-scaled in A_K, B_K: ``A_K = I + hÂ_K``, ``B_K = hB̂_K``)."""
    basis = []
    for key, factor in (("A", h), ("B", h), ("C", 1.0), ("D", 1.0)):
        shape = getattr(K0, key).shape
        for index in np.ndindex(*shape):
            parts = {k: np.zeros_like(getattr(K0, k)) for k in "ABCD"}
            parts[key][index] = factor
            basis.append(VertexMatrices(**parts))
    return basis


def pd_controllers(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
                   matrices: tuple[np.ndarray, ...], gamma_scale: float, solver: str = "CLARABEL",
                   max_rate: float | None = None
                   ) -> tuple[tuple[VertexMatrices, ...], tuple[float, ...]] | None:
    """With the 𝒫_i fixed, the controller of each grid vertex i minimising γ_i over the pairs (i, j).

    The Schur form of :class:`PairBrl` is affine in the closed loop, so in K_i; the pairs of vertex i
    involve K_i alone (with ``max_rate``, the j whose :func:`rate_band` holds h_i). Returns the
    controllers and the γ_i, or None when a solve fails.
    """
    import cvxpy as cp

    h = brl.h_scale
    r = len(raw)
    controllers, gammas = [], []
    for i in range(r):
        plant = augmented.vertices[i]
        K0 = raw[i]
        zero = VertexMatrices(*(np.zeros_like(getattr(K0, k)) for k in "ABCD"))
        basis = _controller_basis(plant, K0, h)
        base_loop = closed_loop(plant, K0)
        zero_loop = closed_loop(plant, zero)
        diffs = [tuple(a - b for a, b in zip(closed_loop(plant, E), zero_loop, strict=True)) for E in basis]
        weights = np.zeros(r)
        weights[i] = 1.0
        gamma, theta = cp.Variable(), cp.Variable(len(basis))
        cons = []
        periods = augmented.polytope.periods
        for j in range(r):
            if not _in_band(float(periods[i]), rate_band(periods, j, max_rate)):
                continue
            pair = PairBrl.of(brl, matrices[j], matrices)
            F0 = pair.blocks(*base_loop)
            F0 = F0 + pair.pair_term(weights, F0.shape[0])
            G = pair.blocks(*(np.array(part) for part in zip(*diffs, strict=True)), linear=True)
            n2 = pair.calP.shape[0]
            mask = CongruentBrl.gamma_mask(n2, base_loop[1].shape[1], base_loop[2].shape[0])
            mask = np.concatenate([mask, np.zeros(F0.shape[0] - len(mask))])
            d = 1.0 / np.sqrt(np.maximum(np.abs(np.diag(F0)), 1e-9))
            d[mask > 0] = 1.0 / np.sqrt(gamma_scale)
            F0s, Gs = F0 * np.outer(d, d), G * np.outer(d, d)[None]
            size = F0.shape[0]
            expr = F0s + cp.reshape(theta @ Gs.reshape(len(basis), -1), (size, size), order="C")
            expr = (expr + expr.T) / 2 - gamma * np.diag(mask * d**2)
            cons.append(expr << -MARGIN * np.eye(size))
        problem = cp.Problem(cp.Minimize(gamma), cons + [cp.norm(theta, "inf") <= 1e4])
        status = _solve(problem, solver)
        if theta.value is None or not status.startswith("optimal"):
            log.info("parameter-dependent controller step, vertex %d: %s", i, status)
            return None
        step = theta.value
        K = VertexMatrices(*(getattr(K0, k) + sum(s * getattr(E, k) for s, E in zip(step, basis, strict=True))
                             for k in "ABCD"))
        controllers.append(K)
        gammas.append(float(gamma.value))
    return tuple(controllers), tuple(gammas)


def prove_parameter_dependent(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
                              matrices: tuple[np.ndarray, ...], gamma_scale: float,
                              max_rate: float | None = None) -> ExactProof:
    """The exact-plant proof with P(h) the hat blend of ``matrices``, for every grid period ahead.

    One :func:`prove_exact` per grid period j (𝒬 = 𝒫_j) on the continuum of the current period (with
    ``max_rate``, on its :func:`rate_band`); the γ proved is the largest of them (every admissible
    pair of periods is covered: see the module docstring).
    """
    start = time.perf_counter()
    proofs = []
    periods = augmented.polytope.periods
    for j, matrix in enumerate(matrices):
        if not np.all(np.linalg.eigvalsh((matrix + matrix.T) / 2) > 0):
            return ExactProof(float("inf"), float("inf"), False, augmented.polytope.h_min, 0, 0, 0,
                              time.perf_counter() - start)
        band = rate_band(periods, j, max_rate)
        proof = prove_exact(augmented, raw, PairBrl.of(brl, matrix, matrices), gamma_scale,
                            band=None if band == (periods[0], periods[-1]) else band)
        proofs.append(proof)
        if not np.isfinite(proof.gamma):
            break
    worst = max(proofs, key=lambda p: p.gamma)
    return ExactProof(gamma=float(worst.gamma), gamma_grid=max(p.gamma_grid for p in proofs),
                      stable=all(p.stable for p in proofs), worst_period=worst.worst_period,
                      num_cells=sum(p.num_cells for p in proofs),
                      num_evaluations=sum(p.num_evaluations for p in proofs),
                      refinements=sum(p.refinements for p in proofs), seconds=time.perf_counter() - start)


