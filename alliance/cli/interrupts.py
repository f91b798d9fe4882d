"""Ctrl-C and SIGTERM: a command stops, says what is recorded, and the same command resumes.

SIGTERM (``kill``, a batch scheduler's end of a job) is taken as Ctrl-C is (:class:`TerminateAsInterrupt`),
so that a run is marked interrupted, not left running; a second SIGTERM, a second or more after the first,
ends the process at once (one sent to the process and to its group arrives twice at once, and is one).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Any, Self

__all__ = ["SECOND_SIGTERM_AFTER", "TerminateAsInterrupt", "end_at_a_second_sigterm", "report_interrupted"]

#: Seconds after the first SIGTERM from which a second one ends the process at once. One sent to a process and
#: to its group (``timeout``, some batch schedulers) arrives twice within milliseconds: that is one request.
SECOND_SIGTERM_AFTER = 1.0


def end_at_a_second_sigterm(first: float) -> None:
    """A SIGTERM came after the first (at ``time.monotonic()`` ``first``): end the process at once if it is a
    second request (:data:`SECOND_SIGTERM_AFTER` later or more), else take it as the first one delivered twice."""
    if time.monotonic() - first >= SECOND_SIGTERM_AFTER:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTERM)


def report_interrupted(done: int, what: str, db: str) -> int:
    """Say, after Ctrl-C, how much is recorded and how to resume; returns the exit status, 130.

    Args:
        done: How many are recorded.
        what: Of what (``"evaluations"``, ``"episodes"``).
        db: The records file.
    """
    print(f"\ninterrupted: {done} {what} are recorded in {db}; run the same command again to resume", file=sys.stderr)
    return 130


class TerminateAsInterrupt:
    """While active, SIGTERM raises ``KeyboardInterrupt`` in the main thread (and is then restored to kill).

    Use it as a context manager around a command; :attr:`terminated` says afterwards whether SIGTERM came.
    Outside the main thread, where no signal handler can be set, it does nothing.
    """

    def __init__(self) -> None:
        self._event = threading.Event()
        self._previous: Any = None
        self._first = 0.0

    @property
    def terminated(self) -> bool:
        """Whether SIGTERM came while it was active."""
        return self._event.is_set()

    def _on_sigterm(self, signum: int, frame: object) -> None:
        if self._event.is_set():
            end_at_a_second_sigterm(self._first)
            return
        self._event.set()
        self._first = time.monotonic()
        raise KeyboardInterrupt

    def __enter__(self) -> Self:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._on_sigterm)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)
            self._previous = None
