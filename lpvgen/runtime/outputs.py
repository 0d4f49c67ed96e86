"""Every file lpvgen writes goes through this module, atomically and with the user's umask.

* :func:`write_bytes_atomic`, :func:`write_text_atomic`: one file, through a temporary file in the
  same folder and ``os.replace``; a reader sees the old file or the new one, never a part.
* :func:`atomic_output`: the same for writers that want a path (``figure.savefig(path)``).
* :func:`write_folder`: a set of files in a folder that lpvgen shares with its user (an emitted C
  folder, a report, a cosim run). lpvgen owns a file only if the folder's manifest
  ``lpvgen-manifest.json`` names it with its sha256 and this write produces a file of that name;
  a re-write replaces only those, never touches any other file or folder, and deletes nothing
  (not even a listed file it no longer writes). One writer at a time holds the folder
  (:mod:`lpvgen.runtime.folder_lock`). SIGINT and SIGTERM during the write leave the old complete set or
  the new one.
* :func:`require_output_folder`, :func:`check_output_folder`: the same rules checked before a
  command's work, so that a bad ``-o`` costs nothing.

Outputs are regular files and folders: a device, FIFO or socket (or a symlink to one) is refused,
a symlink to a regular file or folder is written through (the link stays). Every ``OSError`` of
an output becomes one :class:`~lpvgen.runtime.errors.SpecError` line.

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
import stat
import struct
import sys
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path

from lpvgen.runtime import folder_lock
from lpvgen.runtime.errors import LpvgenError, SpecError

log = logging.getLogger(__name__)

#: The manifest of an output folder: the names and sha256 of the files lpvgen wrote there.
MANIFEST_NAME = "lpvgen-manifest.json"
#: Format of the manifest.
MANIFEST_FORMAT = 1
#: A manifest larger than this is not lpvgen's.
MANIFEST_MAX_BYTES = 1 << 20
#: Marks lpvgen's temporary files (``.NAME.TOKEN.lpvgen-tmp``).
TEMPORARY_TAG = ".lpvgen-tmp"
#: Files are hashed in pieces of this size (a large file in an output folder is never read whole).
HASH_CHUNK_BYTES = 1 << 20

#: Test hook: called with the name of each step of :func:`write_folder` (``"staged NAME"``,
#: ``"commit"``, ``"backed-up NAME"``, ``"replaced NAME"``, ``"manifest"``, ``"done"``) and of
#: :func:`atomic_output` (``"write NAME"``, just before the rename), so that tests can inject a
#: signal or an error between any two steps.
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


def _kind(mode: int) -> str:
    """What a path that is neither a regular file nor a folder is, in words."""
    for test, name in ((stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device"),
                       (stat.S_ISFIFO, "FIFO"), (stat.S_ISSOCK, "socket")):
        if test(mode):
            return name
    return "special file"  # pragma: no cover - doors, whiteouts


def _shown(path: Path, option: str | None) -> str:
    return f"{option} {path}" if option else str(path)


def _existing_ancestor(path: Path) -> Path:
    while not os.path.lexists(path) and path != path.parent:
        path = path.parent
    return path


def _status(path: Path, shown: str, other: str, missing: tuple[type[OSError], ...]) -> os.stat_result | None:
    """``os.stat(path)``; None if missing; a SpecError for a symlink to nothing or an unreadable path.

    ``shown`` names the output in the message and ``other`` is what to choose instead.
    """
    try:
        return os.stat(path)
    except missing:
        if os.path.islink(path):
            raise SpecError(f"{shown}: is a symlink to nothing ({os.readlink(path)}); remove it or choose "
                            f"{other}") from None
        return None
    except OSError as error:
        raise SpecError(f"{shown}: cannot be examined ({error.strerror}); choose {other}") from None


def output_file_target(path: str | os.PathLike, option: str | None = None) -> Path:
    """The regular file that an output path names: the path, or the file a symlink points to.

    Parameters
    ----------
    path : str or path-like
        The output the user gave (it may not exist yet; an existing folder is returned as it is,
        for the caller to refuse in its own words).
    option : str, optional
        The option's name for the message (``-o``, ``--plot``).

    Returns
    -------
    Path
        ``path``, or for a symlink to a regular file the file it points to (written in place
        of the link, which stays).

    Raises
    ------
    SpecError
        If ``path`` is a device, FIFO or socket, a symlink to one or to nothing, or cannot be
        examined.

    """
    path = Path(path)
    status = _status(path, _shown(path, option), f"another {option or 'output'}", (FileNotFoundError,))
    if status is None:
        return path
    if not stat.S_ISREG(status.st_mode) and not stat.S_ISDIR(status.st_mode):
        through = " (through a symlink)" if os.path.islink(path) else ""
        raise SpecError(f"{_shown(path, option)}: is a {_kind(status.st_mode)}{through}, not a regular "
                        f"file; lpvgen writes only regular files, give a file path")
    if stat.S_ISREG(status.st_mode) and os.path.islink(path):
        return _resolved(path, status, option)
    return path


def _resolved(path: Path, status: os.stat_result, option: str | None) -> Path:
    """Where the symlink ``path`` leads, if that name reaches the same file (not a /proc magic link)."""
    real = Path(os.path.realpath(path))
    try:
        same = os.stat(real)
    except OSError:
        same = None
    if same is None or (same.st_dev, same.st_ino) != (status.st_dev, status.st_ino):
        raise SpecError(f"{_shown(path, option)}: is a symlink ({os.readlink(path)}) to something "
                        "without a path lpvgen can write through; give a regular path")
    return real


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
        The path as given.

    Raises
    ------
    SpecError
        If the folder does not exist, or the path is a device, FIFO or socket (or a symlink to
        one), see :func:`output_file_target`.

    """
    path = Path(value)
    folder = _folder_of(path)
    if not folder.is_dir():
        raise SpecError(f"{option} {value}: the folder {folder} does not exist; create it "
                        f"(mkdir -p {folder}) or choose another {option}")
    output_file_target(path, option)
    return path


