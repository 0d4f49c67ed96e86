"""The static anti-windup in fixed point: the contraction check, the E term's error bound, C = Python.

A small hand-made anti-windup controller (2 states, u = C x, one C at every vertex, clamped to ±0.15
while its unclamped u reaches several times that) keeps these cheap: no synthesis, its plans solve in
about a second.
"""

import numpy as np
import pytest

from lpvgen.codegen.fixedpoint.c_source import emit_fixed_c
from lpvgen.codegen.fixedpoint.cffi_build import build_fixed_controller
from lpvgen.codegen.fixedpoint.fuzz import fuzz_against_exact
from lpvgen.codegen.fixedpoint.plan import anti_windup_vertices, plan_fixed_point
from lpvgen.codegen.fixedpoint.reference import FixedPointController
from lpvgen.runtime.errors import NotCertifiedError
from lpvgen.spec.signals import Signal, Signals
from lpvgen.synthesis.antiwindup_contraction import common_metric, contraction_margins
from lpvgen.synthesis.controller import LPVController, VertexMatrices
from lpvgen.synthesis.polytope import Polytope

LIMIT = 0.15
E = np.array([[0.25], [0.1]])


def aw_controller(E: np.ndarray = E) -> tuple[LPVController, Signals]:
    polytope = Polytope.build("reduced", 2, 0.001, 0.003)
    vertices = []
    for i in range(3):
        A = np.array([[0.9 - 0.02 * i, 0.05], [-0.04, 0.8 + 0.03 * i]])
        B = np.array([[0.10, -0.05 * (i + 1)], [0.02, 0.07]])
        vertices.append(VertexMatrices(A, B, np.array([[1.5, -0.6]]), np.zeros((1, 2))))
    controller = LPVController(polytope, tuple(vertices), ("r", "y"), ("u",), ((-LIMIT, LIMIT),), anti_windup=E)
    signals = Signals(inputs=(Signal("u", "V", -LIMIT, LIMIT),), outputs=(Signal("y", "rad", -1.0, 1.0),),
                      tracked=(Signal("y", "rad", -1.0, 1.0),))
    return controller, signals


@pytest.fixture(scope="module")
def plans():
    controller, signals = aw_controller()
    return controller, {p: plan_fixed_point(controller, signals, 1e6, p) for p in ("q31", "q15")}


# ------------------------------------------------------------------------------ the contraction check
def test_contraction_margin_changes_sign_at_the_spectral_norm():
    # P = I, one vertex: (C) says ‖A − EC‖₂² ≤ 1 − τ, and A (the unclamped corner) non-expanding
    A = np.array([[0.7, 0.2], [0.0, 0.5]])
    C = np.array([[1.0, 0.5]])
    gain = np.array([[0.3], [0.1]])
    assert np.linalg.norm(A, 2) < 1.0
    edge = 1.0 - np.linalg.norm(A - gain @ C, 2) ** 2
    assert np.max(contraction_margins([A], C, gain, np.eye(2), 0.99 * edge)) < 0
    assert np.max(contraction_margins([A], C, gain, np.eye(2), 1.01 * edge)) > 0
    # an expanding unclamped corner fails whatever the decay
    assert np.max(contraction_margins([1.5 * A], C, gain, np.eye(2), 0.0)) > 0


def test_common_metric_is_refused_for_matrices_without_one():
    rotation = np.array([[0.0, -1.0], [1.0, 0.0]])
    assert common_metric([0.5 * np.eye(2), 0.9 * rotation]) is not None
    assert common_metric([np.diag([1.01, 0.5])]) is None


