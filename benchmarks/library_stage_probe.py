"""Why a library plant is slow after its synthesis: the reconstruction and the exact-plant proof's inputs.

    PYTHONPATH=. python benchmarks/library_stage_probe.py flex08

Synthesises the plant of benchmarks/plants/library.py once (the design's primary solver, its bound),
then prints, without running the long stages:

* per vertex, the projection of the change-of-variables LMI onto ker Γᵀ at γ_backoff (it does not
  depend on Θ: an SDP asking ``≺ −margin·I`` is infeasible at a γ where its largest eigenvalue is
  above −margin) and the
  Jacobi-scaled margin of the explicit central controller at each γ step (docs/synthesis.md);
* for the exact-plant proof of :mod:`lpvgen.certificate.exact_certificate`: its rounding allowance, the
largest
  eigenvalue of the state block of the exact BRL with the synthesis's P̂ at 5 periods (positive: that
  P̂ cannot prove the period), ‖Z‖₂ against the spectral radius of Z, ‖sym A‖₂, ‖[I 0]Z⁴‖₂, σ_G and
  the column-by-column factor (they scale its remainder bound).
"""

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from plant_library import load_library  # noqa: E402


def main(name: str) -> None:
    from lpvgen.certificate import exact_certificate as ec
    from lpvgen.certificate.verify import LyapunovData
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant
    from lpvgen.synthesis.explicit import affine_cov_lmi, central_controller
    from lpvgen.synthesis.lmi import LmiOptions, synthesise
    from lpvgen.synthesis.lyapunov import psd_sqrt, scaled_max_eigenvalue
    from lpvgen.synthesis.reconstruct import EXPLICIT_GAMMA_STEPS, reconstruct, sdp_unknowns

    plant = next(p for p in load_library().library() if p.name == name)
    spec = parse_spec(plant.spec, f"{name}.toml")
    augmented = build_augmented_plant(spec)
    start = time.perf_counter()
    solution = synthesise(augmented, (spec.synthesis.solver,),
                          LmiOptions(bound=spec.synthesis.lyapunov_bound, backoff=spec.synthesis.backoff))
    dp = solution.delta_plant
    print(f"{name}: n = {dp.n}, {dp.num_vertices} vertices, SDP unknowns {sdp_unknowns(dp)}, γ_backoff "
          f"{solution.gamma_backoff:.9g} ({solution.solver}, {time.perf_counter() - start:.1f} s)")
    roots = psd_sqrt(solution.R_hat) + psd_sqrt(solution.S_hat)
    for i in range(dp.num_vertices):
        lmi = affine_cov_lmi(dp, i, roots)
        basis, _ = np.linalg.qr(lmi.Gamma, mode="complete")
        kernel = basis[:, lmi.Gamma.shape[1]:]
        projection = np.linalg.eigvalsh(kernel.T @ lmi.psi(solution.gamma_backoff) @ kernel)
        margins = []
        for step in EXPLICIT_GAMMA_STEPS:
            gamma = solution.gamma_backoff * (1.0 + step)
            theta = central_controller(lmi, gamma)
            margins.append("none" if theta is None else f"{scaled_max_eigenvalue(lmi.at(theta, gamma)):.2e}")
        print(f"vertex {i}: ker Γᵀ projection eigenvalues [{projection[0]:.3g}, {projection[-1]:.3g}]; "
              f"explicit margins at γ_backoff·(1 + {EXPLICIT_GAMMA_STEPS}): {margins}")
    recon = reconstruct(solution, method="explicit")
    lyapunov = LyapunovData(dp.h_scale, dp.transform, solution.R_hat, solution.S_hat)
    raw = recon.vertex_controllers
    brl = ec.CongruentBrl.from_lyapunov(lyapunov, raw[0].A.shape[0])
    ex = ec._expand(augmented, raw, brl, max(recon.vertex_gammas))
    n = augmented.continuous.A.shape[0]
    allowance = ec._self_check(ex, augmented, raw, brl, n)
    polytope = augmented.polytope
    periods = np.linspace(polytope.h_min, polytope.h_max, 5)
    F, _, _ = ec._taylor_terms(ex, polytope, n, periods)
    state_block = np.linalg.eigvalsh(F[:, ex.J][:, :, ex.J])[:, -1]
    print(f"exact proof: rounding allowance {allowance:.3g}; largest eigenvalue of the state block at "
          f"h = {np.array2string(periods, precision=4)}: {np.array2string(state_block, precision=3)}")
    print(f"exact proof: ‖Z‖₂ = {np.linalg.norm(ex.Z, 2):.3g}, spectral radius of Z "
          f"{np.max(np.abs(np.linalg.eigvals(ex.Z))):.3g}, ‖sym A‖₂ = {ex.growth:.3g} (the remainder's "
          f"exponential rate), ‖[I 0]Z⁴‖₂ = {ex.Zp_norms[0]:.3g}, σ_G = {ex.sigma_G:.3g}, column by column "
          f"Σ_b σ_b‖W_b‖ = {ex.column_bound:.3g} (against σ_G‖[I 0]Z⁴‖₂ = {ex.sigma_G * ex.Zp_norms[0]:.3g})")


if __name__ == "__main__":
    main(sys.argv[1])
