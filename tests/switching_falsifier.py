"""A worst-case switching search, independent of lpvgen's certificate.

Nothing here imports lpvgen.certificate.verify, lpvgen.certificate.brl or lpvgen.certificate.exact_certificate. It takes a design's
blended controller (``LPVController.matrices_at``, the implementation's blend) and the augmented
plant's weights, discretises the plant itself (scipy ``expm`` of the ZOH block matrix), and looks for
a switching signal h_k in [h_min, h_max] whose ℓ2 gain from w to z is large:

* periodic patterns over a period grid (each constant period, and a^j b^k for every pair a, b): the monodromy product gives the spectral
  radius (a lower bound of the joint spectral radius), and the lifted LTI system over one pattern
  (state x_{kL}, inputs and outputs stacked) has an H∞ norm equal to the ℓ2 gain of the periodic
  loop; it is found by a frequency sweep refined around the peak (a lower bound);
* the finite-horizon ℓ2 gain of a given switching sequence from zero state, by power iteration on
  ``TᵀT`` (forward simulation and its adjoint, backwards): also a lower bound of the switching gain.

Every number returned is a gain some admissible switching signal attains (up to the sweep's
resolution), so a certified γ must never be below it.
"""

from dataclasses import dataclass
from itertools import combinations

import numpy as np
from lti_reference import closed_loop_matrices
from scipy.linalg import expm


@dataclass(frozen=True)
class SwitchingWitness:
    """The worst switching found: its gain, the pattern of periods (s) and the largest ρ^(1/L)."""

    gain: float
    pattern: tuple[float, ...]
    spectral_radius: float


#: The information patterns: which period the controller's step k (its output and its update) is blended at.
#: ``"ahead"``: h_k, the interval that starts at sample k; ``"lagged"``: h_{k−1}, the interval that ended
#: at it (what ``set_period(h_last)`` then ``step`` does). ``step_behind`` of a ``schedule = "behind"``
#: design runs each update a sample late, over its own interval: the ``"ahead"`` pattern.
SCHEDULES = ("ahead", "lagged")


def controller_periods(pattern, schedule: str) -> tuple[float, ...]:
    """The period the controller is given at each step of a periodic ``pattern`` of plant periods.

    With ``"lagged"`` step k gets h_{k−1}, cyclically (the pattern repeats, so the first step gets
    the last period of the previous repetition).
    """
    if schedule == "ahead":
        return tuple(pattern)
    if schedule == "lagged":
        return tuple(pattern[-1:]) + tuple(pattern[:-1])
    raise ValueError(f"schedule {schedule!r}: use one of {SCHEDULES}")


def exact_loops(design, augmented, periods, blend_periods=None) -> list[tuple[np.ndarray, ...]]:
    """Closed loops (A, B, C, D) of the exact ZOH plant over each period with the blended K.

    K is blended at ``blend_periods[k]`` (default: the plant's own period, the ``"ahead"`` pattern).
    """
    blend_periods = periods if blend_periods is None else blend_periods
    plant = augmented.continuous
    n = plant.A.shape[0]
    B = np.hstack([plant.Bw, plant.Bu])
    block = np.zeros((n + B.shape[1], n + B.shape[1]))
    block[:n, :n], block[:n, n:] = plant.A, B
    loops = []
    for h, theta in zip(periods, blend_periods, strict=True):
        E = expm(block * h)
        P = augmented.interconnect_discrete(E[:n, :n], E[:n, n:])
        loops.append(closed_loop_matrices(P, design.synthesis_controller.matrices_at(float(theta))))
    return loops


