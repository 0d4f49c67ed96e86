"""How well conditioned the synthesis LMI data are, before and after the state scaling.

The projected LMIs see the augmented plant only through its δ-form vertex data
``[[Â_i, B̂1_i, B̂2], [C1_i, D11_i, D12], [C2, D21, 0]]`` (lpvgen.synthesis.lmi). Of the γ-preserving
transformations, only the state coordinates change those LMIs: scalings of u and y leave the null
spaces of ``[B̂2ᵀ D12ᵀ]`` and ``[C2 D21]`` unchanged, and scalings of w and z change γ itself. So
the scaling applied before the LMIs is a state similarity, the same at every vertex (A1-A3 hold in
any coordinates): LAPACK gebal on vertex 0 (:func:`lpvgen.synthesis.lmi.balancing_transform`), then the
Lyapunov balancing of the presolve pair.

The measure reported here is the **spread** of the vertex data: the ratio of the largest to the
smallest non-zero row norm, or column norm, of the block matrix above (what a change of units
moves), together with the 2-norm condition number of ``Â_0`` (``inf`` when Â₀ is singular, as with
integrators or unobservable filter states).
"""

from dataclasses import dataclass

import numpy as np

from lpvgen.synthesis.augment import AugmentedPlant
from lpvgen.synthesis.lmi import DeltaPlant, balancing_transform, delta_form


@dataclass(frozen=True)
class DataConditioning:
    """Spread and condition number of the δ-form LMI data, before and after the state scaling."""

    spread_before: float
    spread_after: float
    cond_A_before: float
    cond_A_after: float

    def describe(self) -> str:
        """One phrase for messages and logs."""
        spreads = f"{self.spread_before:.1e} → {self.spread_after:.1e}"
        conditions = f"{self.cond_A_before:.1e} → {self.cond_A_after:.1e}"
        return f"LMI data spread {spreads} after the state scaling (cond Â₀ {conditions})"

    def as_dict(self) -> dict:
        """A JSON-ready dict."""
        return {"spread_before": self.spread_before, "spread_after": self.spread_after,
                "cond_A_before": self.cond_A_before, "cond_A_after": self.cond_A_after}


def vertex_data(dp: DeltaPlant, vertex: int = 0) -> np.ndarray:
    """The block matrix ``[[Â, B̂1, B̂2], [C1, D11, D12], [C2, D21, 0]]`` of one vertex."""
    py, mu = dp.C2.shape[0], dp.B2.shape[1]
    return np.block([[dp.A[vertex], dp.B1[vertex], dp.B2],
                     [dp.C1[vertex], dp.D11[vertex], dp.D12],
                     [dp.C2, dp.D21, np.zeros((py, mu))]])


def spread(M: np.ndarray) -> float:
    """Largest over smallest non-zero 2-norm among the rows, and among the columns, of M (the larger).

    A diagonal similarity that balances the data makes these norms comparable; a change of units
    of the states spreads them by the ratio of the units.
    """
    ratios = []
    for norms in (np.linalg.norm(M, axis=1), np.linalg.norm(M, axis=0)):
        nonzero = norms[norms > 0]
        ratios.append(float(nonzero.max() / nonzero.min()) if nonzero.size else 1.0)
    return max(ratios)


def condition_number(A: np.ndarray) -> float:
    """2-norm condition number, ``inf`` for a singular matrix."""
    s = np.linalg.svd(A, compute_uv=False)
    return float(s[0] / s[-1]) if s.size and s[-1] > 0 else float("inf")


def data_conditioning(augmented: AugmentedPlant) -> DataConditioning:
    """Spread and cond(Â) of vertex 0 before and after the diagonal state scaling of lpvgen.synthesis.lmi."""
    before = delta_form(augmented)
    after = before.transformed(balancing_transform(before))
    return DataConditioning(spread(vertex_data(before)), spread(vertex_data(after)),
                            condition_number(before.A[0]), condition_number(after.A[0]))
