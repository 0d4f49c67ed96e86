"""Outputs lose no file of the user's: concurrent writers, special files, append-only folders, big files.

Each test is a red-team case that failed before: two emits into one new folder at once, ``-o`` a
FIFO, a device or a symlink to one (as root ``design -o /dev/null`` replaced /dev/null), a spec
that is a FIFO (the open blocked), a re-emit into an append-only folder (an internal
PermissionError and six temporary files left), a multi-gigabyte file read whole to hash it.
"""

import os
import shutil
import subprocess
import sys
import threading
import tracemalloc
from pathlib import Path

import pytest
from conftest import cached_design, pendulum_spec_text
from test_codegen_c import CASES, synthetic_controller

from lpvgen.cli.main import main
from lpvgen.codegen import c as codegen_c
from lpvgen.runtime import folder_lock, outputs
from lpvgen.runtime.errors import SpecError
from lpvgen.runtime.outputs import read_manifest, write_folder, write_text_atomic

ROOT = Path(__file__).resolve().parents[2]


def rendered(case: int) -> dict[str, bytes]:
    return codegen_c.render_files(codegen_c.template_context(synthetic_controller(CASES[case]), prefix="t_lpv"))


def temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if outputs.TEMPORARY_TAG in p.name)


def assert_manifest_matches_disk(folder: Path, files: dict[str, bytes]) -> None:
    owned = read_manifest(folder)
    assert owned is not None and sorted(owned) == sorted(files)
    for name, digest in owned.items():
        assert outputs.sha256_of((folder / name).read_bytes()) == digest, name


# ------------------------------------------------------------------------------ concurrent writers
def test_a_second_writer_waits_for_the_first_and_the_manifest_matches_the_disk(tmp_path):
    """The race of two emits into one new folder, made certain: B starts while A is staged."""
    out = tmp_path / "race"
    first, second = rendered(0), rendered(1)
    results: dict[str, object] = {}

    def writer_b():
        try:
            results["b"] = write_folder(second, out)
        except Exception as error:  # noqa: BLE001 - recorded for the assertion
            results["b"] = error

    other = threading.Thread(target=writer_b)

    def hook(step):
        if step == "commit" and not other.is_alive() and "b" not in results:
            other.start()
            other.join(0.5)  # without a lock B finishes here and removes A's staged files
            results["b_waited"] = other.is_alive()

    outputs._STEP_HOOK = hook
    try:
        write_folder(first, out)
    finally:
        outputs._STEP_HOOK = None
    other.join(30)
    assert results["b_waited"], "the second writer did not wait for the first"
    assert results["b"] == out
    assert_manifest_matches_disk(out, second)
    for name, content in second.items():
        assert (out / name).read_bytes() == content
    assert temporaries(out) == []


def test_a_writer_that_waits_too_long_gives_one_line_and_writes_nothing(tmp_path, monkeypatch):
    out = tmp_path / "busy"
    monkeypatch.setattr(folder_lock, "LOCK_WAIT_S", 0.2)
    errors: list[BaseException] = []

    def hook(step):
        if step == "commit":
            other = threading.Thread(target=lambda: _record(errors, write_folder, rendered(1), out))
            other.start()
            other.join(10)

    outputs._STEP_HOOK = hook
    try:
        write_folder(rendered(0), out)
    finally:
        outputs._STEP_HOOK = None
    assert len(errors) == 1 and isinstance(errors[0], SpecError)
    assert "is being written by another lpvgen process" in str(errors[0]) and "\n" not in str(errors[0])
    assert_manifest_matches_disk(out, rendered(0))


def _record(errors, function, *args):
    try:
        function(*args)
    except Exception as error:  # noqa: BLE001 - recorded for the assertion
        errors.append(error)


def test_two_cli_emits_into_one_new_folder_both_succeed_with_a_complete_folder(tmp_path):
    design_file = cached_design(pendulum_spec_text()).save(tmp_path / "d.json")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for trial in range(3):
        out = tmp_path / f"race{trial}"
        command = [sys.executable, "-m", "lpvgen", "emit", str(design_file), "-o", str(out)]
        runs = [subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                for _ in range(2)]
        for run in runs:
            stdout, stderr = run.communicate(timeout=120)
            assert run.returncode == 0, stderr
        owned = read_manifest(out)
        assert owned is not None and "t_pendulum.c" in owned
        for name, digest in owned.items():
            assert outputs.sha256_of((out / name).read_bytes()) == digest, name
        assert temporaries(out) == []


