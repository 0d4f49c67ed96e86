"""The closed-loop BRL matrix of lpvgen.certificate.brl for a stack of closed loops (the exact proof's map G)
against the formula of its docstring, written out with np.block for each loop."""

import numpy as np
import pytest

from lpvgen.certificate.brl import CongruentBrl


def _formula(brl, A, B, C, D, linear):
    h = brl.h_scale
    A_hat = brl.S_in @ A @ brl.S_out - (0 if linear else np.eye(brl.S_in.shape[0]))
    calA = brl.left @ (A_hat / h) @ brl.Pi1
    calB = brl.left @ brl.S_in @ B / h
    calC = C @ brl.S_out @ brl.Pi1
    n2, m, p = calA.shape[0], B.shape[1], C.shape[0]
    r = np.sqrt(h)
    last = np.zeros((n2, n2)) if linear else -brl.calP
    return np.block([[calA + calA.T, calB, calC.T, r * calA.T], [calB.T, np.zeros((m, m)), D.T, r * calB.T],
                     [calC, D, np.zeros((p, p)), np.zeros((p, n2))], [r * calA, r * calB, np.zeros((n2, p)), last]])


@pytest.mark.parametrize("linear", [True, False])
@pytest.mark.parametrize("projected", [False, True])
def test_a_stack_of_closed_loops_gives_each_loops_brl_matrix(linear, projected):
    """Badly scaled coordinates (Π₁ over 6 decades), and rectangular S_in, S_out (a loop restricted to
    a subspace, as the fixed-point certificate uses)."""
    rng = np.random.default_rng(5)
    nA, n2, m, p = 7, 5 if projected else 7, 2, 3
    S_in = rng.standard_normal((n2, nA))
    S_out = rng.standard_normal((nA, n2))
    Pi1 = rng.standard_normal((n2, n2)) @ np.diag(10.0 ** np.linspace(-3, 3, n2))
    X = rng.standard_normal((n2, n2))
    brl = CongruentBrl(4e-3, Pi1, rng.standard_normal((n2, n2)), X @ X.T, S_in, S_out)
    stack = 4
    A = rng.standard_normal((stack, 3, nA, nA))
    B = rng.standard_normal((stack, 3, nA, m))
    C = rng.standard_normal((stack, 3, p, nA))
    D = rng.standard_normal((stack, 3, p, m))
    F = brl.blocks(A, B, C, D, linear=linear)
    assert F.shape == (stack, 3, 2 * n2 + m + p, 2 * n2 + m + p)
    for i in range(stack):
        for j in range(3):
            expected = _formula(brl, A[i, j], B[i, j], C[i, j], D[i, j], linear)
            assert np.allclose(F[i, j], expected, rtol=1e-13, atol=1e-13 * np.abs(expected).max())
