"""Fixed-point emit: spec ranges and tick_hz, the integer arithmetic, α(h) from ticks, the
quantised tables; each against an independent computation (Fractions, Polytope.coordinates)."""

import math
from fractions import Fraction

import numpy as np
import pytest
from conftest import cached_design, cached_fixed_plan, pendulum_spec_text

from lpvgen.cli.main import main
from lpvgen.codegen.fixedpoint.arithmetic import QFormat, frac_for_magnitude, round_shift, word_size
from lpvgen.codegen.fixedpoint.schedule import (
    alpha_error_bound,
    fraction_error_bound,
    integer_alpha,
    seconds_frac_bits,
    seconds_time_base,
    tick_time_base,
)
from lpvgen.spec.document import parse_spec
from lpvgen.spec.signals import Signal, Signals, controller_inputs
from lpvgen.synthesis.controller import LPVController, VertexMatrices
from lpvgen.synthesis.polytope import Polytope

#: The pendulum's measured outputs with ranges: z (m) and θ (rad); the θ reference takes θ's.
OUTPUT_RANGES = """[[plant.outputs]]
name = "z"
unit = "m"
min = -0.2
max = 0.2
[[plant.outputs]]
name = "theta"
unit = "rad"
min = -0.3
max = 0.3
"""


def fixed_spec_text(tick_hz: str | None = "1e6", ranges: str = OUTPUT_RANGES) -> str:
    """The paper's pendulum spec with output ranges and a 1 MHz timer."""
    text = pendulum_spec_text().replace("# [plant.params]", ranges + "# [plant.params]")
    if tick_hz is not None:
        text = text.replace('polytope = "reduced"', f'polytope = "reduced"\ntick_hz = {tick_hz}', 1)
    return text


def cached_plan(precision: str = "q31"):
    """The pendulum's fixed-point plan (its spec's tick_hz, 1 MHz), once per test session."""
    return cached_fixed_plan(fixed_spec_text(), precision)


def small_controller() -> tuple[LPVController, Signals]:
    """A well-scaled 2-state, 2-input controller on [1, 3] ms (N = 2): fits q15 as well as q31."""
    polytope = Polytope.build("reduced", 2, 0.001, 0.003)
    vertices = []
    for i in range(3):
        A = np.array([[0.9 - 0.02 * i, 0.05], [-0.04, 0.8 + 0.03 * i]])
        B = np.array([[0.10, -0.05 * (i + 1)], [0.02, 0.07]])
        C = np.array([[1.5, -0.7 + 0.1 * i]])
        D = np.array([[0.2, 0.0]])
        vertices.append(VertexMatrices(A, B, C, D))
    controller = LPVController(polytope, tuple(vertices), ("r", "y"), ("u",), ((-2.0, 2.0),))
    signals = Signals(inputs=(Signal("u", "V", -2.0, 2.0),), outputs=(Signal("y", "rad", -1.0, 1.0),),
                      tracked=(Signal("y", "rad", -1.0, 1.0),))
    return controller, signals


@pytest.fixture(scope="module")
def fixed_design():
    return cached_design(fixed_spec_text())


# ------------------------------------------------------------------------------------ the spec
def test_output_ranges_and_the_reference_range_come_from_the_spec():
    spec = parse_spec(fixed_spec_text())
    signals = spec.signals
    assert [s.range for s in signals.outputs] == [(-0.2, 0.2), (-0.3, 0.3)]
    assert signals.tracked[0].range == (-0.3, 0.3)  # the tracked row equals theta's row of C
    entries = controller_inputs(signals)
    assert [(e.signal.name, e.signal.range) for e in entries] == [
        ("theta_ref", (-0.3, 0.3)), ("z", (-0.2, 0.2)), ("theta", (-0.3, 0.3))]
    assert spec.sampling.tick_hz == 1e6
    assert parse_spec(pendulum_spec_text()).sampling.tick_hz is None


