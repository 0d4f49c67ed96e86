"""Progress of the long stages: one log line per stage that took longer than ``SLOW_STAGE_SECONDS``.

The records go to the ``lpvgen.progress`` logger at INFO (faster stages at DEBUG). The CLI shows
them on stderr as ``lpvgen design: synthesis 12.3 s`` when stderr is a terminal or with ``-v``.
"""

import logging

log = logging.getLogger("lpvgen.progress")

#: A stage that took at least this long gets a progress line (issue 13, §5: "anything over ~2 s").
SLOW_STAGE_SECONDS = 2.0


def stage_done(stage: str, seconds: float) -> None:
    """Log that ``stage`` took ``seconds`` (INFO if slow, DEBUG otherwise)."""
    level = logging.INFO if seconds >= SLOW_STAGE_SECONDS else logging.DEBUG
    log.log(level, "%s %.1f s", stage, seconds)
