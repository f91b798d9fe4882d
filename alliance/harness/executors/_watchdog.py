"""The orphan watchdog: a worker process ends itself once the process that drives it is gone.

A driver killed with SIGKILL shuts nothing down, and a pool worker waiting for work would wait for ever (it
holds both ends of its work pipe, so it never reads an end of file). :func:`watch_driver` starts a daemon
thread that ends the worker once its driver is gone.
"""

from __future__ import annotations

import os
import threading
import time

__all__ = ["ORPHAN_POLL_INTERVAL", "watch_driver"]

#: Seconds between two looks of a pool worker at its driver: a worker outlives a killed driver by at most this.
ORPHAN_POLL_INTERVAL = 0.5


def watch_driver(driver: int | None = None) -> None:
    """In a worker process: end it once its driver is gone, even mid-task (a pool initializer's job).

    Starts a daemon thread that looks every :data:`ORPHAN_POLL_INTERVAL` seconds at the process's parent and
    ends the process once it has been re-parented or ``driver`` no longer exists. :class:`ProcessPool` does
    this in its own workers; any other pool (``concurrent.futures.ProcessPoolExecutor``,
    ``multiprocessing.Pool``, as the benchmarks build) gets it with ``initializer=watch_driver``, so that a
    driver killed with SIGKILL leaves no worker running or waiting for ever.

    Args:
        driver: The driving process's id; None for this process's parent.

    Example:
        >>> import concurrent.futures
        >>> with concurrent.futures.ProcessPoolExecutor(1, initializer=watch_driver) as pool:
        ...     pool.submit(sum, [1, 2]).result()
        3
    """
    parent = os.getppid()
    threading.Thread(
        target=_exit_with_driver,
        args=(parent if driver is None else driver, parent),
        name="alliance-orphan-watch",
        daemon=True,
    ).start()


def _exit_with_driver(driver: int, parent: int) -> None:
    while True:
        time.sleep(ORPHAN_POLL_INTERVAL)
        if os.getppid() != parent or not _exists(driver):
            os._exit(1)  # nothing to clean up that the driver still wants: its evaluations are lost with it


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # the number was taken by another user's process: ours is gone
        return False
    return True