# ------------------------------------------------------------------------------ the plan and its bounds
def test_the_plan_sizes_the_states_by_the_anti_windup_controller(plans):
    controller, by_precision = plans
    plan = by_precision["q31"]
    assert plan.anti_windup and plan.tables.cols == controller.nx + controller.ny + controller.nu
    # E's column is the same integer at every vertex (the blend keeps it exact) and the output rows
    # have no coefficient on sat(u)
    tables = np.array([plan.tables.array(i) for i in range(plan.num_vertices)])
    assert np.all(tables[:, plan.nu:, -1] == tables[0, plan.nu:, -1]) and np.all(tables[:, :plan.nu, -1] == 0)
    # the quantised linear equivalent is A_i within the tables' rounding
    for v, q in zip(controller.vertices, plan.quantised, strict=True):
        assert np.max(np.abs(q.A - v.A)) < 1e-6
    # an independent simulation of the anti-windup controller with y in range and sat(u) in the
    # limits stays inside the proved state bound
    aw = anti_windup_vertices(controller)
    rng = np.random.default_rng(0)
    x, peak = np.zeros(2), np.zeros(2)
    for _ in range(20_000):
        v = aw[int(rng.integers(3))]
        x = v.A @ x + v.B @ np.concatenate([rng.choice([-1.0, 1.0], 2), [rng.choice([-LIMIT, LIMIT])]])
        peak = np.maximum(peak, np.abs(x))
    assert np.all(peak <= plan.state_bound)


def test_an_expanding_clamp_corner_is_refused():
    # E that makes the clamped controller A − EC unstable: no state bound, no plan
    controller, signals = aw_controller(np.array([[-2.0], [1.5]]))
    with pytest.raises(NotCertifiedError, match="anti-windup controller with its outputs clamped.*not strictly stable"):
        plan_fixed_point(controller, signals, 1e6, "q31")


@pytest.mark.parametrize("precision", ["q31", "q15"])
def test_c_equals_python_and_the_error_bound_holds_with_saturation_active(plans, tmp_path, precision):
    controller, by_precision = plans
    plan = by_precision[precision]
    emit_fixed_c(plan, controller, tmp_path / precision, prefix="aw", signals=aw_controller()[1])
    c_words = build_fixed_controller(tmp_path / precision, "aw")
    result = fuzz_against_exact(plan, controller, (c_words,), steps=4000, seed=3)
    assert result.mismatch_step is None and result.overflow_steps == 0
    assert np.all(result.worst <= result.bound)
    # saturation was active: replay the reference alone and count the clamped samples
    reference, rng = FixedPointController(plan), np.random.default_rng(3)
    low, high = [f.low for f in plan.y_formats], [f.high for f in plan.y_formats]
    clamped = sum(bool(np.any(reference.step(rng.integers(low, np.array(high) + 1)) != reference.u_unclamped))
                  for _ in range(2000))
    assert clamped > 200


