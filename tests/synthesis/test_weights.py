import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from lpvgen.runtime.errors import SpecError
from lpvgen.synthesis.weights import VariableWeight, sensitivity_weight

H_MIN, H_MAX = 1e-3, 3e-3
PERIODS = [H_MIN, 0.5 * (H_MIN + H_MAX), H_MAX]


def variable_tf(weight: VariableWeight, f: float) -> control.TransferFunction:
    """V(s) = β Π (s − b_i f)/(s − a_i f) built as a product of first-order transfer functions."""
    V = control.tf([weight.gain], [1.0])
    for a, b in zip(weight.poles, weight.zeros, strict=True):
        V = V * control.tf([1.0, -b * f], [1.0, -a * f])
    return V


WEIGHTS = [
    sensitivity_weight(H_MIN, 2.0, 0.01, 1.5),
    VariableWeight.from_rad_per_s(H_MIN, 0.7, [-30.0, -2.0], [-300.0, -0.5]),
    VariableWeight.from_rad_per_s(H_MIN, 3.0, [-5.0, -50.0, -1.0], [-100.0, -80.0, -0.2]),
]


@pytest.mark.parametrize("weight", WEIGHTS, ids=["W_e", "order2", "order3"])
def test_discrete_weight_equals_zoh_of_V_at_each_period(weight):
    discrete = weight.discrete()
    for h in PERIODS:
        f = 1.0 / h
        reference = control.sample_system(control.ss(variable_tf(weight, f)), h, method="zoh")
        for w in np.linspace(1e-4, np.pi, 60):
            z = np.exp(1j * w)
            ours = discrete.frequency_response(z)[0, 0]
            theirs = complex(reference(z)[0, 0]) if np.ndim(reference(z)) else complex(reference(z))
            assert abs(ours - theirs) <= 1e-12 * max(1.0, abs(theirs)), (h, w, ours, theirs)
        cont = weight.continuous(f)
        A_ref, B_ref, *_ = cont2discrete((cont.A, cont.B, cont.C, cont.D), h, method="zoh")
        np.testing.assert_allclose(discrete.A, A_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(discrete.B, B_ref, rtol=0, atol=1e-12)


def test_discrete_weight_matrices_do_not_depend_on_h():
    weight = WEIGHTS[1]
    # discrete() takes no h at all; the ZOH of the continuous realisation at each h agrees bit-near.
    mats = [cont2discrete((weight.continuous(1 / h).A, weight.continuous(1 / h).B,
                           weight.continuous(1 / h).C, weight.continuous(1 / h).D), h, method="zoh")
            for h in PERIODS]
    for A, B, *_ in mats[1:]:
        np.testing.assert_allclose(A, mats[0][0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(B, mats[0][1], rtol=0, atol=1e-13)


def test_tf2ss_realisation_would_depend_on_h():
    """docs/numerics.md §3: only the observable form (21) gives h-independent B_d; tf2ss does not."""
    from scipy.signal import tf2ss

    Bs = []
    for h in (H_MIN, H_MAX):
        f = 1 / h
        A, B, C, D = tf2ss([0.5, 0.5 * 3.0 * f * H_MIN], [1.0, 0.015 * f * H_MIN])
        Bs.append(cont2discrete((A, B, C, D), h, method="zoh")[1])
    assert abs(Bs[0][0, 0] - Bs[1][0, 0]) > 1e-4


def test_sensitivity_weight_has_corrected_gains():
    W = sensitivity_weight(H_MIN, 2.0, 0.01, 1.5)
    for h in PERIODS:
        V = variable_tf(W, 1 / h)
        assert abs(abs(V(0.0)) - 100.0) < 1e-9          # DC gain 1/ε_S
        assert abs(abs(V(1e9j)) - 0.5) < 1e-6           # HF gain 1/M_S
    # ω_S ∝ f: the corner frequencies triple from h_max to h_min.
    assert np.allclose(np.array(W.poles) / H_MIN, [-0.015])
    assert np.allclose(np.array(W.zeros) / H_MIN, [-3.0])


@pytest.mark.parametrize("kwargs, match", [
    (dict(gain=1.0, zeros=[-1.0], poles=[-2.0], pole_offsets=[0.5]), r"poles?\b.*proportional to f"),
    (dict(gain=1.0, zeros=[-1.0], poles=[-2.0], zero_offsets=[0.1]), r"zero_offsets\[0\].*proportional"),
    (dict(gain=1.0, zeros=[-1.0], poles=[[-2.0, 1.0]]), r"poles\[0\].*complex"),
    (dict(gain=1.0, zeros=["-1+2j"], poles=[-2.0]), r"zeros\[0\].*complex"),
    (dict(gain=1.0, zeros=[-1.0], poles=[0.0]), r"poles\[0\] = 0"),
    (dict(gain=1.0, zeros=[-1.0], poles=[3.0]), r"poles\[0\].*unstable"),
    (dict(gain=1.0, zeros=[-1.0, -2.0], poles=[-3.0]), r"2 zeros and 1 poles"),
])
def test_bad_variable_weights_are_named(kwargs, match):
    with pytest.raises(SpecError, match=match):
        VariableWeight.from_rad_per_s(H_MIN, field="weights.output[0]", **kwargs)


def test_sensitivity_weight_rejects_non_positive_eps():
    with pytest.raises(SpecError, match=r"weights.error.eps_S"):
        sensitivity_weight(H_MIN, 2.0, 0.0, 1.5)
