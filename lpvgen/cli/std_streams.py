"""The CLI's standard streams: a closed, full or broken stdout or stderr is an error, not a crash.

Before: stdout on /dev/full or a closed pipe ended in "internal error: OSError: [Errno 28] …" (exit 1);
a closed stdout (``>&-``) let a command run and exit 0 with its summary lost; a closed stderr ended in
exit 1 from an AttributeError, before the command ran.

* stdout closed: refused up front (exit 2), before any work (a summary nobody can read is a failure);
* stdout write error (ENOSPC, EPIPE, EIO): :class:`StdoutError` (exit 2), one line on stderr, and
  stdout is pointed at /dev/null so that the interpreter's last flush does not fail again;
* stderr closed: the command runs, its error lines go to /dev/null; the exit code still tells.
"""

import contextlib
import os
import sys
from collections.abc import Iterator

from lpvgen.runtime.errors import LpvgenError


class StdoutError(LpvgenError):
    """Standard output cannot be written (closed, full, or a reader that went away)."""

    exit_code = 2


class _GuardedStdout:
    """A text stream that turns the OSError of a write or flush into :class:`StdoutError`."""

    def __init__(self, stream) -> None:
        self._stream = stream

    def _guard(self, method: str, *args):
        try:
            return getattr(self._stream, method)(*args)
        except OSError as error:
            raise StdoutError(f"cannot write to standard output: {error.strerror or error}") from None

    def write(self, text: str) -> int:
        return self._guard("write", text)

    def flush(self) -> None:
        self._guard("flush")

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def silence_stdout() -> None:
    """Point fd 1 and sys.stdout at /dev/null (after a write error: nothing more can be shown)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)
    except OSError:
        pass
    sys.stdout = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 - lives until exit


@contextlib.contextmanager
def guarded_streams() -> Iterator[None]:
    """Within: stderr is never None, stdout write errors raise :class:`StdoutError`.

    Raises
    ------
    StdoutError
        stdout is closed (checked on entry).
    """
    if sys.stderr is None:
        sys.stderr = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 - lives until exit
    if sys.stdout is None:
        raise StdoutError("standard output is closed; run with stdout open (redirect it to /dev/null "
                          "to discard the summary)")
    original = sys.stdout
    sys.stdout = _GuardedStdout(original)
    try:
        yield
        sys.stdout.flush()
    except StdoutError:
        silence_stdout()
        raise
    finally:
        if isinstance(sys.stdout, _GuardedStdout):
            sys.stdout = original
