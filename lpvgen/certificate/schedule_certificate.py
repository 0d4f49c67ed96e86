"""The certificate for a controller blended at any period of the range, not only the plant's own.

The exact-plant certificate (:mod:`lpvgen.certificate.exact_certificate`) proves the loop in which the
controller
at sample k is blended at ``h_k``, the interval that sample starts. Firmware that measures the period
passes the interval *behind* the sample, ``h_{k−1}``: the loop at step k is then the plant over
``h_k`` with the controller blended at another period θ. This module proves the ℓ2 gain of the loop
for **every** pair ``(h, θ)`` of ``[h_min, h_max]²`` at every step, arbitrarily switching: that covers
the interval behind, a late or early sample and any period the C is given inside the range.

The proof. ``F(h, K)``, the closed-loop bounded-real matrix of :class:`~lpvgen.certificate.brl.CongruentBrl`
with
a fixed Lyapunov matrix, is affine in the closed loop, which is affine in the controller matrices K
for a fixed plant period (``D'_yu = 0``). The blended controller ``K(θ) = Σ_i α_i(θ)K_i`` is a
polynomial in ``t = (θ − h_min)/(h_max − h_min)``
(:func:`~lpvgen.certificate.exact_certificate.alpha_polynomials`);
on a cell ``[t_a, t_b]`` of t it is ``Σ_j B_j(u) K̃_j`` in the Bernstein basis of degree d
(``B_j(u) >= 0``, ``Σ_j B_j(u) = 1``, ``u = (t − t_a)/(t_b − t_a)``) with the Bernstein coefficients
``K̃_j`` (controllers, not on the curve). Hence ``F(h, K(θ)) = Σ_j B_j(u) F(h, K̃_j)``: if the BRL at γ
holds for each ``K̃_j`` alone with the exact plant at every h of the range, with one common matrix, it
holds at every ``(h, θ)`` of the cell. Each of those is a one-dimensional proof that
:func:`~lpvgen.certificate.exact_certificate.prove_exact` already does (a constant controller). The per-step
dissipation inequality of the common matrix then gives the ℓ2 gain under any sequence of pairs.
Splitting a cell (de Casteljau) gives coefficients that are convex combinations of its own, so a
finer partition can only lower the γ needed; the worst cell is split while that pays. The class
contains constant mismatched pairs, so a frozen loop (plant at h, controller at θ) that is not stable
refutes it: a grid of pairs is screened first (:func:`unstable_frozen_pair`), and only ever stops a
proof that would fail.

The common matrix is the ahead certificate's (the synthesis's P̂ or its fresh matrix) or a fresh one
from the SDP of :func:`~lpvgen.certificate.exact_lyapunov.fresh_lyapunov_of_loops` on the Bernstein
controllers
of the first partition at a grid of plant periods; whichever proves the smaller γ counts. Sufficient,
not necessary: docs/synthesis.md ("Which period the controller is given") measures its cost.
"""

import logging
import time
from dataclasses import dataclass
from math import comb

import numpy as np

from lpvgen.certificate.brl import CongruentBrl, LyapunovData, closed_loop
from lpvgen.certificate.exact_certificate import FRESH_PERIODS, alpha_polynomials, jacobi_scale, prove_exact
from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.controller import VertexMatrices

log = logging.getLogger(__name__)

#: Cells of t of the first partition (and of the fresh SDP's controllers).
INITIAL_CELLS = 4
#: Most cells of t the worst-cell splitting goes to.
MAX_CELLS = 32
#: The worst cell is split again while that lowers the class γ by more than this fraction.
SPLIT_GAIN = 2e-3
#: Points per axis of the grid of (plant period, controller period) pairs screened for a frozen
#: loop that is not stable: the class holds every pair at every step, so such a pair refutes it.
SCREEN_POINTS = 5


@dataclass(frozen=True)
class AnyPeriodProof:
    """The proof of the loop with the controller blended at any period of the range.

    Attributes
    ----------
    gamma : float
        Every γ above this is proved for every pair (plant period, controller period) (``inf``: none).
    lyapunov : str
        ``"ahead"`` (the ahead certificate's matrix), ``"fresh"`` (this proof's own SDP) or ``"none"``
        (a frozen pair is not stable: :attr:`unstable_pair`).
    cells : int
        Cells of the controller's period in the final partition.
    controllers : int
        Bernstein controllers proved (each on the whole period range).
    worst_controller_period : float
        The centre (s) of the controller-period cell that needs the largest γ.
    worst_plant_period : float
        The plant period (s) that needs the largest γ there.
    seconds : float
        Wall time, SDP included.
    matrix : ndarray or None
        The fresh matrix, when it is the one that proves.
    unstable_pair : tuple of float or None
        (plant period, controller period, spectral radius) of a frozen loop that is not stable.
    """

    gamma: float
    lyapunov: str
    cells: int
    controllers: int
    worst_controller_period: float
    worst_plant_period: float
    seconds: float
    matrix: np.ndarray | None = None
    unstable_pair: tuple[float, float, float] | None = None

    def as_dict(self) -> dict:
        """A JSON-ready dict (the fresh matrix, when it is the one that proves, as ``matrix``)."""
        data = {key: value for key, value in self.__dict__.items() if key not in ("matrix", "unstable_pair")}
        if self.lyapunov == "fresh" and self.matrix is not None:
            data["matrix"] = self.matrix.tolist()
        return data