def _check_file_target(path: Path) -> tuple[Path, Path]:
    """The file to replace (through a symlink) and its folder; SpecError for what cannot be one."""
    target = output_file_target(path)
    if target.is_dir():
        raise SpecError(f"{path}: is a folder; give a file name (e.g. {path / 'design.json'})")
    folder = _folder_of(target)
    if not folder.is_dir():
        raise SpecError(f"{path}: the folder {folder} does not exist; create it or choose another -o")
    return target, folder


def _require_replaceable(target: Path, path: Path) -> None:
    """Just before the rename: ``target`` must still be absent or a regular file (not swapped)."""
    try:
        status = os.lstat(target)
    except FileNotFoundError:
        return
    if not stat.S_ISREG(status.st_mode):
        what = "a folder" if stat.S_ISDIR(status.st_mode) else f"a {_kind(status.st_mode)}"
        if stat.S_ISLNK(status.st_mode):
            what = "a symlink"
        raise SpecError(f"{path}: became {what} while lpvgen was writing it; nothing was written")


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
        If the folder does not exist, ``path`` is a folder, a device, FIFO or socket (or a
        symlink to one), or the file cannot be written. A symlink to a regular file is written
        through: the file it points to is replaced, the link stays.

    """
    path = Path(path)
    target, folder = _check_file_target(path)
    try:
        fd, temporary = _create_temporary(folder, target.name, target.suffix)
        os.close(fd)
    except OSError as error:
        raise _cannot_write(path, error) from None
    with _SignalGuard() as guard:
        try:
            yield temporary
            _fsync_file(temporary)
            _step(f"write {path.name}")
            guard.commit()
            _require_replaceable(target, path)
            os.replace(temporary, target)
        except BaseException as error:
            guard.commit()
            with contextlib.suppress(OSError):
                temporary.unlink(missing_ok=True)
            if isinstance(error, OSError):
                raise _cannot_write(path, error) from None
            raise


# --------------------------------------------------------------------------------- the manifest
def sha256_of(data: bytes) -> str:
    """Hex sha256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def _is_plain_name(name: object) -> bool:
    """A file name without folders that is not hidden: the only names lpvgen writes."""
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