def lifted(loops) -> tuple[np.ndarray, ...]:
    """The LTI lifting of the periodic loop x_{k+1} = A_k x_k + B_k w_k, z_k = C_k x_k + D_k w_k."""
    L = len(loops)
    n, m = loops[0][1].shape
    p = loops[0][2].shape[0]
    A = np.eye(n)
    C_rows, B_cols = [], []
    D = np.zeros((L * p, L * m))
    transitions = [np.eye(n)]  # A_{i-1}···A_0
    for A_i, _, _, _ in loops:
        transitions.append(A_i @ transitions[-1])
    A = transitions[-1]
    for i, (_, _, C_i, D_i) in enumerate(loops):
        C_rows.append(C_i @ transitions[i])
        D[i * p:(i + 1) * p, i * m:(i + 1) * m] = D_i
    for j, (_, B_j, _, _) in enumerate(loops):
        tail = np.eye(n)
        for A_k, _, _, _ in loops[j + 1:]:
            tail = A_k @ tail
        B_cols.append(tail @ B_j)
        carry = B_j
        for i in range(j + 1, L):
            D[i * p:(i + 1) * p, j * m:(j + 1) * m] = loops[i][2] @ carry
            carry = loops[i][0] @ carry
    return A, np.hstack(B_cols), np.vstack(C_rows), D


def hinf_sweep(A, B, C, D, points: int = 400) -> float:
    """max σ(G(e^{jω})) on a log grid of ω in (0, π], refined around the peak: a lower bound of ‖G‖∞."""
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        return float("inf")
    n = A.shape[0]

    def gains(omegas):
        z = np.exp(1j * omegas)[:, None, None]
        G = C[None] @ np.linalg.solve(z * np.eye(n)[None] - A[None], np.broadcast_to(B, (len(omegas),) + B.shape))
        return np.linalg.norm(G + D[None], ord=2, axis=(1, 2))

    omegas = np.concatenate([[0.0], np.logspace(-6, np.log10(np.pi), points)])
    values = gains(omegas)
    best = int(np.argmax(values))
    for _ in range(3):  # zoom around the peak
        low, high = omegas[max(best - 1, 0)], omegas[min(best + 1, len(omegas) - 1)]
        omegas = np.linspace(low, high, 60)
        local = gains(omegas)
        best = int(np.argmax(local))
        values = np.append(values, local[best])
    return float(values.max())


#: Repetitions (j, k) of the two-period patterns a^j b^k (the slow period held longer, or not).
REPEATS = ((1, 1), (1, 2), (1, 3), (1, 4), (2, 1), (3, 1), (4, 1))


def design_schedule(design) -> str:
    """The information pattern of a design's C: ``"ahead"`` for ``sampling.schedule`` ``"ahead"`` and
    ``"behind"`` alike (``step_behind`` updates over the interval it has measured)."""
    return "ahead"


def periodic_search(design, augmented, grid_size: int = 5) -> SwitchingWitness:
    """The worst of the constant periods and the patterns a^j b^k on a uniform grid of periods.

    The controller is blended at the period the design's schedule gives it (:func:`design_schedule`).
    """
    polytope = design.polytope
    schedule = design_schedule(design)
    periods = np.linspace(polytope.h_min, polytope.h_max, grid_size)
    patterns = [(h,) for h in periods]
    patterns += [(a,) * j + (b,) * k for a, b in combinations(periods, 2) for j, k in REPEATS]
    pairs = {(h, theta) for pattern in patterns
             for h, theta in zip(pattern, controller_periods(pattern, schedule), strict=True)}
    loops = dict(zip(pairs, exact_loops(design, augmented, [p[0] for p in pairs], [p[1] for p in pairs]),
                     strict=True))
    worst, radius = SwitchingWitness(0.0, (), 0.0), 0.0
    for pattern in patterns:
        A, B, C, D = lifted([loops[pair] for pair in zip(pattern, controller_periods(pattern, schedule),
                                                         strict=True)])
        radius = max(radius, float(np.max(np.abs(np.linalg.eigvals(A)))) ** (1.0 / len(pattern)))
        gain = hinf_sweep(A, B, C, D)
        if gain > worst.gain:
            worst = SwitchingWitness(gain, tuple(float(h) for h in pattern), 0.0)
    return SwitchingWitness(worst.gain, worst.pattern, radius)


