"""A writable matplotlib config folder before matplotlib is imported.

With an unwritable ``~/.config`` matplotlib prints a three-line complaint on every import (and
python-control imports it). If ``MPLCONFIGDIR`` is unset and matplotlib's default folder cannot be
written, point ``MPLCONFIGDIR`` at a private folder under the system temporary folder instead.
"""

import logging
import os
import tempfile
from pathlib import Path

log = logging.getLogger(__name__)


def _default_config_dir() -> Path:
    """matplotlib's own default (``$XDG_CONFIG_HOME/matplotlib`` or ``~/.config/matplotlib``) on Linux."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "matplotlib"


def _writable(folder: Path) -> bool:
    """Whether ``folder`` is, or could be created as, a writable folder."""
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            return False
        probe = probe.parent
    return probe.is_dir() and os.access(probe, os.W_OK | os.X_OK)


def ensure_config_dir() -> None:
    """Set ``MPLCONFIGDIR`` to a private temporary folder if matplotlib's default is not writable."""
    if os.environ.get("MPLCONFIGDIR"):
        return
    try:
        if _writable(_default_config_dir()):
            return
    except (OSError, RuntimeError):  # no home folder at all
        pass
    folder = Path(tempfile.gettempdir()) / f"lpvgen-matplotlib-{os.getuid()}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        owned = not folder.is_symlink() and folder.stat().st_uid == os.getuid()
    except OSError:
        owned = False
    if not owned:  # someone else's folder of that name: use a fresh one
        folder = Path(tempfile.mkdtemp(prefix="lpvgen-matplotlib-"))
    os.environ["MPLCONFIGDIR"] = str(folder)
    log.debug("matplotlib config folder not writable; using %s", folder)
