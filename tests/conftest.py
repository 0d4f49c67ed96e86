"""Shared fixtures and helpers. tests/ mirrors lpvgen/: one folder per package (tests/<package>/test_*.py).

Test modules of one folder import helpers from another (``from test_codegen_c import CASES``): every
test folder is on ``sys.path`` from the start, so such an import does not depend on collection order.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

TESTS = Path(__file__).resolve().parent
sys.path[:0] = [str(folder) for folder in sorted(TESTS.iterdir())
                if folder.is_dir() and any(folder.glob("test_*.py")) and str(folder) not in sys.path]


def pendulum_closed_form() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The T-pendulum linear model, closed form of docs/numerics.md §1 with its default parameters."""
    m1, m2, l0, lc, delta, f_vz, g = 0.2, 1.0, 0.33, 0.05, 0.025, 1.0, 9.81
    A = np.array([
        [0.0, 1.0, 0.0, 0.0],
        [-g * l0 * m1 / delta, -f_vz * (1 / m1 + l0**2 / delta), g - g * l0 * m2 * lc / delta, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [g * m1 / delta, f_vz * l0 / delta, g * m2 * lc / delta, 0.0],
    ])
    B = np.array([[0.0], [1 / m1 + l0**2 / delta], [0.0], [-l0 / delta]])
    C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    return A, B, C


@pytest.fixture
def pendulum():
    return pendulum_closed_form()


def random_plant(rng: np.random.Generator, n: int, m: int, p: int, stable: bool = False):
    A = rng.standard_normal((n, n))
    if stable:
        A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n))


PENDULUM_SPEC_PATH = "examples/t_pendulum/design.toml"
_DESIGNS: dict = {}


def pendulum_spec_text(order: int = 2, polytope: str = "reduced") -> str:
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / PENDULUM_SPEC_PATH).read_text()
    return text.replace("taylor_order = 2", f"taylor_order = {order}").replace(
        'polytope = "reduced"', f'polytope = "{polytope}"')


def cached_design(text: str):
    """Design once per test session for each spec text (designs take seconds)."""
    from lpvgen.pipeline.design import design
    from lpvgen.spec.document import parse_spec

    if text not in _DESIGNS:
        _DESIGNS[text] = design(parse_spec(text))
    return _DESIGNS[text]


_PLANS: dict = {}


def cached_fixed_plan(text: str, precision: str = "q31", computed=None):
    """The fixed-point plan of :func:`cached_design` (text) at ``tick_hz``, once per session (it proves
    the signal and error bounds: tens of seconds for a grid design). ``computed``: the plan an emit of
    that design already made, kept instead of planning again."""
    from lpvgen.codegen.fixedpoint.plan import plan_fixed_point

    key = (text, precision)
    if computed is not None:
        _PLANS.setdefault(key, computed)
    if key not in _PLANS:
        made = cached_design(text)
        _PLANS[key] = plan_fixed_point(made.controller, made.spec.signals, made.spec.sampling.tick_hz, precision)
    return _PLANS[key]


@pytest.fixture
def pendulum_design():
    """The paper's design: N = 2, reduced polytope, [1, 3] ms."""
    return cached_design(pendulum_spec_text())


def pendulum_antiwindup_text() -> str:
    """The bundled pendulum spec with ``problem.anti_windup = "static"``."""
    text = pendulum_spec_text()
    marker = "input_disturbance = true"
    assert marker in text
    return text.replace(marker, marker + '\nanti_windup = "static"', 1)


@pytest.fixture
def pendulum_antiwindup_design():
    """The paper's design with the static anti-windup (E and its region)."""
    return cached_design(pendulum_antiwindup_text())


#: The general-kind servo 1/(s(s+1)) with a disturbance and sensor noise, as a [plant] TOML table.
SERVO_PLANT = """[plant]
A = [[0.0, 1.0], [0.0, -1.0]]
Bw = [[0.0, 0.0], [1.0, 0.0]]
Bu = [[0.0], [1.0]]
Cz = [[1.0, 0.0], [0.0, 0.0]]
Dzu = [[0.0], [0.3]]
Cy = [[1.0, 0.0]]
Dyw = [[0.0, 0.1]]
"""


def servo_spec_text(sampling: str, rest: str = "") -> str:
    """A general-kind servo spec: ``sampling`` is the [sampling] body, ``rest`` any further tables."""
    return f'name = "servo"\n{SERVO_PLANT}[sampling]\n{sampling}\n[problem]\nkind = "general"\n{rest}'


def servo_weights(pole: str = "-0.03", output_extra: str = "") -> str:
    """The servo's weights: unit gains on both w, z_0 shaped by a zero at -3 and a pole at ``pole``
    (TOML; ``output_extra`` adds keys to that weight), z_1 unweighted."""
    shaped = f"gain = 0.5\nzeros = [-3.0]\npoles = [{pole}]\n" + (f"{output_extra}\n" if output_extra else "")
    return f"[[weights.input]]\ngain = 1.0\n[[weights.input]]\ngain = 1.0\n[[weights.output]]\n{shaped}" \
           "[[weights.output]]\ngain = 1.0\n"


_CANDIDATES: dict = {}


def candidate_design(text: str):
    """Synthesis and reconstruction only (no certificate), once per session: for designs the
    certificate refuses. Returns a namespace with ``spec``, ``augmented``, ``polytope``,
    ``synthesis_controller``, ``implemented``, ``lyapunov``, ``vertex_gammas`` and ``gamma_opt``."""
    from types import SimpleNamespace

    from lpvgen.certificate.brl import LyapunovData
    from lpvgen.spec.document import parse_spec
    from lpvgen.synthesis.augment import build_augmented_plant
    from lpvgen.synthesis.controller import LPVController
    from lpvgen.synthesis.lmi import LmiOptions, synthesise
    from lpvgen.synthesis.realisation import implemented_controller
    from lpvgen.synthesis.reconstruct import reconstruct

    if text not in _CANDIDATES:
        spec = parse_spec(text)
        augmented = build_augmented_plant(spec)
        options = LmiOptions(bound=spec.synthesis.lyapunov_bound, backoff=spec.synthesis.backoff)
        solution = synthesise(augmented, (spec.synthesis.solver,), options, spec.synthesis.time_limit)
        recon = reconstruct(solution, time_limit=spec.synthesis.time_limit)
        _CANDIDATES[text] = SimpleNamespace(
            spec=spec, augmented=augmented, polytope=augmented.polytope,
            synthesis_controller=LPVController(augmented.polytope, recon.vertex_controllers,
                                               augmented.y_names, augmented.u_names),
            implemented=implemented_controller(recon.vertex_controllers, augmented),
            lyapunov=LyapunovData(solution.delta_plant.h_scale, solution.delta_plant.transform,
                                  solution.R_hat, solution.S_hat),
            vertex_gammas=recon.vertex_gammas, gamma_opt=solution.gamma_opt)
    return _CANDIDATES[text]


def pendulum_range_text(h_max: float, order) -> str:
    """The bundled pendulum spec over [1 ms, h_max] with Taylor order ``order`` (an int or "auto")."""
    order_text = f'"{order}"' if isinstance(order, str) else str(order)
    return pendulum_spec_text().replace("h_max = 0.003", f"h_max = {h_max!r}").replace(
        "taylor_order = 2", f"taylor_order = {order_text}")


def rehashed(data: dict) -> dict:
    """A copy of design.json's content with its integrity hash recomputed, as someone editing it would."""
    import copy

    from lpvgen.artifact.design_record import integrity_hash

    data = copy.deepcopy(data)
    data["integrity"] = integrity_hash(data)
    return data
