"""Fixed-point fuzz: 10⁶ steps with inputs anywhere in range and random periods.

For the pendulum (q31; q15 is refused for it, see docs/fixedpoint.md) and a small well-scaled
controller (q31 and q15): the emitted C (through cffi) and the integer Python reference run the same
random in-range input words and tick counts (held 1-49 samples); the exact controller (float64,
exact α(h)) runs the same inputs. Printed per case: overflow steps (must be 0), whether C = Python bit
for bit, the largest |u_fixed − u_exact| and the proved bound, their ratio, and the time.

    PYTHONPATH=. python benchmarks/fixedpoint_fuzz.py [--steps 1000000] [--anti-windup]

``--anti-windup``: instead, the controllers with the static anti-windup (E active: the clamp is hit at
most steps): the thermal example (examples/thermal/design.toml, q31) and the 2-state controller of
tests/codegen/test_fixed_point_antiwindup.py (q31 and q15).
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# the tests' fixed-point spec and small controller
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "codegen")]


def main() -> int:
    from test_fixed_point import fixed_spec_text, small_controller

    from lpvgen.codegen.fixedpoint.c_source import emit_fixed_c
    from lpvgen.codegen.fixedpoint.cffi_build import build_fixed_controller
    from lpvgen.codegen.fixedpoint.fuzz import fuzz_against_exact
    from lpvgen.codegen.fixedpoint.plan import plan_fixed_point
    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import parse_spec

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=17)
    parser.add_argument("--anti-windup", action="store_true")
    args = parser.parse_args()

    if args.anti_windup:
        from test_fixed_point_antiwindup import aw_controller

        from lpvgen.spec.document import load_spec

        thermal = design(load_spec(ROOT / "examples" / "thermal" / "design.toml"))
        small, small_signals = aw_controller()
        cases = [("thermal", thermal.controller, thermal.spec.signals, "q31"),
                 ("small_aw", small, small_signals, "q31"), ("small_aw", small, small_signals, "q15")]
    else:
        pendulum = design(parse_spec(fixed_spec_text()))
        small, small_signals = small_controller()
        cases = [("pendulum", pendulum.controller, pendulum.spec.signals, "q31"),
                 ("small", small, small_signals, "q31"), ("small", small, small_signals, "q15")]
    print(f"{'controller':10} {'prec':4} {'steps':>8} {'overflow':>8} {'C = Python':>10} "
          f"{'max |du|':>11} {'bound':>11} {'ratio':>9} {'seconds':>8}")
    with tempfile.TemporaryDirectory() as scratch:
        for name, controller, signals, precision in cases:
            plan = plan_fixed_point(controller, signals, 1e6, precision)
            folder = Path(scratch) / f"{name}_{precision}"
            emit_fixed_c(plan, controller, folder, prefix=name, signals=signals)
            c_words = build_fixed_controller(folder, name)
            start = time.process_time()
            result = fuzz_against_exact(plan, controller, (c_words,), steps=args.steps, seed=args.seed)
            seconds = time.process_time() - start
            exact = "yes" if result.mismatch_step is None else f"no ({result.mismatch_step})"
            for i in range(plan.nu):
                print(f"{name:10} {precision:4} {result.steps:8d} {result.overflow_steps:8d} {exact:>10} "
                      f"{result.worst[i]:11.4g} {result.bound[i]:11.4g} {result.ratio[i]:9.3g} "
                      f"{seconds:8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
