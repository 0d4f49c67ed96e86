"""The synthesis SDPs (γ minimisation, back-off) on CVXOPT's structured normal equations.

In every synthesis LMI the Lyapunov pair enters only through congruences ``L R̂ Mᵀ + M R̂ Lᵀ``
(lpvgen.synthesis.lmi), i.e. ``½(L + M) R̂ (L + M)ᵀ − ½(L − M) R̂ (L − M)ᵀ``: the form of
:mod:`lpvgen.solvers.congruence_sdp`, with R̂ and Ŝ the two diagonal blocks of one block-diagonal X. There the
normal-equations matrix of the interior-point method is formed from products of the factors
(n⁴ per term pair) instead of from the columns of a dense constraint matrix, whose KKT system is what
makes Clarabel slow, and numerically fragile, from plant order ~24 on (docs/benchmarks.md).

:class:`CongruenceBuilder` takes the calls of :func:`lpvgen.synthesis.lmi.vertex_lmi_cones` and
``_coupling_and_bound_cones`` (those of :class:`lpvgen.solvers.conic.ConicBuilder`), records the factors, and
:meth:`CongruenceBuilder.solve` returns a :class:`lpvgen.solvers.conic.ConicResult` whose ``x`` is laid out as
the ConicBuilder's would be, so the callers read R̂, Ŝ, γ or t with the same ``Variable.value``.
Nothing returned is trusted: lpvgen.synthesis.lmi checks every pair by eigenvalues.
"""

import time

import numpy as np

from lpvgen.solvers.congruence_sdp import CongruenceLmi, solve_congruence_sdp
from lpvgen.solvers.conic import ConicResult, Variable


class CongruenceBuilder:
    """A :class:`lpvgen.solvers.conic.ConicBuilder` look-alike that keeps the LMIs as congruence factors."""

    def __init__(self) -> None:
        self._count = 0
        self._matrices: list[Variable] = []
        self._block_start: dict[int, int] = {}    # a matrix variable's offset → its first row in X
        self._scalar_index: dict[int, int] = {}   # a scalar's offset → its index among the scalars
        self._lmis: list[tuple[np.ndarray, list[tuple]]] = []

    def _variable(self, shape: tuple[int, int], symmetric: bool) -> Variable:
        variable = Variable(self._count, shape, symmetric)
        self._count += variable.size
        if symmetric:
            self._block_start[variable.offset] = sum(v.shape[0] for v in self._matrices)
            self._matrices.append(variable)
        else:
            self._scalar_index[variable.offset] = len(self._scalar_index)
        return variable

    def symmetric(self, n: int) -> Variable:
        """A new symmetric n×n matrix variable (a diagonal block of X)."""
        return self._variable((n, n), True)

    def scalar(self) -> Variable:
        """A new scalar variable."""
        return self._variable((1, 1), False)

    @staticmethod
    def congruence(variable: Variable, left: np.ndarray, right: np.ndarray) -> tuple:
        """The term ``L X Rᵀ + R X Lᵀ`` of a symmetric matrix variable X."""
        if not variable.symmetric:
            raise ValueError("congruence terms of general matrix variables are not supported here")
        return ("matrix", variable, np.asarray(left, float), np.asarray(right, float))

    @staticmethod
    def scalar_times(variable: Variable, matrix: np.ndarray) -> tuple:
        """The term ``v · M`` of a scalar variable v."""
        return ("scalar", variable, (np.asarray(matrix, float) + np.asarray(matrix, float).T) / 2)

    def lmi(self, constant: np.ndarray, terms: list[tuple], margin: float = 0.0) -> None:
        """``F₀ + Σ terms ⪯ −margin·I``."""
        size = constant.shape[0]
        self._lmis.append(((constant + constant.T) / 2 + margin * np.eye(size), list(terms)))

    def at_least(self, variable: Variable, value: float) -> None:
        """The scalar ``variable >= value`` (a 1×1 LMI ``value − v ⪯ 0``)."""
        self._lmis.append((np.array([[float(value)]]), [("scalar", variable, -np.ones((1, 1)))]))

    def lmis(self) -> tuple[list[CongruenceLmi], tuple[int, ...]]:
        """The recorded LMIs in :mod:`lpvgen.solvers.congruence_sdp`'s form, and the block orders of X."""
        sizes = tuple(v.shape[0] for v in self._matrices)
        n = sum(sizes)
        out = []
        for constant, terms in self._lmis:
            d = constant.shape[0]
            factors, weights = [], []
            scalars = np.zeros((len(self._scalar_index), d, d))
            for kind, variable, *data in terms:
                if kind == "scalar":
                    scalars[self._scalar_index[variable.offset]] += data[0]
                    continue
                left, right = data
                start, size = self._block_start[variable.offset], variable.shape[0]
                for factor, weight in ((left + right, 0.5), (left - right, -0.5)):
                    if not np.any(factor):
                        continue
                    full = np.zeros((n, d))
                    full[start:start + size] = factor.T
                    factors.append(full)
                    weights.append(weight)
            # A bound X ⪯ ρI is scaled to X/ρ ⪯ I (the same LMI): CVXOPT's feasibility test is
            # relative to the norm of all constants, which ρI (1e5) would dominate: the coupling of
            # library plant mimo04 then came back violated by 1.2e-4 (Jacobi-scaled). Scaling every LMI
            # to constants <= 1 instead stalled CVXOPT on unst07 (γ 6.55 against 4.29).
            diagonal = constant[0, 0]
            is_bound = diagonal < -1.0 and np.allclose(constant, diagonal * np.eye(d), rtol=0.0, atol=1e-12)
            scale = 1.0 / abs(diagonal) if is_bound else 1.0
            out.append(CongruenceLmi(scale * constant, np.array(factors).reshape(len(factors), n, d),
                                     scale * np.array(weights, float), scale * scalars))
        return out, sizes

    def problem(self, objective: list[tuple[Variable, float]]) -> "StructuredProblem":
        """The problem minimising ``Σ c·v`` over the scalars (as ``ConicBuilder.problem``)."""
        return StructuredProblem(self, objective)

    def solve(self, objective: list[tuple[Variable, float]]) -> ConicResult:
        """Minimise ``Σ c·v`` over the scalars; ``x`` laid out as a ConicBuilder's."""
        lmis, sizes = self.lmis()
        c = np.zeros(len(self._scalar_index))
        for variable, weight in objective:
            c[self._scalar_index[variable.offset]] += weight
        start = time.perf_counter()
        found = solve_congruence_sdp(lmis, sum(sizes), c, blocks=sizes, any_point=True)
        wall = time.perf_counter() - start
        if found.X is None:
            return ConicResult(found.status, None, None, None, None, found.iterations, found.solve_time,
                               wall, {})
        x = np.zeros(self._count)
        for variable in self._matrices:
            first, size = self._block_start[variable.offset], variable.shape[0]
            block = found.X[first:first + size, first:first + size]
            x[variable.columns] = block[np.triu_indices(size)]
        for offset, index in self._scalar_index.items():
            x[offset] = found.scalars[index]
        objective_value = float(c @ found.scalars)
        return ConicResult(found.status, x, None, None, objective_value, found.iterations, found.solve_time,
                           wall, {})


class StructuredProblem:
    """What :meth:`CongruenceBuilder.problem` returns: the recorded SDP and its objective."""

    def __init__(self, builder: CongruenceBuilder, objective: list[tuple[Variable, float]]) -> None:
        self.builder, self.objective = builder, list(objective)

    def solve(self) -> ConicResult:
        """Solve it (:meth:`CongruenceBuilder.solve`)."""
        return self.builder.solve(self.objective)

