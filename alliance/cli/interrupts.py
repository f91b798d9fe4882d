"""Ctrl-C and SIGTERM: a command stops, says what is recorded, and the same command resumes.

SIGTERM (``kill``, a batch scheduler's end of a job) is taken as Ctrl-C is (:class:`TerminateAsInterrupt`),
so that a run is marked interrupted, not left running; a second SIGTERM, a second or more after the first,
ends the process at once (one sent to the process and to its group arrives twice at once, and is one).

A stop has a deadline: from the first Ctrl-C or SIGTERM, the command has :data:`STOP_WITHIN` seconds to stop
cleanly. The clean stop takes a tenth of a second or so, but it runs through libraries (a process pool's
manager thread, a cluster's close, the interpreter's own exit, which joins every pool's manager thread without
a time limit) that a signal can catch at a moment they never recover from. Past the deadline the process is
ended (``os._exit``) with the same exit status, after one line if the command has not said its own. Nothing
recorded is lost: every record is committed as it is made, and what is ended is what SIGKILL would end
(pool workers watch their driver and exit, league servers die with it).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Any, Self

__all__ = [
    "SECOND_SIGTERM_AFTER",
    "STOP_WITHIN",
    "TerminateAsInterrupt",
    "end_at_a_second_sigterm",
    "report_interrupted",
    "stop_said",
]

#: Seconds after the first SIGTERM from which a second one ends the process at once. One sent to a process and
#: to its group (``timeout``, some batch schedulers) arrives twice within milliseconds: that is one request.
SECOND_SIGTERM_AFTER = 1.0


#: Seconds from the first Ctrl-C or SIGTERM within which a command stops; past them it is ended.
STOP_WITHIN = 1.5

_deadline_lock = threading.Lock()
_deadline: list[threading.Thread] = []  # the one deadline of this process, once a stop was asked
_said = threading.Event()  # the command said, in its one line, that it stopped


def stop_said() -> None:
    """Note that the command is saying, in its one line, that it stopped: the deadline then says nothing."""
    _said.set()


def start_stop_deadline(status: int, line: str, within: float = STOP_WITHIN) -> None:
    """End this process ``within`` seconds from now, with exit status ``status``, unless it ended before.

    Called at the first Ctrl-C or SIGTERM; later calls do nothing. At the deadline, ``line`` is written to
    stderr unless the command said its own (:func:`stop_said`), and the process exits without running anything
    more (``os._exit``): no lock another thread holds, the output streams' included, can keep it.
    """
    with _deadline_lock:
        if _deadline:
            return
        thread = threading.Thread(target=_end_at_deadline, args=(within, status, line), daemon=True)
        thread.name = "alliance: the stop's deadline"
        _deadline.append(thread)
    thread.start()


def _end_at_deadline(within: float, status: int, line: str) -> None:
    time.sleep(within)
    if not _said.is_set():
        try:
            os.write(2, (line + "\n").encode("utf-8", "backslashreplace"))
        except OSError:
            pass
    os._exit(status)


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
    stop_said()
    print(f"\ninterrupted: {done} {what} are recorded in {db}; run the same command again to resume", file=sys.stderr)
    return 130


class TerminateAsInterrupt:
    """While active, SIGTERM raises ``KeyboardInterrupt`` in the main thread (and is then restored to kill), and
    the first Ctrl-C or SIGTERM starts the stop's deadline (:func:`start_stop_deadline`).

    Use it as a context manager around a command; :attr:`terminated` says afterwards whether SIGTERM came.
    Outside the main thread, where no signal handler can be set, it does nothing.

    Args:
        name: What the deadline's line names (``"alliance experiment"``).
    """

    def __init__(self, name: str = "alliance") -> None:
        self.name = name
        self._event = threading.Event()
        self._previous: Any = None
        self._previous_int: Any = None
        self._first = 0.0

    @property
    def terminated(self) -> bool:
        """Whether SIGTERM came while it was active."""
        return self._event.is_set()

    def _on_sigterm(self, signum: int, frame: object) -> None:
        if self._event.is_set():
            end_at_a_second_sigterm(self._first)
            return
        # The time before the flag: a second SIGTERM delivered at once may run this handler again between any
        # two of its lines, and must then find the first one's time, not 0.
        self._first = time.monotonic()
        self._event.set()
        start_stop_deadline(143, f"{self.name}: terminated")
        raise KeyboardInterrupt

    def _on_sigint(self, signum: int, frame: object) -> None:
        start_stop_deadline(143 if self._event.is_set() else 130, f"{self.name}: interrupted")
        raise KeyboardInterrupt

    def __enter__(self) -> Self:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._on_sigterm)
            if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not where it is ignored
                self._previous_int = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGTERM, self._previous)
            self._previous = None
        if self._previous_int is not None:
            signal.signal(signal.SIGINT, self._previous_int)
            self._previous_int = None
