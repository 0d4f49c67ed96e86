"""Emit never loses a file: lpvgen owns exactly the files of its manifest.

Every case of the issue is here: a home-like folder and a firmware folder (foreign files, a
vendored runtime), a re-emit into an earlier emit beside a CMake build tree, the user's notes and
the design.json being emitted, and SIGINT, SIGTERM or an error injected between any two steps of
the write (through the step hook of lpvgen.runtime.outputs, not timing luck). After each: the old complete
output or the new complete one, every foreign file byte-identical, no temporary file left.
"""

import hashlib
import json
import os
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from test_codegen_c import CASES, synthetic_controller

from lpvgen.cli.main import main
from lpvgen.codegen import c as codegen_c
from lpvgen.codegen import emit_c
from lpvgen.runtime import outputs
from lpvgen.runtime.errors import SpecError
from lpvgen.runtime.outputs import MANIFEST_NAME, write_bytes_atomic, write_folder, write_text_atomic

PREFIX = "t_lpv"


def tree(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` with its bytes (None for folders)."""
    return {p.relative_to(folder).as_posix(): (None if p.is_dir() else p.read_bytes())
            for p in sorted(folder.rglob("*"))}


def emit(outdir: Path, case: int = 0, prefix: str = PREFIX, **kwargs) -> Path:
    return emit_c(synthetic_controller(CASES[case]), outdir, prefix=prefix, **kwargs)


_RENDERED: dict[int, dict[str, bytes]] = {}


def write_case(outdir: Path, case: int) -> Path:
    """What emit_c writes for ``case`` (rendered once), through the same write_folder."""
    if case not in _RENDERED:
        context = codegen_c.template_context(synthetic_controller(CASES[case]), prefix=PREFIX)
        _RENDERED[case] = codegen_c.render_files(context)
    return write_folder(_RENDERED[case], outdir)


def expected_emit(tmp_path: Path, case: int, prefix: str = PREFIX) -> dict[str, bytes | None]:
    """What a fresh emit of ``case`` into an empty folder holds."""
    return tree(emit(tmp_path / f"reference-{case}-{prefix}", case, prefix))


def user_files(folder: Path) -> dict[str, bytes]:
    """A user's files: dotfiles, a project, a git folder, a cmake build tree."""
    files = {".bashrc": b"export PS1='$ '\n", "app.c": b"int main(void) { return 0; }\n",
             "board.h": b"#define LED 13\n", "my_notes.txt": b"gains tuned on 3 May\n",
             ".git/HEAD": b"ref: refs/heads/main\n", "cmake/CMakeCache.txt": b"CMAKE_BUILD_TYPE:STRING=\n",
             "cmake/CMakeFiles/x.o": b"\x7fELF"}
    for name, content in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(content)
    return files


def assert_user_files_intact(folder: Path, files: dict[str, bytes]) -> None:
    for name, content in files.items():
        assert (folder / name).read_bytes() == content, name


def no_temporaries(folder: Path) -> bool:
    return not [p for p in folder.rglob("*") if outputs.TEMPORARY_TAG in p.name]


# ------------------------------------------------------------------------------ foreign folders
def test_home_like_folder_without_manifest_is_refused_and_untouched(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    user_files(home)
    (home / "lpv_runtime.h").write_text("/* someone else's runtime */\n")
    before = tree(home)
    with pytest.raises(SpecError, match="holds files lpvgen did not write .* and no lpvgen-manifest.json"):
        emit(home)
    assert tree(home) == before
    # --force adds beside foreign files, but never overwrites one: lpv_runtime.h is not lpvgen's
    with pytest.raises(SpecError, match=r"lpv_runtime.h \(not written by lpvgen\) would be overwritten"):
        emit(home, force=True)
    assert tree(home) == before


def test_forced_emit_into_a_firmware_folder_adds_files_and_keeps_every_foreign_one(tmp_path):
    firmware = tmp_path / "firmware"
    firmware.mkdir()
    files = user_files(firmware)
    runtime = expected_emit(tmp_path, 0)["lpv_runtime.h"]
    (firmware / "lpv_runtime.h").write_bytes(runtime)  # vendored, identical: adopted
    emit(firmware, force=True)
    assert_user_files_intact(firmware, files)
    fresh = expected_emit(tmp_path, 0)
    manifest = json.loads((firmware / MANIFEST_NAME).read_text())
    assert sorted(manifest["files"]) == sorted(n for n in fresh if n != MANIFEST_NAME)
    for name, content in fresh.items():
        assert (firmware / name).read_bytes() == content, name
    assert no_temporaries(firmware)


def test_reemit_into_an_earlier_emit_keeps_build_tree_notes_and_the_design_file(tmp_path):
    """The README workflow: cmake -B <out>/cmake, notes and design.json in the output folder."""
    out = tmp_path / "out"
    emit(out, 0)
    files = user_files(out)
    (out / "design.json").write_text("{}")
    emit(out, 1)
    assert_user_files_intact(out, files)
    assert (out / "design.json").read_text() == "{}"
    for name, content in expected_emit(tmp_path, 1).items():
        assert (out / name).read_bytes() == content, name
    assert no_temporaries(out)


def test_reemit_with_a_new_prefix_leaves_the_old_files_and_lists_only_the_new(tmp_path, caplog):
    """lpvgen deletes nothing: a file the manifest names but this emit does not write stays."""
    out = tmp_path / "out"
    emit(out, 0, prefix="old_name")
    old = {name: (out / name).read_bytes() for name in ("old_name.h", "old_name.c")}
    files = user_files(out)
    emit(out, 1, prefix=PREFIX)
    assert {name: (out / name).read_bytes() for name in old} == old
    assert_user_files_intact(out, files)
    owned = json.loads((out / MANIFEST_NAME).read_text())["files"]
    assert f"{PREFIX}.h" in owned and "old_name.h" not in owned and "old_name.c" not in owned
    assert "old_name.h is listed in lpvgen-manifest.json but not written now; left in place" in caplog.text
    emit(out, 0, prefix="old_name")  # the same content again: adopted, listed again
    assert "old_name.h" in json.loads((out / MANIFEST_NAME).read_text())["files"]


def test_a_hand_edited_manifest_cannot_make_lpvgen_delete_a_users_file(tmp_path):
    """A manifest that lists the user's notes.txt with its true sha256: the next emit keeps the file."""
    out = tmp_path / "out"
    emit(out, 0)
    notes = out / "notes.txt"
    notes.write_bytes(b"my notes\n")
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    manifest["files"]["notes.txt"] = hashlib.sha256(b"my notes\n").hexdigest()
    (out / MANIFEST_NAME).write_text(json.dumps(manifest))
    emit(out, 1)
    assert notes.read_bytes() == b"my notes\n"
    assert "notes.txt" not in json.loads((out / MANIFEST_NAME).read_text())["files"]


def test_an_edited_generated_file_is_never_overwritten(tmp_path):
    out = tmp_path / "out"
    emit(out, 0)
    with (out / "main.c").open("a") as handle:
        handle.write("/* my change */\n")
    before = tree(out)
    for force in (False, True):
        with pytest.raises(SpecError, match=r"main.c \(edited since lpvgen wrote it\)"):
            emit(out, 1, force=force)
        assert tree(out) == before


def test_an_edited_file_that_is_no_longer_generated_is_left_in_place(tmp_path):
    out = tmp_path / "out"
    emit(out, 0, prefix="old_name")
    (out / "old_name.h").write_text("/* mine now */\n")
    emit(out, 1, prefix=PREFIX)
    assert (out / "old_name.h").read_text() == "/* mine now */\n"


@pytest.mark.parametrize("names", [{".bashrc": "0" * 64}, {"../escape.txt": "0" * 64}, {"a/b.c": "0" * 64},
                                   {"main.c": "not a hash"}])
def test_a_manifest_naming_files_lpvgen_never_writes_is_refused(tmp_path, names):
    out = tmp_path / "out"
    emit(out, 0)
    (out / MANIFEST_NAME).write_text(json.dumps({"format": 1, "generator": "lpvgen", "files": names}))
    before = tree(out)
    with pytest.raises(SpecError, match="lpvgen-manifest.json"):
        emit(out, 1)
    assert tree(out) == before


@pytest.mark.parametrize("content", [b"", b"[]", b"{\"files\": {}}", b"\xff\xfe", b"[" * 100_000])
def test_a_corrupt_manifest_is_refused(tmp_path, content):
    out = tmp_path / "out"
    emit(out, 0)
    (out / MANIFEST_NAME).write_bytes(content)
    with pytest.raises(SpecError, match="lpvgen-manifest.json"):
        emit(out, 1)


def test_cli_emit_into_a_foreign_folder_exits_2_with_one_line_and_force_keeps_the_files(tmp_path, capsys):
    from conftest import cached_design, pendulum_spec_text

    design_file = tmp_path / "project" / "design.json"
    design_file.parent.mkdir()
    cached_design(pendulum_spec_text()).save(design_file)
    files = user_files(design_file.parent)
    before = tree(design_file.parent)
    code = main(["emit", str(design_file), "-o", str(design_file.parent)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--force" in err and "Traceback" not in err
    assert tree(design_file.parent) == before
    assert main(["emit", str(design_file), "-o", str(design_file.parent), "--force"]) == 0
    assert_user_files_intact(design_file.parent, files)
    assert (design_file.parent / "t_pendulum.h").is_file()
    assert main(["emit", str(design_file), "-o", str(design_file.parent)]) == 0  # a manifest now


# ---------------------------------------------------------------------------------- interrupts
def write_steps(tmp_path: Path) -> list[str]:
    """The step names of a re-emit of case 0 over case 1 beside user files (recorded once)."""
    out = tmp_path / "record"
    write_case(out, 1)
    user_files(out)
    steps: list[str] = []
    outputs._STEP_HOOK = steps.append
    try:
        write_case(out, 0)
    finally:
        outputs._STEP_HOOK = None
    return steps


@pytest.fixture(autouse=True)
def sigint_raises_keyboard_interrupt():
    """Python's own SIGINT handler for every test here, whatever the process inherited.

    A shell starts background jobs with SIGINT ignored (``cmd &``), and the write guard rightly
    leaves an ignored signal ignored: these tests then saw no interrupt at all.
    """
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.fixture
def prepared(tmp_path):
    """An earlier emit (case 1) beside user files, the expected old and new contents, and the steps."""
    old, new = expected_emit(tmp_path, 1), expected_emit(tmp_path, 0)
    return old, new, write_steps(tmp_path)


def generated_part(folder: Path, files: dict[str, bytes]) -> dict[str, bytes | None]:
    """The files of ``folder`` that are not the user's (nor the user's folders)."""
    return {name: content for name, content in tree(folder).items()
            if name not in files and content is not None}


def test_the_write_has_the_documented_steps(prepared):
    _, new, steps = prepared
    assert steps.index("commit") == len(new)  # every file (and the manifest) staged first
    assert steps[-1] == "done" and "manifest" in steps
    assert steps.index("manifest") > max(i for i, s in enumerate(steps) if s.startswith("replaced"))


def test_sigint_between_any_two_steps_leaves_the_old_or_the_new_complete_output(tmp_path, prepared):
    old, new, steps = prepared
    for k, step in enumerate(steps):
        out = tmp_path / f"sigint-{k}"
        write_case(out, 1)
        files = user_files(out)

        def hook(name, step=step):
            if name == step:
                os.kill(os.getpid(), signal.SIGINT)

        outputs._STEP_HOOK = hook
        try:
            with pytest.raises(KeyboardInterrupt):
                write_case(out, 0)
        finally:
            outputs._STEP_HOOK = None
        expected = old if k <= steps.index("commit") else new  # "commit" is the last step before it
        assert generated_part(out, files) == expected, step
        assert_user_files_intact(out, files)
        assert no_temporaries(out), step
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_error_at_any_step_before_the_commit_ends_restores_the_old_output(tmp_path, prepared):
    old, _, steps = prepared
    for k, step in enumerate(steps[: steps.index("manifest") + 1]):
        out = tmp_path / f"error-{k}"
        write_case(out, 1)
        files = user_files(out)

        def hook(name, step=step):
            if name == step:
                raise OSError(28, "No space left on device")

        outputs._STEP_HOOK = hook
        try:
            with pytest.raises(SpecError, match="No space left on device"):
                write_case(out, 0)
        finally:
            outputs._STEP_HOOK = None
        assert generated_part(out, files) == old, step
        assert_user_files_intact(out, files)
        assert no_temporaries(out), step


def test_temporary_files_of_a_killed_write_do_not_block_the_next_and_are_removed(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    leftovers = [".t_lpv.c.0123abcd.lpvgen-tmp", ".main.c.deadbeef.lpvgen-tmp.old"]
    for name in leftovers:
        (out / name).write_text("half")
    (out / ".t_lpv.c.notours.lpvgen-tmp").write_text("a user's file that only looks alike")
    with pytest.raises(SpecError, match="notours"):  # foreign: refused without a manifest
        emit(out)
    (out / ".t_lpv.c.notours.lpvgen-tmp").unlink()
    emit(out)
    assert not any((out / name).exists() for name in leftovers)


def test_interrupted_first_emit_leaves_no_folder_behind(tmp_path):
    target = tmp_path / "new" / "deeper" / "out"
    outputs._STEP_HOOK = lambda name: os.kill(os.getpid(), signal.SIGINT) if name == "commit" else None
    try:
        with pytest.raises(KeyboardInterrupt):
            emit(target)
    finally:
        outputs._STEP_HOOK = None
    assert list(tmp_path.iterdir()) == []


SIGTERM_SCRIPT = textwrap.dedent("""
    import os, signal, sys
    sys.path[:0] = {tests!r}
    from test_codegen_c import CASES, synthetic_controller
    from lpvgen.runtime import outputs
    from lpvgen.codegen import emit_c
    step = sys.argv[2]
    outputs._STEP_HOOK = lambda name: os.kill(os.getpid(), signal.SIGTERM) if name == step else None
    emit_c(synthetic_controller(CASES[0]), sys.argv[1], prefix="t_lpv")
    print("returned")
""")


@pytest.mark.parametrize("when", ["before", "during"])
def test_sigterm_before_or_during_the_commit_ends_the_process_with_a_complete_folder(tmp_path, prepared, when):
    old, new, steps = prepared
    step = steps[1] if when == "before" else next(s for s in steps if s.startswith("replaced"))
    out = tmp_path / "out"
    emit(out, 1)
    files = user_files(out)
    here = Path(__file__).resolve().parent
    script = SIGTERM_SCRIPT.format(tests=[str(here), str(here.parent)])
    result = subprocess.run([sys.executable, "-c", script, str(out), step], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == -signal.SIGTERM, result.stderr
    assert "returned" not in result.stdout and "Traceback" not in result.stderr
    assert generated_part(out, files) == (old if when == "before" else new)
    assert_user_files_intact(out, files)
    assert no_temporaries(out)


# ------------------------------------------------------------------------------- file writers
@pytest.fixture
def umask_027():
    previous = os.umask(0o027)
    yield
    os.umask(previous)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_every_output_honours_the_umask(tmp_path, umask_027):
    write_text_atomic(tmp_path / "a.json", "{}\n")
    write_bytes_atomic(tmp_path / "b.csv", b"t,h\n")
    with outputs.atomic_output(tmp_path / "c.png") as temporary:
        assert temporary.suffix == ".png" and temporary.parent == tmp_path
        temporary.write_bytes(b"\x89PNG")
    folder = write_folder({"x.c": b"int x;\n"}, tmp_path / "out")
    for path in (tmp_path / "a.json", tmp_path / "b.csv", tmp_path / "c.png", folder / "x.c",
                 folder / MANIFEST_NAME):
        assert mode(path) == 0o640, path
    assert mode(folder) == 0o750


def test_design_json_honours_the_umask(tmp_path, umask_027):
    from conftest import cached_design, pendulum_spec_text

    path = cached_design(pendulum_spec_text()).save(tmp_path / "design.json")
    assert mode(path) == 0o640


def test_atomic_output_keeps_the_old_file_when_the_writer_fails(tmp_path):
    target = tmp_path / "figure.png"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), outputs.atomic_output(target) as temporary:
        temporary.write_bytes(b"half")
        raise RuntimeError("the writer failed")
    assert target.read_bytes() == b"old" and sorted(p.name for p in tmp_path.iterdir()) == ["figure.png"]


def test_sigint_before_the_rename_of_a_single_file_keeps_the_old_file(tmp_path):
    target = tmp_path / "design.json"
    target.write_text("old")
    outputs._STEP_HOOK = lambda name: os.kill(os.getpid(), signal.SIGINT) if name == "write design.json" else None
    try:
        with pytest.raises(KeyboardInterrupt):
            write_text_atomic(target, "new")
    finally:
        outputs._STEP_HOOK = None
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["design.json"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.parametrize("writer", [write_text_atomic, write_bytes_atomic])
def test_a_file_output_into_a_folder_path_or_a_missing_folder_is_one_named_error(tmp_path, writer):
    content = "x" if writer is write_text_atomic else b"x"
    with pytest.raises(SpecError, match="is a folder; give a file name"):
        writer(tmp_path, content)
    with pytest.raises(SpecError, match="does not exist"):
        writer(tmp_path / "no" / "file.json", content)
    assert list(tmp_path.iterdir()) == []


def test_manifest_is_reproducible_and_lists_the_sha256_of_every_file(tmp_path):
    files = {"b.c": b"int b;\n", "a.h": b"#define A 1\n"}
    first = write_folder(files, tmp_path / "one") / MANIFEST_NAME
    second = write_folder(dict(reversed(files.items())), tmp_path / "two") / MANIFEST_NAME
    assert first.read_bytes() == second.read_bytes()
    listed = json.loads(first.read_text())["files"]
    assert listed == {name: hashlib.sha256(content).hexdigest() for name, content in files.items()}


def test_a_failed_rename_in_the_commit_restores_the_old_output_and_leaves_no_temporary(tmp_path, monkeypatch):
    out = tmp_path / "out"
    write_case(out, 1)
    before = tree(out)
    real_replace = os.replace
    calls = []

    def failing_replace(source, target):
        calls.append(target)
        if Path(target).name == f"{PREFIX}.c" and outputs.TEMPORARY_TAG in Path(source).name:
            raise OSError(28, "No space left on device")
        return real_replace(source, target)

    monkeypatch.setattr(outputs.os, "replace", failing_replace)
    with pytest.raises(SpecError, match="No space left on device"):
        write_case(out, 0)
    assert tree(out) == before and calls
