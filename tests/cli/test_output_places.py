"""One rule for the default output place (README, "Output places"): the current folder, named after what
is written."""

import re

import pytest
from conftest import cached_design, pendulum_spec_text

from lpvgen.cli.main import build_parser, main

#: The default of each command's -o, as the README states it.
DEFAULTS = {"design": "design.json", "emit": "<prefix>/", "report": "report/", "cosim": "cosim/"}


def _help(command: str) -> str:
    sub = build_parser()._subparsers._group_actions[0].choices[command]
    return " ".join(sub.format_help().split())


@pytest.mark.parametrize("command", sorted(DEFAULTS))
def test_every_help_states_the_rule(command):
    assert f"(default: {DEFAULTS[command]} in the current folder)" in _help(command)


def test_the_readme_states_the_same_defaults():
    from pathlib import Path

    readme = " ".join((Path(__file__).resolve().parents[2] / "README.md").read_text().split())
    rule = readme[readme.index("**Output places.**"):][:700]
    for command, place in DEFAULTS.items():
        assert re.search(rf"`lpvgen {command}` → `{re.escape(place)}`", rule), command
    assert "simulate" in rule and "writes only what `-o` and `--plot` name" in rule


def test_simulate_without_an_output_writes_nothing():
    assert "default: none" in _help("simulate")


def test_design_and_emit_without_o_write_into_the_current_folder(tmp_path, monkeypatch, capsys):
    import lpvgen.pipeline.design

    design = cached_design(pendulum_spec_text())
    monkeypatch.setattr(lpvgen.pipeline.design, "design", lambda spec: design)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "spec.toml").write_text(pendulum_spec_text())
    assert main(["design", "spec.toml"]) == 0
    assert (tmp_path / "design.json").is_file()
    assert main(["emit", "design.json"]) == 0
    prefix = design.name
    assert (tmp_path / prefix / f"{prefix}.h").is_file()
    assert not (tmp_path / "build").exists()
    capsys.readouterr()
