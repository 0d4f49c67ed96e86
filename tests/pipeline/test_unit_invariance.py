"""Same problem, same controller: γ_certified does not depend on the state units or on the solver order.

Only the plant's state coordinates change (x' = diag(10^k) x, k uniform in [-6, 6], seeded; y, u, w,
z and the weights are the same), so the problem and its optimum are the same. The reference is the
design in the plant's own units, and each interior-point solver of the default chain alone
(``fallback_solvers = []``): the default must be within 1 % of the first and within 2 % of the best of
the others (the issue's bounds). Before the plant's states were made unit-free, the
magnetic-levitation plant certified 4.69 in SI and 21.5 with position and velocity in mm, and 2.07
with CVXOPT alone.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from unit_scaling import in_units, maglev_text, with_solver

from lpvgen.pipeline.design import design
from lpvgen.spec.document import parse_spec

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("plant_library_units", ROOT / "benchmarks" / "plants" / "library.py")
library = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(library)
PLANTS = {p.name: p.spec for p in library.library()}

#: (plant, number of random unit sets, solvers run alone): the maglev plant with the issue's five unit
#: sets and both solvers; three library plants of other families (a flexible structure, an unstable
#: plant, a plant written in mixed units) with one unit set and CVXOPT alone (CI time;
#: benchmarks/unit_invariance.py runs five and both on ten plants).
CASES = [("maglev", 5, ("CLARABEL", "CVXOPT")), ("flex01", 1, ("CVXOPT",)), ("unst02", 1, ("CVXOPT",)),
         ("units00", 1, ("CVXOPT",))]


def _text(name: str) -> str:
    return maglev_text() if name == "maglev" else PLANTS[name]


def _certified(text: str) -> float:
    return float(design(parse_spec(text)).gamma.certified)


@pytest.mark.parametrize(("name", "scalings", "solvers"), CASES)
def test_gamma_certified_does_not_depend_on_the_state_units_or_on_the_solver(name, scalings, solvers):
    text = _text(name)
    own = design(parse_spec(text))
    n = len(own.spec.plant.A) if own.spec.kind == "tracking" else own.spec.problem.plant.A.shape[0]
    rng = np.random.default_rng(2600 + len(name))
    for _ in range(scalings):
        exponents = rng.uniform(-6.0, 6.0, n)
        scaled = _certified(in_units(text, exponents))
        assert scaled == pytest.approx(own.gamma.certified, rel=0.01), exponents
    alone = [_certified(with_solver(text, solver)) for solver in solvers]
    assert own.gamma.certified <= 1.02 * min(alone), alone
    # and no certificate below what any LTI controller can do at one period
    assert own.gamma.certified >= own.gamma.lti_optimum_lower


def test_every_library_plant_reaches_the_synthesis_in_the_same_matrices_in_any_units():
    """The whole library (the designs above are a sample: they take minutes each), 5 unit sets each: the
    unit-free continuous augmented plant the synthesis starts from is the same to rounding. The scaling
    enters as exp(log d) with |log d| ≤ 14 (10^±6) and each entry is one product or quotient of it, so a
    few 1e-15 relative to the largest entry is rounding; 1e-13 leaves 30× of it. Before the balancing's
    gradient was taken from E − Eᵀ and its Newton step kept where the cost's rounding hides the decrease,
    flex09's last mode differed by 1.9e-8 and flex00's by 2e-9 in some unit sets."""
    import tomllib

    from lpvgen.synthesis.augment import build_augmented_plant

    rng = np.random.default_rng(26)
    for name, text in PLANTS.items():
        reference = build_augmented_plant(parse_spec(text)).continuous
        n = len(tomllib.loads(text)["plant"]["A"])
        for _ in range(5):
            exponents = rng.uniform(-6.0, 6.0, n)
            other = build_augmented_plant(parse_spec(in_units(text, exponents))).continuous
            for matrix in ("A", "Bw", "Bu", "Cz", "Cy"):
                ref, got = getattr(reference, matrix), getattr(other, matrix)
                assert np.max(np.abs(got - ref)) <= 1e-13 * np.max(np.abs(ref)), (name, matrix, exponents)


def test_the_spec_change_of_units_is_a_change_of_state_coordinates():
    """The helper itself: the scaled plant has the same transfer function (an independent check)."""
    import control

    text = in_units(maglev_text(), [3.0, -2.0, 5.0])
    spec = parse_spec(text)
    P = spec.plant
    G = control.ss(P.A, P.B, P.C, P.D)
    ref = control.ss([[0.0, 1.0, 0.0], [1962.0, 0.0, -19.6], [0.0, 0.0, -50.0]], [[0.0], [0.0], [25.0]],
                     [[1.0, 0.0, 0.0]], [[0.0]])
    for w in (0.1, 10.0, 1e3):
        assert complex(G(1j * w)) == pytest.approx(complex(ref(1j * w)), rel=1e-12)
    assert not np.allclose(P.A, ref.A)
