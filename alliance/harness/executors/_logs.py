"""Log filters for the noise of a Dask shutdown: tracebacks of futures an interrupted run cancelled on purpose."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Iterator


class _DropCancelled(logging.Filter):
    """Drops Tornado's log records of a cancelled task: futures of an interrupted run, cancelled on purpose."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        return not isinstance(exc, asyncio.CancelledError)


_DROP_CANCELLED = _DropCancelled()


@contextlib.contextmanager
def _quiet_loggers(*names: str) -> Iterator[None]:
    """Silence the named loggers (below CRITICAL) for the duration of the block."""
    loggers = [logging.getLogger(name) for name in names]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)
