"""Every file lpvgen writes goes through this module, atomically and with the user's umask.

* :func:`write_bytes_atomic`, :func:`write_text_atomic`: one file, through a temporary file in the
  same folder and ``os.replace``; a reader sees the old file or the new one, never a part.
* :func:`atomic_output`: the same for writers that want a path (``figure.savefig(path)``).
* :func:`write_folder`: a set of files in a folder that lpvgen shares with its user (an emitted C
  folder). lpvgen owns exactly the files named in the folder's manifest ``lpvgen-manifest.json``
  (names and sha256); a re-write replaces or removes only those, and never touches any other
  file or folder. SIGINT and SIGTERM during the write leave the old complete set or the new one.

Temporary files are created with mode ``0o666`` and ``O_EXCL``, so the umask applies to them as
to any new file (``tempfile.mkstemp`` would make them 0600).
"""

import contextlib
import errno
import hashlib
import json
import logging
import os
import re
import secrets
import signal
import threading
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

from .errors import LpvgenError, SpecError

log = logging.getLogger(__name__)

#: The manifest of an output folder: the names and sha256 of the files lpvgen wrote there.
MANIFEST_NAME = "lpvgen-manifest.json"
#: Format of the manifest.
MANIFEST_FORMAT = 1
#: A manifest larger than this is not lpvgen's.
MANIFEST_MAX_BYTES = 1 << 20
#: Marks lpvgen's temporary files (``.NAME.TOKEN.lpvgen-tmp``).
TEMPORARY_TAG = ".lpvgen-tmp"

#: Test hook: called with the name of each step of :func:`write_folder` (``"staged NAME"``,
#: ``"commit"``, ``"backed-up NAME"``, ``"replaced NAME"``, ``"manifest"``, ``"removed NAME"``,
#: ``"done"``) and of :func:`atomic_output` (``"write NAME"``, just before the rename), so that
#: tests can inject a signal or an error between any two steps.
_STEP_HOOK: Callable[[str], None] | None = None


class WriteInterruptedError(LpvgenError):
    """SIGINT or SIGTERM arrived before a folder write was committed; nothing was changed."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted by {signal.Signals(signum).name}; nothing was written")
        self.exit_code = 128 + signum


def _step(name: str) -> None:
    if _STEP_HOOK is not None:
        _STEP_HOOK(name)


# ------------------------------------------------------------------------------------ one file
def _folder_of(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


_TEMPORARY_NAME = re.compile(r"\..+\.[0-9a-f]{8}" + re.escape(TEMPORARY_TAG) + r"(\.[A-Za-z0-9]+)?\Z")


def is_temporary(name: str) -> bool:
    """Whether ``name`` is one of lpvgen's temporary files (left by a killed process)."""
    return bool(_TEMPORARY_NAME.match(name))


def _create_temporary(folder: Path, name: str, suffix: str = "") -> tuple[int, Path]:
    """A new file ``folder/.NAME.TOKEN.lpvgen-tmpSUFFIX``, mode 0o666 minus the umask."""
    while True:
        candidate = folder / f".{name}.{secrets.token_hex(4)}{TEMPORARY_TAG}{suffix}"
        try:
            return os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), candidate
        except FileExistsError:  # pragma: no cover - a 32-bit token collision
            continue


def require_output_folder(value: str, option: str) -> Path:
    """The path of an output option, checked before any work: its folder must already exist.

    Parameters
    ----------
    value : str
        The path the user gave.
    option : str
        The option's name for the message (``-o``, ``--plot``).

    Returns
    -------
    Path
    """
    path = Path(value)
    folder = _folder_of(path)
    if not folder.is_dir():
        raise SpecError(f"{option} {value}: the folder {folder} does not exist; create it "
                        f"(mkdir -p {folder}) or choose another {option}")
    return path


def _check_file_target(path: Path) -> Path:
    folder = _folder_of(path)
    if path.is_dir():
        raise SpecError(f"{path}: is a folder; give a file name (e.g. {path / 'design.json'})")
    if not folder.is_dir():
        raise SpecError(f"{path}: the folder {folder} does not exist; create it or choose another -o")
    return folder


