"""Property-based tests of the whole pipeline on random plants (hypothesis).

Random stable and unstable plants (n <= 6 states, 1-2 inputs, 1-3 outputs), of the tracking kind
(one random tracked row) or the general kind, random period ranges (h_min in [1e-3, 5e-2] s,
h_max/h_min in [1, 4]), Taylor order N in 1..3, both polytopes. Whenever ``design`` returns:

* an independent re-check, built here from ``spec.plant`` (or ``spec.problem.plant``) and
  :func:`lpvgen.synthesis.sampling.zoh` only, finds the loop of the exact ZOH plant and the implemented
  controller blended at α(h) stable (spectral radius < 1) on a fresh random grid of h, denser
  than the certificate's (20 periods here);
* the emitted C (double) and the Python reference, each in its own closed loop with the exact
  ZOH plant, give the same u step for step (within 1e-9·(1 + max_k |u_k|) per channel) over 300
  steps with a period that varies every step (and is now and then NaN or out of range, where the
  flags must agree too).

``InfeasibleError``, ``NotCertifiedError`` and ``SpecError`` are accepted outcomes; they are
counted in ``OUTCOMES`` and :func:`test_some_random_designs_are_certified` (which must run after
the property test, as it does in file order) fails if none of the examples was certified.

Cost: a design takes 0.5-15 s here (the reconstruction of the 8-vertex box dominates), the cffi
build about 0.8 s. The synthesis is run without the SCS fallback (it spends about 60 s on a
problem CLARABEL already failed) and with a 20-period certificate grid. Measured on the 2-core
CI machine with ``MAX_EXAMPLES`` = 14: 20-70 s for the whole file, depending on the load from
parallel jobs (16 examples: up to 79 s; a few 8-vertex full-box designs of 10-15 s dominate).
"""

import collections
import os
from dataclasses import dataclass

import numpy as np
import pytest
import switching_falsifier
from cbuild import build_c_controller
from hypothesis import HealthCheck, Phase, given, settings, target
from hypothesis import strategies as st

from lpvgen.codegen import emit_c
from lpvgen.pipeline.design import design
from lpvgen.runtime.errors import InfeasibleError, NotCertifiedError, SpecError
from lpvgen.spec.document import Spec, parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.controller import LPVController, VertexMatrices
from lpvgen.synthesis.sampling import zoh

#: Examples per run; LPVGEN_PROPERTY_EXAMPLES overrides it for a longer local run.
MAX_EXAMPLES = int(os.environ.get("LPVGEN_PROPERTY_EXAMPLES", 14))
#: Random periods of the stability re-check (the certificate uses 20 equally spaced ones).
RECHECK_PERIODS = 60
SIMULATION_STEPS = 300
#: C and Python in two separate closed loops: 300 steps of a random loop amplify 1e-16 roundings.
CLOSED_LOOP_TOLERANCE = 1e-9
#: The outcome of every example: "certified", or the name of the error design raised.
OUTCOMES: collections.Counter = collections.Counter()
FAILURES: list[str] = []


@dataclass(frozen=True)
class Case:
    kind: str
    n: int
    m: int
    p: int
    stable: bool
    h_min: float
    ratio: float
    order: int
    polytope: str
    seed: int
    feedthrough: bool
    input_disturbance: bool
    weighted: bool

    @property
    def h_max(self) -> float:
        return self.h_min * self.ratio


@st.composite
def cases(draw) -> Case:
    return Case(
        kind=draw(st.sampled_from(["tracking", "general"])),
        n=draw(st.integers(1, 6)),
        m=draw(st.integers(1, 2)),
        p=draw(st.integers(1, 3)),
        stable=draw(st.booleans()),
        h_min=draw(st.floats(1e-3, 5e-2)),
        ratio=draw(st.floats(1.0, 4.0)),
        order=draw(st.integers(1, 3)),
        polytope=draw(st.sampled_from(["reduced", "full"])),
        seed=draw(st.integers(0, 2**32 - 1)),
        feedthrough=draw(st.booleans()),
        input_disturbance=draw(st.booleans()),
        weighted=draw(st.booleans()),
    )


# ------------------------------------------------------------------------------ spec text
def toml_matrix(M: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]" for row in M) + "]"


