"""A library of badly scaled plants for the synthesis, generated deterministically.

Every plant is a continuous generalised plant of the *general* kind (full H∞ data w → z, no extra
weights) built from a physical-looking core ``ẋ = Ax + Bu``, ``y = Cx``:

* w = [d (input disturbances), v (sensor noise), extra process noise], ``Bw = [B·σ_d, 0, E]``,
  ``Dyw = [0, σ_v I, 0]``;
* z = [performance rows of x, ρ·u], ``Dzu = [0; ρ I]``.

Families (the issue's list): lightly damped flexible modes (ζ down to 1e-3), mixed time scales (pole
magnitudes spread over 1e4), integrators and unstable poles, states in mixed units (a diagonal change
of units with entries 10^k, k in [-6, 6]), MIMO up to 20 states, non-square D12/D21 (more z than u,
more w than y), and singular problems (D12 or D21 rank-deficient: an input without penalty, an output
without noise). Sampling: ``h_min = 0.05/|fastest pole|``, ``h_max = 2·h_min``, Taylor order 2,
reduced polytope; input filter ω_F = 10·|fastest pole| (a·h_min = 0.5).

Everything is seeded: :func:`library` returns the same plants, bit for bit, on every call.
"""

from dataclasses import dataclass

import numpy as np

from lpvgen.spec.builder import toml_matrix


@dataclass(frozen=True)
class BenchmarkPlant:
    """One benchmark problem: its name, family, the spec text and the core dimensions."""

    name: str
    family: str
    spec: str
    n: int
    m: int
    p: int
    note: str



def fastest_pole(A: np.ndarray) -> float:
    """Largest |eigenvalue| of A (rad/s); 1 for a plant of pure integrators."""
    magnitude = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    return magnitude if magnitude > 0.0 else 1.0


def spec_text(name: str, A, Bw, Bu, Cz, Dzu, Cy, Dyw, order: int = 2, polytope: str = "reduced",
              h_min: float | None = None, ratio: float = 2.0, filter_bandwidth: float | None = None,
              certificate_periods: int = 100) -> str:
    """The TOML spec of a general-kind problem (sampling by the library's rule unless given)."""
    fast = fastest_pole(A)
    h_min = 0.05 / fast if h_min is None else h_min
    bandwidth = 10.0 * fast if filter_bandwidth is None else filter_bandwidth
    return f"""name = "{name}"
[sampling]
h_min = {h_min!r}
h_max = {ratio * h_min!r}
taylor_order = {order}
polytope = "{polytope}"
[synthesis]
certificate_periods = {certificate_periods}
[plant]
A = {toml_matrix(A)}
Bw = {toml_matrix(Bw)}
Bu = {toml_matrix(Bu)}
Cz = {toml_matrix(Cz)}
Dzu = {toml_matrix(Dzu)}
Cy = {toml_matrix(Cy)}
Dyw = {toml_matrix(Dyw)}
[problem]
kind = "general"
[problem.input_filter]
bandwidth = {bandwidth!r}
"""


def generalised(name: str, family: str, A: np.ndarray, B: np.ndarray, C: np.ndarray, rng: np.random.Generator,
                note: str, perf: np.ndarray | None = None, rho: np.ndarray | float = 0.1,
                noise: np.ndarray | float = 0.01, disturbance: float = 1.0, extra_w: int = 0,
                extra_z: int = 0) -> BenchmarkPlant:
    """Wrap a core plant into the general-kind H∞ problem described in the module docstring."""
    n, m = B.shape
    p = C.shape[0]
    perf = C if perf is None else perf
    rho = np.broadcast_to(np.asarray(rho, dtype=float), (m,))
    noise = np.broadcast_to(np.asarray(noise, dtype=float), (p,))
    E = rng.standard_normal((n, extra_w)) * np.mean(np.abs(B)) if extra_w else np.zeros((n, 0))
    Bw = np.hstack([disturbance * B, np.zeros((n, p)), E])
    Dyw = np.hstack([np.zeros((p, m)), np.diag(noise), np.zeros((p, extra_w))])
    extra = rng.standard_normal((extra_z, n)) * np.mean(np.abs(perf)) if extra_z else np.zeros((0, n))
    rows = np.vstack([perf, extra])
    Cz = np.vstack([rows, np.zeros((m, n))])
    Dzu = np.vstack([np.zeros((rows.shape[0], m)), np.diag(rho)])
    return BenchmarkPlant(name, family, spec_text(name, A, Bw, B, Cz, Dzu, C, Dyw), n, m, p, note)