def read_manifest(outdir: Path, label: Path | None = None) -> dict[str, str] | None:
    """The files lpvgen wrote into ``outdir`` (name to sha256), or None without a manifest.

    Parameters
    ----------
    outdir : Path
        The folder.
    label : Path, optional
        Its name in messages (default ``outdir``).

    Raises
    ------
    SpecError
        If the manifest exists but is not a manifest lpvgen wrote (too large, not JSON, names
        with folders or hidden names, hashes that are not sha256).

    """
    path = outdir / MANIFEST_NAME
    outdir = outdir if label is None else label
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
    """sha256 of a regular file, read in pieces, or None for anything else (folder, symlink, device)."""
    if path.is_symlink() or not path.is_file():
        return None
    digest = hashlib.sha256()
    with path.open("rb", buffering=0) as handle:
        while chunk := handle.read(HASH_CHUNK_BYTES):
            digest.update(chunk)
    return digest.hexdigest()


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
def _unwritable(outdir: Path, error: OSError, leftovers: list[Path] = ()) -> SpecError:
    reason = error.strerror or type(error).__name__
    left = ""
    if leftovers:
        names = _listing([path.name for path in leftovers])
        left = f"; {len(leftovers)} temporary files could not be removed ({names})"
    if error.errno == errno.ENAMETOOLONG:
        return SpecError(f"output folder '{outdir}': a path is too long ({reason}); choose a shorter "
                         f"folder (-o DIR) or a shorter name/--prefix{left}")
    return SpecError(f"output folder '{outdir}' cannot be written ({reason}); "
                     f"choose a writable folder (-o DIR){left}")


def _listing(names: list[str]) -> str:
    shown = ", ".join(sorted(names)[:3])
    return shown + (f" and {len(names) - 3} more" if len(names) > 3 else "")


def output_folder_target(outdir: str | os.PathLike, option: str = "-o") -> Path:
    """The folder an output folder path names: the path, or the folder a symlink points to.

    Parameters
    ----------
    outdir : str or path-like
        The folder the user gave (it may not exist yet).
    option : str
        The option's name for the message.

    Returns
    -------
    Path
        ``outdir``, or for a symlink to a folder the folder it points to.

    Raises
    ------
    SpecError
        If ``outdir`` exists and is not a folder (a file, a device, FIFO or socket, a symlink to
        one or to nothing), or a missing ``outdir`` is below something that is not a folder.

    """
    outdir = Path(outdir)
    status = _status(outdir, f"output folder '{outdir}'", f"another folder ({option} DIR)",
                     (FileNotFoundError, NotADirectoryError))
    if status is None:
        ancestor = _existing_ancestor(outdir)
        if not ancestor.is_dir():
            raise SpecError(f"output folder '{outdir}': {ancestor} is not a folder; choose another "
                            f"folder ({option} DIR)")
        return outdir
    if not stat.S_ISDIR(status.st_mode):
        what = "a file" if stat.S_ISREG(status.st_mode) else f"a {_kind(status.st_mode)}"
        through = " (through a symlink)" if os.path.islink(outdir) else ""
        raise SpecError(f"output folder '{outdir}' exists and is {what}{through}, not a folder; choose "
                        f"another path ({option} DIR)")
    return _resolved(outdir, status, option) if os.path.islink(outdir) else outdir


def _plan(files: Mapping[str, bytes | None], folder: Path, owned: dict[str, str] | None, force: bool,
          label: Path) -> list[str]:
    """The existing files that get replaced; refuse everything else that is in the way.

    A content of None (a check before the content exists) counts a file of that name as lpvgen's
    only if the manifest names it with its current sha256.
    """
    if owned is None and folder.is_dir():
        foreign = [p.name for p in folder.iterdir() if p.name not in files and not is_temporary(p.name)]
        if foreign and not force:
            raise SpecError(
                f"output folder '{label}' holds files lpvgen did not write ({_listing(foreign)}) and "
                f"no {MANIFEST_NAME}; choose a new or empty folder, or pass --force to add the "
                "generated files beside them (nothing of yours is replaced or deleted)")
    owned = owned or {}
    replaced, conflicts = [], []
    for name, content in files.items():
        target = folder / name
        if not os.path.lexists(target):
            continue
        digest = _hash_of_file(target)
        if digest is not None and (owned.get(name) == digest
                                   or (content is not None and digest == sha256_of(content))):
            replaced.append(name)
        else:
            edited = name in owned and digest is not None
            why = "edited since lpvgen wrote it" if edited else "not written by lpvgen"
            conflicts.append(f"{name} ({why})")
    if conflicts:
        raise SpecError(
            f"output folder '{label}': {_listing(conflicts)} would be overwritten; lpvgen replaces "
            "only files it wrote and that are unchanged; move them away or choose another folder (-o DIR)")
    for name in sorted(set(owned) - set(files)):
        if os.path.lexists(folder / name):
            log.warning("%s: %s is listed in %s but not written now; left in place and no longer listed "
                        "(lpvgen deletes nothing; remove it if it is not needed)", label, name, MANIFEST_NAME)
    return replaced