def random_plant(case: Case, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """A, B, C, D with the slowest mode at -0.2..-2 rad/s (stable) or +0.2..+3 rad/s (unstable)."""
    A = rng.standard_normal((case.n, case.n))
    slowest = -rng.uniform(0.2, 2.0) if case.stable else rng.uniform(0.2, 3.0)
    A += (slowest - np.max(np.linalg.eigvals(A).real)) * np.eye(case.n)
    B = rng.standard_normal((case.n, case.m))
    C = rng.standard_normal((case.p, case.n))
    D = 0.1 * rng.standard_normal((case.p, case.m)) if case.feedthrough else np.zeros((case.p, case.m))
    return A, B, C, D


def spec_text(case: Case) -> str:
    rng = np.random.default_rng(case.seed)
    A, B, C, D = random_plant(case, rng)
    n, m, p = case.n, case.m, case.p
    head = f"""name = "prop"
[sampling]
h_min = {case.h_min!r}
h_max = {case.h_max!r}
taylor_order = {case.order}
polytope = "{case.polytope}"
[synthesis]
fallback_solvers = []
certificate_periods = 20
time_limit = 30.0
"""
    if case.kind == "tracking":
        tracked = rng.standard_normal((1, n))
        return head + f"""[plant]
A = {toml_matrix(A)}
B = {toml_matrix(B)}
C = {toml_matrix(C)}
D = {toml_matrix(D)}
[problem]
kind = "tracking"
tracked = {toml_matrix(tracked)}
input_disturbance = {"true" if case.input_disturbance else "false"}
"""
    # general: w = [input disturbances (m), measurement noise (p)], z = [Cz x; 0.2 u]
    Bw = np.hstack([B, np.zeros((n, p))])
    Cz = np.vstack([rng.standard_normal((1, n)), np.zeros((m, n))])
    Dzu = np.vstack([np.zeros((1, m)), 0.2 * np.eye(m)])
    Dyw = np.hstack([np.zeros((p, m)), 0.1 * np.eye(p)])
    text = head + f"""[plant]
A = {toml_matrix(A)}
Bw = {toml_matrix(Bw)}
Bu = {toml_matrix(B)}
Cz = {toml_matrix(Cz)}
Dzu = {toml_matrix(Dzu)}
Cy = {toml_matrix(C)}
Dyw = {toml_matrix(Dyw)}
Dyu = {toml_matrix(D)}
[problem]
kind = "general"
"""
    if case.weighted:  # a low-frequency emphasis on the performance output, as W_e does
        text += "[[weights.output]]\ngain = 0.5\nzeros = [-3.0]\npoles = [-0.015]\n"
        text += "[[weights.output]]\ngain = 1.0\n" * m
    return text


# -------------------------------------------------------------------- independent re-check
@dataclass(frozen=True)
class Loop:
    """The plant seen by the implemented controller: x⁺ = A_d x + B_d u, y = Cy x + Dyu u."""

    A: np.ndarray
    B: np.ndarray
    Cy: np.ndarray
    Dyu: np.ndarray
    references: int  # controller inputs before the measurements (tracking: r)


def plant_loop(spec: Spec) -> Loop:
    if spec.kind == "tracking":
        plant = spec.plant
        return Loop(plant.A, plant.B, plant.C, plant.D, spec.problem.tracked.shape[0])
    plant = spec.problem.plant
    return Loop(plant.A, plant.Bu, plant.Cy, plant.Dyu, 0)


def checked_coordinates(controller: LPVController, h: float) -> np.ndarray:
    """α(h), after checking what defines it: α >= 0, Σα = 1, Σ α_i ω_i = H(h) (eq. 37)."""
    polytope = controller.polytope
    alpha = polytope.coordinates(h)
    H = (h - polytope.h0) ** np.arange(1, polytope.order + 1)
    assert alpha.min() >= -1e-15 and abs(alpha.sum() - 1.0) <= 1e-12
    scale = np.abs(polytope.vertices).max(axis=0) + 1e-300
    assert np.all(np.abs(alpha @ polytope.vertices - H) <= 1e-10 * scale), (h, alpha)
    return alpha


def blended(controller: LPVController, alpha: np.ndarray) -> VertexMatrices:
    return VertexMatrices(*(sum(a * getattr(v, name) for a, v in zip(alpha, controller.vertices, strict=True))
                            for name in ("A", "B", "C", "D")))


def loop_spectral_radius(loop: Loop, K: VertexMatrices, h: float) -> float:
    """ρ of [plant; controller] with the exact ZOH plant at h (controller inputs [r; y], r = 0)."""
    A_d, B_d = zoh(loop.A, loop.B, h)
    B_K, D_K = K.B[:, loop.references:], K.D[:, loop.references:]
    nu = K.C.shape[0]
    # u = C_K x_K + D_K (Cy x + Dyu u), solved for u
    E = np.linalg.inv(np.eye(nu) - D_K @ loop.Dyu)
    U = E @ np.hstack([D_K @ loop.Cy, K.C])  # u = U [x; x_K]
    n, nK = loop.A.shape[0], K.A.shape[0]
    A_cl = np.block([[A_d, np.zeros((n, nK))], [B_K @ loop.Cy, K.A]])
    A_cl += np.vstack([B_d, B_K @ loop.Dyu]) @ U
    return float(np.max(np.abs(np.linalg.eigvals(A_cl))))


# ---------------------------------------------------------------------------- C vs Python
def simulate(controller, loop: Loop, periods: np.ndarray, scheduled: np.ndarray, references: np.ndarray,
             disturbances: np.ndarray, x0: np.ndarray, split: bool):
    """Closed loop with the exact ZOH plant; the controller sees ``scheduled`` (maybe corrupted) h.

    The implemented controller is strictly proper, so u is read before the sample (``output``
    with zeros) and the sample is then fed by ``update`` (Python) or ``step`` (C, ``split`` False),
    whose u must equal the one read before.
    """
    x = x0.copy()
    ny = controller.ny
    us, flags = [], []
    cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
    for h, h_seen, r, d in zip(periods, scheduled, references, disturbances, strict=True):
        flags.append(controller.set_period(h_seen))
        u = controller.output(np.zeros(ny))
        y = loop.Cy @ x + loop.Dyu @ u
        v = np.concatenate([r, y])
        if split:
            controller.update(v)
        else:
            assert np.array_equal(controller.step(v, h_seen), u)  # strictly proper: u does not see v
        us.append(u)
        if h not in cache:
            cache[h] = zoh(loop.A, loop.B, h)
        A_d, B_d = cache[h]
        x = A_d @ x + B_d @ (u + d)
    return np.array(us), np.array(flags)



def signals(case: Case, loop: Loop, controller: LPVController, rng: np.random.Generator):
    steps = SIMULATION_STEPS
    polytope = controller.polytope
    periods = rng.uniform(polytope.h_min, polytope.h_max, steps)
    periods[rng.random(steps) < 0.2] = polytope.h_max  # repeats: set_period's unchanged-h path
    scheduled = periods.copy()
    corrupted = rng.random(steps) < 0.05
    scheduled[corrupted] = rng.choice([np.nan, np.inf, -1.0, 0.0, 10 * polytope.h_max], corrupted.sum())
    references = np.repeat(rng.standard_normal((steps // 50 + 1, loop.references)), 50, axis=0)[:steps]
    disturbances = 0.1 * rng.standard_normal((steps, loop.B.shape[1]))
    x0 = rng.standard_normal(loop.A.shape[0])
    return periods, scheduled, references, disturbances, x0


# ----------------------------------------------------------------------------------- tests
@settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True, database=None,
          phases=[Phase.explicit, Phase.generate],  # no shrinking or targeting: an example costs seconds
          suppress_health_check=[HealthCheck.too_slow])
@given(case=cases())
def test_certified_random_designs_are_stable_on_a_fresh_grid_and_c_matches_python(case, tmp_path_factory):
    text = spec_text(case)
    try:
        spec = parse_spec(text)
        result = design(spec)
    except (InfeasibleError, NotCertifiedError, SpecError) as error:
        OUTCOMES[type(error).__name__] += 1
        FAILURES.append(f"{case}: {type(error).__name__}: {error}")
        return
    OUTCOMES["certified"] += 1
    controller, loop = result.controller, plant_loop(spec)
    rng = np.random.default_rng(case.seed + 1)
    polytope = controller.polytope

    # 1. stability of the implemented loop on a fresh random grid, exact ZOH plant
    grid = np.concatenate([[polytope.h_min, polytope.h_max],
                           rng.uniform(polytope.h_min, polytope.h_max, RECHECK_PERIODS)])
    radii = [loop_spectral_radius(loop, blended(controller, checked_coordinates(controller, h)), h)
             for h in grid]
    worst = int(np.argmax(radii))
    target(max(radii), label="closed-loop spectral radius")
    assert radii[worst] < 1.0, f"ρ = {radii[worst]!r} at h = {grid[worst]!r}\n{text}"
    # no switching signal the independent search finds beats γ_certified
    witness = switching_falsifier.check_design(result, build_augmented_plant(spec))
    assert witness.gain <= result.gamma.certified, f"{witness}\n{text}"

    # 2. the emitted C against the Python reference, each in its own closed loop
    assert all(not np.any(v.D) for v in controller.vertices)  # the implemented K is strictly proper
    folder = emit_c(controller, tmp_path_factory.mktemp("prop") / "c", prefix="prop")
    c_controller = build_c_controller(folder, "prop")
    inputs = signals(case, loop, controller, rng)
    controller.reset()
    u_python, flags_python = simulate(controller, loop, *inputs, split=True)
    u_loop, flags_c = simulate(c_controller, loop, *inputs, split=False)
    np.testing.assert_array_equal(flags_c, flags_python)
    assert np.all(np.isfinite(u_python)), text
    # C and Python each in their own closed loop (a lockstep replay is no test here: random designs
    # can have open-loop unstable controllers, which amplify any rounding without feedback). The loop
    # amplifies 1e-16 roundings over 300 steps, so the bound is 1e-9 of the signal; the strict 1e-12
    # equivalence is tested on the pendulum and a servo in tests/codegen/test_codegen_closed_loop.py.
    error = np.abs(u_loop - u_python) / (1.0 + np.abs(u_python).max(axis=0))
    assert error.max() <= CLOSED_LOOP_TOLERANCE, f"max relative u error {error.max():.3g} at step {error.argmax()}\n{text}"


def test_some_random_designs_are_certified():
    total = sum(OUTCOMES.values())
    if total == 0:
        pytest.skip("the property test did not run in this session (run the whole file)")
    print(f"design outcomes: {dict(OUTCOMES)}")  # shown with pytest -rP
    for failure in FAILURES:
        print(failure)
    assert OUTCOMES["certified"] >= 1, f"no example was certified: {dict(OUTCOMES)}\n" + "\n".join(FAILURES)
