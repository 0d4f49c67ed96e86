"""PIL of the q31 pendulum controller on QEMU's Cortex-M3 (mps2-an385, no FPU): a 2000-sample recorded
nonlinear closed loop replayed on the target gives the same words as the Python reference and the
host C build, bit for bit (driver: benchmarks/pil/run_pil_fixed.py). Skipped without
arm-none-eabi-gcc or qemu-system-arm."""

import numpy as np
import pytest
from pil_fixed_driver import run_pil_fixed as load_driver
from test_fixed_point import cached_plan, fixed_spec_text

run_pil_fixed = load_driver()

_missing = run_pil_fixed.run_pil.missing_tools()
pytestmark = pytest.mark.skipif(bool(_missing), reason=f"PIL needs {' and '.join(_missing)} on PATH")


def test_q31_on_the_cortex_m3_is_bit_identical_to_the_reference_and_the_host(tmp_path):
    from conftest import cached_design

    made = cached_design(fixed_spec_text())
    plan = cached_plan("q31")
    ticks, y, u, x, flags, build, _ = run_pil_fixed.run_m3(plan, made, 2000, tmp_path)
    assert len(u) == 2000 and np.any(u != 0) and len(set(ticks.tolist())) >= 2
    assert run_pil_fixed.replay_matches(plan, tmp_path / "q31", "t_pendulum", ticks, y, u, x, flags) == (True, True)
    nm = run_pil_fixed.subprocess.run(["arm-none-eabi-nm", str(build.elf)], capture_output=True, text=True,
                                      check=True).stdout
    assert "__aeabi_f" not in nm and "__aeabi_d" not in nm  # no floating point linked in at all


def test_q31_grid_design_on_the_cortex_m3_is_bit_identical_to_the_reference_and_the_host(tmp_path):
    """The same PIL for the pendulum designed on the exact plant (polytope = "grid": hat weights in integers)."""
    from conftest import cached_design, cached_fixed_plan

    text = fixed_spec_text().replace('polytope = "reduced"', 'polytope = "grid"')
    made = cached_design(text)
    assert made.polytope.kind == "grid"
    plan = cached_fixed_plan(text)
    ticks, y, u, x, flags, build, _ = run_pil_fixed.run_m3(plan, made, 2000, tmp_path)
    assert len(u) == 2000 and np.any(u != 0) and len(set(ticks.tolist())) >= 2
    assert run_pil_fixed.replay_matches(plan, tmp_path / "q31", "t_pendulum", ticks, y, u, x, flags) == (True, True)
