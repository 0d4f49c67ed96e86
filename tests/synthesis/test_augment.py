import control
import numpy as np
import pytest
from conftest import pendulum_closed_form, pendulum_spec_text, servo_spec_text

from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.synthesis.augment import build_augmented_plant, check_assumptions


def pendulum_spec(order=2, polytope="reduced"):
    return parse_spec(pendulum_spec_text(order, polytope))


def as_statespace(P, h):
    B = np.hstack([P.Bw, P.Bu])
    C = np.vstack([P.Cz, P.Cy])
    D = np.block([[P.Dzw, P.Dzu], [P.Dyw, P.Dyu]])
    return control.ss(P.A, B, C, D, h)


def independent_tracking_interconnection(h, h_min=1e-3, bw=100.0, M_S=2.0, eps_S=0.01, w_S_max=1.5,
                                         M_U=5.0):
    """Fig. 4 built from separately discretised blocks with python-control's interconnect."""
    A, B, C = pendulum_closed_form()
    M = np.array([[0.0, 0, 1, 0]])
    G = control.ss(A, B, np.vstack([C, M]), np.zeros((3, 1)),
                   inputs=["up"], outputs=["z", "theta", "Mx"], name="G")
    Gd = control.sample_system(G, h, method="zoh", name="Gd")
    f = 1.0 / h
    w_F = bw * h_min * f
    F = control.sample_system(control.tf([w_F], [1.0, w_F]), h, method="zoh")
    Fd = control.ss(F, inputs=["u"], outputs=["uf"], name="F")
    w_S = h_min * w_S_max * f
    We = control.sample_system(control.tf([1 / M_S, w_S], [1.0, w_S * eps_S]), h, method="zoh")
    Wed = control.ss(We, inputs=["e"], outputs=["ze"], name="We")
    sum_up = control.summing_junction(["uf", "du"], "up", name="sum_u", dt=h)
    sum_e = control.summing_junction(["r", "-Mx"], "e", name="sum_e", dt=h)
    Wu = control.ss([], [], [], [[1 / M_U]], inputs=["u"], outputs=["zu"], name="Wu", dt=h)
    yr = control.ss([], [], [], [[1.0]], inputs=["r"], outputs=["yr"], name="yr", dt=h)
    return control.interconnect([Gd, Fd, Wed, sum_up, sum_e, Wu, yr],
                                inplist=["r", "du", "u"], outlist=["ze", "zu", "yr", "z", "theta"],
                                dt=h)


@pytest.mark.parametrize("h", [1e-3, 1.7e-3, 3e-3])
def test_tracking_plant_equals_independent_interconnection(h):
    aug = build_augmented_plant(pendulum_spec(order=12))
    ours = as_statespace(aug.at_parameters(aug.polytope.parameters(h)), h)
    theirs = independent_tracking_interconnection(h)
    for w in np.concatenate([np.logspace(-5, np.log10(np.pi), 80)]):
        z = np.exp(1j * w)
        G1 = ours(z)
        G2 = theirs(z)
        assert np.abs(G1 - G2).max() <= 1e-9 * max(1.0, np.abs(G2).max()), (w, G1, G2)


def test_pendulum_augmented_plant_has_order_six():
    aug = build_augmented_plant(pendulum_spec())
    assert aug.order == 6
    assert aug.state_blocks == {"plant": 4, "input_weights": 0, "output_weights": 1, "filter": 1}


@pytest.mark.parametrize("polytope, order", [("reduced", 2), ("full", 2), ("reduced", 4), ("full", 3)])
def test_a2_matrices_are_bit_identical_across_vertices(polytope, order):
    aug = build_augmented_plant(pendulum_spec(order, polytope))
    first = aug.vertices[0]
    for vertex in aug.vertices[1:]:
        for name in ("Bu", "Cy", "Dzu", "Dyw"):
            assert np.array_equal(getattr(vertex, name), getattr(first, name)), name
        assert not np.array_equal(vertex.A, first.A)  # A does vary


def test_hand_made_a2_violation_is_named():
    from dataclasses import replace

    aug = build_augmented_plant(pendulum_spec())
    vertices = list(aug.vertices)
    vertices[2] = replace(vertices[2], Bu=vertices[2].Bu + 1e-15 * np.ones_like(vertices[2].Bu))
    with pytest.raises(SpecError, match=r"A2 violated: B'_u differs between vertex 0 and vertex 2"):
        check_assumptions(tuple(vertices))


def test_vertex_models_blend_to_taylor_plant():
    aug = build_augmented_plant(pendulum_spec(3, "reduced"))
    for h in np.linspace(1e-3, 3e-3, 11):
        alpha = aug.polytope.coordinates(h)
        blended = sum(a * v.A for a, v in zip(alpha, aug.vertices, strict=True))
        np.testing.assert_allclose(blended, aug.taylor_at_period(h).A, rtol=0, atol=1e-14)


