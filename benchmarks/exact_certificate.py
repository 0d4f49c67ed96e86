"""The exact-plant certificate per design, next to the independent switching falsifier.

For each pendulum configuration (and the general-kind servo of the tests) it runs the synthesis and
the reconstruction, then the certificate (:func:`lpvgen.certificate.verify.certify`), and prints γ_opt, the
Taylor-vertex γ, the exact-plant γ (γ_certified), the frozen-period norm of the loop, the worst switching
gain the falsifier of ``tests/switching_falsifier.py`` finds, whether the design is certified, and the
CPU time of the exact-plant certificate (with and without its fresh SDP).

    PYTHONPATH=. python benchmarks/exact_certificate.py [--quick]

``--quick`` runs only the pendulum over [1, 3] and [1, 20] ms with N = 1, 2.
"""

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import switching_falsifier  # noqa: E402  (the falsifier of the test suite, independent of lpvgen.certificate.verify)
from common import machine_summary, pendulum_spec_text, table  # noqa: E402
from conftest import candidate_design  # noqa: E402  (synthesis and reconstruction without the certificate)

from lpvgen.certificate.brl import LyapunovData  # noqa: E402
from lpvgen.certificate.exact_certificate import certify_exact  # noqa: E402
from lpvgen.certificate.verify import certify  # noqa: E402


def pendulum(h_min: float, h_max: float, order: int, kind: str = "reduced") -> str:
    """The bundled pendulum spec over [h_min, h_max] at order N and polytope kind."""
    text = pendulum_spec_text(order, kind)
    return text.replace("h_min = 0.001", f"h_min = {h_min!r}").replace("h_max = 0.003", f"h_max = {h_max!r}")


def row(label: str, text: str) -> list:
    candidate = candidate_design(text)  # synthesis and reconstruction, no certificate
    augmented, lyapunov, spec = candidate.augmented, candidate.lyapunov, candidate.spec
    raw = candidate.synthesis_controller.vertices
    cert = certify(augmented, raw, candidate.implemented, lyapunov, max(candidate.vertex_gammas),
                   spec.synthesis.certificate_periods)
    # the exact-plant certificate alone, timed in CPU seconds: first as design runs it (SDP included),
    # then as verify runs it (the fresh matrix saved)
    cpu = time.process_time()
    first = certify_exact(augmented, raw, lyapunov, cert.gamma_taylor_vertices)
    cpu_design = time.process_time() - cpu
    saved = LyapunovData(lyapunov.h_scale, lyapunov.transform, lyapunov.R_hat, lyapunov.S_hat,
                         first.fresh_lyapunov)
    cpu = time.process_time()
    certify_exact(augmented, raw, saved, cert.gamma_taylor_vertices)
    cpu_verify = time.process_time() - cpu
    witness = switching_falsifier.check_design(candidate, augmented)
    return [label, f"{candidate.gamma_opt:.6g}", f"{cert.gamma_taylor_vertices:.6g}",
            f"{cert.gamma_certified:.6g}", f"{cert.frozen_loop_norm:.6g}", f"{witness.gain:.4g}",
            "yes" if cert.passed else "**no**", first.as_dict()["lyapunov"], f"{cpu_design:.2f}",
            f"{cpu_verify:.2f}"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    cases = [("[1, 3] ms, N = 1", pendulum(1e-3, 3e-3, 1)), ("[1, 3] ms, N = 2", pendulum(1e-3, 3e-3, 2)),
             ("[1, 20] ms, N = 1", pendulum(1e-3, 2e-2, 1)), ("[1, 20] ms, N = 2", pendulum(1e-3, 2e-2, 2))]
    if not args.quick:
        cases += [("[1, 3] ms, N = 2, full", pendulum(1e-3, 3e-3, 2, "full")),
                  ("[1, 3] ms, N = 4", pendulum(1e-3, 3e-3, 4)),
                  ("[1, 3] ms, N = 4, full", pendulum(1e-3, 3e-3, 4, "full")),
                  ("[0.1, 3] ms, N = 1", pendulum(1e-4, 3e-3, 1)),
                  ("[0.1, 3] ms, N = 2", pendulum(1e-4, 3e-3, 2)),
                  ("[1, 10] ms, N = 1", pendulum(1e-3, 1e-2, 1)),
                  ("[1, 10] ms, N = 2", pendulum(1e-3, 1e-2, 2))]
    print(machine_summary())
    rows = []
    for label, text in cases:
        rows.append(row(label, text))
        print(" | ".join(rows[-1]), flush=True)
    print(table(["pendulum", "γ_opt", "Taylor-vertex γ", "exact-plant γ (γ_certified)",
                 "frozen-period norm of the loop", "worst switching gain found", "certified",
                 "Lyapunov matrix",
                 "exact cert. CPU s (design)", "exact cert. CPU s (verify)"], rows,
                title="Exact-plant certificate and switching falsifier"))


if __name__ == "__main__":
    main()