def _cannot_write(path: Path, error: OSError) -> SpecError:
    return SpecError(f"{path}: cannot write ({error.strerror or type(error).__name__}); choose another -o")


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, then a rename).

    Parameters
    ----------
    path : str or path-like
        The file to create or replace. Its folder must exist.
    data : bytes
        The content.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    SpecError
        If the folder does not exist, ``path`` is a folder, or the file cannot be written.

    """
    with atomic_output(path) as temporary, temporary.open("wb") as handle:
        handle.write(data)
    return Path(path)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8, newlines as given) to ``path`` atomically; see :func:`write_bytes_atomic`."""
    return write_bytes_atomic(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path next to ``path`` that becomes ``path`` when the block ends without error.

    For writers that take a path, e.g. ``with atomic_output("fig.png") as tmp: fig.savefig(tmp)``.
    The temporary file exists (empty, with the umask's mode) and has the suffix of ``path``, so
    writers that choose the format by suffix work. On an exception, SIGINT or SIGTERM it is
    removed and ``path`` is left as it was (the signal then takes effect).

    Parameters
    ----------
    path : str or path-like
        The file to create or replace. Its folder must exist.

    Yields
    ------
    Path
        The temporary path to write to.

    Raises
    ------
    SpecError
        If the folder does not exist, ``path`` is a folder, or the file cannot be written.

    """
    path = Path(path)
    folder = _check_file_target(path)
    try:
        fd, temporary = _create_temporary(folder, path.name, path.suffix)
        os.close(fd)
    except OSError as error:
        raise _cannot_write(path, error) from None
    with _SignalGuard() as guard:
        try:
            yield temporary
            _fsync_file(temporary)
            _step(f"write {path.name}")
            guard.commit()
            os.replace(temporary, path)
        except BaseException as error:
            guard.commit()
            temporary.unlink(missing_ok=True)
            if isinstance(error, OSError):
                raise _cannot_write(path, error) from None
            raise


# --------------------------------------------------------------------------------- the manifest
def sha256_of(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def _is_plain_name(name: object) -> bool:
    """A file name without folders that is not hidden: the only names lpvgen writes or removes."""
    return (isinstance(name, str) and bool(name) and name == os.path.basename(name) and "\\" not in name
            and not name.startswith(".") and "\0" not in name)


def manifest_text(files: Mapping[str, bytes]) -> str:
    """The manifest of ``files``: their names and sha256, sorted (byte-for-byte reproducible)."""
    entries = {name: sha256_of(content) for name, content in sorted(files.items())}
    return json.dumps({"format": MANIFEST_FORMAT, "generator": "lpvgen", "files": entries},
                      indent=1, sort_keys=True) + "\n"


def _not_a_manifest(outdir: Path, why: str) -> SpecError:
    return SpecError(f"output folder '{outdir}': {MANIFEST_NAME} {why}, so lpvgen cannot tell its files "
                     "from yours; remove that file if the folder holds no lpvgen output, or choose "
                     "another folder (-o DIR)")


def read_manifest(outdir: Path) -> dict[str, str] | None:
    """The files lpvgen owns in ``outdir`` (name to sha256), or None without a manifest.

    Raises
    ------
    SpecError
        If the manifest exists but is not a manifest lpvgen wrote (too large, not JSON, names
        with folders or hidden names, hashes that are not sha256).

    """
    path = outdir / MANIFEST_NAME
    if not os.path.lexists(path):
        return None
    if path.is_symlink() or not path.is_file():
        raise _not_a_manifest(outdir, "is not a regular file")
    try:
        with path.open("rb") as handle:
            raw = handle.read(MANIFEST_MAX_BYTES + 1)
    except OSError as error:
        raise _not_a_manifest(outdir, f"cannot be read ({error.strerror})") from None
    if len(raw) > MANIFEST_MAX_BYTES:
        raise _not_a_manifest(outdir, f"is larger than {MANIFEST_MAX_BYTES} bytes")
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise _not_a_manifest(outdir, "is not valid JSON") from None
    files = data.get("files") if isinstance(data, dict) else None
    if not isinstance(data, dict) or data.get("generator") != "lpvgen" or not isinstance(files, dict):
        raise _not_a_manifest(outdir, "is not an lpvgen manifest")
    if data.get("format") != MANIFEST_FORMAT:
        raise _not_a_manifest(outdir, f"has format {data.get('format')!r}, not {MANIFEST_FORMAT}")
    for name, digest in files.items():
        if not _is_plain_name(name) or name == MANIFEST_NAME:
            raise _not_a_manifest(outdir, f"names {name!r}, which lpvgen never writes")
        if not (isinstance(digest, str) and len(digest) == 64
                and all(c in "0123456789abcdef" for c in digest)):
            raise _not_a_manifest(outdir, f"has no sha256 for {name!r}")
    return dict(files)


def _hash_of_file(path: Path) -> str | None:
    """sha256 of a regular file, or None for anything else (folder, symlink, device)."""
    if path.is_symlink() or not path.is_file():
        return None
    return sha256_of(path.read_bytes())


# ------------------------------------------------------------------------------------- signals
class _SignalGuard:
    """SIGINT/SIGTERM while a folder is written: abort before the commit, defer during it.

    Before :meth:`commit`, the first signal raises :class:`WriteInterruptedError` at once (the caller rolls
    back). From :meth:`commit` on, signals are only recorded. On exit the previous handlers are
    restored and a recorded signal is raised again, so the process then reacts as it would have
    (KeyboardInterrupt for SIGINT, termination for a default SIGTERM), with the folder whole.
    Outside the main thread no handler can be installed and signals act as usual.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.pending: int | None = None
        self.armed = False
        self.previous: dict[int, object] = {}

    def __enter__(self) -> "_SignalGuard":
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                handler = signal.getsignal(signum)
                if handler in (signal.SIG_IGN, None):
                    continue
                self.previous[signum] = handler
                signal.signal(signum, self._handle)
        self.armed = True
        return self

    def _handle(self, signum: int, frame: object) -> None:
        if self.pending is None:
            self.pending = signum
        if self.armed:
            self.armed = False
            raise WriteInterruptedError(signum)

    def commit(self) -> None:
        """From now on signals wait until the write is complete."""
        self.armed = False

    def __exit__(self, *exc_info: object) -> None:
        self.armed = False
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)  # type: ignore[arg-type]
        if self.pending is not None:
            signal.raise_signal(self.pending)


# ------------------------------------------------------------------------------------- a folder
def _unwritable(outdir: Path, error: OSError) -> SpecError:
    reason = error.strerror or type(error).__name__
    if error.errno == errno.ENAMETOOLONG:
        return SpecError(f"output folder '{outdir}': a path is too long ({reason}); choose a shorter "
                         "folder (-o DIR) or a shorter name/--prefix")
    return SpecError(f"output folder '{outdir}' cannot be written ({reason}); "
                     "choose a writable folder (-o DIR)")


def _listing(names: list[str]) -> str:
    shown = ", ".join(sorted(names)[:3])
    return shown + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def _plan(files: Mapping[str, bytes], outdir: Path, owned: dict[str, str] | None,
          force: bool) -> tuple[list[str], list[str]]:
    """Which existing files get replaced and which owned files become obsolete; refuse the rest."""
    if owned is None and outdir.is_dir():
        foreign = [p.name for p in outdir.iterdir() if p.name not in files and not is_temporary(p.name)]
        if foreign and not force:
            raise SpecError(
                f"output folder '{outdir}' holds files lpvgen did not write ({_listing(foreign)}) and "
                f"no {MANIFEST_NAME}; choose a new or empty folder, or pass --force to add the "
                "generated files beside them (nothing of yours is replaced or deleted)")
    owned = owned or {}
    replaced, conflicts = [], []
    for name, content in files.items():
        target = outdir / name
        if not os.path.lexists(target):
            continue
        digest = _hash_of_file(target)
        if digest is not None and (owned.get(name) == digest or digest == sha256_of(content)):
            replaced.append(name)
        else:
            edited = name in owned and digest is not None
            why = "edited since lpvgen wrote it" if edited else "not written by lpvgen"
            conflicts.append(f"{name} ({why})")
    if conflicts:
        raise SpecError(
            f"output folder '{outdir}': {_listing(conflicts)} would be overwritten; lpvgen replaces "
            "only files it wrote and that are unchanged; move them away or choose another folder (-o DIR)")
    obsolete = []
    for name, digest in owned.items():
        if name in files or not os.path.lexists(outdir / name):
            continue
        if _hash_of_file(outdir / name) == digest:
            obsolete.append(name)
        else:
            log.warning("%s: %s was edited since lpvgen wrote it; left in place", outdir, name)
    return replaced, obsolete


def _missing_folders(outdir: Path) -> list[Path]:
    """``outdir`` and its missing parents, innermost first."""
    missing = []
    folder = outdir
    while not os.path.lexists(folder) and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    return missing


def write_folder(files: Mapping[str, bytes], outdir: str | os.PathLike, *, force: bool = False) -> Path:
    """Write ``files`` into the folder ``outdir``, owning exactly them.

    ``outdir`` is created if needed. If it holds a manifest, the files it names (and whose
    content is unchanged) are replaced or, if no longer generated, removed; every other file and
    folder stays as it is. The new manifest is written last. A folder with other files and no
    manifest is refused unless ``force``; a file that would be overwritten and is not lpvgen's
    (not in the manifest, or edited since) is always refused, unless its content is already
    exactly the new one.

    Every file is first written to a temporary file beside its target; then, with SIGINT and
    SIGTERM deferred, the old files are kept as hard links (or renamed), the new ones renamed in,
    the manifest replaced and the obsolete files removed. An error or a signal before that commit
    removes the temporary files and restores the folder; a signal during it is raised again
    once the folder is complete. So an interrupt leaves the old complete output or the new one
    (a power cut or SIGKILL during the few renames of the commit can leave a mix, which the
    manifest then describes as the old set: re-run the emit).

    Parameters
    ----------
    files : mapping of str to bytes
        Plain file name (no folders, not hidden) to content.
    outdir : str or path-like
        The folder.
    force : bool, default False
        Write beside files of a folder that has no manifest (they are left alone).

    Returns
    -------
    Path
        ``outdir``.

    Raises
    ------
    SpecError
        If ``outdir`` cannot be written, is not a folder, would lose a file that is not lpvgen's,
        or holds foreign files without a manifest (and not ``force``).
    WriteInterruptedError
        If SIGINT or SIGTERM arrived before the commit and its handler did not raise.

    """
    outdir = Path(outdir)
    for name in files:
        if not _is_plain_name(name) or name == MANIFEST_NAME:
            raise ValueError(f"write_folder: {name!r} is not a plain file name lpvgen may write")
    if outdir.is_symlink() or (os.path.lexists(outdir) and not outdir.is_dir()):
        raise SpecError(f"output folder '{outdir}' exists and is not a folder; choose another path (-o DIR)")
    owned = read_manifest(outdir) if outdir.is_dir() else None
    try:
        replaced, obsolete = _plan(files, outdir, owned, force)
    except OSError as error:
        raise _unwritable(outdir, error) from None
    all_files = dict(files)
    manifest = manifest_text(all_files).encode("utf-8")
    created = _missing_folders(outdir)
    staged: dict[str, Path] = {}
    backups: dict[str, Path] = {}
    done: list[str] = []
    with _SignalGuard() as guard:
        try:
            outdir.mkdir(parents=True, exist_ok=True)
            for name, content in [*all_files.items(), (MANIFEST_NAME, manifest)]:
                fd, staged[name] = _create_temporary(outdir, name)
                with os.fdopen(fd, "wb") as handle:
                    handle.write(content)
                    handle.flush()
                    os.fsync(handle.fileno())
                _step(f"staged {name}")
            _step("commit")
            guard.commit()
            for name in [*replaced, *([MANIFEST_NAME] if owned is not None else [])]:
                backups[name] = _keep_old(outdir / name, outdir)
                _step(f"backed-up {name}")
            for name in [*all_files, MANIFEST_NAME]:
                os.replace(staged[name], outdir / name)
                del staged[name]  # after the rename: a failed rename leaves it to the roll-back
                done.append(name)
                _step(f"replaced {name}" if name != MANIFEST_NAME else "manifest")
        except BaseException as error:
            guard.commit()  # no second interrupt while rolling back
            _roll_back(outdir, done, backups, staged, created)
            if isinstance(error, OSError):
                raise _unwritable(outdir, error) from None
            raise
        for name in obsolete:
            with contextlib.suppress(OSError):
                (outdir / name).unlink()
            _step(f"removed {name}")
        for backup in backups.values():
            backup.unlink(missing_ok=True)
        for leftover in outdir.iterdir():  # temporary files of a killed earlier write
            if is_temporary(leftover.name) and leftover.is_file() and not leftover.is_symlink():
                with contextlib.suppress(OSError):
                    leftover.unlink()
        _fsync_folder(outdir)
        _step("done")
    return outdir


def _keep_old(path: Path, outdir: Path) -> Path:
    """A temporary hard link to the file at ``path`` (a rename where links are not supported)."""
    fd, backup = _create_temporary(outdir, path.name, ".old")
    os.close(fd)
    backup.unlink()
    try:
        os.link(path, backup)
    except OSError:
        os.rename(path, backup)
    return backup


def _roll_back(outdir: Path, done: list[str], backups: dict[str, Path], staged: dict[str, Path],
               created: list[Path]) -> None:
    """Undo an unfinished :func:`write_folder`: old files back, new and temporary files gone."""
    for name in done:
        if name in backups:
            with contextlib.suppress(OSError):
                os.replace(backups.pop(name), outdir / name)
        else:
            (outdir / name).unlink(missing_ok=True)
    for name, backup in backups.items():  # backed up but not replaced (or a rename fallback)
        with contextlib.suppress(OSError):
            if not os.path.lexists(outdir / name):
                os.replace(backup, outdir / name)
            else:
                backup.unlink()
    for temporary in staged.values():
        temporary.unlink(missing_ok=True)
    for folder in created:  # innermost first; only folders this call made, and only if empty
        with contextlib.suppress(OSError):
            folder.rmdir()


def _fsync_file(path: Path) -> None:
    """Flush ``path`` (written and closed by someone else) to the disk before it is renamed."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_folder(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

