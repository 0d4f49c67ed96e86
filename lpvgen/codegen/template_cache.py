"""A cache of the compiled C templates, so that ``lpvgen emit`` does not compile them on every run.

Jinja compiles a template's text to Python code before it renders it: about 40 ms for the five
templates of a floating-point target, on every ``lpvgen emit`` (docs/benchmarks.md). Jinja's
own :class:`jinja2.FileSystemBytecodeCache` keeps that code between runs, the way Python keeps
``.pyc`` files. This module gives it a place of its own and makes it harmless:

* the folder is ``$XDG_CACHE_HOME/lpvgen`` (default ``~/.cache/lpvgen``), or ``$LPVGEN_CACHE_DIR``;
  ``LPVGEN_CACHE_DIR=""`` (empty) turns the cache off;
* an entry is keyed by the template's name, lpvgen's version and the environment's options, and it
  is used only if the template's text is the one it was compiled from (Jinja stores a checksum of
  the source, and the Jinja and Python versions);
* Jinja writes an entry to a temporary file and renames it, so a reader never sees half of one;
* a folder that cannot be made or written, and an entry that cannot be read, are no cache: the
  template is compiled as before. The rendered C is the same, byte for byte, in every case.
"""

import hashlib
import logging
import os
from pathlib import Path

import jinja2
from jinja2.bccache import Bucket

from lpvgen.runtime.version import __version__

log = logging.getLogger(__name__)

#: Environment variable naming the cache folder; set and empty, it turns the cache off.
CACHE_DIR_VARIABLE = "LPVGEN_CACHE_DIR"


def cache_folder() -> Path | None:
    """The folder of lpvgen's compiled templates, or None when the cache is turned off."""
    chosen = os.environ.get(CACHE_DIR_VARIABLE)
    if chosen is not None:
        return Path(chosen) if chosen else None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lpvgen"


class TemplateCache(jinja2.FileSystemBytecodeCache):
    """Jinja's file-system bytecode cache, keyed by the environment's options, never an error.

    Parameters
    ----------
    folder : Path
        Where the entries are kept (created if missing).
    options : str
        A description of the environment's options: entries compiled with other options, or by
        another lpvgen version, have other keys.
    """

    def __init__(self, folder: Path, options: str):
        super().__init__(str(folder), "templates-%s.cache")
        self._fingerprint = f"{__version__}|{options}"

    def get_cache_key(self, name: str, filename: str | None = None) -> str:
        """The entry's key: the template's name with lpvgen's version and the options."""
        text = f"{self._fingerprint}|{name}|{filename or ''}"
        return hashlib.sha256(text.encode("utf-8")).hexdigest()

    def load_bytecode(self, bucket: Bucket) -> None:
        """Jinja's load; an unreadable or damaged entry is ignored (the template is compiled)."""
        try:
            super().load_bytecode(bucket)
        except Exception as error:  # noqa: BLE001 - a bad cache entry must never stop an emit
            log.debug("template cache: entry %s ignored (%s)", bucket.key, error)
            bucket.reset()

    def dump_bytecode(self, bucket: Bucket) -> None:
        """Jinja's atomic write; a folder that cannot be written is ignored."""
        try:
            super().dump_bytecode(bucket)
        except OSError as error:
            log.debug("template cache: entry %s not written (%s)", bucket.key, error)


def template_cache(options: str) -> TemplateCache | None:
    """The cache for an environment with these options, or None (turned off, or no folder)."""
    folder = cache_folder()
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        log.debug("template cache: no folder %s (%s)", folder, error)
        return None
    return TemplateCache(folder, options)
