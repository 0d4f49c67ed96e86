"""The static anti-windup: its region ℰ falsified by simulation, its numpy check, the spec and the file.

The saturated loop is simulated here from the matrices (exact ZOH of the plant, the controller's
blended matrices, the clamp and E), not through LPVController, except where the reference step itself
is the subject.
"""

import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import pendulum_antiwindup_text, rehashed

from lpvgen.artifact.design_record import Design
from lpvgen.certificate.saturation_certificate import check_saturation, implemented_region
from lpvgen.runtime.errors import NotCertifiedError, SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.antiwindup import (
    AntiWindup,
    decrease_margins,
    region_margins,
    saturated_plant,
)
from lpvgen.synthesis.controller import LPVController, VertexMatrices
from lpvgen.synthesis.sampling import zoh


class SaturatedLoop:
    """ξ = (x_plant, x_controller) of the regulation loop, r = 0, u clamped to ±limit, with E."""

    def __init__(self, design):
        self.design, self.controller = design, design.controller
        self.plant = saturated_plant(design.spec)
        self.E = design.controller.anti_windup
        self.limit = design.anti_windup.limits
        self.n = self.plant.order
        self.cache = {}

    def matrices(self, h):
        if h not in self.cache:
            A_p, B_p = zoh(self.plant.A, self.plant.B, h)
            self.cache[h] = (A_p, B_p, self.controller.matrices_at(h))
        return self.cache[h]

    def step(self, xi, h):
        A_p, B_p, m = self.matrices(h)
        x_p, x_c = xi[:self.n], xi[self.n:]
        u = m.C @ x_c
        u_sat = np.clip(u, -self.limit, self.limit)
        y = self.plant.Cy @ x_p + self.plant.Dy @ u_sat
        x_c = m.A @ x_c + m.B @ y + self.E @ (u_sat - u)
        x_p = A_p @ x_p + B_p @ u_sat
        return np.concatenate([x_p, x_c])


def _periods(rng, design, count):
    poly = design.polytope
    return rng.uniform(poly.h_min, poly.h_max, count)


def _saturating_steps_while_decreasing(loop: SaturatedLoop, P: np.ndarray, rng, points: int, steps: int) -> int:
    """From ``points`` random points just inside {ξᵀPξ ≤ 1}, ``steps`` random periods each: V must fall at
    every step (asserted); returns how many steps had u in the deadzone."""
    L = np.linalg.cholesky(np.linalg.inv(P))
    saturating = 0
    for _ in range(points):
        xi = L @ rng.standard_normal(P.shape[0])
        xi *= 0.999 / np.sqrt(xi @ P @ xi)
        V = xi @ P @ xi
        for h in _periods(rng, loop.design, steps):
            saturating += bool(np.any(np.abs(loop.controller.vertices[0].C @ xi[loop.n:]) > loop.limit))
            xi = loop.step(xi, h)
            V_next = xi @ P @ xi
            assert V_next < V, (V, V_next)
            V = V_next
    return saturating


def test_lyapunov_function_decreases_from_the_boundary_of_the_region(pendulum_antiwindup_design):
    # from points just inside ℰ, at periods drawn from the continuum (not the synthesis grid), V must
    # fall at every step: the property the certificate claims, tested on trajectories
    design = pendulum_antiwindup_design
    saturating = _saturating_steps_while_decreasing(SaturatedLoop(design), design.anti_windup.P,
                                                    np.random.default_rng(3), 12, 300)
    assert saturating > 0  # the boundary of ℰ reaches into the deadzone: the sector part is exercised


def _implemented_loop(design, vertices, E) -> SaturatedLoop:
    """The saturated loop with the controller a C implements: ``vertices`` and gain ``E``."""
    c = design.controller
    loop = SaturatedLoop(design)
    loop.controller = LPVController(c.polytope, tuple(vertices), c.input_names, c.output_names, c.output_limits,
                                    anti_windup=E)
    loop.E = E
    return loop