BAD_SPECS = [
    ("output_one_limit", fixed_spec_text(ranges=OUTPUT_RANGES.replace("max = 0.2\n", "")),
     "plant.outputs[0].max: missing; give both min and max (the range of the measured output"),
    ("tick_hz_too_fast", fixed_spec_text(tick_hz="1e10").replace("h_max = 0.003", "h_max = 1.0"),
     "sampling.tick_hz = 10000000000.0: h_max = 1.0 s is 1e+10 ticks, more than a uint32 holds"),
    ("tick_hz_no_whole_tick", fixed_spec_text(tick_hz="100.0"),
     "sampling.tick_hz = 100.0: no whole number of ticks lies in [h_min, h_max]"),
]


@pytest.mark.parametrize("text, message", [b[1:] for b in BAD_SPECS], ids=[b[0] for b in BAD_SPECS])
def test_bad_range_or_tick_rate_gives_one_named_line(text, message, tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    code = main(["design", str(spec), "-o", str(tmp_path / "design.json")])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert code == 2 and len(errors) == 1 and message in errors[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml"]


def _emit_refusal(design, tmp_path, capsys, *extra):
    path = tmp_path / "design.json"
    path.write_text(design.dumps())
    code = main(["emit", str(path), "-o", str(tmp_path / "out"), *extra])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert not (tmp_path / "out").exists(), "something was written"
    return code, errors, err


EMIT_REFUSALS = [
    ("fixed_without_output_range", pendulum_spec_text(), ("--precision", "q31"),
     "plant.outputs[0].min: missing (output 'z'); the fixed-point emit needs the range of every measured output"),
    ("fixed_without_tick_hz", fixed_spec_text(tick_hz=None), ("--precision", "q15"),
     "sampling.tick_hz: missing; the fixed-point emit takes the period in timer ticks"),
    ("fixed_with_check", fixed_spec_text(), ("--precision", "q31", "--check"),
     "--check: not available with --precision q31"),
]


@pytest.mark.parametrize("text, args, message", [c[1:] for c in EMIT_REFUSALS], ids=[c[0] for c in EMIT_REFUSALS])
def test_fixed_point_emit_refuses_a_missing_range_or_tick_rate(text, args, message, tmp_path, capsys):
    code, errors, err = _emit_refusal(cached_design(text), tmp_path, capsys, *args)
    assert code == 2 and len(errors) == 1 and message in errors[0], err
    assert errors[0].startswith("lpvgen emit: error: ") and "Traceback" not in err


def test_fixed_point_error_cases_are_documented():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "errors.md").read_text()
    for name, *_, message in BAD_SPECS + EMIT_REFUSALS:
        assert f"`{name}`" in doc and message.split(": ")[0] in doc, name


# ------------------------------------------------------------------------------ the arithmetic
def test_round_shift_is_round_half_up_of_the_exact_quotient():
    rng = np.random.default_rng(1)
    for _ in range(3000):
        shift = int(rng.integers(0, 61))
        value = int(rng.integers(-(2**62), 2**62))
        exact = Fraction(value, 2**shift)
        assert round_shift(value, shift) == math.floor(exact + Fraction(1, 2))
    assert round_shift(-3, 1) == -1 and round_shift(-5, 1) == -2 and round_shift(5, 1) == 3


@pytest.mark.parametrize("bits", [16, 32])
def test_format_holds_the_magnitude_with_the_most_fractional_bits(bits):
    for magnitude in (1e-7, 0.2, 0.3, 1.0, 1.5, 61038.8, 2.0**20):
        frac = frac_for_magnitude(magnitude, bits)
        word_max = 2 ** (bits - 1) - 1
        assert Fraction(magnitude) * Fraction(2) ** frac <= word_max
        assert Fraction(magnitude) * Fraction(2) ** (frac + 1) > word_max or frac == 2 * bits
    fmt = QFormat("y", "rad", 32, 32, 0, 0)
    assert fmt.describe() == "Q-1.32" and fmt.to_integer(0.3) == round(0.3 * 2**32)


# ------------------------------------------------------------------------------------ α(h)
@pytest.mark.parametrize("precision", ["q31", "q15"])
def test_integer_alpha_at_every_tick_is_in_the_simplex_and_within_its_bound(fixed_design, precision):
    word = word_size(precision)
    poly = fixed_design.polytope
    base = tick_time_base(poly, 1e6, word)
    assert (base.lowest, base.highest) == (1000, 3000)  # 1 and 3 ms at 1 MHz, despite 0.001 > 1/1000
    bound = alpha_error_bound(base, word, poly)
    one = 2**word.alpha_bits
    worst = 0.0
    for ticks in range(base.lowest, base.highest + 1):
        alpha, flags = integer_alpha(ticks, base, poly, word)
        assert flags == 0 and sum(alpha) == one and min(alpha) >= 0
        exact = poly.coordinates(ticks / 1e6)
        worst = max(worst, float(np.max(np.abs(np.array(alpha) / one - exact))))
    assert worst <= bound
    assert bound < 5 * 2.0 ** -word.alpha_bits  # the bound is a few LSB, not a loose constant
    assert worst > bound / 10, (worst, bound)  # and not 10x loose
    assert integer_alpha(base.lowest - 1, base, poly, word) == ([one, 0, 0], 1)
    assert integer_alpha(base.highest + 1, base, poly, word) == ([0, 0, one], 2)


def test_seconds_time_base_uses_the_most_bits_a_uint32_holds(fixed_design):
    word = word_size("q31")
    base = seconds_time_base(fixed_design.polytope, word)
    frac = seconds_frac_bits(base)
    assert 0.003 * 2**frac < 2**32 <= 0.003 * 2 ** (frac + 1)
    assert fraction_error_bound(base, word, fixed_design.polytope) < 2.0 ** -word.alpha_bits


# ------------------------------------------------------------------------------ the tables
@pytest.mark.parametrize("precision", ["q31"])
def test_tables_cannot_overflow_an_accumulator_and_represent_the_controller(fixed_design, precision):
    plan = cached_plan(precision)
    word = plan.word
    tables = np.array([plan.tables.array(i) for i in range(plan.num_vertices)])
    row_l1 = np.abs(tables).max(axis=0).sum(axis=1)
    assert np.all(row_l1 <= word.word_max)
    assert np.all(row_l1 > word.word_max // 2), "a row shift is not the largest"
    # the largest accumulator for any words: < 2^(2W-2), inside int64 with a bit to spare
    assert int(row_l1.max()) * 2 ** (word.bits - 1) < 2 ** (2 * word.bits - 2)
    nx, nu = plan.nx, plan.nu
    rows = plan.u_formats + plan.x_formats
    cols = plan.x_formats + plan.y_formats
    for vertex, quantised in zip(fixed_design.controller.vertices, plan.quantised, strict=True):
        exact = np.block([[vertex.C, vertex.D], [vertex.A - np.eye(nx), vertex.B]])
        approx = np.block([[quantised.C, quantised.D], [quantised.A - np.eye(nx), quantised.B]])
        for r in range(nu + nx):
            for j in range(nx + plan.ny):
                lsb = 2.0 ** (cols[j].frac - rows[r].frac - plan.tables.shifts[r])
                assert abs(approx[r, j] - exact[r, j]) <= 0.5 * lsb * (1 + 1e-9) + 1e-15 * abs(exact[r, j])


def test_the_fixed_point_example_is_the_spec_these_tests_use():
    """examples/t_pendulum/fixed_point.toml (the README's q31 command) = fixed_spec_text(), key for key."""
    import tomllib
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "t_pendulum" / "fixed_point.toml"
    assert tomllib.loads(example.read_text()) == tomllib.loads(fixed_spec_text())