def check_output_folder(outdir: str | os.PathLike, names: Iterable[str], *, force: bool = False,
                        option: str = "-o") -> Path:
    """Check, before a command's work, that :func:`write_folder` could write ``names`` into ``outdir``.

    Parameters
    ----------
    outdir : str or path-like
        The output folder (it may not exist yet).
    names : iterable of str
        The files the command will write.
    force : bool, default False
        As for :func:`write_folder`.
    option : str
        The option's name for the message.

    Returns
    -------
    Path
        The folder to write (a symlink resolved).

    Raises
    ------
    SpecError
        For everything :func:`write_folder` would refuse; a file of one of ``names`` that the
        manifest does not name with its current sha256 is refused here (its content is not known
        yet).

    """
    label = Path(outdir)
    folder = output_folder_target(label, option)
    if folder.is_dir():
        try:
            _plan(dict.fromkeys(names), folder, read_manifest(folder, label), force, label)
        except OSError as error:
            raise _unwritable(label, error) from None
    return folder


#: ``FS_IOC_GETFLAGS`` (Linux): ``_IOR('f', 1, long)``, and the flags that forbid renames.
_FS_IOC_GETFLAGS = (2 << 30) | (struct.calcsize("l") << 16) | (ord("f") << 8) | 1
_FS_IMMUTABLE_FL, _FS_APPEND_FL = 0x10, 0x20


def _refuse_append_only(folder: Path, label: Path) -> None:
    """Refuse a folder marked append-only or immutable (``chattr +a/+i``) before anything is staged.

    In such a folder files can be created but not renamed or removed, so every temporary file
    would stay behind. Where the flags cannot be read (not Linux, a file system without them)
    nothing is refused; a failed rename is then rolled back as usual.
    """
    if not sys.platform.startswith("linux"):
        return
    try:
        import fcntl

        fd = os.open(folder, os.O_RDONLY)
        try:
            flags = bytearray(8)
            fcntl.ioctl(fd, _FS_IOC_GETFLAGS, flags, True)
        finally:
            os.close(fd)
    except (OSError, ImportError):
        return
    value = int.from_bytes(flags[:4], sys.byteorder)
    if value & (_FS_APPEND_FL | _FS_IMMUTABLE_FL):
        which = "append-only (chattr +a)" if value & _FS_APPEND_FL else "immutable (chattr +i)"
        raise SpecError(f"output folder '{label}' is {which}: lpvgen could add files but not replace "
                        "them; choose another folder (-o DIR) or clear the flag (chattr -a/-i)")


def write_folder(files: Mapping[str, bytes], outdir: str | os.PathLike, *, force: bool = False) -> Path:
    """Write ``files`` into the folder ``outdir``; replace only files lpvgen wrote there.

    ``outdir`` is created if needed (a symlink to a folder is written through). An existing file
    of one of ``files``' names is replaced only if the folder's manifest names it with its
    current content (lpvgen wrote it and nobody edited it since) or it already holds exactly the
    new content; anything else in the way is refused. Nothing else is ever replaced, moved or
    deleted: files the manifest names that this write does not produce are left in place (with a
    warning) and no longer listed. The new manifest, written last, names exactly ``files``. A
    folder with other files and no manifest is refused unless ``force`` (the files are then
    left beside the new ones).

    One writer at a time: the folder is locked (:func:`lpvgen.runtime.folder_lock.locked`) from before
    the manifest is read until the write is complete; a second writer waits for the first, for
    at most :data:`lpvgen.runtime.folder_lock.LOCK_WAIT_S`. Files that appear during the write are left
    alone.

    Every file is first written to a temporary file beside its target; then, with SIGINT and
    SIGTERM deferred, the old files are kept as hard links (or renamed), the new ones renamed in
    and the manifest replaced. An error or a signal before that commit removes the temporary
    files and restores the folder; a signal during it is raised again once the folder is
    complete. So an interrupt leaves the old complete output or the new one (a power cut or
    SIGKILL during the few renames of the commit can leave a mix, which the manifest then
    describes as the old set: re-run the command).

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
        If ``outdir`` cannot be written, is not a folder, is append-only, would lose a file that is
        not lpvgen's, holds foreign files without a manifest (and not ``force``), or another writer
        holds it for too long. Every OSError becomes this one-line error.
    WriteInterruptedError
        If SIGINT or SIGTERM arrived before the commit and its handler did not raise.

    """
    label = Path(outdir)
    for name in files:
        if not _is_plain_name(name) or name == MANIFEST_NAME:
            raise ValueError(f"write_folder: {name!r} is not a plain file name lpvgen may write")
    folder = output_folder_target(label)
    all_files = dict(files)
    manifest = manifest_text(all_files).encode("utf-8")
    try:
        with folder_lock.locked(folder, label):
            _refuse_append_only(folder, label)
            owned = read_manifest(folder, label)
            replaced = _plan(all_files, folder, owned, force, label)
            _commit(all_files, manifest, folder, label, replaced, owned is not None)
    except OSError as error:  # creating or opening the folder, reading it for the plan
        raise _unwritable(label, error) from None
    return label


