"""Processor-in-the-loop: the generated pendulum controller, bare metal on QEMU's Cortex-M4F (mps2-an386).

A 2000-sample closed loop of the nonlinear pendulum under the square period profile is recorded
with the Python reference controller; its (h_k, v_k) are replayed on the target (harness and
driver in ``benchmarks/pil/``). The target's u_k and x_k are compared with the Python reference
and with the same C built for the host. Skipped where arm-none-eabi-gcc or qemu-system-arm is
missing (apt: gcc-arm-none-eabi qemu-system-arm).
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("run_pil", ROOT / "benchmarks" / "pil" / "run_pil.py")
run_pil = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("run_pil", run_pil)
_spec.loader.exec_module(run_pil)

_missing = run_pil.missing_tools()
pytestmark = pytest.mark.skipif(
    bool(_missing),
    reason=f"PIL needs {' and '.join(_missing)} on PATH (apt-get install gcc-arm-none-eabi qemu-system-arm)")


@pytest.fixture(scope="module")
def pendulum():
    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import load_spec

    return design(load_spec(ROOT / "examples" / "t_pendulum" / "design.toml"))


@pytest.fixture(scope="module")
def recording(pendulum):
    return run_pil.record_closed_loop(pendulum, run_pil.STEPS)


@pytest.fixture(scope="module")
def pil(pendulum, recording, tmp_path_factory):
    runs = {}

    def run(precision: str):
        if precision not in runs:
            runs[precision] = run_pil.run_pil(pendulum, tmp_path_factory.mktemp(f"pil-{precision}"), precision,
                                              recording)
        return runs[precision]
    return run


def test_recording_has_2000_samples_switching_between_h_min_and_h_max(pendulum, recording):
    assert recording.v.shape == (run_pil.STEPS, pendulum.controller.ny)
    assert set(np.unique(recording.h)) == {pendulum.polytope.h_min, pendulum.polytope.h_max}


def test_single_precision_target_step_matches_python_reference_at_float_tolerance(pil):
    # |e| <= 1e-4 |ref| + 1e-6 sum_j |theta_ij z_j| at every sample, from the target's own state.
    assert pil("single").one_step < 1.0


def test_single_precision_target_equals_host_build_bit_for_bit(pil):
    run = pil("single")
    assert run.host_identical, f"max |target - host| = {run.host_max_difference}"


def test_single_precision_target_trajectory_matches_python_reference(pil):
    # The whole open-loop replay: |du| <= 1e-4 |u_ref| + 1e-4 max|u_ref| (run_pil.TRAJECTORY_TOLERANCE).
    run = pil("single")
    assert run.trajectory < 1.0, f"max |du| = {run.trajectory_max_error} N"


def test_double_precision_target_trajectory_matches_python_reference(pil):
    # Soft-float double on the target: the whole replay within 1e-9 (relative + absolute), same flags.
    run = pil("double")
    assert run.trajectory < 1.0, f"max |du| = {run.trajectory_max_error} N"
    assert np.array_equal(run.flags, run.flags_reference)
    assert run.host_identical


def test_target_exit_status_reaches_the_host(pil, tmp_path):
    # Without pil_input.bin the harness exits with PIL_EXIT_NO_INPUT (10) through SYS_EXIT_EXTENDED:
    # a non-zero status from the target is not lost on the way to the test.
    with pytest.raises(RuntimeError, match="exit status 10"):
        run_pil.run_qemu(pil("single").elf, tmp_path)
