"""Semidefinite programs in Clarabel's standard form, built in numpy and solved without cvxpy.

Clarabel solves ``min qᵀx`` subject to ``A x + s = b``, ``s ∈ K`` (no quadratic term here), with
K a product of zero, nonnegative and PSD-triangle cones. A PSD-triangle cone of order d holds
``svec(M)``: the upper triangle of the symmetric M column by column, ``(0,0), (0,1), (1,1), (0,2),
…``, off-diagonal entries times √2 (so that ``svec(M)ᵀsvec(N) = trace(MN)``).

lpvgen's SDPs are LMIs affine in symmetric or general matrix variables and scalars. An LMI
``F(x) = F₀ + Σ_k x_k F_k ≺ −margin·I`` becomes the cone block ``s = svec(−F(x) − margin·I) ⪰ 0``:
its rows of A are ``svec(F_k)``, its b is ``svec(−F₀ − margin·I)``. The coefficient matrices of
all the entries of a variable are computed at once (einsum), never one entry at a time.

The assembled data (:class:`ConicProblem`: A, b, the cones) and the result (:class:`ConicResult`:
x, s, z, status, the solver's own time and iterations) are plain values, so a caller can check a
solution or an infeasibility certificate on the very data the solver saw.
"""

import logging
import time
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from lpvgen.runtime import interrupts

log = logging.getLogger(__name__)

#: Clarabel's status names, read as cvxpy reads them (so solver reports mean the same on both paths).
STATUS = {
    "Solved": "optimal", "AlmostSolved": "optimal_inaccurate",
    "PrimalInfeasible": "infeasible", "AlmostPrimalInfeasible": "infeasible_inaccurate",
    "DualInfeasible": "unbounded", "AlmostDualInfeasible": "unbounded_inaccurate",
    "MaxIterations": "user_limit", "MaxTime": "user_limit",
}
#: Statuses with a primal point (cvxpy's ``SOLUTION_PRESENT``).
WITH_SOLUTION = ("optimal", "optimal_inaccurate", "user_limit")


@dataclass(frozen=True)
class Variable:
    """A block of the decision vector x.

    Attributes
    ----------
    offset : int
        Index of its first entry in x.
    shape : tuple of int
        ``(n, n)`` for a symmetric matrix, ``(rows, cols)`` for a general one, ``(1, 1)`` for a scalar.
    symmetric : bool
        A symmetric matrix is stored by its upper triangle, row by row (``np.triu_indices``).
    """

    offset: int
    shape: tuple[int, int]
    symmetric: bool

    @property
    def size(self) -> int:
        """Number of entries of x it takes."""
        rows, cols = self.shape
        return rows * (rows + 1) // 2 if self.symmetric else rows * cols

    @property
    def columns(self) -> slice:
        """Its entries of x."""
        return slice(self.offset, self.offset + self.size)

    def value(self, x: np.ndarray) -> np.ndarray:
        """The matrix (shape ``shape``) of this variable in the point x."""
        entries = np.asarray(x[self.columns], dtype=float)
        if not self.symmetric:
            return entries.reshape(self.shape)
        n = self.shape[0]
        rows, cols = np.triu_indices(n)
        matrix = np.zeros((n, n))
        matrix[rows, cols] = entries
        matrix[cols, rows] = entries
        return matrix