def finite_horizon_gain(loops, iterations: int = 60, seed: int = 0) -> float:
    """Power iteration for ‖T‖ of w ↦ z over the sequence ``loops`` (x_0 = 0): a lower bound."""
    rng = np.random.default_rng(seed)
    m = loops[0][1].shape[1]
    w = rng.standard_normal((len(loops), m))
    w /= np.linalg.norm(w)
    gain = 0.0
    for _ in range(iterations):
        z = _forward(loops, w)
        gain = max(gain, float(np.linalg.norm(z)))
        w = _adjoint(loops, z)
        norm = np.linalg.norm(w)
        if norm == 0.0:
            break
        w /= norm
    return gain


def _forward(loops, w):
    x = np.zeros(loops[0][0].shape[0])
    z = []
    for (A, B, C, D), w_k in zip(loops, w, strict=True):
        z.append(C @ x + D @ w_k)
        x = A @ x + B @ w_k
    return np.array(z)


def _adjoint(loops, z):
    """Tᵀz: λ_k = A_kᵀλ_{k+1} + C_kᵀz_k backwards, w_k = B_kᵀλ_{k+1} + D_kᵀz_k."""
    lam = np.zeros(loops[0][0].shape[0])
    w = []
    for (A, B, C, D), z_k in zip(reversed(loops), reversed(z), strict=True):
        w.append(B.T @ lam + D.T @ z_k)
        lam = A.T @ lam + C.T @ z_k
    return np.array(w[::-1])


def check_design(design, augmented) -> SwitchingWitness:
    """The periodic search, then power iteration over 200+ steps of its worst pattern (both with the
    controller at the period the design's schedule gives it)."""
    witness = periodic_search(design, augmented)
    pattern = witness.pattern or (design.polytope.h_min,)
    loops = exact_loops(design, augmented, pattern, controller_periods(pattern, design_schedule(design)))
    horizon = [loops[k % len(loops)] for k in range(max(200, 2 * len(loops)))]
    finite = finite_horizon_gain(horizon)
    return SwitchingWitness(max(witness.gain, finite), witness.pattern, witness.spectral_radius)


# ------------------------------------------------------------------ rate-bounded and dwell-time classes
def admissible(pattern, max_rate=None, dwell=None) -> bool:
    """Whether the periodic repetition of ``pattern`` is in the class (wrap-around step included).

    ``max_rate``: every step ``|h_(k+1) − h_k| <= max_rate``; ``dwell``: every run of one period, taken
    cyclically, at least ``dwell`` samples long (a constant pattern never changes).
    """
    h = np.asarray(pattern, dtype=float)
    steps = np.roll(h, -1) - h
    if max_rate is not None and np.any(np.abs(steps) > max_rate * (1 + 1e-9)):
        return False
    changes = np.flatnonzero(steps != 0.0)
    if dwell is None or len(changes) == 0:
        return True
    runs = np.diff(np.concatenate([changes, [changes[0] + len(h)]]))
    return bool(np.all(runs >= dwell))


def _held(levels, hold: int) -> tuple[float, ...]:
    return tuple(float(h) for h in levels for _ in range(hold))


def _sweep(a: float, b: float, max_rate: float) -> list[float]:
    """a, a ± ν, …, b: the levels of a ramp from a to b whose steps are at most ν (the last one smaller)."""
    count = int(np.ceil(abs(b - a) / max_rate * (1 - 1e-12)))
    return list(np.linspace(a, b, count + 1))