def test_a_changed_gain_the_design_region_does_not_cover_gets_its_own_proved_region(pendulum_antiwindup_design):
    # E changed by the smallest relative step (1e-5 … 1e-3, E·(1 + δ)) for which the design's P, G, T no
    # longer prove the decrease (the optimal ℰ is thin): the region is solved again with that E fixed,
    # and the new region is checked here on trajectories of the loop with that E. A C's rounding of E is
    # such a change (2^-21 broke one pendulum design's certificate; the current one holds to 2^-14), so
    # the test looks for the step rather than fixing it.
    design = pendulum_antiwindup_design
    plant, aw = saturated_plant(design.spec), design.anti_windup
    for delta in (1e-5, 3e-5, 1e-4, 3e-4, 1e-3):
        rounded = aw.E * (1.0 + delta)
        if not check_saturation(plant, design.controller.with_anti_windup(rounded), replace(aw, E=rounded)).holds:
            break
    else:
        pytest.fail("E·(1 + 1e-3) still inside the design's region: nothing to re-prove")
    region = implemented_region(plant, design.controller, aw, design.controller.vertices, rounded)
    assert region.solved_again and region.check.holds
    np.testing.assert_array_equal(region.anti_windup.E, rounded)
    assert region.gain_error == pytest.approx(np.linalg.norm(rounded - aw.E, 2))
    # a relative change of E of at most 1e-3 moves the largest region by little: within 5 % of the design's
    assert 0.95 * aw.radius <= region.check.radius <= 1.05 * aw.radius
    loop = _implemented_loop(design, design.controller.vertices, rounded)
    assert _saturating_steps_while_decreasing(loop, region.anti_windup.P, np.random.default_rng(4), 4, 150) > 0


def test_the_fixed_point_emit_proves_the_region_of_the_tables_it_plans(pendulum_antiwindup_design):
    # quantised_region reads the plan's linear equivalent Ã_i + ẼC̃ and Ẽ (a stand-in plan here: the
    # design's vertices and E on a 2^-24 grid, 3.6e-8 off, which the design's region still covers)
    from types import SimpleNamespace

    from lpvgen.codegen.fixedpoint.emit import quantised_region

    design = pendulum_antiwindup_design
    gain = np.round(design.anti_windup.E * 2.0**24) / 2.0**24
    plan = SimpleNamespace(quantised=design.controller.vertices, anti_windup_gain=gain)
    region = quantised_region(design, plan)
    assert region.check.holds and not region.solved_again
    np.testing.assert_array_equal(region.anti_windup.E, gain)
    np.testing.assert_array_equal(region.anti_windup.P, design.anti_windup.P)
    assert quantised_region(replace(design, anti_windup=None), plan) is None


def test_a_single_precision_c_states_the_region_of_its_float32_tables_and_gain(pendulum_antiwindup_design,
                                                                                tmp_path):
    from lpvgen.codegen.emit import emit, float32_region

    design = pendulum_antiwindup_design
    controller, aw = design.controller, design.anti_windup
    E32 = aw.E.astype(np.float32).astype(float)
    region = float32_region(design)
    assert region.check.holds
    np.testing.assert_array_equal(region.anti_windup.E, E32)
    # independent: the tables rounded here from the increment form the C holds, in the simulated loop
    n, vertices = controller.nx, []
    for v in controller.vertices:
        table = v.increment_form().astype(np.float32).astype(float)
        vertices.append(VertexMatrices(np.eye(n) + table[:n, :n], table[:n, n:], table[n:, :n], table[n:, n:]))
    loop = _implemented_loop(design, vertices, E32)
    _saturating_steps_while_decreasing(loop, region.anti_windup.P, np.random.default_rng(6), 4, 150)
    header = (emit(design, tmp_path / "c", precision="single") / "t_pendulum.h").read_text()
    assert "anti_windup_float32: region re-proved for the float32 tables and their E (|E_32 - E| = " in header
    assert f"initial tracked offset <= {region.check.radius:.4g}" in header


def test_verify_with_a_precision_re_proves_the_region_of_that_c(pendulum_antiwindup_design, tmp_path, capsys):
    from lpvgen.cli.commands import _verify_saturation

    path = tmp_path / "design.json"
    pendulum_antiwindup_design.save(path)
    _verify_saturation(Design.load(path), str(path), "single")
    lines = capsys.readouterr().out.splitlines()
    assert "float32" not in lines[-2]  # the design's own region first, then the float32 C's
    assert lines[-1].startswith(f"{path}: single: saturation region re-proved for the float32 tables and their E")


def test_a_rounded_controller_that_loses_the_contraction_is_refused(pendulum_antiwindup_design):
    # the fixed-point error bound needs (C) in the design's metric; no region solve can restore it
    design = pendulum_antiwindup_design
    bogus = replace(design.anti_windup, metric=np.eye(design.controller.nx), decay=0.5)
    with pytest.raises(NotCertifiedError, match="does not contract in the design's metric"):
        implemented_region(saturated_plant(design.spec), design.controller, bogus, design.controller.vertices,
                           bogus.E)


