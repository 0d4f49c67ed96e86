"""The compiled-template cache of ``lpvgen emit`` changes nothing but the time.

The same C, byte for byte, with the cache cold, warm, turned off, unwritable or damaged; an entry
compiled from another template text, or with other environment options, is never used.
"""

import jinja2
import pytest
from test_codegen_c import CASES, synthetic_controller

from lpvgen.codegen import c as codegen_c
from lpvgen.codegen.template_cache import CACHE_DIR_VARIABLE, TemplateCache, cache_folder, template_cache


def rendered(case: int = 1) -> dict[str, bytes]:
    context = codegen_c.template_context(synthetic_controller(CASES[case]), prefix="t_cache")
    return codegen_c.render_files(context)


def entries(folder):
    return sorted(folder.glob("templates-*.cache"))


def test_warm_cache_gives_the_same_files(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_DIR_VARIABLE, "")
    reference = rendered()
    folder = tmp_path / "cache"
    monkeypatch.setenv(CACHE_DIR_VARIABLE, str(folder))
    cold = rendered()
    assert len(entries(folder)) == len(codegen_c.TEMPLATES)
    stamps = {p: p.stat().st_mtime_ns for p in entries(folder)}
    warm = rendered()
    assert cold == reference and warm == reference
    assert {p: p.stat().st_mtime_ns for p in entries(folder)} == stamps  # read, not rewritten


def test_warm_cache_skips_the_compiler(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_DIR_VARIABLE, str(tmp_path))
    rendered()
    calls = []
    original = jinja2.Environment.compile

    def counting(self, *args, **kwargs):
        calls.append(args[1] if len(args) > 1 else kwargs.get("name"))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(jinja2.Environment, "compile", counting)
    rendered()
    assert calls == []


def test_damaged_entries_are_compiled_again(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_DIR_VARIABLE, "")
    reference = rendered()
    monkeypatch.setenv(CACHE_DIR_VARIABLE, str(tmp_path))
    rendered()
    damaged = entries(tmp_path)
    for i, path in enumerate(damaged):  # truncated, garbage, empty
        data = path.read_bytes()
        path.write_bytes((data[: len(data) // 2], b"\x00garbage" * 7, b"")[i % 3])
    assert rendered() == reference


def test_unwritable_folder_is_no_cache(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_DIR_VARIABLE, "")
    reference = rendered()
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("a file where the cache folder would be")
    monkeypatch.setenv(CACHE_DIR_VARIABLE, str(blocker / "cache"))
    assert template_cache("options") is None
    assert rendered() == reference


def test_folder_choice(tmp_path, monkeypatch):
    monkeypatch.setenv(CACHE_DIR_VARIABLE, "")
    assert cache_folder() is None
    monkeypatch.delenv(CACHE_DIR_VARIABLE)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_folder() == tmp_path / "lpvgen"
    monkeypatch.setenv(CACHE_DIR_VARIABLE, str(tmp_path / "mine"))
    assert cache_folder() == tmp_path / "mine"


@pytest.mark.parametrize("change", ["source", "options"])
def test_stale_entry_is_not_used(tmp_path, change):
    sources = {"t.j2": "first {{ x }}\n"}

    def environment(options: str, keep_trailing_newline: bool = True) -> jinja2.Environment:
        return jinja2.Environment(loader=jinja2.DictLoader(sources), keep_trailing_newline=keep_trailing_newline,
                                  bytecode_cache=TemplateCache(tmp_path, options))

    assert environment("a").get_template("t.j2").render(x=1) == "first 1\n"
    assert len(entries(tmp_path)) == 1
    if change == "source":
        sources["t.j2"] = "second {{ x }}\n"
        assert environment("a").get_template("t.j2").render(x=2) == "second 2\n"
    else:  # the same text compiled with other options gets its own entry
        text = environment("b", keep_trailing_newline=False).get_template("t.j2").render(x=3)
        assert text == "first 3"
        assert len(entries(tmp_path)) == 2
