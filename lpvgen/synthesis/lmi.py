"""Polytopic H∞ synthesis LMIs (33)-(35), corrected and in δ-operator form (docs/numerics.md §4-§5).

The discrete LMIs are badly conditioned at kHz sampling because ``A ≈ I + hÂ``. We use the exact
δ-operator rewriting with a scale ``h_s`` (h_min): ``A_i = I + h_s Â_i``, ``B_i = h_s B̂_i``,
``R = h_s R̂``, ``S = Ŝ/h_s``. Then (33) and (34) become, at every vertex i,

``N_Rᵀ(X_R + h_s V_R R̂ V_Rᵀ)N_R ≺ 0``, ``X_R = [[ÂR̂ + R̂Âᵀ, R̂C1ᵀ, B̂1], [C1R̂, −γI, D11], [B̂1ᵀ, D11ᵀ, −γI]]``,
``V_R = [Â; C1; 0]``, ``N_R`` (extended by I on w) a basis of ``ker [B̂2ᵀ D12ᵀ]``; and
``N_Sᵀ(X_S + h_s V_S Ŝ V_Sᵀ)N_S ≺ 0``, ``X_S = [[ÂᵀŜ + ŜÂ, ŜB̂1, C1ᵀ], [B̂1ᵀŜ, −γI, D11ᵀ], [C1, D11, −γI]]``,
``V_S = [Âᵀ; B̂1ᵀ; 0]``, ``N_S`` a basis of ``ker [C2 D21]``; the coupling (35) is ``[[R̂, I], [I, Ŝ]] ⪰ 0``.

Every block is O(1) and the LMIs tend to their continuous-time forms as ``h_s → 0``. The quadratic
term is kept unexpanded: it is linear in R̂ (Ŝ) for fixed vertex data, and ``V ↦ V R̂ Vᵀ`` is
matrix-convex, so the vertex LMIs imply the LMI at every convex combination. (The Schur-complement
form of docs/numerics.md §4 is equivalent but its −R̂ corner made R̂ collapse towards singularity; measured in
docs/synthesis.md.)

Conditioning, each step measured on the pendulum (docs/synthesis.md):

1. a diagonal balancing similarity of the mean δ-plant (LAPACK gebal);
2. ``R̂, Ŝ ⪯ ρI``: the tracking problem is *singular* (noise-free measurements, D21 rank-deficient),
   its γ infimum is approached only as ``Ŝ → ∞``; the bound makes the optimum attained;
3. a first solve at vertex 0 alone (h = h0, common to the full and the reduced polytope) at a
   loose bound, then the similarity that balances its Lyapunov pair (``T⁻¹R̂T⁻ᵀ = TᵀŜT = Σ``), and
   the γ minimisation with ``R̂, Ŝ ⪯ ρI`` in those coordinates. Both polytopes share them, so the
   reduced γ is <= the full γ by construction (its vertices are a subset of the box's);
4. the back-off solve at ``(1 + β)γ_opt`` maximising t in ``[[R̂, tI], [tI, Ŝ]] ⪰ 0``;
5. for the reconstruction, the pair is balanced once more (``R̂ = Ŝ = Σ``).

Similarities leave γ and the controller's input-output map unchanged. No solver status is trusted:
each returned pair is checked by eigenvalues (:func:`verified_gamma`).
"""

import logging
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import matrix_balance, null_space

from lpvgen.linear.balancing import two_norm_scaling
from lpvgen.runtime import interrupts
from lpvgen.runtime.deadline import Deadline, seconds_left
from lpvgen.runtime.errors import LmiFailedError
from lpvgen.spec.document import DEFAULT_BACKOFF
from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.lyapunov import (
    balancing_similarity,
    blocks_threshold,
    projected_lmis,
    scaled_max_eigenvalue,
    smallest_gamma,
)

if TYPE_CHECKING:  # cvxpy (~0.7 s to import) is imported by the functions that build SDPs
    import cvxpy as cp

    from lpvgen.solvers.conic import ConicBuilder, ConicProblem, ConicResult, Variable

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class DeltaPlant:
    """The augmented plant in δ-form and in the coordinates ``x = T x̃``.

    Attributes
    ----------
    h_scale : float
        h_s of the δ-operator (s).
    transform : ndarray, shape (n, n)
        The similarity T from the coordinates of P' to these.
    A, B1, C1, D11 : ndarray
        Per vertex, shapes (r, n, n), (r, n, m_w), (r, p_z, n), (r, p_z, m_w):
        ``Â_i = T⁻¹(A_i − I)T/h_s``, ``B̂1_i = T⁻¹B1_i/h_s``, ``C1_i T``, ``D11_i``.
    B2, C2, D12, D21 : ndarray
        Vertex-independent (A2): ``T⁻¹B2/h_s``, ``C2 T``, ``D12``, ``D21``.
    """

    h_scale: float
    transform: np.ndarray
    A: np.ndarray
    B1: np.ndarray
    C1: np.ndarray
    D11: np.ndarray
    B2: np.ndarray
    C2: np.ndarray
    D12: np.ndarray
    D21: np.ndarray

    @property
    def num_vertices(self) -> int:
        """Number of vertices r."""
        return self.A.shape[0]

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[1]

    def vertex_subset(self, indices: list[int]) -> "DeltaPlant":
        """The same plant restricted to some vertices."""
        return replace(self, A=self.A[indices], B1=self.B1[indices], C1=self.C1[indices],
                       D11=self.D11[indices])

    def transformed(self, T: np.ndarray) -> "DeltaPlant":
        """The same plant in the coordinates ``x̃ = T x̂`` (total transform ``self.transform @ T``)."""
        T_inv = np.linalg.inv(T)
        return replace(
            self, transform=self.transform @ T,
            A=np.einsum("ij,vjk,kl->vil", T_inv, self.A, T), B1=np.einsum("ij,vjk->vik", T_inv, self.B1),
            B2=T_inv @ self.B2, C1=np.einsum("vij,jk->vik", self.C1, T), C2=self.C2 @ T,
        )