def test_divergence_under_switching_starts_outside_the_region(pendulum_antiwindup_design):
    # initial θ (controller at rest) from well inside ℰ to past the physical limit 0.0286 rad of ±1 N
    # (unstable mode 4.96 rad/s: no controller recovers more)
    design = pendulum_antiwindup_design
    loop, P = SaturatedLoop(design), design.anti_windup.P
    rng = np.random.default_rng(5)
    periods = _periods(rng, design, 6000)
    outcome = {}
    for theta in (0.5 * design.anti_windup.radius, 0.99 * design.anti_windup.radius, 0.02, 0.031):
        xi = np.zeros(P.shape[0])
        xi[2] = theta
        inside = xi @ P @ xi <= 1.0
        for h in periods:
            xi = loop.step(xi, h)
            if np.abs(xi).max() > 1e3:
                break
        diverged = np.abs(xi).max() > 1e3
        outcome[theta] = diverged
        assert not (diverged and inside), theta
        if inside:
            assert np.abs(xi[:loop.n]).max() < 0.2 * theta  # converging (slowly: near-integrators)
    assert outcome[0.031]  # the run can diverge at all


def test_numpy_check_refuses_a_gain_or_region_it_was_not_proved_for(pendulum_antiwindup_design):
    design = pendulum_antiwindup_design
    plant, aw = saturated_plant(design.spec), design.anti_windup
    periods = np.linspace(design.polytope.h_min, design.polytope.h_max, 21)
    assert decrease_margins(plant, design.controller, aw, periods).max() < 0.0
    assert region_margins(design.controller, aw, plant.order).min() >= 0.0
    wrong_E = AntiWindup(-aw.E, aw.P, aw.G, aw.T, aw.limits, aw.direction, aw.periods)
    assert decrease_margins(plant, design.controller, wrong_E, periods).max() > 0.0
    too_large = AntiWindup(aw.E, aw.P / 1.5, aw.G, aw.T / 1.5, aw.limits, aw.direction, aw.periods)
    assert region_margins(design.controller, too_large, plant.order).min() < 0.0


def test_reference_update_adds_e_times_the_clamped_excess(pendulum_antiwindup_design):
    design = pendulum_antiwindup_design
    controller = design.controller
    controller.reset()
    h = 0.5 * (design.polytope.h_min + design.polytope.h_max)
    y = np.array([0.0, 0.0, 0.4])  # a θ error that drives u past 1 N within a few steps
    m = controller.matrices_at(h)
    x = np.zeros(controller.nx)
    for _ in range(40):
        u_python = controller.step(y, h)
        u = m.C @ x
        u_sat = np.clip(u, -1.0, 1.0)
        np.testing.assert_allclose(u_python, u_sat, rtol=1e-12, atol=1e-15)
        x = m.A @ x + m.B @ y + controller.anti_windup @ (u_sat - u)
        np.testing.assert_allclose(controller.state, x, rtol=1e-10, atol=1e-12 * np.abs(x).max())
    assert np.abs(u).max() > 1.0  # it saturated
    controller.reset()


def test_pendulum_region_numbers(pendulum_antiwindup_design):
    design = pendulum_antiwindup_design
    check = design.saturation
    assert check.holds
    assert check.radius == pytest.approx(design.anti_windup.radius)
    # the E = 0 region on the same LMIs is 0.0032 rad (docs/antiwindup.md): the designed E must beat it
    assert 0.005 < check.radius < 0.0286
    again = check_saturation(saturated_plant(design.spec), design.controller, design.anti_windup, periods=301)
    assert again.holds and again.reference_step == pytest.approx(check.reference_step)


def test_design_file_round_trip_and_spec_consistency(pendulum_antiwindup_design, pendulum_design):
    text = pendulum_antiwindup_design.dumps()
    loaded = Design.loads(text)
    np.testing.assert_array_equal(loaded.controller.anti_windup, pendulum_antiwindup_design.controller.anti_windup)
    assert loaded.saturation == pendulum_antiwindup_design.saturation
    plain = json.loads(pendulum_design.dumps())
    assert "anti_windup" not in plain
    plain["anti_windup"] = json.loads(text)["anti_windup"]
    with pytest.raises(SpecError, match="anti_windup"):
        Design.loads(json.dumps(rehashed(plain)))


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('anti_windup = "static"', 'anti_windup = "dynamic"'), "use one of 'none', 'static'"),
    (lambda t: t.replace('model = "t_pendulum"', 'model = "t_pendulum"\n[[plant.inputs]]\nname = "force"'),
     "needs actuator limits"),
])
def test_spec_errors(edit, message):
    with pytest.raises(SpecError, match=message):
        parse_spec(edit(pendulum_antiwindup_text()))


