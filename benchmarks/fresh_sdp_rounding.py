"""How much the certified γ of a random plant moves with the rounding of the fresh-Lyapunov SDP.

The exact-plant certificate of the random plants of order ≥ 8 proves a fresh X found by CVXOPT on
the structured normal equations (``lpvgen.solvers.congruence_sdp``). Its margin problem has no unique
optimum, so any change of the solver's arithmetic (a different summation order in forming the
normal matrix, another BLAS) can return a very different X, and the γ the numpy proof then
certifies with it moves, while every such γ is proved. This script synthesises one design, then
runs the certificate with the normal matrix as lpvgen forms it (seed 0) and multiplied entrywise by
``1 + ε`` (ε symmetric, uniform in ±2.2e-16, one draw per seed), and prints γ_certified, the
fresh X's extreme eigenvalues for each (docs/benchmarks.md)::

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/fresh_sdp_rounding.py \
        [--config "random n=24"] [--seeds 4]
"""

import argparse
import sys

import numpy as np
from common import machine_summary, table, timed_synthesis
from design_cost import config_text

#: Size of the entrywise relative perturbation of the normal matrix (one unit in the last place).
ULP = 2.2e-16


def main(argv: list[str] | None = None) -> int:
    from lpvgen.certificate.verify import certify
    from lpvgen.solvers import congruence_sdp
    from lpvgen.synthesis.realisation import implemented_controller
    from lpvgen.synthesis.reconstruct import reconstruct

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="random n=24")
    parser.add_argument("--seeds", type=int, default=4, help="seed 0 is the unperturbed matrix")
    args = parser.parse_args(argv)
    run = timed_synthesis(config_text(args.config))
    recon = reconstruct(run.solution, time_limit=run.spec.synthesis.time_limit)
    implemented = implemented_controller(recon.vertex_controllers, run.augmented)
    formed = congruence_sdp._Operator.normal_matrix
    rows = []
    for seed in range(args.seeds):
        rng = np.random.default_rng(seed)

        def perturbed(self, V, linear, rng=rng, seed=seed):
            H = formed(self, V, linear)
            if not seed:
                return H
            E = rng.uniform(-ULP, ULP, H.shape)
            return H * (1.0 + (E + E.T) / 2)

        congruence_sdp._Operator.normal_matrix = perturbed
        try:
            cert = certify(run.augmented, recon.vertex_controllers, implemented, run.lyapunov(),
                           max(recon.vertex_gammas), run.spec.synthesis.certificate_periods)
        finally:
            congruence_sdp._Operator.normal_matrix = formed
        X = cert.exact_lyapunov
        eigenvalues = np.linalg.eigvalsh(X)[[0, -1]] if X is not None else (np.nan, np.nan)
        rows.append([seed, "none" if not seed else f"±{ULP:.1e}", f"{cert.gamma_certified:.6g}",
                     f"{cert.gamma_taylor_vertices:.6g}", f"{eigenvalues[0]:.4g}", f"{eigenvalues[1]:.4g}",
                     "yes" if cert.passed else "no"])
    print(machine_summary())
    headers = ["seed", "perturbation", "γ_certified", "Taylor vertices", "λ_min(X)", "λ_max(X)", "certified"]
    title = f"{args.config}: the certificate with the fresh SDP's normal matrix perturbed"
    print(table(headers, rows, title=title))
    return 0


if __name__ == "__main__":
    sys.exit(main())
