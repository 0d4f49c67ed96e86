"""Atomic writes of the analysis outputs (CSV, PNG): a temporary file in the target folder, then a rename."""

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from ..errors import SpecError


def write_atomically(path: str | os.PathLike, write: Callable, text: bool) -> Path:
    """Call ``write(handle)`` on a temporary file beside ``path``, then ``os.replace`` it onto ``path``.

    Raises
    ------
    SpecError
        The folder of ``path`` does not exist.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise SpecError(f"{path}: the folder {folder} does not exist; create it or choose another path")
    handle = tempfile.NamedTemporaryFile(
        mode="w" if text else "wb", dir=folder, prefix=f".{path.name}.", suffix=".tmp", delete=False,
        **({"encoding": "utf-8", "newline": ""} if text else {}))
    try:
        with handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(handle.name, path)
    except BaseException:
        Path(handle.name).unlink(missing_ok=True)
        raise
    return path
