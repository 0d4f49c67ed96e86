"""Progress of the long stages: a heartbeat while a stage runs, one line when it took long.

The records go to the ``lpvgen.runtime.progress`` logger at INFO (faster stages at DEBUG). The CLI shows
them on stderr as ``lpvgen design: synthesis 12.3 s`` when stderr is a terminal or with ``-v``, and
nothing otherwise. While a stage runs, :func:`heartbeat` adds ``lpvgen design: synthesis (CLARABEL):
still running, 10 s`` every :data:`HEARTBEAT_SECONDS` (a line appeared only once a stage ended: the
pendulum's q31 emit ran 76 s with one line). A native solver that holds the GIL delays a beat until
its call returns.
"""

import contextlib
import logging
import threading
import time
from collections.abc import Iterator

log = logging.getLogger("lpvgen.runtime.progress")

#: A stage that took at least this long gets a progress line (§5: "anything over ~2 s").
SLOW_STAGE_SECONDS = 2.0


def stage_done(stage: str, seconds: float) -> None:
    """Log that ``stage`` took ``seconds`` (INFO if slow, DEBUG otherwise)."""
    level = logging.INFO if seconds >= SLOW_STAGE_SECONDS else logging.DEBUG
    log.log(level, "%s %.1f s", stage, seconds)


#: Interval of :func:`heartbeat`'s lines (s).
HEARTBEAT_SECONDS = 10.0


@contextlib.contextmanager
def heartbeat(stage: str, interval: float = HEARTBEAT_SECONDS) -> Iterator[None]:
    """Log ``"<stage>: still running, <t> s"`` every ``interval`` s while the block runs.

    Nothing (no thread) unless the progress logger shows INFO (a terminal, or ``-v``).
    """
    if not log.isEnabledFor(logging.INFO):
        yield
        return
    start, stop = time.perf_counter(), threading.Event()

    def beat() -> None:
        while not stop.wait(interval):
            log.info("%s: still running, %.0f s", stage, time.perf_counter() - start)

    thread = threading.Thread(target=beat, name=f"lpvgen heartbeat: {stage}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
