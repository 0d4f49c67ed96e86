"""The pendulum's per-vertex reconstruction SDPs: how much the controller depends on the solver's path.

``min γ_i`` s.t. ``Ψ(γ_i) + ΓΘΛ + (ΓΘΛ)ᵀ ⪯ −margin·I`` has one optimal γ_i but a face of optimal Θ.
The controller lpvgen emits is the point of that face the interior-point method stops at. This script
solves the three SDPs of ``examples/t_pendulum/design.toml`` (the very problems ``lpvgen design``
solves, taken from the run) with

* lpvgen's dense normal-equations method (:mod:`lpvgen.solvers.dense_sdp`), as lpvgen calls it (the
reference),
* Clarabel, as lpvgen called it before (docs/benchmarks.md),
* Clarabel with a setting that should not matter (no chordal decomposition; no equilibration),
* CVXOPT's dense ``solvers.sdp`` on the same LMI (the normal-equations method),

and prints γ_i, the relative change ‖Θ − Θ_ref‖/‖Θ_ref‖, the iterations and the wall time of each.
It is the evidence for docs/benchmarks.md-1.0i: a faster solver for these SDPs is a different
controller, not the same one sooner. With ``--claims`` it also designs the pendulum with CVXOPT's Θ
at every vertex (everything else as ``lpvgen design`` does it), prints its certificate and runs
``lpvgen report --check`` on it (the report's claims, Figs. 5-8). Run::

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/reconstruction_face.py [--claims]
"""

import argparse
import subprocess
import sys
import time

import numpy as np
from common import PENDULUM_SPEC, captured_calls, machine_summary, scratch_folder, table


def captured_vertex_lmis() -> list:
    """The (AffineLmi, margin) of every SDP ``lpvgen design`` solves for the pendulum's vertices."""
    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import load_spec
    from lpvgen.synthesis import reconstruct

    calls = captured_calls(reconstruct, "_conic_vertex", lambda: design(load_spec(PENDULUM_SPEC)))
    return [(args[0], args[2]) for args in calls]


def clarabel(lmi, margin: float, changes: dict) -> tuple[np.ndarray, float, int, float]:
    """Θ, γ, iterations and wall time of lpvgen's own Clarabel problem, with settings changed."""
    from lpvgen.solvers.conic import solve
    from lpvgen.synthesis.lmi import SOLVER_OPTIONS
    from lpvgen.synthesis.reconstruct import vertex_problem

    problem, theta, gamma = vertex_problem(lmi, margin)
    result = solve(problem, {**SOLVER_OPTIONS["CLARABEL"], **changes})
    return theta.value(result.x), float(gamma.value(result.x)[0, 0]), result.iterations, result.wall_time


def dense(lmi, margin: float) -> tuple[np.ndarray, float, int, float]:
    """The same problem by :mod:`lpvgen.solvers.dense_sdp` (what ``lpvgen design`` uses)."""
    from lpvgen.solvers import dense_sdp
    from lpvgen.synthesis.reconstruct import vertex_problem

    problem, theta, gamma = vertex_problem(lmi, margin)
    result = dense_sdp.solve(problem)
    return theta.value(result.x), float(gamma.value(result.x)[0, 0]), result.iterations, result.wall_time


def cvxopt_dense(lmi, margin: float) -> tuple[np.ndarray, float, int, float]:
    """The same LMI for ``cvxopt.solvers.sdp``: ``G x + s = h``, s in the PSD cone, x = (γ, vec Θ)."""
    from cvxopt import matrix, solvers

    p, q, size = lmi.Gamma.shape[1], lmi.Lambda.shape[0], lmi.psi0.shape[0]
    columns = [-np.diag(lmi.gamma_rows).ravel(order="F")]
    for j in range(q):
        for i in range(p):
            term = np.outer(lmi.Gamma[:, i], lmi.Lambda[j, :])
            columns.append((term + term.T).ravel(order="F"))
    h = -(lmi.psi0 + lmi.psi0.T) / 2 - margin * np.eye(size)
    c = np.zeros(1 + p * q)
    c[0] = 1.0
    options = {"show_progress": False, "abstol": 1e-10, "reltol": 1e-10, "feastol": 1e-10}
    start = time.perf_counter()
    solution = solvers.sdp(matrix(c), Gs=[matrix(np.column_stack(columns))], hs=[matrix(h)], options=options)
    wall = time.perf_counter() - start
    x = np.array(solution["x"]).ravel()
    return x[1:].reshape((p, q), order="F"), float(x[0]), int(solution["iterations"]), wall