def bernstein_controllers(raw: tuple[VertexMatrices, ...], polytope, t_low: float,
                          t_high: float) -> tuple[VertexMatrices, ...]:
    """The Bernstein coefficients ``K̃_j`` of ``K(t) = Σ_i α_i(t)K_i`` on ``t ∈ [t_low, t_high]``.

    ``K(t_low + (t_high − t_low)u) = Σ_j C(d, j)u^j(1 − u)^(d−j) K̃_j`` for u in [0, 1], d the degree
    of α; checked against the direct blend at five points of the cell.
    """
    coeffs = alpha_polynomials(polytope)                      # α_i(t) = Σ_q coeffs[i, q] t^q
    degree = coeffs.shape[1] - 1
    width = t_high - t_low
    out = {}
    for key in "ABCD":
        stack = np.array([getattr(v, key) for v in raw])
        power = np.tensordot(coeffs.T, stack, axes=1)          # K(t) = Σ_q power[q] t^q
        shifted = [sum(comb(q, k) * t_low ** (q - k) * power[q] for q in range(k, degree + 1)) * width**k
                   for k in range(degree + 1)]                 # K = Σ_k shifted[k] u^k
        out[key] = [sum(comb(j, k) / comb(degree, k) * shifted[k] for k in range(j + 1))
                    for j in range(degree + 1)]
    result = tuple(VertexMatrices(*(out[key][j] for key in "ABCD")) for j in range(degree + 1))
    for u in np.linspace(0.0, 1.0, 5):
        basis = [comb(degree, j) * u**j * (1 - u) ** (degree - j) for j in range(degree + 1)]
        alpha = np.array([np.polynomial.polynomial.polyval(t_low + width * u, c) for c in coeffs])
        for key in "ABCD":
            direct = sum(a * getattr(v, key) for a, v in zip(alpha, raw, strict=True))
            blended = sum(b * getattr(k, key) for b, k in zip(basis, result, strict=True))
            if np.max(np.abs(direct - blended)) > 1e-9 * max(1.0, float(np.max(np.abs(direct)))):
                raise RuntimeError("Bernstein form of the blended controller disagrees with the blend")
    return result


@dataclass
class _Cell:
    low: float                  # t at the ends of the cell
    high: float
    gamma: float = float("nan")
    plant_period: float = float("nan")
    controllers: int = 0


