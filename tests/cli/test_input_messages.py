"""Messages for bad input: a misspelled key gets a "did you mean", a huge integer is one named line."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_a_scenario_integer_of_5001_digits_is_one_named_error():
    """Python's integer-string limit (4300 digits) was a ValueError behind "internal error"."""
    from lpvgen.cosim.scenario import parse_scenario
    from lpvgen.runtime.errors import SpecError

    with pytest.raises(SpecError, match=r"^s\.toml: a number has more than 4300 digits; no value needs that "
                                        r"many \(see docs/cosim\.md\)$"):
        parse_scenario('design = "d.json"\nduration = 1.0\nseed = ' + "9" * 5001 + "\n", "s.toml")


@pytest.mark.parametrize("old, new, expected", [
    ("M_S = 2.0", "M_s = 2.0", "weights.error.M_s: unknown key (M_s in weights.error); did you mean M_S (docs/spec.md)?"),
    ("taylor_order = 2", "taylor_order = 2\ntaylor = 3",
     "sampling.taylor: unknown key (taylor in sampling); did you mean taylor_order (docs/spec.md)?"),
    ('solver = "CLARABEL"', 'solver = "CLARABEL"\nzzz = 1',
     "synthesis.zzz: unknown key (zzz in synthesis); check the spelling against docs/spec.md"),
])
def test_a_misspelled_key_gets_a_did_you_mean(old, new, expected):
    from lpvgen.runtime.errors import SpecError
    from lpvgen.spec.document import parse_spec

    text = (ROOT / "examples/t_pendulum/design.toml").read_text()
    assert old in text
    with pytest.raises(SpecError) as raised:
        parse_spec(text.replace(old, new, 1))
    assert str(raised.value) == expected
