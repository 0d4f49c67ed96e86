"""The heartbeat of a long stage (lpvgen.runtime.progress.heartbeat)."""


def test_a_long_stage_beats_while_it_runs_and_only_where_progress_shows():
    """A progress line came only when a stage ended: 76 s of emit with one line."""
    import logging
    import time

    from lpvgen.runtime import progress

    records = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    handler, logger = Keep(), logging.getLogger("lpvgen.runtime.progress")
    level = logger.level
    logger.addHandler(handler)
    try:
        logger.setLevel(logging.WARNING)  # not a terminal, no -v: silent, and no thread
        with progress.heartbeat("quiet stage", interval=0.05):
            time.sleep(0.3)
        assert records == []
        logger.setLevel(logging.INFO)
        with progress.heartbeat("synthesis (CLARABEL)", interval=0.05):
            time.sleep(0.32)
        time.sleep(0.15)  # no beat after the block
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    assert 3 <= len(records) <= 7
    assert all(r.startswith("synthesis (CLARABEL): still running, ") and r.endswith(" s") for r in records)
