"""The design pipeline on the T-pendulum and its artifact."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import cached_design, pendulum_spec_text

from lpvgen.pipeline.design import Design
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant
from lpvgen.synthesis.lmi import synthesise

CONFIGS = [(2, "full"), (2, "reduced"), (4, "full"), (4, "reduced")]


@pytest.fixture(scope="module")
def pendulum_designs():
    return {(n, kind): cached_design(pendulum_spec_text(n, kind)) for n, kind in CONFIGS}


def test_all_four_pendulum_configurations_are_certified(pendulum_designs):
    rows = []
    for (n, kind), d in pendulum_designs.items():
        cert = d.certificate
        assert cert.passed, cert.failures
        assert d.polytope.num_vertices == (2**n if kind == "full" else n + 1)
        assert d.gamma.taylor_vertices <= d.gamma.optimal * (1 + d.spec.synthesis.backoff) * (1 + 1e-6)
        # the exact-plant γ: measured within +0.1 % of the Taylor-vertex γ on all four
        assert d.gamma.certified <= d.gamma.taylor_vertices * 1.001
        assert cert.hinf_exact_max <= d.gamma.certified
        assert cert.grid_spectral_radius < 1 and cert.implemented_spectral_radius < 1
        rows.append(f"N={n} {kind:7s} r={d.polytope.num_vertices:2d} γ_opt={d.gamma.optimal:.5f} "
                    f"γ_cert={d.gamma.certified:.5f}")
    print("\n".join(rows))


@pytest.mark.parametrize("order", [2, 4])
def test_reduced_gamma_is_not_above_full_gamma(pendulum_designs, order):
    full, reduced = pendulum_designs[(order, "full")], pendulum_designs[(order, "reduced")]
    # Same bound in the same (vertex-0) coordinates, and the simplex vertices are box vertices.
    assert full.solver.options["lyapunov_bound_used"] == reduced.solver.options["lyapunov_bound_used"]
    assert reduced.gamma.optimal_verified <= full.gamma.optimal_verified * (1 + 1e-4)


def test_lpv_gamma_is_above_every_frozen_period_lti_gamma(pendulum_design):
    """γ_LPV >= max_h γ_LTI(h): the LTI γ at a frozen h is the same LMIs with one vertex."""
    lti = []
    for h in (1e-3, 2e-3, 3e-3):
        text = pendulum_spec_text().replace("h_min = 0.001", f"h_min = {h!r}").replace(
            "h_max = 0.003", f"h_max = {h!r}")
        lti.append(synthesise(build_augmented_plant(parse_spec(text))).gamma_opt_verified)
    assert pendulum_design.gamma.optimal_verified >= max(lti) * (1 - 1e-4), (pendulum_design.gamma, lti)
    # The weights scale with f, so the frozen problems are close to each other (the paper's point).
    assert max(lti) / min(lti) < 1.05


def test_design_json_round_trips_and_is_deterministic(pendulum_design, tmp_path):
    path = pendulum_design.save(tmp_path / "design.json")
    loaded = Design.load(path)
    assert loaded == pendulum_design
    assert loaded.dumps() == path.read_text()
    data = json.loads(path.read_text())
    for key in ("format", "lpvgen_version", "name", "spec", "spec_sha256", "controller",
                "synthesis_controller", "gamma", "solver", "certificate", "integrity"):
        assert key in data, key
    # one source for the period range and the polytope: the embedded spec
    assert "sampling" not in data and "vertices" not in data
    assert data["format"] == 1
    assert data["controller"]["inputs"] == ["r0", "y0", "y1"] and data["controller"]["outputs"] == ["u0"]
    assert data["controller"]["nx"] == 7  # K (6) + input filter (1)
    assert set(data["gamma"]) >= {"optimal", "certified"}
    assert (loaded.polytope.h_min, loaded.polytope.h_max, loaded.polytope.order) == (0.001, 0.003, 2)


def test_implemented_controller_is_strictly_proper_and_matches_k_then_filter(pendulum_design):
    import control

    F = build_augmented_plant(pendulum_design.spec).input_filter
    for h in (1e-3, 2.2e-3, 3e-3):
        impl = pendulum_design.controller.at(h)
        assert np.all(impl.D == 0)
        series = control.series(pendulum_design.synthesis_controller.at(h), control.ss(F.A, F.B, F.C, F.D, h))
        for w in np.logspace(-3, np.log10(np.pi), 30):
            z = np.exp(1j * w)
            np.testing.assert_allclose(impl(z), series(z), rtol=1e-9, atol=1e-9)


def test_tampered_design_is_rejected(pendulum_design, tmp_path):
    path = pendulum_design.save(tmp_path / "design.json")
    data = json.loads(path.read_text())
    data["spec"] = data["spec"].replace("M_U = 5.0", "M_U = 6.0")
    path.write_text(json.dumps(data))
    with pytest.raises(SpecError, match="integrity hash does not match"):
        Design.load(path)


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "lpvgen", *args], capture_output=True, text=True, cwd=cwd)


def test_cli_design_then_verify(tmp_path):
    spec = tmp_path / "p.toml"
    spec.write_text(pendulum_spec_text())
    out = tmp_path / "d.json"
    result = run_cli("design", str(spec), "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert "γ_certified" in result.stdout and out.exists()
    # the loop's frozen norm, its gap, the best LTI controller, and (γ_certified > 1) the channel that
    # misses its spec
    saved = json.loads(out.read_text())["gamma"]
    assert (f"frozen-period norm of this loop {saved['frozen_loop_norm']:.6g} "
            f"(gap {100 * saved['frozen_loop_gap']:.3g} %)") in result.stdout
    assert (f"best LTI controller at the worst period {saved['lti_optimum']:.6g} (h = "
            f"{1e3 * saved['lti_optimum_period']:.6g} ms; γ_certified is "
            f"{saved['certified'] / saved['lti_optimum']:.3g}× it)") in result.stdout
    assert "the weighted specs are not met; the largest frozen gain is W_e·(tracking error of theta (rad))" \
        in result.stdout
    verify = run_cli("verify", str(out))
    assert verify.returncode == 0, verify.stderr
    assert "certified" in verify.stdout
    # the same names, recomputed (the same computation: the same digits on the same machine)
    assert f"frozen-period norm of this loop {saved['frozen_loop_norm']:.6g}" in verify.stdout
    assert f"best LTI controller at the worst period {saved['lti_optimum']:.6g} (h = " in verify.stdout


def test_cli_infeasible_spec_exits_3_with_one_line_and_writes_nothing(tmp_path):
    spec = tmp_path / "slow.toml"
    spec.write_text(pendulum_spec_text().replace("h_min = 0.001", "h_min = 0.5").replace(
        "h_max = 0.003", "h_max = 1.0"))
    out = tmp_path / "d.json"
    result = run_cli("design", str(spec), "-o", str(out))
    assert result.returncode == 3, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].startswith("lpvgen design: error:")
    assert not out.exists() and list(tmp_path.iterdir()) == [spec]


def test_cli_uncertifiable_spec_exits_3(tmp_path):
    """N = 1 over [1, 50] ms: the Taylor error breaks the exact plant; the certificate says so in one line."""
    spec = tmp_path / "wide.toml"
    spec.write_text(pendulum_spec_text(1).replace("h_max = 0.003", "h_max = 0.05").replace(
        'solver = "CLARABEL"', 'solver = "CLARABEL"\nfallback_solvers = []'))
    result = run_cli("design", str(spec), "-o", str(tmp_path / "d.json"))
    assert result.returncode == 3
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("lpvgen design: error: Taylor order N = 1 is too low for "
                                                   "[1, 50] ms (Taylor remainder "), result.stderr
    assert "raise sampling.taylor_order" in lines[0]
    assert not (tmp_path / "d.json").exists()
