"""The same spec with its plant's states in other units, x' = diag(d) x (y, u, w, z unchanged).

A change of state coordinates leaves the problem, its optimum and every frozen LTI bound the same, so
a design must not depend on it (benchmarks/unit_invariance.py, tests/pipeline/test_unit_invariance.py).
"""

import re
import tomllib

import numpy as np

from lpvgen.spec.builder import toml_matrix

#: Matrices a state change x' = Sx moves: S·M (inputs) or M·S⁻¹ (outputs, the tracked rows); and S·A·S⁻¹.
LEFT, RIGHT = ("B", "Bw", "Bu"), ("C", "Cz", "Cy", "tracked")



def _moved(name: str, M: np.ndarray, d: np.ndarray) -> str:
    """``name = M`` after the state change x' = diag(d) x."""
    if name == "A":
        M = d[:, None] * M / d[None, :]
    elif name in LEFT:
        M = d[:, None] * M
    else:  # C, Cz, Cy and the tracked rows e = r − Mx
        M = M / d[None, :]
    return f"{name} = {toml_matrix(M)}"


def in_units(text: str, exponents) -> str:
    """The spec ``text`` with its plant's states in other units, x' = diag(10^exponents) x.

    The spec gives its plant as matrices (``[plant] A = [[...]]``, one line each); the tracked rows
    of a tracking problem (``[problem] tracked``) move with the states.
    """
    document = tomllib.loads(text)
    d = 10.0 ** np.asarray(exponents, dtype=float)
    lines = text.splitlines()
    for table in ("plant", "problem"):
        start = lines.index(f"[{table}]")
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
        for i in range(start + 1, end):
            match = re.match(r"^(\w+)\s*=\s*\[\[", lines[i])
            if match and match.group(1) in ("A", *LEFT, *RIGHT):
                lines[i] = _moved(match.group(1), np.array(document[table][match.group(1)], dtype=float), d)
    return "\n".join(lines) + "\n"


def with_solver(text: str, solver: str) -> str:
    """The spec ``text`` with ``synthesis.solver = solver`` and no fallbacks."""
    setting = f'solver = "{solver}"\nfallback_solvers = []'
    if "[synthesis]" in text:
        return text.replace("[synthesis]", "[synthesis]\n" + setting, 1)
    return text + "\n[synthesis]\n" + setting + "\n"


def maglev_text() -> str:
    """The magnetic-levitation spec (3 states, unstable, h ∈ [0.5, 2] ms) in SI units, as TOML."""
    import control

    from lpvgen.spec.builder import tracking_toml
    from lpvgen.spec.signals import Signal

    A = [[0.0, 1.0, 0.0], [1962.0, 0.0, -19.6], [0.0, 0.0, -50.0]]
    return tracking_toml(
        control.ss(A, [[0.0], [0.0], [25.0]], [[1.0, 0.0, 0.0]], [[0.0]]), h=(0.0005, 0.002),
        tracked=["position"], name="maglev", inputs=[Signal("voltage", "V", min=-12.0, max=12.0)],
        outputs=[Signal("position", "m")], weights={"M_S": 2.0, "eps_S": 0.01, "w_S_max": 20.0, "M_U": 2e4},
        filter_bandwidth=500.0)
