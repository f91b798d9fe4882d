"""Time limits of evaluations (``eval_timeout``): a call past its limit is interrupted where it runs and its
future fails with :class:`EvaluationTimeout`.

In a main thread (a pool worker, the serial executor) a ``SIGALRM`` timer interrupts the call; in another thread
(a Dask worker's) the exception is raised into the thread through ``PyThreadState_SetAsyncExc`` (ctypes). Either
reaches Python code, not one C call that never returns: a pool worker stuck so ends its process
:data:`HARD_STOP_GRACE` seconds after the limit.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable
from typing import Any

from alliance.errors import ConfigError, ExecutorError
from alliance.harness.executors._host import worker_id

__all__ = ["HARD_STOP_GRACE", "EvaluationTimeout", "check_eval_timeout", "mark_pool_worker"]

#: Seconds a process-pool worker is given, after its evaluation's time limit, to stop by itself (the limit
#: interrupts Python code; code stuck in a C call does not see it) before it exits and the pool is restarted.
HARD_STOP_GRACE = 5.0


class EvaluationTimeout(ExecutorError):
    """An evaluation ran past the executor's time limit (``eval_timeout``); the future raises it.

    The evaluation code records it as a failed evaluation with this message, and the run goes on.

    Attributes:
        seconds: The limit it ran past, s.
        worker: ``"host:pid"`` of the worker that ran it.
    """

    def __init__(self, seconds: float, worker: str = "") -> None:
        super().__init__(seconds, worker)  # the arguments, so that it pickles back from a worker
        self.seconds = float(seconds)
        self.worker = worker

    def __str__(self) -> str:
        return f"evaluation timed out after {self.seconds:g} s"


#: The longest evaluation time limit, s: a year (the interval timer takes no more than 2^63 ns).
MAX_EVAL_TIMEOUT = 365 * 24 * 3600.0


def check_eval_timeout(seconds: Any) -> float | None:
    """An evaluation time limit: None (no limit) or a positive, finite number of seconds.

    Raises:
        ConfigError: On anything else (a bool, a string, zero, a negative number, infinity, NaN).
    """
    if seconds is None:
        return None
    if isinstance(seconds, bool) or not isinstance(seconds, int | float):
        raise ConfigError(f"eval_timeout must be a number of seconds or None, got {seconds!r}")
    if not (seconds > 0 and seconds <= MAX_EVAL_TIMEOUT):
        raise ConfigError(
            f"eval_timeout must be a positive, finite number of seconds, at most {MAX_EVAL_TIMEOUT:g} (a year), "
            f"got {seconds!r}"
        )
    return float(seconds)


#: Set in the workers of a :class:`~alliance.harness.executors.ProcessPool` by their initializer.
_IN_POOL_WORKER = False


def mark_pool_worker() -> None:
    """In a process-pool worker (its initializer): a call stuck past its limit may end this process."""
    global _IN_POOL_WORKER
    _IN_POOL_WORKER = True


class _Expired(BaseException):
    """Raised into an evaluation whose time is up. Not an ``Exception``, so that the evaluation's own
    ``except Exception`` (``Problem.evaluate`` turns errors into failed evaluations) lets it through."""


def _call_timed(seconds: float, hard_stop: bool, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any:
    """Run ``fn(*args, **kwargs)`` with a time limit; past it, raise :class:`EvaluationTimeout`.

    In a main thread (a pool worker, the serial executor) a ``SIGALRM`` timer interrupts the call, blocking
    waits such as ``time.sleep`` included; in another thread (a Dask worker's) the exception is raised into
    the thread, which interrupts Python code but not one blocking C call. With ``hard_stop`` (pool
    workers), a process still stuck :data:`HARD_STOP_GRACE` seconds after the limit exits.
    """
    on_main = threading.current_thread() is threading.main_thread()
    alarm = _SignalAlarm(seconds) if on_main and hasattr(signal, "setitimer") else _ThreadAlarm(seconds)
    backstop = None
    if hard_stop and _IN_POOL_WORKER:
        backstop = threading.Timer(seconds + HARD_STOP_GRACE, os._exit, (1,))
        backstop.daemon = True
        backstop.start()
    try:
        with alarm:
            return fn(*args, **kwargs)
    except _Expired:
        raise EvaluationTimeout(seconds, worker_id()) from None
    finally:
        if backstop is not None:
            backstop.cancel()


class _SignalAlarm:
    """Raises :class:`_Expired` in the main thread after ``seconds`` (``setitimer``), restoring the previous
    ``SIGALRM`` handler after."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds

    def __enter__(self) -> None:
        self._previous = signal.signal(signal.SIGALRM, _raise_expired)
        signal.setitimer(signal.ITIMER_REAL, self.seconds)

    def __exit__(self, *exc: object) -> None:
        try:
            signal.setitimer(signal.ITIMER_REAL, 0)
        finally:
            signal.signal(signal.SIGALRM, self._previous)


def _raise_expired(signum: int, frame: Any) -> None:
    raise _Expired


class _ThreadAlarm:
    """Raises :class:`_Expired` in the calling thread after ``seconds`` (``PyThreadState_SetAsyncExc``).

    Disarming clears an exception set but not yet raised, so that none escapes the block.
    """

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds
        self._lock = threading.Lock()
        self._armed = False

    def __enter__(self) -> None:
        self._thread = threading.get_ident()
        self._armed = True
        self._timer = threading.Timer(self.seconds, self._fire)
        self._timer.daemon = True
        self._timer.start()

    def _fire(self) -> None:
        with self._lock:
            if self._armed:
                _set_async_exc(self._thread, _Expired)

    def __exit__(self, *exc: object) -> None:
        self._timer.cancel()
        with self._lock:
            self._armed = False
            _set_async_exc(self._thread, None)


def _set_async_exc(thread: int, exc: type[BaseException] | None) -> None:
    import ctypes

    ctypes.pythonapi.PyThreadState_SetAsyncExc(
        ctypes.c_ulong(thread), ctypes.py_object(exc) if exc is not None else None
    )