def test_general_kind_refuses_static_anti_windup():
    from conftest import SERVO_PLANT

    text = (f'name = "servo"\n{SERVO_PLANT}\n[sampling]\nh_min = 0.01\nh_max = 0.03\n[problem]\n'
            'kind = "general"\nanti_windup = "static"\n')
    with pytest.raises(SpecError, match="only \"none\" with kind = \"general\""):
        parse_spec(text)


def test_fixed_point_emit_of_an_anti_windup_design_keeps_E(pendulum_antiwindup_design):
    # the fixed-point plan of an anti-windup design has the E columns (it used to be refused; E is
    # never dropped): its tables read sat(u), whatever the ranges' outcome for the pendulum
    from lpvgen.codegen.fixedpoint.plan import anti_windup_vertices

    E = pendulum_antiwindup_design.controller.anti_windup
    vertices = anti_windup_vertices(pendulum_antiwindup_design.controller)
    assert all(np.array_equal(v.B[:, -E.shape[1]:], E) for v in vertices)


def test_verify_rechecks_the_region_and_emit_check_replays_saturated_steps(pendulum_antiwindup_design,
                                                                           tmp_path, capsys):
    from lpvgen.cli.main import main
    from lpvgen.codegen import emit_c
    from lpvgen.codegen.check import check_folder, find_compilers

    path = tmp_path / "design.json"
    pendulum_antiwindup_design.save(path)
    assert main(["verify", str(path)]) == 0
    assert "saturation: region holds on a 1001-period grid" in capsys.readouterr().out
    compilers = find_compilers()
    if not compilers:
        pytest.skip("no C compiler")
    out = tmp_path / "c"
    emit_c(pendulum_antiwindup_design.controller, out, prefix="t_pendulum",
           signals=pendulum_antiwindup_design.spec.signals)
    result, = check_folder(pendulum_antiwindup_design, out, steps=600, compilers=compilers[:1])
    assert result.saturated is not None and result.saturated.clamped > 100
    assert result.saturated.ratio <= 2.0 and result.saturated.one_step_ratio <= 2.0
    assert "saturated replay (anti-windup" in result.summary()


def test_emit_check_refuses_a_c_without_the_anti_windup_term(pendulum_antiwindup_design, tmp_path):
    # the C of the same controller without E: identical while u is inside its limits, so only the
    # saturated replay can tell
    from lpvgen.codegen import emit_c
    from lpvgen.codegen.check import check_folder, find_compilers
    from lpvgen.runtime.errors import NotCertifiedError

    compilers = find_compilers()
    if not compilers:
        pytest.skip("no C compiler")
    out = tmp_path / "c"
    emit_c(pendulum_antiwindup_design.controller.with_anti_windup(None), out, prefix="t_pendulum",
           signals=pendulum_antiwindup_design.spec.signals)
    with pytest.raises(NotCertifiedError, match="saturated replay: .*departs from the Python reference"):
        check_folder(pendulum_antiwindup_design, out, steps=600, compilers=compilers[:1])


def test_verify_rechecks_the_contraction_of_the_anti_windup_controller(pendulum_antiwindup_design, tmp_path):
    # a metric the clamped controller does not contract at the claimed decay fails the check (and
    # verify's saturation check) although the region holds; the metric and decay survive design.json

    from lpvgen.cli.commands import _verify_saturation
    from lpvgen.runtime.errors import NotCertifiedError

    design = pendulum_antiwindup_design
    plant = saturated_plant(design.spec)
    bogus = replace(design.anti_windup, metric=np.eye(design.controller.nx), decay=0.5)
    check = check_saturation(plant, design.controller, bogus, periods=21)
    assert check.decrease_margin < 0 and check.region_margin >= 0
    assert check.contraction_margin > 0 and not check.holds
    path = tmp_path / "design.json"
    replace(design, anti_windup=bogus, saturation=check).save(path)
    loaded = Design.load(path)
    assert np.array_equal(loaded.anti_windup.metric, bogus.metric) and loaded.anti_windup.decay == 0.5
    with pytest.raises(NotCertifiedError, match="contraction margin"):
        _verify_saturation(loaded, str(path))