def prove_any_period(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], brl: CongruentBrl,
                     gamma_scale: float, initial_cells: int = INITIAL_CELLS,
                     max_cells: int = MAX_CELLS) -> tuple[float, list[_Cell]]:
    """γ proved for every pair ``(h, θ)`` with the common matrix of ``brl``, and the final cells.

    Each cell's γ is the largest of :func:`~lpvgen.certificate.exact_certificate.prove_exact` over its
    Bernstein
    controllers; the worst cell is split in two while the class γ drops by more than SPLIT_GAIN.
    """
    polytope = augmented.polytope
    r = polytope.num_vertices
    if polytope.h_max == polytope.h_min or r == 1:
        initial_cells = 1
    edges = np.linspace(0.0, 1.0, initial_cells + 1)
    cells = [_Cell(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]

    def prove(cell: _Cell) -> None:
        worst, period = 0.0, polytope.h_min
        for K in bernstein_controllers(raw, polytope, cell.low, cell.high):
            proof = prove_exact(augmented, (K,) * r, brl, gamma_scale)
            cell.controllers += 1
            if not proof.gamma <= worst:          # inf or nan included
                worst, period = proof.gamma, proof.worst_period
            if not np.isfinite(worst):
                break
        cell.gamma, cell.plant_period = float(worst), float(period)

    for cell in cells:
        prove(cell)
    while len(cells) < max_cells:
        worst = max(range(len(cells)), key=lambda i: cells[i].gamma)
        before = cells[worst].gamma
        if not np.isfinite(before) and len(cells) >= 4 * initial_cells:
            break
        middle = 0.5 * (cells[worst].low + cells[worst].high)
        halves = [_Cell(cells[worst].low, middle), _Cell(middle, cells[worst].high)]
        for half in halves:
            prove(half)
        cells[worst:worst + 1] = halves
        after = max(c.gamma for c in cells)
        if np.isfinite(before) and after > before * (1.0 - SPLIT_GAIN):
            break
    return max(c.gamma for c in cells), cells


def pair_loops(augmented: AugmentedPlant, controllers, periods) -> list[tuple[np.ndarray, ...]]:
    """The closed loops of the exact plant at each period with each controller."""
    plants = [augmented.exact_at_period(float(h)) for h in periods]
    return [closed_loop(P, K) for K in controllers for P in plants]


def certify_any_period(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], lyapunov: LyapunovData,
                       gamma_ahead: float, solver: str = "CLARABEL") -> AnyPeriodProof:
    """The ℓ2 gain proved for the controller blended at any period, the plant at any other.

    Parameters
    ----------
    augmented : AugmentedPlant
        The augmented plant.
    raw : tuple of VertexMatrices
        The synthesis controllers (as the ahead certificate uses them).
    lyapunov : LyapunovData
        The synthesis's pair, with the ahead certificate's fresh matrix if it has one.
    gamma_ahead : float
        The ahead certificate's γ (the scale of the w, z blocks; no class γ is below it).
    solver : str
        cvxpy solver of the fresh SDP (Clarabel: lpvgen's own conic path).

    Returns
    -------
    AnyPeriodProof
        ``gamma = inf`` when neither matrix proves any γ.
    """
    from lpvgen.certificate.exact_lyapunov import fresh_lyapunov_of_loops

    start = time.perf_counter()
    polytope = augmented.polytope
    unstable = unstable_frozen_pair(augmented, raw)
    if unstable is not None:
        log.info("any-period certificate: no γ, the frozen loop with the plant at %.6g s and the controller "
                 "at %.6g s has spectral radius %.9f", *unstable)
        return AnyPeriodProof(float("inf"), "none", 0, 0, unstable[1], unstable[0],
                              time.perf_counter() - start, None, unstable)
    scale_gamma = gamma_ahead if np.isfinite(gamma_ahead) and gamma_ahead > 0 else 1.0
    base = CongruentBrl.from_lyapunov(lyapunov, raw[0].A.shape[0])
    ahead = base if lyapunov.exact is None else base.with_lyapunov(lyapunov.exact)
    candidates = [("ahead", *prove_any_period(augmented, raw, ahead, scale_gamma))]
    controllers = []
    edges = np.linspace(0.0, 1.0, INITIAL_CELLS + 1)
    for low, high in zip(edges[:-1], edges[1:], strict=True):
        controllers += bernstein_controllers(raw, polytope, float(low), float(high))
    periods = np.linspace(polytope.h_min, polytope.h_max, FRESH_PERIODS)
    scale = jacobi_scale(augmented, raw, ahead, scale_gamma)
    found = fresh_lyapunov_of_loops(pair_loops(augmented, controllers, periods), ahead, scale,
                                    scale_gamma, solver)
    if found.coordinates is not None and np.all(np.linalg.eigvalsh(found.coordinates.calP) > 0):
        candidates.append(("fresh", *prove_any_period(augmented, raw, found.coordinates, scale_gamma)))
    name, gamma, cells = min(candidates, key=lambda c: c[1])
    matrix = found.coordinates.calP if name == "fresh" else None
    worst = max(cells, key=lambda c: c.gamma)
    span = polytope.h_max - polytope.h_min
    proof = AnyPeriodProof(
        gamma=float(gamma), lyapunov=name, cells=len(cells), controllers=sum(c.controllers for c in cells),
        worst_controller_period=float(polytope.h_min + span * 0.5 * (worst.low + worst.high)),
        worst_plant_period=worst.plant_period, seconds=time.perf_counter() - start, matrix=matrix)
    log.info("any-period certificate: γ = %.9g (%s matrix; %s), %d cells, %.3f s", proof.gamma, name,
             ", ".join(f"{n}: {g:.6g}" for n, g, _ in candidates), proof.cells, proof.seconds)
    return proof


def unstable_frozen_pair(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...],
                         points: int = SCREEN_POINTS) -> tuple[float, float, float] | None:
    """The first grid pair (plant period, controller period, spectral radius) whose loop is not stable.

    None when every frozen loop of the grid has spectral radius < 1. The class holds every pair at
    every step, a constant mismatched pair included, so one such pair means no γ can be proved for it.
    """
    polytope = augmented.polytope
    periods = np.linspace(polytope.h_min, polytope.h_max, points)
    for h in periods:
        plant = augmented.exact_at_period(float(h))
        for theta in periods:
            alpha = polytope.coordinates(float(theta))
            K = VertexMatrices(*(sum(a * getattr(v, k) for a, v in zip(alpha, raw, strict=True))
                                 for k in "ABCD"))
            radius = float(np.max(np.abs(np.linalg.eigvals(closed_loop(plant, K)[0]))))
            if radius >= 1.0:
                return float(h), float(theta), radius
    return None