def delta_form(augmented: AugmentedPlant, h_scale: float | None = None,
               transform: np.ndarray | None = None) -> DeltaPlant:
    """The vertices of P' in δ-form, optionally in the coordinates ``x = T x̃``.

    Parameters
    ----------
    augmented : AugmentedPlant
        The polytopic augmented plant.
    h_scale : float, optional
        δ-operator scale (s), default ``h_min``.
    transform : ndarray, optional
        The similarity T (identity by default).
    """
    h_s = augmented.polytope.h_min if h_scale is None else float(h_scale)
    vertices = augmented.vertices
    n = vertices[0].A.shape[0]
    plant = DeltaPlant(
        h_scale=h_s, transform=np.eye(n),
        A=np.array([(v.A - np.eye(n)) / h_s for v in vertices]),
        B1=np.array([v.Bw / h_s for v in vertices]),
        C1=np.array([v.Cz for v in vertices]),
        D11=np.array([v.Dzw for v in vertices]),
        B2=vertices[0].Bu / h_s, C2=vertices[0].Cy, D12=vertices[0].Dzu, D21=vertices[0].Dyw,
    )
    return plant if transform is None else plant.transformed(transform)


def balancing_transform(dp: DeltaPlant) -> np.ndarray:
    """Diagonal T (powers of 2) from LAPACK gebal on ``|[[Â, B̂], [C, 0]]|`` of vertex 0.

    Vertex 0 (h = h0) is common to the full and the reduced polytope, so both share the coordinates.
    """
    A = dp.A[0]
    B = np.hstack([dp.B1[0], dp.B2])
    C = np.vstack([dp.C1[0], dp.C2])
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    size = n + max(m, p)
    M = np.zeros((size, size))
    M[:n, :n] = np.abs(A)
    M[:n, n:n + m] = np.abs(B)
    M[n:n + p, :n] = np.abs(C)
    _, (scale, _) = matrix_balance(M, permute=False, separate=True)
    rest = scale[n:]
    return np.diag(scale[:n] / (np.exp(np.mean(np.log(rest))) if rest.size else 1.0))


def exact_balancing_transform(dp: DeltaPlant, max_steps: int = 100) -> np.ndarray:
    """Diagonal T that balances ``[[Â, B̂], [C, 0]]`` of vertex 0 exactly, the inputs and outputs fixed.

    :func:`lpvgen.linear.balancing.two_norm_scaling` of the δ-plant: it does not depend on the
    coordinates the δ-plant is given in, where LAPACK's gebal (:func:`balancing_transform`) does, and
    the Lyapunov bound ρ, imposed in them, moved γ with them (a magnetic-levitation plant: γ_opt 4.75
    in SI, 22.6 with position and velocity in mm).
    """
    B = np.hstack([dp.B1[0], dp.B2])
    C = np.vstack([dp.C1[0], dp.C2])
    return np.diag(two_norm_scaling(dp.A[0], B, C, max_steps))


@dataclass(frozen=True, eq=False)
class SolverReport:
    """What a solver said about one SDP."""

    stage: str
    solver: str
    status: str
    objective: float | None
    iterations: int | None
    solve_time: float | None
    setup_time: float | None
    wall_time: float
    residuals: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """A JSON-ready dict."""
        return {"stage": self.stage, "solver": self.solver, "status": self.status,
                "objective": self.objective, "iterations": self.iterations,
                "solve_time": self.solve_time, "setup_time": self.setup_time,
                "wall_time": self.wall_time, "residuals": self.residuals}


