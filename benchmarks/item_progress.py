"""Progress of a long benchmark on stderr, one item at a time; stdout (the tables of docs/) untouched.

    with item("flex02"):
        ...

prints ``[benchmark] flex02: started`` when the item starts, ``[benchmark] flex02: still running, 60 s``
every :data:`INTERVAL` s while it runs, and ``[benchmark] flex02: 73.4 s`` when it ends (``failed after``
when it raised), so a run of minutes shows life between its table rows.
"""

import contextlib
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

#: Seconds between the "still running" lines of one item.
INTERVAL = 30.0


def _say(text: str) -> None:
    print(f"[{Path(sys.argv[0]).stem}] {text}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def item(label: str, interval: float = INTERVAL) -> Iterator[None]:
    """Lines on stderr while the block runs: started, still running every ``interval`` s, its seconds."""
    start, stop = time.perf_counter(), threading.Event()
    _say(f"{label}: started")

    def beat() -> None:
        while not stop.wait(interval):
            _say(f"{label}: still running, {time.perf_counter() - start:.0f} s")

    thread = threading.Thread(target=beat, name=f"progress: {label}", daemon=True)
    thread.start()
    try:
        yield
    except BaseException:
        _say(f"{label}: failed after {time.perf_counter() - start:.1f} s")
        raise
    else:
        _say(f"{label}: {time.perf_counter() - start:.1f} s")
    finally:
        stop.set()
        thread.join()