def design_with_cvxopt_vertices() -> int:
    """The pendulum designed with CVXOPT's Θ at each vertex, then ``lpvgen report --check`` on it."""
    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import load_spec
    from lpvgen.synthesis import reconstruct
    from lpvgen.synthesis.lmi import SolverReport

    def vertex(lmi, i, margin, time_limit):
        theta, gamma, iterations, wall = cvxopt_dense(lmi, margin)
        return theta, gamma, SolverReport(stage=f"reconstruct vertex {i}", solver="CVXOPT", status="optimal",
                                          objective=gamma, iterations=iterations, solve_time=wall,
                                          setup_time=None, wall_time=wall, residuals={})

    solve_vertex = reconstruct._conic_vertex
    reconstruct._conic_vertex = vertex
    try:
        result = design(load_spec(PENDULUM_SPEC))
    finally:
        reconstruct._conic_vertex = solve_vertex
    folder = scratch_folder("reconstruction-face")
    result.save(folder / "design.json")
    gamma = result.gamma
    print(f"with CVXOPT's Θ: γ_opt {gamma.optimal_verified:.6g}, γ_certified {gamma.certified:.6g}, "
          f"certified {result.certificate.passed}; {folder / 'design.json'}")
    report = subprocess.run([sys.executable, "-m", "lpvgen", "report", str(folder / "design.json"), "-o",
                             str(folder / "report"), "--check"], capture_output=True, text=True)
    print(report.stdout + report.stderr)
    return report.returncode


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--claims", action="store_true",
                        help="also design with CVXOPT's Θ and run `lpvgen report --check` on it")
    args = parser.parse_args(argv)
    print(machine_summary())
    rows = []
    for vertex, (lmi, margin) in enumerate(captured_vertex_lmis()):
        reference, gamma_ref, iterations, wall = dense(lmi, margin)
        runs = {"dense_sdp, as lpvgen calls it": (reference, gamma_ref, iterations, wall),
                "Clarabel, as lpvgen called it before": clarabel(lmi, margin, {}),
                "Clarabel, no chordal decomposition": clarabel(lmi, margin,
                                                               {"chordal_decomposition_enable": False}),
                "Clarabel, no equilibration": clarabel(lmi, margin, {"equilibrate_enable": False}),
                "CVXOPT solvers.sdp (dense)": cvxopt_dense(lmi, margin)}
        for name, (theta, gamma, its, seconds) in runs.items():
            worst = float(np.linalg.eigvalsh(lmi.at(theta, gamma))[-1])
            rows.append([vertex, name, f"{gamma:.12g}", f"{(gamma - gamma_ref) / gamma_ref:+.1e}",
                         f"{np.linalg.norm(theta - reference) / np.linalg.norm(reference):.2e}",
                         f"{worst:.2e}", its, f"{seconds:.3f}"])
    print(table(["vertex", "solver", "γ_i", "γ_i vs reference", "‖Θ − Θ_ref‖/‖Θ_ref‖",
                 "λ_max of the LMI", "iterations", "wall (s)"], rows,
                "Pendulum reconstruction SDPs: one γ_i, many Θ"))
    return design_with_cvxopt_vertices() if args.claims else 0


if __name__ == "__main__":
    raise SystemExit(main())