#: Solver settings, measured on the pendulum (docs/synthesis.md).
SOLVER_OPTIONS: dict[str, dict] = {
    "CLARABEL": {"max_iter": 500, "tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9},
    "SCS": {"max_iters": 100000, "eps_abs": 1e-9, "eps_rel": 1e-9},
    "CVXOPT": {"kktsolver": "robust", "max_iters": 200},
    "SDPA": {},
    "MOSEK": {},
}


def run_solver(problem: "cp.Problem", solver: str, stage: str = "",
               time_limit: "float | Deadline | None" = None) -> SolverReport:
    """Solve ``problem`` with ``solver``; a solver crash or time-out becomes a status, not an exception.

    ``time_limit`` is a per-solve limit (s) or the design's :class:`Deadline` (its remainder).
    """
    import cvxpy as cp

    options = dict(SOLVER_OPTIONS.get(solver, {}))
    limit = seconds_left(time_limit)
    if limit is not None:
        if solver == "CLARABEL":
            options["time_limit"] = float(limit)
        elif solver == "SCS":
            options["time_limit_secs"] = float(limit)
    start = time.perf_counter()
    if solver not in cp.installed_solvers():
        status = "not_installed"
    elif limit is not None and limit <= 0.0:
        status = "user_limit"  # the design's time is up: do not start another solve
    else:
        log.debug("solving %s with %s", stage or "an SDP", solver)
        try:
            with warnings.catch_warnings(), interrupts.native_call(), interrupts.solver_interrupts(solver):
                warnings.simplefilter("ignore")  # "may be inaccurate": reported, verified by eigenvalues
                problem.solve(solver=solver, **options)
            status = str(problem.status)
        except cp.error.SolverError as error:
            status = f"solver_error: {str(error).splitlines()[0] if str(error) else 'failed'}"
        except Exception as error:  # noqa: BLE001 - a crash inside a solver is reported, not raised
            status = f"solver_crash: {type(error).__name__}: {error}"
    wall = time.perf_counter() - start
    stats = problem.solver_stats if problem.status is not None else None
    extra = getattr(stats, "extra_stats", None)
    residuals = {}
    for key in ("r_prim", "r_dual", "gap", "res_primal", "res_dual"):
        value = getattr(extra, key, None) if extra is not None and not isinstance(extra, dict) else \
            (extra.get(key) if isinstance(extra, dict) else None)
        if isinstance(value, int | float):
            residuals[key] = float(value)
    value = problem.value if problem.status is not None else None
    return SolverReport(
        stage=stage, solver=solver, status=status,
        objective=float(value) if isinstance(value, int | float) and np.isfinite(value) else None,
        iterations=getattr(stats, "num_iters", None) if stats else None,
        solve_time=getattr(stats, "solve_time", None) if stats else None,
        setup_time=getattr(stats, "setup_time", None) if stats else None,
        wall_time=wall, residuals=residuals,
    )


def describe_status(status: str) -> str:
    """A short, user-facing reading of a solver status."""
    if status.startswith("solver_error"):
        return "numerical failure"
    if status.startswith("solver_crash"):
        return "solver crashed (" + status.split(":", 1)[1].strip()[:80] + ")"
    return {"user_limit": "time limit reached (raise synthesis.time_limit)",
            "not_installed": "not installed", "infeasible": "infeasible",
            "infeasible_inaccurate": "infeasible (inaccurate)", "unbounded": "unbounded",
            "optimal_inaccurate": "inaccurate result that failed the eigenvalue check",
            "optimal": "result failed the eigenvalue check"}.get(status, status)


@dataclass(frozen=True)
class LmiOptions:
    """Conditioning settings of the synthesis (each measured in docs/synthesis.md).

    Attributes
    ----------
    bound : float
        ρ in ``R̂, Ŝ ⪯ ρI``, in the Lyapunov-balanced coordinates of the vertex-0 presolve. If the
        result at ρ fails the eigenvalue check, ρ/10 and then ρ/100 are tried.
    presolve_bound : float
        ρ of the first pass that defines those coordinates.
    backoff : float
        β: the back-off solve runs at ``(1 + β)γ_opt``.
    margin : float
        Strictness margin of every LMI.
    h_scale : float, optional
        δ-operator scale (s), default h_min.
    failed_bounds : tuple of (str, float)
        ``(solver, ρ)`` pairs at which this γ minimisation already failed its eigenvalue check:
        :func:`synthesise` does not solve them again (the same data give the same result). The
        design loop's retries at 10ρ and ρ/10 overlap the ρ, ρ/10, ρ/100 of its first call.
    exact_balancing : bool
        Also solve in the exactly balanced coordinates and keep the lower verified γ_opt.
    consult : tuple of str
        Other solvers whose γ minimisation in the exactly balanced coordinates competes with the
        chain's: a solver's "optimal" is not the optimum on an ill-conditioned singular problem
        (Clarabel's 0.926 against CVXOPT's 0.731 on the same magnetic-levitation LMIs, docs/synthesis.md).
    """

    bound: float = 1e5
    presolve_bound: float = 1e3
    backoff: float = DEFAULT_BACKOFF
    margin: float = 1e-8
    h_scale: float | None = None
    failed_bounds: tuple[tuple[str, float], ...] = ()
    #: Also solve in the exactly balanced coordinates (:func:`exact_balancing_transform`).
    exact_balancing: bool = True
    #: Solvers that also run the γ minimisation, in the exactly balanced coordinates only, beside each
    #: solver of the chain; the lowest verified γ_opt of all is kept (:func:`synthesise`).
    consult: tuple[str, ...] = ()


def _sym(expr: "cp.Expression") -> "cp.Expression":
    return (expr + expr.T) / 2


def vertex_lmi_constraints(dp: DeltaPlant, R: "cp.Variable", S: "cp.Variable",
                           gamma: "cp.Expression | float", margin: float) -> list:
    """Constraints (33)-(34) in δ-form at every vertex (see the module docstring)."""
    import cvxpy as cp

    mw, pz = dp.B1.shape[2], dp.C1.shape[1]
    N_R = null_space(np.hstack([dp.B2.T, dp.D12.T]))
    N_S = null_space(np.hstack([dp.C2, dp.D21]))
    h = dp.h_scale
    constraints = []
    for i in range(dp.num_vertices):
        A, B1, C1, D11 = dp.A[i], dp.B1[i], dp.C1[i], dp.D11[i]
        if N_R.shape[1] > 0:
            V = N_R.T @ np.vstack([A, C1])
            top = cp.bmat([[A @ R + R @ A.T, R @ C1.T], [C1 @ R, -gamma * np.eye(pz)]])
            cross = N_R.T @ np.vstack([B1, D11])
            lmi = cp.bmat([[N_R.T @ top @ N_R + h * V @ R @ V.T, cross], [cross.T, -gamma * np.eye(mw)]])
            constraints.append(_sym(lmi) << -margin * np.eye(lmi.shape[0]))
        if N_S.shape[1] > 0:
            V = N_S.T @ np.vstack([A.T, B1.T])
            top = cp.bmat([[A.T @ S + S @ A, S @ B1], [B1.T @ S, -gamma * np.eye(mw)]])
            cross = N_S.T @ np.vstack([C1.T, D11.T])
            lmi = cp.bmat([[N_S.T @ top @ N_S + h * V @ S @ V.T, cross], [cross.T, -gamma * np.eye(pz)]])
            constraints.append(_sym(lmi) << -margin * np.eye(lmi.shape[0]))
    return constraints


def vertex_lmi_cones(dp: DeltaPlant, builder: "ConicBuilder", R: "Variable", S: "Variable",
                     gamma: "Variable | float", margin: float) -> None:
    """Constraints (33)-(34) of :func:`vertex_lmi_constraints` as Clarabel cones (no cvxpy).

    With ``V = [Â; C1]``, ``E = [I; 0]`` and ``J = diag(0, I_pz)``, the R̂ block is
    ``N_Rᵀ(V R̂ Eᵀ + E R̂ Vᵀ + h_s V R̂ Vᵀ − γJ)N_R``: the congruence term ``L R̂ Mᵀ + M R̂ Lᵀ`` with
    ``L = N_RᵀV``, ``M = N_Rᵀ(E + h_s V/2)``; the Ŝ block likewise with ``V = [Âᵀ; B̂1ᵀ]``.
    ``builder`` is a :class:`~lpvgen.solvers.conic.ConicBuilder` or a
    :class:`~lpvgen.solvers.structured_synthesis.CongruenceBuilder` (the same calls).
    """
    mw, pz, n = dp.B1.shape[2], dp.C1.shape[1], dp.n
    N_R = null_space(np.hstack([dp.B2.T, dp.D12.T]))
    N_S = null_space(np.hstack([dp.C2, dp.D21]))
    for i in range(dp.num_vertices):
        A, B1, C1, D11 = dp.A[i], dp.B1[i], dp.C1[i], dp.D11[i]
        sides = ((R, N_R, np.vstack([A, C1]), np.vstack([B1, D11]), pz, mw),
                 (S, N_S, np.vstack([A.T, B1.T]), np.vstack([C1.T, D11.T]), mw, pz))
        for variable, N, V, cross_data, inner, outer in sides:
            if N.shape[1] == 0:
                continue
            k = N.shape[1]
            size = k + outer
            E = np.vstack([np.eye(n), np.zeros((inner, n))])
            L = np.zeros((size, n))
            M = np.zeros((size, n))
            L[:k] = N.T @ V
            M[:k] = N.T @ (E + 0.5 * dp.h_scale * V)
            gamma_part = np.zeros((size, size))
            gamma_part[:k, :k] = -N[n:].T @ N[n:]
            gamma_part[k:, k:] = -np.eye(outer)
            constant = np.zeros((size, size))
            constant[:k, k:] = N.T @ cross_data
            constant[k:, :k] = constant[:k, k:].T
            terms = [builder.congruence(variable, L, M)]
            if isinstance(gamma, float | int):
                constant = constant + gamma * gamma_part
            else:
                terms.append(builder.scalar_times(gamma, gamma_part))
            builder.lmi(constant, terms, margin)


def _coupling_and_bound_cones(builder: "ConicBuilder", R: "Variable", S: "Variable", bound: float,
                              G: np.ndarray | None, t: "Variable | None" = None) -> None:
    """``[[R̂, tI], [tI, Ŝ]] ⪰ 0`` (t = 1 unless given) and the bounds of :func:`_bound_constraints`."""
    congruence, scalar_times = builder.congruence, builder.scalar_times
    n = R.shape[0]
    eye, zero = np.eye(n), np.zeros((n, n))
    first, second = np.vstack([eye, zero]), np.vstack([zero, eye])
    off_diagonal = np.block([[zero, eye], [eye, zero]])
    terms = [congruence(R, -first, 0.5 * first), congruence(S, -second, 0.5 * second)]
    if t is None:
        builder.lmi(-off_diagonal, terms)
    else:
        builder.lmi(np.zeros((2 * n, 2 * n)), terms + [scalar_times(t, -off_diagonal)])
    G = np.eye(n) if G is None else G
    G_inv_T = np.linalg.inv(G).T
    builder.lmi(-bound * eye, [congruence(R, G, 0.5 * G)])
    builder.lmi(-bound * eye, [congruence(S, G_inv_T, 0.5 * G_inv_T)])


def gamma_conic(dp: DeltaPlant, bound: float, margin: float, G: np.ndarray | None = None, builder=None
                ) -> "tuple[ConicProblem, Variable, Variable, Variable]":
    """The γ-minimisation SDP of :func:`gamma_problem` in Clarabel's form: ``(problem, R̂, Ŝ, γ)``.

    ``builder`` (default a new :class:`~lpvgen.solvers.conic.ConicBuilder`) may be a
    :class:`~lpvgen.solvers.structured_synthesis.CongruenceBuilder`: the same SDP for CVXOPT's normal
    equations.
    """
    from lpvgen.solvers.conic import ConicBuilder

    builder = builder or ConicBuilder()
    gamma = builder.scalar()  # first, as cvxpy orders them: Clarabel's path then matches cvxpy's
    R, S = builder.symmetric(dp.n), builder.symmetric(dp.n)
    vertex_lmi_cones(dp, builder, R, S, gamma, margin)
    _coupling_and_bound_cones(builder, R, S, bound, G)
    return builder.problem([(gamma, 1.0)]), R, S, gamma


def backoff_conic(dp: DeltaPlant, gamma_target: float, bound: float, margin: float,
                  G: np.ndarray | None = None, builder=None
                  ) -> "tuple[ConicProblem, Variable, Variable, Variable]":
    """The back-off SDP (max t at a fixed γ) in Clarabel's form: ``(problem, R̂, Ŝ, t)``.

    ``builder`` as in :func:`gamma_conic`.
    """
    from lpvgen.solvers.conic import ConicBuilder

    builder = builder or ConicBuilder()
    t = builder.scalar()
    R, S = builder.symmetric(dp.n), builder.symmetric(dp.n)
    vertex_lmi_cones(dp, builder, R, S, float(gamma_target), margin)
    _coupling_and_bound_cones(builder, R, S, bound, G, t)
    builder.at_least(t, 1.0)
    return builder.problem([(t, -1.0)]), R, S, t


#: Solvers lpvgen drives directly through their own API (conic data built by lpvgen.solvers.conic), not cvxpy.
DIRECT_SOLVERS = ("CLARABEL",)
#: CVXOPT on the structured normal equations of the synthesis SDPs (lpvgen.solvers.structured_synthesis). The
#: design puts it first in the chain when R̂ and Ŝ have more than :data:`STRUCTURED_ABOVE` unknowns.
STRUCTURED_SOLVER = "CVXOPT-NE"
#: Unknowns of R̂ and Ŝ (n(n + 1) at augmented order n) above which the synthesis SDPs go to
#: :data:`STRUCTURED_SOLVER` first: from augmented order 14 on. γ-minimisation wall times, Clarabel
#: against CVXOPT-NE (``benchmarks/synthesis_solvers.py``, docs/synthesis.md "CVXOPT-NE"): augmented order
#: 10: 0.17 s / 0.42 s; 14: 0.60 s / 0.45 s; 18: 2.37 s / 1.00 s; 26: 25.6 s / 4.0 s; 34: Clarabel's
#: NumericalError / 11.0 s; CVXOPT-NE's γ the lower one at every order. CVXOPT cannot be stopped by
#: ``synthesis.time_limit`` within a solve (at most 100 iterations; the next solve does not start).
STRUCTURED_ABOVE = 200


def sdp_solver_for(solver: str) -> str:
    """The solver of the reconstruction SDPs after a synthesis by ``solver`` (CVXOPT-NE: CLARABEL)."""
    return "CLARABEL" if solver == STRUCTURED_SOLVER else solver


def _builder_for(solver: str):
    """The SDP builder of a direct solver: CVXOPT-NE's factors, or None (Clarabel's conic data)."""
    if solver != STRUCTURED_SOLVER:
        return None
    from lpvgen.solvers.structured_synthesis import CongruenceBuilder

    return CongruenceBuilder()


def run_conic(problem: "ConicProblem", stage: str = "", time_limit: "float | Deadline | None" = None,
              dense_first: bool = False) -> "tuple[ConicResult | None, SolverReport]":
    """Solve ``problem`` with Clarabel directly, or a StructuredProblem with CVXOPT-NE.

    With ``dense_first``, a small problem goes to :mod:`lpvgen.solvers.dense_sdp` first and to Clarabel only
    if that finds no solution (:func:`lpvgen.solvers.dense_sdp.solve_or_clarabel`; the report names the
    solver whose point it is). The report reads as :func:`run_solver`'s.

    The result is None when the design's time was already up (status ``user_limit``, no solve).
    """
    from lpvgen.solvers.conic import solve
    from lpvgen.solvers.structured_synthesis import StructuredProblem

    structured = isinstance(problem, StructuredProblem)
    name = STRUCTURED_SOLVER if structured else "CLARABEL"
    limit = seconds_left(time_limit)
    if limit is not None and limit <= 0.0:
        return None, SolverReport(stage, name, "user_limit", None, None, None, None, 0.0)
    log.debug("solving %s with %s (direct)", stage or "an SDP", name)
    if structured:
        result = problem.solve()
    elif dense_first:
        from lpvgen.solvers.dense_sdp import solve_or_clarabel

        result, name = solve_or_clarabel(problem, SOLVER_OPTIONS["CLARABEL"], limit)
    else:
        result = solve(problem, SOLVER_OPTIONS["CLARABEL"], limit)
    objective = result.objective if result.objective is not None and np.isfinite(result.objective) else None
    return result, SolverReport(stage=stage, solver=name, status=result.status, objective=objective,
                                iterations=result.iterations, solve_time=result.solve_time, setup_time=None,
                                wall_time=result.wall_time, residuals=result.residuals)


#: The coupling (35) is non-strict; its Jacobi-scaled smallest eigenvalue may be this far below 0.
COUPLING_TOLERANCE = 1e-7


def _positive_definite(matrix: np.ndarray | None) -> bool:
    if matrix is None or not np.all(np.isfinite(matrix)):
        return False
    return bool(np.linalg.eigvalsh((matrix + matrix.T) / 2)[0] > 0.0)


def verified_gamma(dp: DeltaPlant, R_hat: np.ndarray, S_hat: np.ndarray, gamma_hint: float) -> float:
    """The smallest γ for which R̂, Ŝ satisfy (33)-(35) at every vertex, checked by eigenvalues.

    Returns ``inf`` if the coupling (35) fails or no γ works.
    """
    n = R_hat.shape[0]
    coupling = np.block([[R_hat, np.eye(n)], [np.eye(n), S_hat]])
    if not np.all(np.isfinite(coupling)) or -scaled_max_eigenvalue(-coupling) < -COUPLING_TOLERANCE:
        return float("inf")
    # One eigen-decomposition per vertex LMI: the largest eigenvalue of the block diagonal is the
    # largest over its blocks, and the Jacobi scaling is per row, so this is the same number in O(r).
    # The LMIs are affine in γ: built once at γ = 0 and 1, each bisection step is L₀ − γ(L₀ − L₁).
    at_zero = projected_lmis(dp, R_hat, S_hat, 0.0)
    slopes = [L0 - L1 for L0, L1 in zip(at_zero, projected_lmis(dp, R_hat, S_hat, 1.0), strict=True)]
    return smallest_gamma(lambda g: [L0 - g * G for L0, G in zip(at_zero, slopes, strict=True)],
                          max(gamma_hint, 1e-6), tolerance=1e-10, estimate=blocks_threshold(at_zero, slopes))


def _bound_constraints(R: "cp.Variable", S: "cp.Variable", bound: float, G: np.ndarray | None) -> list:
    """``G R Gᵀ ⪯ ρI`` and ``G⁻ᵀ S G⁻¹ ⪯ ρI``: the bound in the reference coordinates ``x = G x̃``."""
    eye = np.eye(R.shape[0])
    if G is None:
        return [R << bound * eye, S << bound * eye]
    G_inv = np.linalg.inv(G)
    return [_sym(G @ R @ G.T) << bound * eye, _sym(G_inv.T @ S @ G_inv) << bound * eye]


def gamma_problem(dp: DeltaPlant, bound: float, margin: float, G: np.ndarray | None = None
                  ) -> "tuple[cp.Problem, cp.Variable, cp.Variable, cp.Variable]":
    """The γ-minimisation SDP (33)-(35) with the bound ρ: ``(problem, R̂, Ŝ, γ)``."""
    import cvxpy as cp

    R, S, gamma = _cvxpy_variables(dp.n)
    constraints = vertex_lmi_constraints(dp, R, S, gamma, margin)
    constraints += [_sym(cp.bmat([[R, np.eye(dp.n)], [np.eye(dp.n), S]])) >> 0]
    constraints += _bound_constraints(R, S, bound, G)
    return cp.Problem(cp.Minimize(gamma), constraints), R, S, gamma


def _cvxpy_variables(n: int) -> "tuple[cp.Variable, cp.Variable, cp.Variable]":
    """R̂, Ŝ (symmetric n×n) and one scalar, as cvxpy variables."""
    import cvxpy as cp

    return cp.Variable((n, n), symmetric=True), cp.Variable((n, n), symmetric=True), cp.Variable()


def minimise_gamma(dp: DeltaPlant, bound: float, margin: float, solver: str, stage: str,
                   time_limit: float | None, G: np.ndarray | None = None
                   ) -> tuple[float, np.ndarray | None, np.ndarray | None, SolverReport]:
    """Minimise γ over (R̂, Ŝ) ⪯ ``bound``·I at every vertex of ``dp``: (γ, R̂, Ŝ, report), by ``solver``."""
    if solver in DIRECT_SOLVERS or solver == STRUCTURED_SOLVER:
        conic, R_var, S_var, gamma_var = gamma_conic(dp, bound, margin, G, _builder_for(solver))
        result, report = run_conic(conic, stage, time_limit)
        if result is None or result.x is None:
            return float("nan"), None, None, report
        return float(gamma_var.value(result.x)[0, 0]), R_var.value(result.x), S_var.value(result.x), report
    problem, R, S, gamma = gamma_problem(dp, bound, margin, G)
    report = run_solver(problem, solver, stage, time_limit)
    if R.value is None or gamma.value is None:
        return float("nan"), None, None, report
    return float(gamma.value), R.value, S.value, report


def backoff_solve(dp: DeltaPlant, gamma_target: float, bound: float, margin: float, solver: str,
                  time_limit: float | None, G: np.ndarray | None = None
                  ) -> tuple[np.ndarray | None, np.ndarray | None, float, SolverReport]:
    """The back-off solve at ``gamma_target``: maximise t in [[R̂, tI], [tI, Ŝ]] ⪰ 0, (R̂, Ŝ, t, report)."""
    if solver in DIRECT_SOLVERS or solver == STRUCTURED_SOLVER:
        conic, R_var, S_var, t_var = backoff_conic(dp, gamma_target, bound, margin, G, _builder_for(solver))
        result, report = run_conic(conic, "backoff", time_limit)
        if result is None or result.x is None:
            return None, None, float("nan"), report
        return R_var.value(result.x), S_var.value(result.x), float(t_var.value(result.x)[0, 0]), report
    import cvxpy as cp

    R, S, t = _cvxpy_variables(dp.n)
    eye = np.eye(dp.n)
    constraints = vertex_lmi_constraints(dp, R, S, gamma_target, margin)
    constraints += [_sym(cp.bmat([[R, t * eye], [t * eye, S]])) >> 0, t >= 1.0]
    constraints += _bound_constraints(R, S, bound, G)
    report = run_solver(cp.Problem(cp.Maximize(t), constraints), solver, "backoff", time_limit)
    if R.value is None or t.value is None:
        return None, None, float("nan"), report
    return R.value, S.value, float(t.value), report


#: A γ-minimisation pair verifies when its checked γ is at most this far above the reported γ.
VERIFY_TOLERANCE = 1e-3


def _verifies(checked: float, gamma: float) -> bool:
    return bool(np.isfinite(checked) and checked <= gamma * (1 + VERIFY_TOLERANCE) + 1e-9)


@dataclass(frozen=True, eq=False)
class LmiSolution:
    """Result of the γ minimisation and the back-off (in the reconstruction coordinates).

    Attributes
    ----------
    gamma_opt : float
        γ_opt reported by the solver of the γ minimisation.
    gamma_opt_verified : float
        The smallest γ its R̂, Ŝ satisfy, recomputed by eigenvalues (>= γ_opt up to tolerance).
    gamma_backoff : float
        γ at which the returned pair is feasible (the back-off level).
    coupling_margin : float
        t of the back-off solve.
    R_hat, S_hat : ndarray
        The Lyapunov pair, balanced: ``R̂ = Ŝ = Σ`` (diagonal) in ``delta_plant`` coordinates.
    delta_plant : DeltaPlant
        The δ-form plant in the coordinates of R̂, Ŝ.
    reports : tuple of SolverReport
        Every solve, with stage names.
    solver : str
        The solver whose results were used.
    bound : float
        The bound ρ actually used (``options.bound`` or a step down from it).
    gamma_status : str
        The solver status of the γ minimisation whose pair was kept.
    """

    gamma_opt: float
    gamma_opt_verified: float
    gamma_backoff: float
    coupling_margin: float
    R_hat: np.ndarray
    S_hat: np.ndarray
    delta_plant: DeltaPlant
    reports: tuple[SolverReport, ...]
    solver: str
    bound: float
    #: The solver status of the γ minimisation whose pair was kept.
    gamma_status: str = "optimal"
    #: The coordinates it was solved in: ``"lapack"`` or ``"exact"`` (:func:`exact_balancing_transform`).
    balancing: str = "lapack"


#: The stage-name suffix of the solves in exactly balanced coordinates (:func:`exact_balancing_transform`).
EXACT_BALANCING = " (exact balancing)"
#: The stage-name suffix of the γ stages after a second presolve round (:func:`_gamma_stages`).
SECOND_PRESOLVE = " (second presolve)"


@dataclass(frozen=True)
class _GammaStage:
    """A verified γ minimisation: γ_opt, its eigenvalue check, the pair, its coordinates, ρ, the report."""

    gamma: float
    checked: float
    R: np.ndarray
    S: np.ndarray
    dp: DeltaPlant
    bound: float
    report: SolverReport
    solver: str = ""

    def __iter__(self):
        return iter((self.gamma, self.checked, self.R, self.S, self.dp, self.bound, self.report))


def _presolved(dp_base: DeltaPlant, solver: str, options: LmiOptions, time_limit, suffix: str,
               reports: list) -> "DeltaPlant | str":
    """``dp_base`` in the coordinates that balance the presolve's Lyapunov pair, or why there is none."""
    # The presolve uses vertex 0 (h = h0) only: it is common to the full and the reduced polytope,
    # so both get the same coordinates and the same bound set (reduced γ <= full γ structurally).
    # If its bound is too tight (large γ needs large R̂, Ŝ), it is relaxed ×100, twice at most.
    for presolve_bound in (options.presolve_bound, 1e2 * options.presolve_bound,
                           1e4 * options.presolve_bound):
        gamma0, R0, S0, report = minimise_gamma(dp_base.vertex_subset([0]), presolve_bound, options.margin,
                                                 solver, "presolve" + suffix, time_limit)
        reports.append(report)
        found = _positive_definite(R0) and _positive_definite(S0)
        if found or not report.status.startswith("infeasible"):
            break
    # The presolve pair only defines the balancing coordinates: it must be positive definite.
    if not (_positive_definite(R0) and _positive_definite(S0)):
        log.info("synthesis presolve%s with %s failed (%s)", suffix, solver, report.status)
        return f"{solver} {describe_status(report.status)}"
    T, _ = balancing_similarity(R0, S0)
    return dp_base.transformed(T)


def _gamma_stages(dp_base: DeltaPlant, solver: str, options: LmiOptions, time_limit, suffix: str,
                  reports: list, failed_bounds: list, rounds: int = 1) -> "list[_GammaStage | str]":
    """The γ stages of presolve rounds 1 to ``rounds``: one entry each, a verified result or why none.

    Each round: the presolve, its balancing, then the γ minimisation at ρ, ρ/10, ρ/100 in those
    coordinates.

    Round 2 presolves again in the coordinates of round 1, which then depend less on ``dp_base`` (the
    pendulum: γ_opt 1.15690 after one round, 1.1559 after two); it continues from round 1's coordinates
    rather than solving round 1's presolve again. Appends every report (stages ``presolve`` and
    ``gamma``, with ``suffix`` and, from round 2, :data:`SECOND_PRESOLVE`) and every failed
    ``(solver, ρ)``. A failed presolve ends the rounds.
    """
    stages: list[_GammaStage | str] = []
    dp = dp_base
    for count in range(1, rounds + 1):
        name = suffix + (SECOND_PRESOLVE if count == 2 else "")
        dp = _presolved(dp, solver, options, time_limit, name, reports)
        if isinstance(dp, str):
            return stages + [dp]
        stages.append(_minimised_gamma(dp, solver, options, time_limit, name, reports, failed_bounds))
    return stages


def _minimised_gamma(dp: DeltaPlant, solver: str, options: LmiOptions, time_limit, suffix: str,
                     reports: list, failed_bounds: list) -> "_GammaStage | str":
    """The γ minimisation at ρ, ρ/10, ρ/100 in ``dp``'s coordinates: the first verified result, or why not."""
    status = "not solved again (failed before at these bounds)"
    for bound in (options.bound, options.bound / 10.0, options.bound / 100.0):
        if any(name == solver and np.isclose(bound, failed, rtol=1e-9, atol=0.0)
               for name, failed in options.failed_bounds):
            log.info("γ minimisation with %s at bound %.3g failed before: not solved again", solver, bound)
            continue
        gamma, R, S, report = minimise_gamma(dp, bound, options.margin, solver, "gamma" + suffix, time_limit)
        reports.append(report)
        checked = verified_gamma(dp, R, S, gamma) if R is not None else float("inf")
        if _verifies(checked, gamma):
            return _GammaStage(gamma, checked, R, S, dp, bound, report, solver)
        status = describe_status(report.status)
        failed_bounds.append((solver, bound))
        log.info("γ minimisation%s with %s at bound %.3g not verified (%s, γ=%s, verified %s)", suffix,
                 solver, bound, report.status, gamma, checked)
    return f"{solver} {status}"


def _consulted_stages(base: tuple[str, DeltaPlant], solver: str, options: LmiOptions, time_limit,
                      reports: list, failed_bounds: list) -> list[_GammaStage]:
    """A consulted solver's verified γ stages, after one presolve round and after two.

    Both always run, so that which one wins does not depend on a solver's luck in one unit set: on the
    magnetic-levitation plant CVXOPT-NE reached 0.722 after one round and 0.689 after two in every
    unit set, but in one unit set it stopped with "float division by zero" at ρ after one round.
    """
    suffix, dp = base
    stages = _gamma_stages(dp, solver, options, time_limit, suffix, reports, failed_bounds, rounds=2)
    return [stage for stage in stages if not isinstance(stage, str)]


def synthesise(augmented: AugmentedPlant, solvers: tuple[str, ...] = ("CLARABEL",),
               options: LmiOptions | None = None, time_limit: float | None = None) -> LmiSolution:
    """γ minimisation then back-off, in scaled δ-form, with solver fallback.

    Each solver in ``solvers`` is tried in turn; its result is used only if the returned pair passes
    the eigenvalue check. A solver status other than optimal is logged, not trusted either way.

    Raises
    ------
    LmiFailedError
        If no solver produced a verified pair (the message names each solver and its status); its
        ``failed_bounds`` are the ``(solver, ρ)`` pairs that failed the check, to pass on in
        :attr:`LmiOptions.failed_bounds`.
    """
    options = options or LmiOptions()
    delta = delta_form(augmented, options.h_scale)
    # Two diagonal balancings of the same plant: LAPACK's (the coordinates the published numbers were
    # made in) and the exact one, which does not depend on the user's state units. The γ minimisation
    # runs in both and the lower verified γ_opt is kept (the first on a tie); CVXOPT-NE, for the large
    # plants, runs in the exact one only (its γ stage is most of a large design's time), and so does
    # every consulted solver.
    bases = [("", delta.transformed(balancing_transform(delta)))]
    if options.exact_balancing:
        bases.append((EXACT_BALANCING, delta.transformed(exact_balancing_transform(delta))))
    reports: list[SolverReport] = []
    failures = []
    failed_bounds: list[tuple[str, float]] = []
    consulted = None
    for solver in solvers:
        stages, problems = [], []
        # Clarabel's γ stages are cheap (0.07 s on the pendulum): also after a second presolve round
        rounds = 2 if solver in DIRECT_SOLVERS else 1
        for suffix, dp_base in bases[-1:] if solver == STRUCTURED_SOLVER else bases:
            for stage in _gamma_stages(dp_base, solver, options, time_limit, suffix, reports, failed_bounds,
                                       rounds):
                (problems if isinstance(stage, str) else stages).append(stage)
        if consulted is None:  # once: the same problem in coordinates that do not depend on the units
            consulted = [stage for other in options.consult if other not in solvers[:1]
                         for stage in _consulted_stages(bases[-1], other, options, time_limit, reports,
                                                        failed_bounds)]
        stages += consulted
        if not stages:
            failures.append(problems[0])
            continue
        best = min(stages, key=lambda s: s.checked)  # min keeps the first of equal values
        gamma, checked, R, S, dp, bound, report = best
        solver = best.solver
        balancing = "exact" if EXACT_BALANCING in report.stage else "lapack"
        log.info("γ_opt = %.6g with %s (%s), verified %.6g", gamma, solver, report.status, checked)
        gamma_b, t = checked, 1.0
        if options.backoff > 0.0:
            target = max(gamma, checked) * (1.0 + options.backoff)
            # the back-off is a feasibility problem at a larger γ: when the γ minimisation's solver fails
            # it (CVXOPT-NE stops "unknown" on the magnetic-levitation plant), the other solvers try
            for backoff_solver in dict.fromkeys((solver, *solvers[:1], *options.consult)):
                R_b, S_b, t_b, report_b = backoff_solve(dp, target, bound, options.margin, backoff_solver,
                                                        time_limit)
                reports.append(report_b)
                checked_b = verified_gamma(dp, R_b, S_b, target) if R_b is not None else float("inf")
                # the γ minimisation's tolerance: CVXOPT-NE's back-off pair of the order-16 random plant
                # verified above target·(1 + 1e-6), the former test, and below target·(1 + 1e-3)
                if _verifies(checked_b, target):
                    R, S, gamma_b, t = R_b, S_b, checked_b, t_b
                    break
                log.info("back-off with %s not verified (%s)", backoff_solver, report_b.status)
            else:
                log.info("no back-off verified; keeping the γ_opt pair")
        T3, sigma = balancing_similarity(R, S)
        dp_final = dp.transformed(T3)
        return LmiSolution(gamma, checked, gamma_b, t, np.diag(sigma), np.diag(sigma), dp_final,
                           tuple(reports), solver, bound, report.status, balancing)
    raise LmiFailedError("no verified solution of the synthesis LMIs (" + "; ".join(failures)
                         + "); relax the weights or the period range, or try another synthesis.solver",
                         tuple(failed_bounds))


def lmi_margin(dp: DeltaPlant, R_hat: np.ndarray, S_hat: np.ndarray, gamma: float) -> float:
    """Largest Jacobi-scaled eigenvalue over all vertex LMIs at γ (negative means satisfied)."""
    return max(scaled_max_eigenvalue(m) for m in projected_lmis(dp, R_hat, S_hat, gamma))
