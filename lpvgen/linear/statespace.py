"""Plain state-space matrices as a frozen value, with the few interconnections lpvgen needs."""

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class StateSpaceMatrices:
    """``(A, B, C, D)`` of a continuous or discrete LTI system (no sampling time attached).

    An empty system (a static gain) has ``A`` of shape (0, 0). ``order``, ``num_inputs`` and
    ``num_outputs`` (the number of states, inputs and outputs) are set from ``A`` and ``D``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    order: int = field(init=False)
    num_inputs: int = field(init=False)
    num_outputs: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "order", self.A.shape[0])
        object.__setattr__(self, "num_outputs", self.D.shape[0])
        object.__setattr__(self, "num_inputs", self.D.shape[1])

    @classmethod
    def gain(cls, D: np.ndarray) -> "StateSpaceMatrices":
        """A static gain ``D`` with no state."""
        D = np.atleast_2d(np.asarray(D, dtype=float))
        return cls(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D)

    def frequency_response(self, z: complex) -> np.ndarray:
        """``C (zI − A)^{-1} B + D`` at the complex point ``z`` (s or z, as the system is)."""
        if self.order == 0:
            return self.D.astype(complex)
        return self.C @ np.linalg.solve(z * np.eye(self.order) - self.A, self.B) + self.D


def block_matrix(rows: list[list[np.ndarray]]) -> np.ndarray:
    """``numpy.block`` of a list of rows of 2-D float arrays, by one allocation and slice copies.

    The same matrix, bit for bit, at a fraction of ``numpy.block``'s cost on the small blocks of
    the per-period loops. Each row's blocks share a height, each column's a width (taken from the
    first row); a block of another shape is a ``ValueError``, as with ``numpy.block``.
    """
    heights = [row[0].shape[0] for row in rows]
    widths = [block.shape[1] for block in rows[0]]
    result = np.empty((sum(heights), sum(widths)), dtype=np.result_type(*(b for row in rows for b in row)))
    top = 0
    for height, row in zip(heights, rows, strict=True):
        left = 0
        for width, block in zip(widths, row, strict=True):
            if block.shape != (height, width):  # a slice assignment would broadcast it silently
                raise ValueError(f"block of shape {block.shape} where ({height}, {width}) belongs")
            result[top:top + height, left:left + width] = block
            left += width
        top += height
    return result


def series(first: StateSpaceMatrices, second: StateSpaceMatrices) -> StateSpaceMatrices:
    """``second ∘ first``: the output of ``first`` drives ``second``. States: (first, second)."""
    n1, n2 = first.order, second.order
    A = np.block([[first.A, np.zeros((n1, n2))], [second.B @ first.C, second.A]])
    B = np.vstack([first.B, second.B @ first.D])
    C = np.hstack([second.D @ first.C, second.C])
    return StateSpaceMatrices(A, B, C, second.D @ first.D)


def block_diagonal(*systems: StateSpaceMatrices) -> StateSpaceMatrices:
    """The parallel, non-interacting stack ``diag(systems)``: inputs and outputs concatenated."""
    from scipy.linalg import block_diag

    return StateSpaceMatrices(
        block_diag(*[s.A for s in systems]) if systems else np.zeros((0, 0)),
        block_diag(*[s.B for s in systems]),
        block_diag(*[s.C for s in systems]),
        block_diag(*[s.D for s in systems]),
    )


@dataclass(frozen=True, eq=False)
class GeneralizedPlant:
    """A generalised plant: ``x⁺ = A x + Bw w + Bu u``, ``z = Cz x + Dzw w + Dzu u``, ``y = Cy x + ...``.

    Continuous (eq. 24, with ``Bu``/``Dyu`` acting on the plant input and ``Dzu`` on the controller
    output) or discrete (eq. 31), as the context says.
    """

    A: np.ndarray
    Bw: np.ndarray
    Bu: np.ndarray
    Cz: np.ndarray
    Dzw: np.ndarray
    Dzu: np.ndarray
    Cy: np.ndarray
    Dyw: np.ndarray
    Dyu: np.ndarray

    @property
    def sizes(self) -> tuple[int, int, int, int, int]:
        """``(n, m_w, m_u, p_z, p_y)``."""
        return (self.A.shape[0], self.Bw.shape[1], self.Bu.shape[1], self.Cz.shape[0], self.Cy.shape[0])