def svec_indices(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of Clarabel's svec order: upper triangle, column by column."""
    cols, rows = np.tril_indices(size)  # the lower triangle row by row is the upper one column by column
    return rows, cols


def svec(matrix: np.ndarray) -> np.ndarray:
    """``svec`` of a symmetric matrix (or of each matrix of a stack), with the √2 off-diagonal scaling."""
    rows, cols = svec_indices(matrix.shape[-1])
    return matrix[..., rows, cols] * np.where(rows == cols, 1.0, np.sqrt(2.0))


def smat(vector: np.ndarray) -> np.ndarray:
    """The symmetric matrix of an svec vector (the inverse of :func:`svec`), or of each vector of a stack."""
    vector = np.asarray(vector)
    size = int(round((np.sqrt(8 * vector.shape[-1] + 1) - 1) / 2))
    rows, cols = svec_indices(size)
    entries = vector * np.where(rows == cols, 1.0, np.sqrt(0.5))
    matrix = np.zeros(vector.shape[:-1] + (size, size))
    matrix[..., rows, cols] = entries
    matrix[..., cols, rows] = entries
    return matrix


def congruence(variable: Variable, left: np.ndarray, right: np.ndarray) -> tuple[Variable, np.ndarray]:
    """The term ``X ↦ L X Rᵀ + R X Lᵀ`` of an LMI of order m, as svec rows per entry of X.

    ``left`` is (m, rows of X) and ``right`` (m, columns of X). For a symmetric X the entry
    ``x_jk`` (j < k) stands for ``X_jk = X_kj``. Returns ``(variable, coefficients)`` with
    coefficients of shape ``(variable.size, m(m+1)/2)``.
    """
    rows, cols = svec_indices(left.shape[0])
    # svec row (a, b) of L E_jk Rᵀ + R E_kj Lᵀ, E_jk = e_j e_kᵀ: L[a, j]R[b, k] + R[a, k]L[b, j]
    coefficients = (np.einsum("rj,rk->jkr", left[rows], right[cols])
                    + np.einsum("rj,rk->jkr", left[cols], right[rows]))
    if variable.symmetric:
        j, k = np.triu_indices(variable.shape[0])
        stacked = coefficients[j, k]
        off = j != k
        stacked[off] += coefficients[k[off], j[off]]
    else:
        stacked = coefficients.reshape(variable.size, -1)
    return variable, stacked * np.where(rows == cols, 1.0, np.sqrt(2.0))[None, :]


def scalar_times(variable: Variable, matrix: np.ndarray) -> tuple[Variable, np.ndarray]:
    """The term ``v · M`` of a scalar variable v and a symmetric M, as svec rows."""
    return variable, svec((matrix + matrix.T) / 2)[None, :]


def stacked_coefficients(variable: Variable, matrices: np.ndarray) -> tuple[Variable, np.ndarray]:
    """A term given by one symmetric coefficient matrix per entry of the variable (shape (size, m, m))."""
    return variable, svec(matrices)


@dataclass(frozen=True, eq=False)
class ConicProblem:
    """``min qᵀx`` subject to ``A x + s = b``, ``s ∈ K`` (Clarabel's standard form, P = 0).

    Attributes
    ----------
    q : ndarray
        Objective, one entry per entry of x.
    A : scipy.sparse.csc_matrix
        Constraint matrix.
    b : ndarray
        Right-hand side.
    cones : tuple of (str, int)
        The cone of each block of rows, in order: ``("zero", k)``, ``("nonnegative", k)`` or
        ``("psd", d)`` (d the matrix order; the block has d(d+1)/2 rows, in svec order).
    """

    q: np.ndarray
    A: sparse.csc_matrix
    b: np.ndarray
    cones: tuple[tuple[str, int], ...]

    @property
    def cone_rows(self) -> tuple[int, ...]:
        """Number of rows of each cone block."""
        return tuple(dim * (dim + 1) // 2 if kind == "psd" else dim for kind, dim in self.cones)


@dataclass(frozen=True, eq=False)
class ConicResult:
    """What Clarabel returned for a :class:`ConicProblem`.

    Attributes
    ----------
    status : str
        The status in cvxpy's words (``"optimal"``, ``"infeasible"``, ``"user_limit"``,
        ``"solver_error: …"``; see :data:`STATUS`).
    x, s, z : ndarray or None
        Primal point, slacks, dual variables (None when the solver returned none).
    objective : float or None
        ``qᵀx`` at the returned point.
    iterations : int or None
        Interior-point iterations.
    solve_time : float or None
        The solve time Clarabel reports (s).
    wall_time : float
        Wall time of the call, setup included (s).
    residuals : dict
        Clarabel's primal and dual residuals (``r_prim``, ``r_dual``).
    """

    status: str
    x: np.ndarray | None
    s: np.ndarray | None
    z: np.ndarray | None
    objective: float | None
    iterations: int | None
    solve_time: float | None
    wall_time: float
    residuals: dict


class ConicBuilder:
    """Collects variables and constraints, then assembles a :class:`ConicProblem`."""

    def __init__(self) -> None:
        self._count = 0
        self._blocks: list[tuple[str, int, list[tuple[Variable, np.ndarray]], np.ndarray]] = []

    def _variable(self, shape: tuple[int, int], symmetric: bool) -> Variable:
        variable = Variable(self._count, shape, symmetric)
        self._count += variable.size
        return variable

    def symmetric(self, n: int) -> Variable:
        """A new symmetric n×n matrix variable."""
        return self._variable((n, n), True)

    def matrix(self, rows: int, cols: int) -> Variable:
        """A new general rows×cols matrix variable."""
        return self._variable((rows, cols), False)

    def scalar(self) -> Variable:
        """A new scalar variable."""
        return self._variable((1, 1), False)

    @staticmethod
    def congruence(variable: Variable, left: np.ndarray, right: np.ndarray) -> tuple[Variable, np.ndarray]:
        """:func:`congruence`, as a term of this builder's LMIs."""
        return congruence(variable, left, right)

    @staticmethod
    def scalar_times(variable: Variable, matrix: np.ndarray) -> tuple[Variable, np.ndarray]:
        """:func:`scalar_times`, as a term of this builder's LMIs."""
        return scalar_times(variable, matrix)

    def lmi(self, constant: np.ndarray, terms: list[tuple[Variable, np.ndarray]],
            margin: float = 0.0) -> None:
        """Add ``F₀ + Σ terms ⪯ −margin·I`` (terms from :func:`congruence`, :func:`scalar_times`)."""
        size = constant.shape[0]
        offset = svec(margin * np.eye(size) + (constant + constant.T) / 2)
        self._blocks.append(("psd", size, list(terms), -offset))

    def at_least(self, variable: Variable, value: float) -> None:
        """The scalar ``variable >= value``."""
        self._blocks.append(("nonnegative", 1, [(variable, -np.ones((1, 1)))], np.array([-float(value)])))

    def at_most(self, variable: Variable, value: float) -> None:
        """The scalar ``variable <= value``."""
        self._blocks.append(("nonnegative", 1, [(variable, np.ones((1, 1)))], np.array([float(value)])))

    def problem(self, objective: list[tuple[Variable, float]]) -> ConicProblem:
        """The assembled problem minimising ``Σ c·v`` over the scalar variables given."""
        q = np.zeros(self._count)
        for variable, weight in objective:
            q[variable.offset] += weight
        rows, cols, data, b, cones, start = [], [], [], [], [], 0
        for kind, dim, terms, rhs in self._blocks:
            for variable, coefficients in terms:
                entry, row = np.nonzero(coefficients)
                rows.append(row + start)
                cols.append(entry + variable.offset)
                data.append(coefficients[entry, row])
            b.append(rhs)
            cones.append((kind, dim))
            start += len(rhs)
        A = sparse.coo_matrix((np.concatenate(data) if data else np.zeros(0),
                               (np.concatenate(rows) if rows else np.zeros(0, int),
                                np.concatenate(cols) if cols else np.zeros(0, int))),
                              shape=(start, self._count)).tocsc()
        return ConicProblem(q, A, np.concatenate(b) if b else np.zeros(0), tuple(cones))


def solve(problem: ConicProblem, settings: dict, time_limit: float | None = None) -> ConicResult:
    """Solve with ``clarabel.DefaultSolver``; a crash becomes a status, not an exception.

    Parameters
    ----------
    problem : ConicProblem
        The data.
    settings : dict
        Clarabel settings by name (e.g. ``max_iter``, ``tol_gap_rel``); ``verbose`` is off.
    time_limit : float, optional
        Clarabel's ``time_limit`` (s).
    """
    import clarabel

    start = time.perf_counter()
    options = clarabel.DefaultSettings()
    options.verbose = False
    for name, value in settings.items():
        setattr(options, name, value)
    if time_limit is not None:
        options.time_limit = float(time_limit)
    kinds = {"zero": clarabel.ZeroConeT, "nonnegative": clarabel.NonnegativeConeT,
             "psd": clarabel.PSDTriangleConeT}
    cones = [kinds[kind](dim) for kind, dim in problem.cones]
    P = sparse.csc_matrix((len(problem.q), len(problem.q)))
    try:
        with interrupts.native_call():
            solution = clarabel.DefaultSolver(P, problem.q, problem.A, problem.b, cones, options).solve()
    except Exception as error:  # noqa: BLE001 - a crash inside the solver is reported, not raised
        return ConicResult(f"solver_crash: {type(error).__name__}: {error}", None, None, None, None, None,
                           None, time.perf_counter() - start, {})
    name = str(solution.status)
    status = STATUS.get(name, f"solver_error: CLARABEL {name}")
    present = status in WITH_SOLUTION
    x = np.array(solution.x) if present else None
    residuals = {key: float(getattr(solution, key)) for key in ("r_prim", "r_dual")
                 if isinstance(getattr(solution, key, None), int | float)}
    return ConicResult(
        status=status, x=x, s=np.array(solution.s) if present else None, z=np.array(solution.z),
        objective=float(problem.q @ x) if x is not None else None, iterations=int(solution.iterations),
        solve_time=float(solution.solve_time), wall_time=time.perf_counter() - start, residuals=residuals)
