"""The switching class a design claims: ``[sampling] max_rate`` and ``dwell``, read, recorded and stated.

The class is checked against a plain loop over the sequence (not numpy's diff), the record of
design.json against the spec it embeds, and the header's macros by compiling them.
"""

import json
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import cached_design, pendulum_spec_text, rehashed

from lpvgen.artifact.design_record import Design
from lpvgen.codegen.c import emit_c
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.spec.switching import SwitchingClass

BASE = pendulum_spec_text()


def _with(lines: str) -> str:
    return BASE.replace("h_max = 0.003", f"h_max = 0.003\n{lines}", 1)


def _violations_by_hand(periods, max_rate, dwell) -> int:
    """The definition, one sample at a time: a change too large, or too soon after the last change."""
    count, last_change = 0, None
    for k in range(1, len(periods)):
        step = periods[k] - periods[k - 1]
        bad = max_rate is not None and abs(step) > max_rate * (1 + 1e-9)
        if step != 0.0:
            if dwell is not None and last_change is not None and k - last_change < dwell:
                bad = True
            last_change = k
        count += bad
    return count


def test_the_spec_reads_the_class_and_defaults_to_arbitrary():
    assert parse_spec(BASE).sampling.switching == SwitchingClass()
    assert parse_spec(BASE).sampling.switching.kind == "arbitrary"
    both = parse_spec(_with("max_rate = 0.0002\ndwell = 4")).sampling.switching
    assert (both.kind, both.max_rate, both.dwell) == ("rate_bounded_dwell", 0.0002, 4)
    assert parse_spec(_with("max_rate = 0.0002")).sampling.switching.kind == "rate_bounded"
    assert parse_spec(_with("dwell = 4")).sampling.switching.kind == "dwell"
    with pytest.raises(SpecError, match=r"^sampling.max_rate = 0.005: not below h_max - h_min"):
        parse_spec(_with("max_rate = 0.005"))
    with pytest.raises(SpecError, match=r"^sampling.dwell = 0: must be >= 2"):
        parse_spec(_with("dwell = 0"))
    with pytest.raises(SpecError, match=r"^sampling.max_rat: unknown key .*did you mean max_rate"):
        parse_spec(_with("max_rat = 1e-4"))


@pytest.mark.parametrize("max_rate, dwell", [(None, None), (2e-4, None), (None, 3), (2e-4, 3), (1e-9, 7)])
def test_violations_count_what_the_definition_counts(max_rate, dwell):
    rng = np.random.default_rng(5)
    cls = SwitchingClass(max_rate, dwell)
    for _ in range(40):
        # runs of held periods with steps of mixed sizes: every kind of violation occurs
        runs = rng.integers(1, 6, size=12)
        values = 1e-3 + np.cumsum(rng.choice([0.0, 1e-4, 2e-4, 3e-4, -2e-4], size=12))
        periods = np.repeat(values, runs).tolist()
        assert cls.violations(periods) == _violations_by_hand(periods, max_rate, dwell)
        assert cls.admits(periods) == (cls.violations(periods) == 0)
    held = [1e-3] * 4 + [1.2e-3] * 3 + [1.4e-3] * 3
    assert SwitchingClass(2e-4, 3).violations(held) == 0
    assert SwitchingClass(2e-4, 4).violations(held) == 1    # the second change comes 3 samples after the first
    assert SwitchingClass(1e-4, None).violations(held) == 2


@pytest.fixture(scope="module")
def declared_design():
    """The pendulum's design under a spec that also declares a class (the class changes no synthesis)."""
    design = cached_design(BASE)
    return replace(design, spec=parse_spec(_with("max_rate = 0.0002\ndwell = 3")))


def test_design_json_records_the_class_and_refuses_another(declared_design, tmp_path):
    data = json.loads(declared_design.dumps())
    assert data["switching"] == {"kind": "rate_bounded_dwell", "max_rate": 0.0002, "dwell": 3}
    loaded = Design.loads(declared_design.dumps())
    assert loaded.spec.sampling.switching == SwitchingClass(0.0002, 3)
    assert loaded.dumps() == declared_design.dumps()
    # a file without the record is one written before it: arbitrary, and only if its spec says so
    plain = json.loads(cached_design(BASE).dumps())
    assert plain["switching"]["kind"] == "arbitrary"
    del plain["switching"]
    assert Design.loads(json.dumps(rehashed(plain))).spec.sampling.switching.arbitrary
    del data["switching"]
    with pytest.raises(SpecError, match="switching: missing, but the spec declares"):
        Design.loads(json.dumps(rehashed(data)))
    data["switching"] = {"kind": "rate_bounded_dwell", "max_rate": 0.0003, "dwell": 3}
    with pytest.raises(SpecError, match="max_rate = 0.0003"):
        Design.loads(json.dumps(rehashed(data)))


@pytest.mark.parametrize("precision", ["double", "single"])
def test_the_header_states_the_class_and_compiles(declared_design, tmp_path, precision):
    folder = emit_c(declared_design.controller, tmp_path / "c", prefix="t_pendulum", precision=precision,
                    signals=declared_design.spec.signals, switching=declared_design.spec.sampling.switching)
    header = (Path(folder) / "t_pendulum.h").read_text()
    assert "Switching class the design claims: rate-bounded dwell-time switching, |h_(k+1) - h_k| <= " \
           "0.0002 s and h held >= 3 samples after each change" in header
    literal = "0.0002f" if precision == "single" else "0.0002"
    assert f"#define T_PENDULUM_MAX_RATE {literal} " in header
    assert "#define T_PENDULUM_DWELL 3 " in header
    plain = emit_c(declared_design.controller, tmp_path / "plain", prefix="t_pendulum", precision=precision,
                   signals=declared_design.spec.signals)
    plain_header = (Path(plain) / "t_pendulum.h").read_text()
    assert "Switching class the design claims: arbitrary switching." in plain_header
    assert "#define T_PENDULUM_DWELL 1 " in plain_header
    # the class is in the header only: the tables and the code are the same
    assert (Path(folder) / "t_pendulum.c").read_bytes() == (Path(plain) / "t_pendulum.c").read_bytes()
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    probe = tmp_path / "probe.c"
    probe.write_text('#include "t_pendulum.h"\ndouble rate(void);\nint dwell(void);\n'
                     "double rate(void) { return (double)T_PENDULUM_MAX_RATE; }\n"
                     "int dwell(void) { return T_PENDULUM_DWELL; }\n")
    flags = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Werror"]
    defines = ["-DLPV_USE_FLOAT"] if precision == "single" else []
    run = subprocess.run(["gcc", *flags, *defines, "-I", str(folder), "-c", str(probe), "-o", str(tmp_path / "p.o")],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