def class_patterns(h_min: float, h_max: float, max_rate: float | None = None, dwell: int | None = None,
                   grid_size: int = 5, max_length: int = 240) -> list[tuple[float, ...]]:
    """Periodic patterns of periods admissible for the class, each checked by :func:`admissible`.

    Without a rate bound: each constant period and a^j b^k over a grid of periods, j, k >= ``dwell``.
    With ``max_rate`` ν: alternations a^j (a ± ν)^k at each grid period, and triangle waves (up by
    steps of at most ν, down again) over the whole range, each half and each grid interval, each
    level held ``dwell`` samples (1 without), the ends held 1 or 4 times longer.
    """
    hold = dwell or 1
    periods = np.linspace(h_min, h_max, grid_size)
    repeats = [(j, k) for j, k in REPEATS if j >= hold and k >= hold]
    if dwell is not None:
        repeats += [(dwell, dwell), (dwell, 2 * dwell), (2 * dwell, dwell)]
    patterns = [(float(h),) for h in periods]
    if max_rate is None:
        patterns += [(float(a),) * j + (float(b),) * k for a, b in combinations(periods, 2) for j, k in repeats]
    else:
        for a in periods:
            for b in (a + max_rate, a - max_rate):
                if h_min <= b <= h_max:
                    patterns += [(float(a),) * j + (float(b),) * k for j, k in repeats or [(1, 1)]]
        spans = [(h_min, h_max), (h_min, 0.5 * (h_min + h_max)), (0.5 * (h_min + h_max), h_max)]
        spans += list(zip(periods[:-1], periods[1:], strict=True))
        for a, b in spans:
            up = _sweep(float(a), float(b), max_rate)
            for end in (1, 4):
                levels = [up[0]] * (end - 1) + up + [up[-1]] * (end - 1) + up[-2:0:-1]
                pattern = _held(levels, hold)
                if len(pattern) <= max_length:
                    patterns.append(pattern)
    kept = [p for p in dict.fromkeys(patterns) if admissible(p, max_rate, dwell)]
    assert len(kept) == len(set(patterns)), "a pattern outside the class"
    return kept


def class_search(design, augmented, max_rate=None, dwell=None, grid_size: int = 5) -> SwitchingWitness:
    """The worst of :func:`class_patterns` (lifting and frequency sweep), then power iteration over 200+
    steps of it: a gain some sequence of the class attains, with the design's information pattern."""
    polytope = design.polytope
    schedule = design_schedule(design)
    patterns = class_patterns(polytope.h_min, polytope.h_max, max_rate, dwell, grid_size)
    pairs = {(h, theta) for pattern in patterns
             for h, theta in zip(pattern, controller_periods(pattern, schedule), strict=True)}
    pairs = sorted(pairs)
    loops = dict(zip(pairs, exact_loops(design, augmented, [p[0] for p in pairs], [p[1] for p in pairs]),
                     strict=True))
    worst, radius = SwitchingWitness(0.0, (), 0.0), 0.0
    for pattern in patterns:
        sequence = [loops[pair] for pair in zip(pattern, controller_periods(pattern, schedule), strict=True)]
        A, B, C, D = lifted(sequence)
        radius = max(radius, float(np.max(np.abs(np.linalg.eigvals(A)))) ** (1.0 / len(pattern)))
        gain = hinf_sweep(A, B, C, D)
        if gain > worst.gain:
            worst = SwitchingWitness(gain, pattern, 0.0)
    sequence = [loops[pair] for pair in zip(worst.pattern, controller_periods(worst.pattern, schedule),
                                            strict=True)]
    horizon = [sequence[k % len(sequence)] for k in range(max(200, 2 * len(sequence)))]
    return SwitchingWitness(max(worst.gain, finite_horizon_gain(horizon)), worst.pattern, radius)


def textbook_brl(loop, P: np.ndarray, Q: np.ndarray, gamma: float) -> float:
    """The textbook discrete bounded-real LMI of one step, V = xᵀPx now and xᵀQx next: its largest
    eigenvalue (≤ 0 where the step keeps the ℓ2 gain below γ), for the loop ``(A, B, C, D)``."""
    A, B, C, D = loop
    m, p = B.shape[1], C.shape[0]
    M = np.block([[A.T @ Q @ A - P, A.T @ Q @ B, C.T], [B.T @ Q @ A, B.T @ Q @ B - gamma * np.eye(m), D.T],
                  [C, D, -gamma * np.eye(p)]])
    return float(np.linalg.eigvalsh((M + M.T) / 2)[-1])
