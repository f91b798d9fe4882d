"""The serial executor: every evaluation in the calling process, at ``submit`` time (for debugging)."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from alliance.harness.executors._managed import ManagedExecutor

__all__ = ["SerialExecutor"]


class SerialExecutor(ManagedExecutor):
    """Runs each function at ``submit`` time in the calling process; returns a completed future.

    An exception raised by the function is set on the future, as a pool would do. For debugging: a crash
    of the simulator crashes the run, and nothing needs to be picklable.

    Example:
        >>> SerialExecutor().submit(divmod, 7, 2).result()
        (3, 1)
    """

    kind = "serial"
    in_process = True
    needs_pickling = False

    def __init__(self, eval_timeout: float | None = None) -> None:
        super().__init__(1, "serial: in this process", eval_timeout)

    def _submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        try:
            result = fn(*args, **kwargs)
        except BaseException as exc:
            if not isinstance(exc, Exception):  # Ctrl-C, SystemExit: not the call's to keep
                raise
            future.set_exception(exc)
        else:
            future.set_result(result)
        return future

    def attempts_lost(self, exc: BaseException) -> int:
        """0: an error of a call run here is always the call's own."""
        return 0

    def _close(self, wait: bool) -> None:
        pass