# ----------------------------------------------------------------------------------- cores
def modal_structure(freqs: np.ndarray, zetas: np.ndarray, m: int, p: int, rng: np.random.Generator,
                    rigid: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flexible structure in modal form: blocks [[0, 1], [−ω², −2ζω]], random mode shapes."""
    blocks, B_rows, C_cols = [], [], []
    if rigid:  # a rigid-body double integrator first
        blocks.append(np.array([[0.0, 1.0], [0.0, 0.0]]))
        shape_b, shape_c = rng.uniform(0.5, 1.5, m), rng.uniform(0.5, 1.5, p)
        B_rows += [np.zeros(m), shape_b]
        C_cols += [shape_c, np.zeros(p)]
    for w, z in zip(freqs, zetas, strict=True):
        blocks.append(np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]]))
        shape_b, shape_c = rng.standard_normal(m), rng.standard_normal(p)
        B_rows += [np.zeros(m), shape_b]
        C_cols += [shape_c, np.zeros(p)]  # displacement sensors
    from scipy.linalg import block_diag

    return block_diag(*blocks), np.array(B_rows), np.array(C_cols).T


def real_modes(poles: np.ndarray, m: int, p: int, rng: np.random.Generator, coupling: float = 0.3
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A plant with the given real or complex poles, mildly non-normal (upper-triangular coupling)."""
    n = len(poles)
    A = np.zeros((n, n))
    k = 0
    while k < n:
        pole = poles[k]
        if np.iscomplexobj(pole) and abs(np.imag(pole)) > 0 and k + 1 < n:
            a, b = np.real(pole), np.imag(pole)
            A[k:k + 2, k:k + 2] = [[a, b], [-b, a]]
            k += 2
        else:
            A[k, k] = np.real(pole)
            k += 1
    scale = np.abs(np.real(poles)) + np.abs(np.imag(poles))
    upper = np.triu(rng.standard_normal((n, n)), 2) * coupling * np.sqrt(np.outer(scale, scale))
    A = A + upper
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n))