def behind_refusal(gamma_ahead: float, unstable: tuple[float, float, float] | None = None) -> str:
    """The message of a design declaring ``schedule = "behind"`` whose class no γ is proved for."""
    if unstable is not None:
        reason = (f"the loop with the plant over {1e3 * unstable[0]:.6g} ms and the controller blended at "
                  f"{1e3 * unstable[1]:.6g} ms is not stable, spectral radius {unstable[2]:.6f}")
    else:
        reason = "one Lyapunov matrix for every pair of plant and controller periods holds for no γ"
    return (f"sampling.schedule = \"behind\": no γ is proved for the controller blended at the interval "
            f"behind ({reason}; the loop given the interval ahead is certified at γ = {gamma_ahead:.6g}); "
            "pass the period of the coming interval to *_set_period and set schedule = \"ahead\" "
            "(docs/synthesis.md, \"Which period the controller is given\")")


def certify_schedule(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], lyapunov: LyapunovData,
                     gamma_ahead: float, solver: str = "CLARABEL") -> tuple[float, dict]:
    """γ_certified of a ``schedule = "behind"`` design and its ``certificate.schedule`` record.

    Raises
    ------
    NotCertifiedError
        If the proof holds for no γ.
    """
    from lpvgen.runtime.errors import NotCertifiedError

    proof = certify_any_period(augmented, raw, lyapunov, gamma_ahead, solver)
    if not np.isfinite(proof.gamma):
        raise NotCertifiedError(behind_refusal(gamma_ahead, proof.unstable_pair))
    return proof.gamma, {"gamma_ahead": float(gamma_ahead), **proof.as_dict()}


def reprove_schedule(augmented: AugmentedPlant, raw: tuple[VertexMatrices, ...], lyapunov: LyapunovData,
                     record, gamma_ahead: float) -> float:
    """The γ the stored ``certificate.schedule`` record proves again, in numpy (no SDP).

    Raises
    ------
    SpecError
        If the record's matrix is not a finite symmetric positive definite matrix of the right order.
    """
    from lpvgen.runtime.errors import SpecError

    base = CongruentBrl.from_lyapunov(lyapunov, raw[0].A.shape[0])
    brl = base if lyapunov.exact is None else base.with_lyapunov(lyapunov.exact)
    if record.get("lyapunov") == "fresh":
        matrix = np.array(record.get("matrix"), dtype=float) if record.get("matrix") is not None else None
        order = brl.calP.shape[0]
        if (matrix is None or matrix.shape != (order, order) or not np.all(np.isfinite(matrix))
                or np.max(np.abs(matrix - matrix.T)) > 1e-9 * max(1.0, float(np.max(np.abs(matrix))))
                or not np.all(np.linalg.eigvalsh((matrix + matrix.T) / 2) > 0)):
            raise SpecError(f"certificate.schedule.matrix: not a symmetric positive definite {order}×{order} "
                            "matrix; re-run `lpvgen design`")
        brl = brl.with_lyapunov(matrix)
    scale = gamma_ahead if np.isfinite(gamma_ahead) and gamma_ahead > 0 else 1.0
    return prove_any_period(augmented, raw, brl, scale)[0]


def verify_schedule(origin: str, design, augmented: AugmentedPlant, gamma_ahead: float) -> float:
    """``lpvgen verify`` of a ``schedule = "behind"`` design: its stored class γ proved again.

    Raises
    ------
    NotCertifiedError
        If the record is missing or the proof gives more than the file's γ_certified.
    """
    from lpvgen.runtime.errors import NotCertifiedError

    record = design.certificate.schedule
    if record is None:
        raise NotCertifiedError(f"{origin}: certificate.schedule: missing for sampling.schedule = "
                                "\"behind\"; re-run `lpvgen design`")
    gamma = reprove_schedule(augmented, design.synthesis_controller.vertices, design.lyapunov, record,
                             gamma_ahead)
    if not gamma <= design.gamma.certified * (1 + 1e-6):
        raise NotCertifiedError(f"{origin}: γ_certified: the proof for the controller at the interval behind "
                                f"gives {gamma:.9g}, the file claims {design.gamma.certified:.9g}; "
                                "re-run `lpvgen design`")
    return gamma