#: The tests' servo (conftest.SERVO_PLANT) with a constant input weight and a shaped output weight.
GENERAL_SPEC = servo_spec_text('h_min = 0.01\nh_max = 0.03\ntaylor_order = 12\npolytope = "reduced"', """\
[problem.input_filter]
bandwidth = 50.0
[[weights.input]]
gain = 1.0
constant_num = [2.0]
constant_den = [1.0, 2.0]
[[weights.input]]
gain = 1.0
[[weights.output]]
gain = 0.5
zeros = [-3.0]
poles = [-0.015]
[[weights.output]]
gain = 1.0
""")


def test_general_plant_equals_independent_interconnection():
    aug = build_augmented_plant(parse_spec(GENERAL_SPEC))
    h = 0.02
    ours = as_statespace(aug.at_parameters(aug.polytope.parameters(h)), h)
    # Independent: constant input weight merged in continuous time, then ZOH; variable weights by ZOH.
    A = np.array([[0.0, 1.0], [0.0, -1.0]])
    P = control.ss(A, np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 1.0]]),
                   np.array([[1.0, 0.0], [0.0, 0.0], [1.0, 0.0]]),
                   np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.1, 0.0]]),
                   inputs=["w0p", "w1", "up"], outputs=["z0", "z1c", "y"], name="P")
    Wc = control.ss(control.tf([2.0], [1.0, 2.0]), inputs=["w0"], outputs=["w0p"], name="Wc")
    Pc = control.interconnect([P, Wc], inplist=["w0", "w1", "up"], outlist=["z0", "z1c", "y"])
    Pd = control.ss(control.sample_system(Pc, h, method="zoh"), inputs=["w0", "w1", "up"],
                    outputs=["z0", "z1c", "y"], name="Pd")
    f = 1 / h
    F = control.ss(control.sample_system(control.tf([50 * 0.01 * f], [1, 50 * 0.01 * f]), h, "zoh"),
                   inputs=["u"], outputs=["up"], name="F")
    w_s = 0.01 * f
    Wo = control.ss(control.sample_system(control.tf([0.5, 0.5 * 3.0 * w_s], [1, 0.015 * w_s]), h, "zoh"),
                    inputs=["z0"], outputs=["zt0"], name="Wo")
    zu = control.summing_junction(["z1c", "uz"], "zt1", dt=h, name="zu")
    Du = control.ss([], [], [], [[0.3]], inputs=["u"], outputs=["uz"], dt=h, name="Du")
    theirs = control.interconnect([Pd, F, Wo, zu, Du], inplist=["w0", "w1", "u"],
                                  outlist=["zt0", "zt1", "y"], dt=h)
    for w in np.logspace(-4, np.log10(np.pi), 60):
        z = np.exp(1j * w)
        assert np.abs(ours(z) - theirs(z)).max() <= 1e-9 * max(1, np.abs(theirs(z)).max())


def test_uncontrollable_unstable_mode_fails_a3():
    spec = parse_spec("""
name = "bad"
[plant]
A = [[1.0, 0.0], [0.0, -1.0]]
B = [[0.0], [1.0]]
C = [[1.0, 1.0]]
[sampling]
h_min = 0.01
h_max = 0.02
[problem]
kind = "tracking"
tracked = [[0.0, 1.0]]
""")
    with pytest.raises(SpecError, match=r"A3 violated: \(A'_0, B'_u\) is not stabilisable"):
        build_augmented_plant(spec)


def test_block_matrix_is_numpy_block_bit_for_bit():
    """The fast assembly of the per-period loops against numpy.block, empty blocks included."""
    from lpvgen.linear.statespace import block_matrix

    rng = np.random.default_rng(2)
    for _ in range(30):
        heights = rng.integers(0, 4, size=int(rng.integers(1, 4)))
        widths = rng.integers(0, 4, size=int(rng.integers(1, 5)))
        rows = [[rng.standard_normal((h, w)) for w in widths] for h in heights]
        expected = np.block(rows)
        assert np.array_equal(block_matrix(rows), expected) and block_matrix(rows).shape == expected.shape
    with pytest.raises(ValueError):
        block_matrix([[np.zeros((2, 2)), np.zeros((2, 1))], [np.zeros((1, 2)), np.zeros((1, 2))]])
    with pytest.raises(ValueError):  # would broadcast into its slot
        block_matrix([[np.zeros((2, 2)), np.zeros((2, 2))], [np.zeros((2, 2)), np.zeros((1, 1))]])
