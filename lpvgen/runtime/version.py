"""The installed lpvgen version (``lpvgen --version``, design.json, the C template cache key)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("lpvgen")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0+unknown"