def change_units(A: np.ndarray, B: np.ndarray, C: np.ndarray, exponents: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same plant with states in other units: x_new = diag(10^k) x."""
    d = 10.0 ** exponents
    return (d[:, None] * A) / d[None, :], d[:, None] * B, C / d[None, :]


def from_poles(name: str, family: str, poles: np.ndarray, m: int, p: int, rng: np.random.Generator, note: str,
               **problem) -> BenchmarkPlant:
    """:func:`real_modes` then :func:`generalised` (``problem``: its keyword arguments)."""
    A, B, C = real_modes(poles, m, p, rng)
    return generalised(name, family, A, B, C, rng, note, **problem)


# -------------------------------------------------------------------------------- families
def _flexible(rng: np.random.Generator) -> list[BenchmarkPlant]:
    plants = []
    configs = [  # (modes, zeta, m, p, rigid, frequency decades)
        (2, 1e-3, 1, 1, False, 1.0), (2, 1e-2, 1, 1, True, 1.5), (3, 1e-3, 1, 1, False, 2.0),
        (3, 5e-3, 1, 2, True, 2.0), (4, 1e-3, 2, 2, False, 2.5), (4, 2e-2, 1, 1, True, 3.0),
        (5, 1e-3, 2, 2, False, 3.0), (6, 5e-3, 2, 3, False, 2.0), (8, 1e-3, 2, 2, True, 3.0),
        (9, 1e-2, 3, 3, True, 3.5),
    ]
    for k, (modes, zeta, m, p, rigid, decades) in enumerate(configs):
        freqs = np.logspace(0.0, decades, modes) * rng.uniform(0.8, 1.2, modes)
        zetas = zeta * rng.uniform(1.0, 3.0, modes)
        zetas[0] = zeta
        A, B, C = modal_structure(freqs, zetas, m, p, rng, rigid)
        note = f"{modes} modes, ζ ≥ {zeta:g}, ω 1…{10 ** decades:.0f} rad/s"
        note += ", rigid body" if rigid else ""
        plants.append(generalised(f"flex{k:02d}", "flexible", A, B, C, rng, note))
    return plants


def _time_scales(rng: np.random.Generator) -> list[BenchmarkPlant]:
    plants = []
    for k, (n, m, p, spread) in enumerate([(3, 1, 1, 1e4), (4, 1, 1, 1e4), (5, 1, 2, 1e4), (6, 2, 1, 3e4),
                                           (7, 2, 2, 1e4), (8, 1, 1, 1e5), (10, 2, 2, 1e4), (12, 3, 2, 1e4)]):
        poles = -np.logspace(0.0, np.log10(spread), n) * rng.uniform(0.7, 1.3, n) * 0.1
        if n >= 5:  # one lightly damped pair among the real poles
            w = np.sqrt(abs(poles[1] * poles[-2]))
            poles = poles.astype(complex)
            poles[1], poles[2] = complex(-0.02 * w, w), complex(-0.02 * w, -w)
        plants.append(from_poles(f"scales{k:02d}", "time scales", poles, m, p, rng,
                                 f"poles 0.1…{0.1 * spread:g} rad/s"))
    return plants


def _unstable(rng: np.random.Generator) -> list[BenchmarkPlant]:
    plants = []
    # double integrator, triple integrator, unstable short-period, unstable + flexible, inverted pendula
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    plants.append(generalised("unst00", "unstable", A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), rng,
                              "double integrator"))
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -50.0]])
    plants.append(generalised("unst01", "unstable", A, np.array([[0.0], [0.0], [50.0]]),
                              np.array([[1.0, 0.0, 0.0]]), rng, "double integrator + 50 rad/s actuator"))
    A = np.array([[-1.2, 1.0], [4.0, -0.8]])  # unstable aircraft short-period (λ ≈ 1.0)
    plants.append(generalised("unst02", "unstable", A, np.array([[-0.1], [-6.0]]), np.array([[0.0, 1.0]]),
                              rng, "unstable short-period mode"))
    for k, (n_unst, n_stab, m, p) in enumerate([(1, 3, 1, 1), (2, 3, 1, 2), (1, 6, 2, 2), (2, 8, 2, 2),
                                                (3, 9, 3, 3)]):
        unstable = rng.uniform(0.5, 5.0, n_unst)
        stable = -np.logspace(0.0, 3.0, n_stab) * rng.uniform(0.7, 1.3, n_stab)
        poles = np.concatenate([unstable, [0.0], stable])
        plants.append(from_poles(f"unst{k + 3:02d}", "unstable", poles, m, p, rng,
                                 f"{n_unst} unstable, 1 integrator, {n_stab} stable (to 1e3 rad/s)"))
    return plants


def _units(rng: np.random.Generator) -> list[BenchmarkPlant]:
    plants = []
    for k, (n, m, p) in enumerate([(3, 1, 1), (4, 1, 1), (4, 2, 1), (5, 1, 2), (6, 2, 2), (8, 2, 2),
                                   (10, 2, 3), (12, 3, 3)]):
        poles = np.concatenate([[rng.uniform(0.2, 2.0)], -np.logspace(-0.5, 2.0, n - 1)])
        A, B, C = real_modes(poles, m, p, rng)
        exponents = rng.uniform(-6.0, 6.0, n)
        A, B, C = change_units(A, B, C, exponents)
        plants.append(generalised(f"units{k:02d}", "mixed units", A, B, C, rng,
                                  f"one unstable pole, states in units 10^({exponents.min():.1f}…"
                                  f"{exponents.max():.1f})"))
    return plants


def _mimo(rng: np.random.Generator) -> list[BenchmarkPlant]:
    plants = []
    for k, (n, m, p, unstable) in enumerate([(10, 2, 2, 0), (12, 3, 3, 1), (14, 2, 4, 1), (16, 4, 2, 0),
                                             (16, 3, 3, 2), (18, 4, 4, 1), (20, 3, 3, 1), (20, 4, 4, 2)]):
        modes = (n - unstable) // 2
        freqs = np.logspace(0.0, 2.5, modes) * rng.uniform(0.8, 1.2, modes)
        zetas = rng.uniform(2e-3, 5e-2, modes)
        A_flex, B_flex, C_flex = modal_structure(freqs, zetas, m, p, rng)
        rest = n - 2 * modes
        poles = np.concatenate([rng.uniform(0.3, 3.0, unstable), -rng.uniform(1.0, 20.0, rest - unstable)])
        A_r, B_r, C_r = real_modes(poles, m, p, rng) if rest else (np.zeros((0, 0)), np.zeros((0, m)),
                                                                   np.zeros((p, 0)))
        from scipy.linalg import block_diag

        A = block_diag(A_flex, A_r)
        coupling = 0.05 * rng.standard_normal((n, n)) * (rng.random((n, n)) < 0.1)
        A = A + coupling
        B = np.vstack([B_flex, B_r])
        C = np.hstack([C_flex, C_r])
        plants.append(generalised(f"mimo{k:02d}", "MIMO", A, B, C, rng,
                                  f"{modes} flexible modes, {unstable} unstable, sparse coupling"))
    return plants


def _non_square(rng: np.random.Generator) -> list[BenchmarkPlant]:
    plants = []
    for k, (n, m, p, extra_w, extra_z) in enumerate([(4, 1, 1, 2, 2), (5, 2, 1, 1, 3), (6, 1, 2, 3, 1),
                                                     (8, 2, 2, 2, 2), (9, 3, 1, 2, 0), (11, 1, 3, 0, 3)]):
        poles = np.concatenate([[rng.uniform(0.1, 1.0)], -np.logspace(-0.3, 2.5, n - 1)])
        A, B, C = real_modes(poles, m, p, rng)
        perf = rng.standard_normal((max(1, p - 1), n))
        plants.append(generalised(f"nonsq{k:02d}", "non-square", A, B, C, rng,
                                  f"z: {perf.shape[0] + extra_z}+{m} rows, w: {m}+{p}+{extra_w}",
                                  perf=perf, extra_w=extra_w, extra_z=extra_z))
    return plants


def _singular(rng: np.random.Generator) -> list[BenchmarkPlant]:
    plants = []
    for k, (n, m, p, which) in enumerate([(3, 2, 1, "D12"), (4, 1, 2, "D21"), (5, 2, 2, "D12"),
                                          (6, 2, 2, "D21"), (7, 2, 2, "both"), (8, 3, 2, "D12")]):
        poles = np.concatenate([[rng.uniform(0.2, 2.0)], -np.logspace(0.0, 2.0, n - 1)])
        rho = np.full(m, 0.1)
        noise = np.full(p, 0.01)
        if which in ("D12", "both"):
            rho[-1] = 0.0  # one input is free: D12 loses rank
        if which in ("D21", "both"):
            noise[-1] = 0.0  # one output is noise-free: D21 loses rank
        plants.append(from_poles(f"sing{k:02d}", "singular", poles, m, p, rng, f"{which} rank-deficient",
                                 rho=rho, noise=noise))
    return plants


def property_reproducer() -> BenchmarkPlant:
    """The 4-state unstable plant of tests/pipeline/test_properties.py once reported infeasible (γ* ≈ 172).

    Case(kind='general', n=4, m=1, p=1, stable=False, h_min=0.001, ratio=1.0, order=1,
    polytope='reduced', seed=0, feedthrough=False, input_disturbance=False, weighted=False),
    rebuilt here with the same random draws.
    """
    rng = np.random.default_rng(0)
    n, m, p = 4, 1, 1
    A = rng.standard_normal((n, n))
    slowest = rng.uniform(0.2, 3.0)
    A += (slowest - np.max(np.linalg.eigvals(A).real)) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    Bw = np.hstack([B, np.zeros((n, p))])
    Cz = np.vstack([rng.standard_normal((1, n)), np.zeros((m, n))])
    Dzu = np.vstack([np.zeros((1, m)), 0.2 * np.eye(m)])
    Dyw = np.hstack([np.zeros((p, m)), 0.1 * np.eye(p)])
    text = spec_text("prop", A, Bw, B, Cz, Dzu, C, Dyw, order=1, h_min=0.001, ratio=1.0,
                     filter_bandwidth=100.0, certificate_periods=20)
    return BenchmarkPlant("prop4", "property test", text, n, m, p,
                          "tests/pipeline/test_properties.py reproducer")


def library() -> list[BenchmarkPlant]:
    """All benchmark plants, in a fixed order (each family has its own seed)."""
    families = [_flexible, _time_scales, _unstable, _units, _mimo, _non_square, _singular]
    plants = []
    for seed, family in enumerate(families):
        plants += family(np.random.default_rng(1800 + seed))
    return plants + [property_reproducer()]


#: The quick subset run by tests/pipeline/test_plant_library.py (< 60 s on a quiet machine).
QUICK = ("prop4", "flex00", "flex01", "unst02", "units00", "sing00")
