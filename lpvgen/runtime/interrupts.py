"""SIGINT and SIGTERM end the CLI within a fraction of a second, with nothing written.

Python runs a signal handler only between bytecodes of the main thread. The synthesis solver
(Clarabel, through cvxpy) runs in native code that holds the GIL and does not check for signals: a
SIGINT during a solve was honoured only when the solve returned (75 s and more). So:

* outside native solver calls, the CLI's handlers raise :class:`Interrupted` (a KeyboardInterrupt)
  for SIGINT and SIGTERM; the CLI prints one line and exits 130 (SIGINT) or 143 (SIGTERM);
* around a native solver call (:func:`native_call`), the handlers are the system default, so the
  signal ends the process at once (a shell sees exit status 130 or 143). Nothing is being written
  then: every output is written after the design, through a temporary file and a rename.

Library use is unaffected: :func:`native_call` changes nothing unless the CLI installed its handlers.
"""

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator

#: The signals the CLI handles, with the exit code of each (128 + signal number).
HANDLED = {signal.SIGINT: 130, signal.SIGTERM: 143}

_installed = False


class Interrupted(KeyboardInterrupt):
    """A SIGINT or SIGTERM received by the CLI."""

    def __init__(self, signum: "int | str"):
        # SimPy re-raises a process's exception as ``type(e)(*e.args)``, i.e. from the name ('SIGINT'):
        # take the name as well as the number (a ValueError from the cosim's event loop before).
        number = signal.Signals[signum] if isinstance(signum, str) else signal.Signals(signum)
        super().__init__(number.name)
        self.signum = int(number)

    def __reduce__(self) -> tuple:
        """Pickled by the signal number (a process-pool worker sends it back to the CLI)."""
        return (type(self), (self.signum,))

    @property
    def exit_code(self) -> int:
        """128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
        return HANDLED.get(self.signum, 128 + self.signum)


def _raise_interrupted(signum: int, frame: object) -> None:
    raise Interrupted(signum)


def install() -> Callable[[], None]:
    """Install the CLI's handlers (main thread only); returns a function that restores the old ones."""
    global _installed
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous = {sig: signal.signal(sig, _raise_interrupted) for sig in HANDLED}
    _installed = True

    def restore() -> None:
        global _installed
        _installed = False
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return restore


@contextlib.contextmanager
def native_call() -> Iterator[None]:
    """Let SIGINT/SIGTERM end the process at once while native code that ignores signals runs."""
    if not _installed or threading.current_thread() is not threading.main_thread():
        yield
        return
    for sig in HANDLED:
        signal.signal(sig, signal.SIG_DFL)
    try:
        yield
    finally:
        for sig in HANDLED:
            signal.signal(sig, _raise_interrupted)


@contextlib.contextmanager
def solver_interrupts(solver: str) -> Iterator[None]:
    """Turn a solver's own catch of SIGINT back into the CLI's interrupt.

    SCS installs its own SIGINT handler for the length of a solve: a Ctrl-C then ends that solve with
    status ``SIGINT``, which cvxpy reports as a solver error, and the design went on with the next
    solver (a SIGINT during an SCS solve ended in a finished design, exit 0). Within this block a solve
    that SCS ended on SIGINT raises :class:`Interrupted` (the CLI exits 130). Does nothing for other
    solvers or when the CLI's handlers are not installed.
    """
    if solver != "SCS" or not _installed:
        yield
        return
    import scs

    native = scs.solve

    def solve(*args, **kwargs):
        result = native(*args, **kwargs)
        info = result.get("info", {}) if isinstance(result, dict) else {}
        if info.get("status_val", info.get("statusVal")) == scs.SIGINT:
            raise Interrupted(signal.SIGINT)
        return result

    scs.solve = solve
    try:
        yield
    finally:
        scs.solve = native