def test_error_bound_holds_in_a_saturating_closed_loop(plans):
    # a plant that makes the controller saturate: x⁺ = 0.98x + 0.2 sat(u), y = x, a square reference of
    # the whole range; the fixed-point controller drives it, the exact one reads the same words' values
    controller, by_precision = plans
    plan = by_precision["q31"]
    fixed = FixedPointController(plan)
    exact = LPVController(controller.polytope, controller.vertices, controller.input_names,
                          controller.output_names, controller.output_limits, anti_windup=controller.anti_windup)
    lsb_y, lsb_u = np.array([f.lsb for f in plan.y_formats]), plan.u_formats[0].lsb
    rng = np.random.default_rng(1)
    x, worst, clamped = 0.0, 0.0, 0
    for k in range(6000):
        ticks = int(rng.integers(plan.ticks.lowest, plan.ticks.highest + 1))
        r = 0.9 if (k // 500) % 2 == 0 else -0.9
        words = fixed.to_words(np.array([r, np.clip(x, -1.0, 1.0)]))
        fixed.set_period_ticks(ticks)
        exact.set_period(ticks / 1e6)
        u_word = fixed.step(words)
        values = words * lsb_y
        worst = max(worst, abs(float(fixed.u_unclamped[0]) * lsb_u - float(exact.output_unclamped(values)[0])))
        exact.output(values)
        exact.update(values)
        clamped += int(fixed.u_unclamped[0] != u_word[0])
        x = 0.98 * x + 0.2 * float(u_word[0]) * lsb_u
    assert clamped > 600
    assert worst <= float(plan.error_output[0])


def test_q31_anti_windup_on_the_cortex_m3_is_bit_identical_to_the_reference_and_the_host(plans, tmp_path):
    # random in-range input words and tick counts (saturation active at most samples), replayed on
    # QEMU's mps2-an385 (Cortex-M3, no FPU): every u, x and flag word as the Python reference's
    import subprocess

    from pil_fixed_driver import run_pil_fixed as load_driver

    run_pil_fixed = load_driver()
    missing = run_pil_fixed.run_pil.missing_tools()
    if missing:
        pytest.skip(f"PIL needs {' and '.join(missing)} on PATH")
    controller, by_precision = plans
    plan = by_precision["q31"]
    rng = np.random.default_rng(11)
    steps = 1500
    ticks = rng.integers(plan.ticks.lowest, plan.ticks.highest + 1, steps).astype(np.uint32)
    y = np.column_stack([rng.integers(f.low, f.high + 1, steps) for f in plan.y_formats])
    emitted = tmp_path / "q31"
    emit_fixed_c(plan, controller, emitted, prefix="aw", signals=aw_controller()[1])
    build = run_pil_fixed.cross_build(emitted, "aw", "lpv_fixed.c", run_pil_fixed.M3_FLAGS, ["-DPIL_FIXED"],
                                      tmp_path / "build", run_pil_fixed.HARNESS / "mps2_an385.ld")
    work = tmp_path / "run"
    work.mkdir()
    run_pil_fixed.write_input(work / "pil_input.bin", ticks, y, np.dtype("<i4"))
    subprocess.run([*run_pil_fixed.M3_QEMU, "-kernel", str(build.elf)], cwd=work, check=True,
                   capture_output=True, timeout=120, stdin=subprocess.DEVNULL)
    u, x, flags = run_pil_fixed.read_output(work / "pil_output.bin", np.dtype("<i4"))
    assert np.mean((flags & 32) != 0) > 0.1  # the clamp, hence the E term, was active
    assert run_pil_fixed.replay_matches(plan, emitted, "aw", ticks, y, u, x, flags) == (True, True)


def test_the_thermal_example_is_the_plant_its_comments_describe():
    from pathlib import Path

    from lpvgen.spec.document import load_spec

    spec = load_spec(Path(__file__).resolve().parents[2] / "examples" / "thermal" / "design.toml")
    assert spec.problem.anti_windup == "static" and spec.problem.anti_windup_decay == 0.5
    assert spec.signals.input_limits == ((-40.0, 40.0),) and spec.signals.outputs[0].range == (-50.0, 50.0)
    assert (spec.sampling.h_min, spec.sampling.h_max, spec.sampling.tick_hz) == (0.05, 0.2, 1e6)
    # C1 = 20 J/K, C2 = 50 J/K, G12 = 1 W/K, G1 = 0.05 W/K, G2 = 0.4 W/K
    C1, C2, G12, G1, G2 = 20.0, 50.0, 1.0, 0.05, 0.4
    A = np.array([[-(G12 + G1) / C1, G12 / C1], [G12 / C2, -(G12 + G2) / C2]])
    assert np.allclose(spec.plant.A, A) and np.allclose(spec.plant.B, [[1.0 / C1], [0.0]])
    time_constants = np.sort(-1.0 / np.linalg.eigvals(A).real)
    assert np.allclose(time_constants, [13.5, 157.0], rtol=0.01)
    assert abs(float(-(spec.plant.C @ np.linalg.solve(A, spec.plant.B))[0, 0]) * 40.0 - 85.0) < 0.5


def test_error_bound_covers_the_clamp_feeding_back_the_fixed_point_error():
    # The proof's model with errors large enough to matter: the "fixed-point" controller has perturbed
    # matrices (a common E perturbed too) and adds a constant rounding push every step; it feeds back its
    # own clamped output. Unclamped, its error follows the slow A (0.9), clamped the faster A − EC: a bound
    # that left out the clamp's feedback (the corner Θ = I and the |Ẽ|·|Δu| drive) is exceeded here.
    from lpvgen.codegen.fixedpoint import bounds

    fast = np.array([[0.5], [0.5]])  # A − EC: spectral radius 0.65, A: 0.9
    controller, _ = aw_controller(fast)
    exact = anti_windup_vertices(controller)
    rng = np.random.default_rng(5)
    E_q = fast + 0.0005
    quantised = []
    for v in controller.vertices:
        A_q, B_q = v.A + 0.0005 * rng.standard_normal((2, 2)), v.B + 0.0005 * rng.standard_normal((2, 2))
        C_q = v.C + 0.0005
        quantised.append(VertexMatrices(A_q - E_q @ C_q, np.hstack([B_q, E_q]), C_q, np.zeros((1, 3))))
    y_max = np.array([1.0, 1.0, LIMIT])
    r, s = np.array([4e-3, -4e-3]), np.array([2e-4])
    proved = bounds.error_bound(exact, quantised, y_max, r, s, 0.0, saturation_gain=E_q)

    def sat(u):
        return np.clip(u, -LIMIT, LIMIT)

    worst = 0.0
    for seed in range(4):
        rng = np.random.default_rng(seed)
        x, xq = np.zeros(2), np.zeros(2)
        level = rng.uniform(-1.0, 1.0, 2)
        for k in range(3000):
            if k % 300 == 0:
                level = rng.uniform(-1.0, 1.0, 2) * (1.0 if k % 600 == 0 else 0.05)  # clamped, then not
            i = int(rng.integers(3))
            u, uq = exact[i].C @ x, quantised[i].C @ xq + s
            worst = max(worst, float(abs(uq - u)[0]))
            x = exact[i].A @ x + exact[i].B @ np.concatenate([level, sat(u)])
            xq = quantised[i].A @ xq + quantised[i].B @ np.concatenate([level, sat(uq)]) + r
    assert worst <= float(proved.output[0])
    assert worst > 0.1 * float(proved.output[0])  # the model is close enough to the bound to test it


def test_the_thermal_example_emits_in_q31_with_its_region_reproved_and_verifies(tmp_path):
    """End to end through the CLI, on a real anti-windup design (examples/thermal): ``emit --precision q31``
    re-proves the saturation region for the rounded tables and E and says so in the header; the C builds
    warning-free; ``verify --precision q31`` re-proves it again from the file."""
    import subprocess
    import sys
    from pathlib import Path

    from lpvgen.codegen.check import STRICT_FLAGS

    spec = Path(__file__).resolve().parents[2] / "examples" / "thermal" / "design.toml"
    design_file, folder = tmp_path / "thermal.json", tmp_path / "q31"

    def lpvgen(*args):
        return subprocess.run([sys.executable, "-m", "lpvgen", *args], capture_output=True, text=True)

    assert lpvgen("design", str(spec), "-o", str(design_file)).returncode == 0
    run = lpvgen("emit", "--target", "c", str(design_file), "-o", str(folder), "--precision", "q31")
    assert run.returncode == 0, run.stderr
    header = (folder / "thermal.h").read_text()
    assert "anti_windup_quantised: region re-proved for the q31 tables and their E" in header
    for source in ("thermal.c", "lpv_fixed.c"):
        build = subprocess.run(["gcc", *STRICT_FLAGS, "-c", str(folder / source), "-o", str(tmp_path / "o.o")],
                               capture_output=True, text=True)
        assert build.returncode == 0, build.stderr
    check = lpvgen("verify", str(design_file), "--precision", "q31")
    assert check.returncode == 0, check.stderr
    assert "re-proved" in check.stdout + check.stderr
