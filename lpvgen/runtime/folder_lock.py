"""One writer at a time per output folder: an exclusive ``flock`` on the folder itself.

:func:`locked` creates the folder (and its missing parents) if needed, opens it and takes an
exclusive advisory lock on that open folder, waiting at most :data:`LOCK_WAIT_S` for another
lpvgen process (or thread) that holds it. Locking the folder, not a lock file inside it, leaves
nothing behind in the user's folder. A folder removed or replaced while this writer waited (the
other writer's first write failed and took the folder it had created with it) is created again
and locked anew. Where ``flock`` is missing (Windows) or refused (some network file systems),
the write goes on unlocked.
"""

import contextlib
import errno
import logging
import os
import time
from collections.abc import Iterator
from pathlib import Path

from lpvgen.runtime.errors import SpecError

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

log = logging.getLogger(__name__)

#: How long a second writer waits for the first before it gives up (s).
LOCK_WAIT_S = 10.0
#: How often a waiting writer tries again (s).
POLL_S = 0.02


def _make_folders(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing parents; the ones this call created, innermost first."""
    missing = []
    current = folder
    while not os.path.lexists(current) and current != current.parent:
        missing.append(current)
        current = current.parent
    created = []
    for path in reversed(missing):
        try:
            path.mkdir()
        except FileExistsError:  # another writer made it first: not ours to remove
            continue
        created.append(path)
    return created[::-1]


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:  # innermost first; rmdir refuses a folder that is not empty
        with contextlib.suppress(OSError):
            folder.rmdir()


def _same_folder(fd: int, folder: Path) -> bool:
    try:
        on_disk = os.stat(folder)
    except OSError:
        return False
    held = os.fstat(fd)
    return (on_disk.st_dev, on_disk.st_ino) == (held.st_dev, held.st_ino) and held.st_nlink > 0


def _try_lock(fd: int) -> bool | None:
    """True if locked, False if another holds the lock, None if this file system cannot lock."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError as error:
        if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            return False
        log.debug("cannot lock %s (%s); writing unlocked", fd, error.strerror)
        return None
    return True


@contextlib.contextmanager
def locked(folder: Path, label: Path | None = None) -> Iterator[list[Path]]:
    """Hold the write lock of ``folder`` (created if missing) for the block.

    Parameters
    ----------
    folder : Path
        The output folder.
    label : Path, optional
        Its name in messages (the path the user gave).

    Yields
    ------
    list of Path
        The folders this call created, innermost first. If the block raises, those that are
        still empty are removed (before the lock is released).

    Raises
    ------
    SpecError
        If another writer holds the lock for longer than :data:`LOCK_WAIT_S`.
    OSError
        If the folder cannot be created or opened (the caller words it).

    """
    label = folder if label is None else label
    deadline = time.monotonic() + LOCK_WAIT_S
    created: list[Path] = []
    fd = -1
    holding = False  # created folders are removed only under the lock: another writer may be in them
    try:
        while True:
            created += [path for path in _make_folders(folder) if path not in created]
            if fcntl is None:  # no flock (Windows): unlocked, and a folder cannot be opened there
                holding = True
                break
            fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
            state = _try_lock(fd)
            while state is False and time.monotonic() < deadline:
                time.sleep(POLL_S)
                state = _try_lock(fd)
            holding = state is not False
            if not holding:
                raise SpecError(f"output folder '{label}' is being written by another lpvgen process "
                                f"(waited {LOCK_WAIT_S:g} s); run one writer at a time or choose another "
                                "folder (-o DIR)")
            if _same_folder(fd, folder):
                break
            os.close(fd)  # removed or replaced while we waited: lock the folder that is there now
            fd, holding = -1, False
        yield created
    except BaseException:
        if holding:
            _remove_empty(created)
        raise
    finally:
        if fd >= 0:
            os.close(fd)  # releases the lock
