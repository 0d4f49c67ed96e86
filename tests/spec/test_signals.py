"""Named signals of the spec: parsing, defaults, the model's own, and every bad input.

Each bad input goes through the CLI: exit 2, one ``lpvgen design: error:`` line naming the field,
nothing written. docs/errors.md lists them in its "Signals" section.
"""

import dataclasses
import shutil
import subprocess

import numpy as np
import pytest
from conftest import pendulum_spec_text, servo_spec_text
from test_codegen_c import WARNING_FLAGS

from lpvgen.cli.main import main
from lpvgen.codegen import emit_c
from lpvgen.runtime.errors import SpecError
from lpvgen.spec.document import parse_spec
from lpvgen.spec.signals import Signal, Signals

MOTOR = """name = "motor"
[plant]
A = [[0.0, 1.0], [0.0, -20.0]]
B = [[0.0], [400.0]]
C = [[1.0, 0.0], [0.0, 1.0]]
{inputs}
{outputs}
[sampling]
h_min = 0.0005
h_max = 0.005
[problem]
tracked = [[1.0, 0.0]]
{tracked}
"""
INPUTS = """[[plant.inputs]]
name = "voltage"
unit = "V"
min = -12.0
max = 12.0"""
OUTPUTS = """[[plant.outputs]]
name = "angle"
unit = "rad"
[[plant.outputs]]
name = "speed"
unit = "rad/s\""""


def motor(inputs: str = INPUTS, outputs: str = OUTPUTS, tracked: str = "") -> str:
    return MOTOR.format(inputs=inputs, outputs=outputs, tracked=tracked)


def test_named_signals_of_a_tracking_spec():
    signals = parse_spec(motor(tracked='tracked_names = ["position"]')).signals
    assert signals.inputs == (Signal("voltage", "V", -12.0, 12.0),)
    assert signals.outputs == (Signal("angle", "rad"), Signal("speed", "rad/s"))
    # the tracked row equals C's first row: the name given, the unit of that output
    assert signals.tracked == (Signal("position", "rad"),)
    assert signals.input_limits == ((-12.0, 12.0),)
    assert signals.outputs[1].label() == "speed (rad/s)"


def test_tracked_row_takes_the_name_of_the_output_it_equals():
    assert parse_spec(motor()).signals.tracked == (Signal("angle", "rad"),)


def test_defaults_without_tables():
    signals = parse_spec(motor(inputs="", outputs="")).signals
    assert signals == Signals.defaults(1, 2, 1)
    assert [s.name for s in signals.outputs] == ["y0", "y1"] and signals.tracked[0].name == "e0"
    assert signals.input_limits == (None,)


def test_limits_are_optional_per_input():
    signals = parse_spec(motor(inputs='[[plant.inputs]]\nname = "voltage"\nunit = "V"')).signals
    assert signals.inputs == (Signal("voltage", "V"),) and not signals.inputs[0].limited


def test_pendulum_model_supplies_its_own_signals():
    from lpvgen.models import t_pendulum

    signals = parse_spec(pendulum_spec_text()).signals
    assert signals.inputs == (Signal("force", "N", -t_pendulum.FORCE_LIMIT, t_pendulum.FORCE_LIMIT),)
    assert signals.outputs == (Signal("z", "m"), Signal("theta", "rad"))
    assert signals.tracked == (Signal("theta", "rad"),)
    # the model's C matrix: θ is the second output, as the names say
    _, _, C, _ = t_pendulum.linearise()
    assert C[1, t_pendulum.THETA_STATE_INDEX] == 1.0


def test_spec_tables_replace_the_models():
    text = pendulum_spec_text().replace('model = "t_pendulum"', 'model = "t_pendulum"\n'
                                        '[[plant.inputs]]\nname = "F"\nunit = "N"\nmin = -0.5\nmax = 0.5')
    assert parse_spec(text).signals.inputs == (Signal("F", "N", -0.5, 0.5),)


GENERAL = servo_spec_text("h_min = 0.01\nh_max = 0.03", """[[problem.w]]
name = "load"
unit = "N*m"
[[problem.w]]
name = "noise"
unit = "rad"
[[problem.z]]
name = "position_error"
unit = "rad"
[[problem.z]]
name = "effort"
""").replace("[sampling]", '[[plant.inputs]]\nname = "torque"\nunit = "N*m"\nmin = -2.0\nmax = 2.0\n'
             '[[plant.outputs]]\nname = "angle"\nunit = "rad"\n[sampling]')