# ------------------------------------------------------------------------------ special files
@pytest.fixture
def instant_design(monkeypatch):
    import lpvgen.pipeline.design

    monkeypatch.setattr(lpvgen.pipeline.design, "design", lambda spec: cached_design(pendulum_spec_text()))


def _special(tmp_path: Path, kind: str) -> Path:
    path = tmp_path / "target"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "symlink to /dev/null":
        path.symlink_to("/dev/null")
    elif kind == "symlink to a fifo":
        os.mkfifo(tmp_path / "pipe")
        path.symlink_to(tmp_path / "pipe")
    return path


SPECIAL = ["fifo", "symlink to /dev/null", "symlink to a fifo"]


@pytest.mark.parametrize("kind", SPECIAL)
def test_design_output_that_is_a_fifo_or_device_is_refused_before_the_synthesis(tmp_path, kind, capsys,
                                                                                monkeypatch):
    import lpvgen.pipeline.design

    monkeypatch.setattr(lpvgen.pipeline.design, "design", lambda spec: pytest.fail("designed before refusing"))
    (tmp_path / "spec.toml").write_text(pendulum_spec_text())
    target = _special(tmp_path, kind)
    before = os.lstat(target)
    assert main(["design", str(tmp_path / "spec.toml"), "-o", str(target)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a regular file" in err and "Traceback" not in err, err
    after = os.lstat(target)
    assert (after.st_ino, after.st_mode) == (before.st_ino, before.st_mode)


def test_design_into_a_folder_whose_design_json_is_a_fifo_is_refused_before_the_synthesis(tmp_path, capsys,
                                                                                        monkeypatch):
    import lpvgen.pipeline.design

    monkeypatch.setattr(lpvgen.pipeline.design, "design", lambda spec: pytest.fail("designed before refusing"))
    (tmp_path / "spec.toml").write_text(pendulum_spec_text())
    (tmp_path / "out").mkdir()
    os.mkfifo(tmp_path / "out" / "design.json")
    assert main(["design", str(tmp_path / "spec.toml"), "-o", str(tmp_path / "out")]) == 2
    assert "design.json: is a FIFO, not a regular file" in capsys.readouterr().err
    assert (tmp_path / "out" / "design.json").is_fifo()


def test_a_dangling_symlink_as_output_is_refused_and_kept(tmp_path, capsys, monkeypatch):
    import lpvgen.pipeline.design

    monkeypatch.setattr(lpvgen.pipeline.design, "design", lambda spec: pytest.fail("designed before refusing"))
    (tmp_path / "spec.toml").write_text(pendulum_spec_text())
    link = tmp_path / "d.json"
    link.symlink_to("nowhere")
    assert main(["design", str(tmp_path / "spec.toml"), "-o", str(link)]) == 2
    assert "is a symlink to nothing (nowhere)" in capsys.readouterr().err
    with pytest.raises(SpecError, match="is a symlink to nothing"):
        write_text_atomic(link, "x")
    assert link.is_symlink() and os.readlink(link) == "nowhere"


def test_a_dangling_symlink_as_output_folder_is_refused_in_one_line_and_kept(tmp_path):
    link = tmp_path / "out"
    link.symlink_to("nowhere")
    with pytest.raises(SpecError, match=r"^output folder '.*out': is a symlink to nothing \(nowhere\); remove it "
                                        r"or choose another folder \(-o DIR\)$"):
        outputs.output_folder_target(link)
    assert link.is_symlink() and os.readlink(link) == "nowhere"


@pytest.mark.skipif(os.geteuid() != 0, reason="only root could replace /dev/null")
def test_design_o_dev_null_as_root_leaves_dev_null_a_device(tmp_path, instant_design, capsys):
    (tmp_path / "spec.toml").write_text(pendulum_spec_text())
    assert main(["design", str(tmp_path / "spec.toml"), "-o", "/dev/null"]) == 2
    assert "/dev/null: is a character device, not a regular file" in capsys.readouterr().err
    assert Path("/dev/null").is_char_device()


@pytest.mark.parametrize("kind", SPECIAL)
def test_every_file_writer_refuses_a_special_file_at_write_time(tmp_path, kind):
    target = _special(tmp_path, kind)
    with pytest.raises(SpecError, match="not a regular file"):
        write_text_atomic(target, "x")
    assert not target.is_file() and temporaries(tmp_path) == []


def test_a_symlink_to_a_regular_file_is_written_through_and_stays_a_link(tmp_path):
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    write_text_atomic(link, "new")
    assert link.is_symlink() and real.read_text() == "new"


def test_simulate_into_a_symlink_to_stdout_is_refused_and_the_link_kept(tmp_path):
    """``-o`` a symlink to /proc/self/fd/1 (a pipe here): refused before the run, the link stays."""
    if not Path("/proc/self/fd/1").exists():
        pytest.skip("needs /proc")
    design_file = cached_design(pendulum_spec_text()).save(tmp_path / "d.json")
    link = tmp_path / "run.csv"
    link.symlink_to("/proc/self/fd/1")
    result = subprocess.run([sys.executable, "-m", "lpvgen", "simulate", str(design_file), "--duration", "0.05",
                             "--plant", "linear", "-o", str(link)], capture_output=True, text=True, timeout=120,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert result.returncode == 2, result.stderr
    assert "is a FIFO (through a symlink), not a regular file" in result.stderr
    assert link.is_symlink() and os.readlink(link) == "/proc/self/fd/1"


@pytest.mark.parametrize("kind", ["fifo", "symlink to /dev/null"])
def test_emit_into_a_fifo_or_device_is_refused_and_it_stays(tmp_path, kind):
    target = _special(tmp_path, kind)
    with pytest.raises(SpecError, match="not a folder"):
        write_folder(rendered(0), target)
    assert os.path.lexists(target) and not target.is_dir() and not target.is_file()


def test_a_spec_that_is_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "f.toml"
    os.mkfifo(fifo)
    result = subprocess.run([sys.executable, "-m", "lpvgen", "design", str(fifo), "-o", str(tmp_path / "d.json")],
                            capture_output=True, text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert result.returncode == 2
    assert result.stderr.strip() == f"lpvgen design: error: {fifo}: not a regular file; give the spec file (.toml)"


# ------------------------------------------------------------------------------ failures of the folder
def _chattr(flag: str, folder: Path) -> bool:
    if os.geteuid() != 0 or shutil.which("chattr") is None:
        return False
    return subprocess.run(["chattr", flag, str(folder)], capture_output=True).returncode == 0


def test_a_reemit_into_an_append_only_folder_is_one_line_and_leaves_no_temporary(tmp_path):
    out = tmp_path / "out"
    write_folder(rendered(1), out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    if not _chattr("+a", out):
        pytest.skip("needs root and chattr on a file system with the append-only flag")
    try:
        code = main(["emit", str(cached_design(pendulum_spec_text()).save(tmp_path / "d.json")), "-o", str(out)])
        with pytest.raises(SpecError, match=r"is append-only \(chattr \+a\)") as error:
            write_folder(rendered(0), out)
        assert "\n" not in str(error.value)
    finally:
        _chattr("-a", out)
    assert code == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_renames_and_removals_that_fail_are_one_line_naming_what_was_left(tmp_path, monkeypatch):
    """What an append-only folder does where its flag cannot be read: no rename, no unlink."""
    out = tmp_path / "out"
    write_folder(rendered(1), out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real_unlink = Path.unlink

    def refuse(*args, **kwargs):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(outputs.os, "replace", refuse)
    monkeypatch.setattr(outputs.os, "rename", refuse)
    monkeypatch.setattr(Path, "unlink", refuse)
    with pytest.raises(SpecError) as error:
        write_folder(rendered(0), out)
    monkeypatch.setattr(Path, "unlink", real_unlink)
    message = str(error.value)
    assert "\n" not in message and "cannot be written (Operation not permitted)" in message
    left = temporaries(out)
    assert f"{len(left)} temporary files could not be removed" in message
    for name in left:
        (out / name).unlink()
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_failed_rename_leaves_no_temporary_when_removal_works(tmp_path, monkeypatch):
    out = tmp_path / "out"
    write_folder(rendered(1), out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    design_file = cached_design(pendulum_spec_text()).save(tmp_path / "d.json")

    def refuse(*args):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(outputs.os, "replace", refuse)
    result = main(["emit", str(design_file), "-o", str(out)])
    assert result == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_large_file_in_the_folder_is_hashed_in_pieces(tmp_path):
    """A 256 MiB file where a generated file goes: hashed with bounded memory, then refused."""
    out = tmp_path / "out"
    write_folder(rendered(0), out)
    big = out / "main.c"
    big.unlink()
    with big.open("wb") as handle:  # sparse: no disk space used
        handle.truncate(256 << 20)
    tracemalloc.start()
    try:
        with pytest.raises(SpecError, match=r"main.c \(edited since lpvgen wrote it\)"):
            write_folder(rendered(1), out)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 16 << 20, f"peak {peak / 2**20:.0f} MiB while hashing a 256 MiB file"