def _commit(files: dict[str, bytes], manifest: bytes, folder: Path, label: Path, replaced: list[str],
            has_manifest: bool) -> None:
    """Stage every file, then swap them in (see :func:`write_folder`); roll back on any error."""
    names = {*files, MANIFEST_NAME}
    staged: dict[str, Path] = {}
    backups: dict[str, Path] = {}
    done: list[str] = []
    with _SignalGuard() as guard:
        try:
            for name, content in [*files.items(), (MANIFEST_NAME, manifest)]:
                fd, staged[name] = _create_temporary(folder, name)
                with os.fdopen(fd, "wb") as handle:
                    handle.write(content)
                    handle.flush()
                    os.fsync(handle.fileno())
                _step(f"staged {name}")
            _step("commit")
            guard.commit()
            for name in [*replaced, *([MANIFEST_NAME] if has_manifest else [])]:
                backups[name] = _keep_old(folder / name, folder)
                _step(f"backed-up {name}")
            for name in [*files, MANIFEST_NAME]:
                _require_replaceable(folder / name, label / name)
                os.replace(staged[name], folder / name)
                del staged[name]  # after the rename: a failed rename leaves it to the roll-back
                done.append(name)
                _step(f"replaced {name}" if name != MANIFEST_NAME else "manifest")
        except BaseException as error:
            guard.commit()  # no second interrupt while rolling back
            leftovers = _roll_back(folder, done, backups, staged)
            if isinstance(error, OSError):
                raise _unwritable(label, error, leftovers) from None
            raise
        for backup in backups.values():
            with contextlib.suppress(OSError):
                backup.unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            for leftover in folder.iterdir():  # temporary files of a killed earlier write of these names
                if _temporary_of(leftover.name, names) and leftover.is_file() and not leftover.is_symlink():
                    with contextlib.suppress(OSError):
                        leftover.unlink()
        _fsync_folder(folder)
        _step("done")


def _temporary_of(name: str, names: set[str]) -> bool:
    """Whether ``name`` is a temporary file of one of ``names`` (``.NAME.TOKEN.lpvgen-tmp...``)."""
    if not is_temporary(name):
        return False
    stem = name[1:name.rindex(TEMPORARY_TAG)]
    return stem.rsplit(".", 1)[0] in names


def _keep_old(path: Path, outdir: Path) -> Path:
    """A temporary hard link to the file at ``path`` (a rename where links are not supported)."""
    while True:
        backup = outdir / f".{path.name}.{secrets.token_hex(4)}{TEMPORARY_TAG}.old"
        try:
            os.link(path, backup)
            return backup
        except FileExistsError:  # pragma: no cover - a 32-bit token collision
            continue
        except OSError:
            break
    os.rename(path, backup)
    return backup


def _roll_back(outdir: Path, done: list[str], backups: dict[str, Path],
               staged: dict[str, Path]) -> list[Path]:
    """Undo an unfinished commit: old files back, new and temporary files gone.

    Never raises; returns the temporary files that could not be removed.
    """
    for name in done:
        with contextlib.suppress(OSError):
            if name in backups:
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
        with contextlib.suppress(OSError):
            temporary.unlink(missing_ok=True)
    return [path for path in [*staged.values(), *backups.values()] if os.path.lexists(path)]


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

