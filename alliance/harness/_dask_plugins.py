"""Worker plugins of the local Dask cluster (imported only where Distributed is used)."""

from __future__ import annotations

import logging
from typing import Any

from distributed import WorkerPlugin
from distributed.core import Status

_CLOSING = frozenset({Status.closing, Status.closing_gracefully, Status.closed})


class QuietWorkerClose(WorkerPlugin):
    """In each worker process, drops the log record of a heartbeat that fails because the worker itself is
    closing: its connections are shut while the heartbeat waits on one, and Distributed logs that as an
    error with a traceback, after the run has said it was interrupted. A failed heartbeat of a running worker
    is still logged."""

    name = "alliance-quiet-worker-close"

    def setup(self, worker: Any) -> None:
        def keep(record: logging.LogRecord) -> bool:
            return not (
                worker.status in _CLOSING
                and record.getMessage().startswith("Failed to communicate with scheduler during heartbeat")
            )

        self._keep = keep
        logging.getLogger("distributed.worker").addFilter(keep)

    def teardown(self, worker: Any) -> None:
        logging.getLogger("distributed.worker").removeFilter(self._keep)
