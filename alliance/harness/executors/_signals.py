"""Ctrl-C for the driving process only: the SIGINT disposition and mask that worker processes inherit.

A terminal sends Ctrl-C (SIGINT) to the whole foreground process group, workers included; a worker that took
it would print a ``KeyboardInterrupt`` traceback and die while the driver is still recording.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT in this process meanwhile, so that the processes it starts inherit the disposition.

    Dask's worker processes are started by their nannies at cluster start; an ignored signal stays ignored
    across ``exec`` and Python (and asyncio) leave it so. Ctrl-C then reaches only the driving process,
    which closes the cluster, instead of a ``KeyboardInterrupt`` traceback from every worker. Outside the
    main thread signals cannot be changed, and nothing is done.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler if previous is None else previous)


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """Block SIGINT in the calling thread meanwhile (it stays pending, and is delivered after); the processes
    it starts inherit the mask, so they never see a SIGINT sent to the process group."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
