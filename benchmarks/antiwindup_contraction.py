"""The contractive anti-windup's trade-off: region against the fixed-point words, per decay fraction.

For a design made with ``anti_windup = "static"`` (E for the region alone), E is designed again by
:func:`lpvgen.synthesis.antiwindup_joint.design_contractive` at each fraction f of the largest decay
τ_max of the clamped controller, and printed per f: τ, the certified region along the tracked signal,
the largest proved state bound of the anti-windup controller (y in range, sat(u) in the limits; the
q31 words are sized by it), and the proved q31 and q15 |u_fixed − u_exact| (or why not).

    PYTHONPATH=. python benchmarks/antiwindup_contraction.py DESIGN.json [--fractions 0,0.25,0.5,0.9]
"""

import argparse
import sys
import time


def main() -> int:
    import numpy as np

    from lpvgen.artifact.design_record import Design
    from lpvgen.certificate.saturation_certificate import check_saturation
    from lpvgen.codegen.fixedpoint.plan import plan_fixed_point
    from lpvgen.runtime.errors import LpvgenError
    from lpvgen.synthesis.antiwindup import saturated_plant
    from lpvgen.synthesis.antiwindup_joint import design_contractive

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("design")
    parser.add_argument("--fractions", default="0,0.25,0.5,0.9")
    args = parser.parse_args()
    design = Design.load(args.design)
    base = design.controller.with_anti_windup(None)
    plant = saturated_plant(design.spec)
    limits, direction = design.anti_windup.limits, design.anti_windup.direction
    print(f"region-only E: region {design.anti_windup.radius:.4g}")
    print(f"{'f':>5} {'tau':>9} {'region':>9} {'holds':>5} {'state bound':>11} {'q31 |du|':>11} "
          f"{'q15 |du|':>30} {'s':>5}")
    for fraction in (float(f) for f in args.fractions.split(",")):
        start = time.process_time()
        aw = design_contractive(plant, base, direction, limits, fraction)
        controller = base.with_anti_windup(aw.E)
        check = check_saturation(plant, controller, aw)
        cells = []
        for precision in ("q31", "q15"):
            try:
                plan = plan_fixed_point(controller, design.spec.signals, design.spec.sampling.tick_hz,
                                        precision)
                cells.append(f"{float(np.max(plan.error_output)):.4g}")
                if precision == "q31":
                    state = float(np.max(plan.state_bound))
            except LpvgenError as error:
                cells.append(str(error).split(": ", 2)[-1][:28])
                if precision == "q31":
                    state = float("nan")
        print(f"{fraction:5.2f} {aw.decay:9.3g} {aw.radius:9.4g} {str(check.holds):>5} {state:11.4g} "
              f"{cells[0]:>11} {cells[1]:>30} {time.process_time() - start:5.0f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