def test_general_kind_names_w_and_z():
    signals = parse_spec(GENERAL).signals
    assert signals.w == (Signal("load", "N*m"), Signal("noise", "rad"))
    assert signals.z == (Signal("position_error", "rad"), Signal("effort"))
    assert signals.inputs == (Signal("torque", "N*m", -2.0, 2.0),) and signals.tracked == ()


def _replace(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


BAD = [
    ("input_count", motor(inputs=INPUTS + "\n" + INPUTS.replace("voltage", "other")),
     "plant.inputs: 2 entries, expected 1; give one per plant input"),
    ("output_count", motor(outputs=OUTPUTS.split("[[plant.outputs]]\nname = \"speed\"")[0]),
     "plant.outputs: 1 entries, expected 2"),
    ("tracked_count", motor(tracked='tracked_names = ["a", "b"]'), "problem.tracked_names: 2 entries, expected 1"),
    ("duplicate_name", motor(outputs=OUTPUTS.replace('"speed"', '"Angle"')),
     "plant.outputs[1].name = 'Angle': duplicate of plant.outputs[0]"),
    ("min_not_below_max", motor(inputs=INPUTS.replace("min = -12.0", "min = 12.0")),
     "plant.inputs[0].min = 12.0 >= max = 12.0"),
    ("nan_limit", motor(inputs=INPUTS.replace("max = 12.0", "max = nan")), "plant.inputs[0].max = nan: must be finite"),
    ("one_limit", motor(inputs=INPUTS.replace("max = 12.0", "")), "plant.inputs[0].max: missing; give both"),
    ("name_not_identifier", motor(inputs=INPUTS.replace('"voltage"', '"volt age"')),
     "plant.inputs[0].name = 'volt age': must be a C identifier"),
    ("name_missing", motor(inputs=INPUTS.replace('name = "voltage"', "")), "plant.inputs[0].name: missing"),
    ("signal_unknown_key", motor(inputs=INPUTS + '\nunits = "V"'), "plant.inputs[0].units: unknown key"),
    ("inputs_not_tables", motor(inputs='inputs = "voltage"').replace("[plant]\n", "[plant]\n"),
     "plant.inputs: expected an array of tables [[plant.inputs]]"),
    ("w_in_tracking", motor(tracked='[[problem.w]]\nname = "r"'), "problem.w: only for kind = \"general\""),
    ("tracked_names_in_general", _replace(GENERAL, 'kind = "general"', 'kind = "general"\ntracked_names = ["a"]'),
     "problem.tracked_names: only for kind = \"tracking\""),
    ("z_count", _replace(GENERAL, '[[problem.z]]\nname = "effort"\n', ""), "problem.z: 1 entries, expected 2"),
    ("input_name_too_long", motor(inputs=INPUTS.replace('"voltage"', '"' + "v" * 64 + '"')),
     "plant.inputs[0].name = 'vvvvvvvvvvvv…': is 64 characters long, at most 32"),
    ("output_name_too_long", motor(outputs=OUTPUTS.replace('"speed"', '"' + "s" * 300 + '"')),
     "plant.outputs[1].name = 'ssssssssssss…': is 300 characters long, at most 32"),
]


@pytest.mark.parametrize("text, message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_signal_table_gives_one_named_line_and_writes_nothing(text, message, tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    code = main(["design", str(spec), "-o", str(tmp_path / "design.json")])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if ": error: " in line]
    assert code == 2, err
    assert len(errors) == 1 and message in errors[0], err
    assert errors[0].startswith("lpvgen design: error: ") and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml"]


def test_bad_signal_cases_are_documented():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "errors.md").read_text()
    for name, _, message in BAD:
        assert f"`{name}`" in doc and message.split(": ")[0] in doc, name


def test_signal_names_whose_macros_clash_are_refused(pendulum_design, tmp_path):
    signals = dataclasses.replace(pendulum_design.spec.signals, outputs=(Signal("z", "m"), Signal("theta_ref")))
    with pytest.raises(SpecError, match="T_PENDULUM_Y_THETA_REF clashes"):
        emit_c(pendulum_design.controller, tmp_path / "c", prefix="t_pendulum", signals=signals)
    assert not (tmp_path / "c").exists()


def test_the_longest_names_fit_but_a_macro_beyond_63_characters_is_refused(pendulum_design, tmp_path):
    """32 characters is the limit of a signal name and of a prefix; their macros must also stay within
    the 63 significant characters C99 guarantees, which the emitter checks for the prefix it is given."""
    assert parse_spec(motor(inputs=INPUTS.replace('"voltage"', '"' + "v" * 32 + '"'))).signals.inputs[0].name == "v" * 32
    inputs = (Signal("f" * 32, "N", -1.0, 1.0),)
    signals = dataclasses.replace(pendulum_design.spec.signals, inputs=inputs)
    emit_c(pendulum_design.controller, tmp_path / "short", prefix="p" * 24, signals=signals)  # 24 + 7 + 32 = 63
    assert f"#define {'P' * 24}_U_MAX_{'F' * 32} " in (tmp_path / "short" / f"{'p' * 24}.h").read_text()
    with pytest.raises(SpecError, match=r"plant.inputs\[0\].name = 'f+': its C macro P+… is 64 characters long"):
        emit_c(pendulum_design.controller, tmp_path / "long", prefix="p" * 25, signals=signals)
    assert not (tmp_path / "long").exists()


@pytest.mark.parametrize("low, high", [(1.0, 1.000000001), (-1e-46, 1e-46), (100.0, 100.000001)])
def test_single_precision_refuses_limits_that_round_to_one_float(pendulum_design, tmp_path, low, high):
    assert low < high and np.float32(low) == np.float32(high)  # the case: distinct doubles, one float
    signals = dataclasses.replace(pendulum_design.spec.signals, inputs=(Signal("force", "N", low, high),))
    with pytest.raises(SpecError, match=r"plant.inputs\[0\].min = .* both round to .* in single precision"):
        emit_c(pendulum_design.controller, tmp_path / "c", prefix="t_pendulum", precision="single",
               signals=signals)
    assert not (tmp_path / "c").exists()
    emit_c(pendulum_design.controller, tmp_path / "d", prefix="t_pendulum", signals=signals)  # double: distinct
    header = (tmp_path / "d" / "t_pendulum.h").read_text()
    assert f"U_MIN_FORCE {low!r} " in header.replace("(", "").replace(")", "")
    assert f"U_MAX_FORCE {high!r} " in header.replace("(", "").replace(")", "")


def test_header_lists_every_signal_with_its_macro(pendulum_design, tmp_path):
    emit_c(pendulum_design.controller, tmp_path / "c", prefix="t_pendulum", signals=pendulum_design.spec.signals)
    header = (tmp_path / "c" / "t_pendulum.h").read_text()
    for line in ("#define T_PENDULUM_Y_THETA_REF 0 /* reference, rad */",
                 "#define T_PENDULUM_Y_Z 1 /* measurement, m */",
                 "#define T_PENDULUM_Y_THETA 2 /* measurement, rad */",
                 "#define T_PENDULUM_U_FORCE 0 /* N */",
                 "#define T_PENDULUM_U_MIN_FORCE (-1.0) ", "#define T_PENDULUM_U_MAX_FORCE 1.0 ",
                 " *   y[0]  theta_ref  (rad)  reference", " *   y[2]  theta  (rad)  measurement",
                 " *   u[0]  force  (N)  clamped to [-1.0, 1.0]"):
        assert line in header, line
    readme = (tmp_path / "c" / "README.md").read_text()
    assert "no anti-windup" in readme and "`T_PENDULUM_U_MAX_FORCE`" in readme


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
@pytest.mark.parametrize("precision", ["double", "single"])
def test_clamping_controller_compiles_warning_free(pendulum_design, tmp_path, compiler, precision):
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} not installed")
    folder = tmp_path / "c"
    emit_c(pendulum_design.controller, folder, prefix="t_pendulum", precision=precision,
           signals=pendulum_design.spec.signals)
    defines = ["-DLPV_USE_FLOAT"] if precision == "single" else []
    sources = [str(folder / name) for name in ("t_pendulum.c", "lpv_runtime.c", "main.c")]
    compiled = subprocess.run([compiler, *WARNING_FLAGS, *defines, "-c", *sources], cwd=tmp_path,
                              capture_output=True, text=True)
    assert compiled.returncode == 0 and compiled.stderr == "", compiled.stderr
    literal = "1.0f" if precision == "single" else "1.0"
    assert f"#define T_PENDULUM_U_MAX_FORCE {literal} " in (folder / "t_pendulum.h").read_text()
    assert np.isfinite(pendulum_design.spec.signals.inputs[0].max)


def test_python_flags_equal_the_runtime_header():
    import re
    from pathlib import Path

    from lpvgen.synthesis import controller

    header = (Path(__file__).resolve().parents[2] / "c_runtime" / "lpv_runtime.h").read_text()
    defined = {name: int(value) for name, value in re.findall(r"^#define LPV_FLAG_(\w+)\s+(\d+)", header, re.M)}
    python = {name[5:]: getattr(controller, name) for name in dir(controller) if name.startswith("FLAG_")}
    assert defined == python and defined["U_SATURATED"] == 32
