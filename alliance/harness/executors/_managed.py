"""The base of the executors :func:`~alliance.harness.executors.make_executor` builds: :class:`ManagedExecutor`."""

from __future__ import annotations

import abc
import functools
from collections.abc import Callable
from typing import Any, ClassVar

from alliance.errors import ExecutorError
from alliance.harness.executors._protocols import is_worker_loss
from alliance.harness.executors._timeouts import _call_timed, check_eval_timeout

__all__ = ["ManagedExecutor"]


class ManagedExecutor(abc.ABC):
    """Base of the executors :func:`make_executor` builds: one subclass per kind, each a
    :class:`RecoverableExecutor` with a description, a worker count and a shutdown.

    The kinds: :class:`SerialExecutor`, :class:`ProcessPool`, :class:`DaskLocalExecutor` and
    :class:`DaskRemoteExecutor`. Each is a context manager that shuts its workers down at the end; a shut
    down executor refuses work with :class:`~alliance.errors.ExecutorError`.

    Attributes:
        kind: ``"serial"``, ``"process"`` or ``"dask"``: what runs the evaluations, for displays.
        workers: Number of workers (for a remote Dask scheduler, the number connected at start).
        description: One line saying what runs the evaluations, for progress displays and logs.
        in_process: Whether evaluations run in this process.
        needs_pickling: See :class:`RecoverableExecutor`.
        max_in_flight: See :class:`RecoverableExecutor`.
        generation: See :class:`RecoverableExecutor`.
        eval_timeout: Seconds a submitted call may run before its future fails with
            :class:`EvaluationTimeout`; None for no limit. The call is interrupted where it runs: by an
            alarm in a pool worker or in this process's main thread, by an exception raised into its
            thread on a Dask worker. Either reaches Python code (an episode's loop of simulator steps),
            not a single C call that never returns: a pool worker stuck so is ended
            :data:`HARD_STOP_GRACE` seconds later (its evaluation is then retried as for any dead worker).
    """

    kind: ClassVar[str]
    in_process: ClassVar[bool] = False
    needs_pickling: ClassVar[bool] = True
    #: Whether a worker stuck past its time limit (plus :data:`HARD_STOP_GRACE`) ends its own process.
    _hard_stop: ClassVar[bool] = False

    def __init__(self, workers: int, description: str, eval_timeout: float | None = None) -> None:
        self.workers = workers
        self.description = description
        self.max_in_flight: int | None = None
        self.generation = 0
        self.eval_timeout = check_eval_timeout(eval_timeout)
        self._closed = False

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.description!r})"

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any:
        """Start ``fn(*args, **kwargs)`` on a worker; return its future (``done()``, ``result()``).

        Raises:
            ExecutorError: If the executor was shut down.
        """
        if self._closed:
            raise ExecutorError(f"{self.description} was shut down; make a new executor")
        if self.eval_timeout is not None:
            fn = functools.partial(_call_timed, self.eval_timeout, self._hard_stop, fn)
        return self._submit(fn, *args, **kwargs)

    def attempts_lost(self, exc: BaseException) -> int:
        """How many evaluation attempts the error ``exc`` from a future stands for.

        Returns:
            0 if ``exc`` is not the loss of a worker (the error belongs to the evaluation itself); 1 if
            the worker running it died (worth one retry).
        """
        return 1 if is_worker_loss(exc) else 0

    def restart(self) -> None:  # noqa: B027 - a no-op by default, overridden by the kinds that need it
        """Make the executor usable after a worker died; a no-op for the kinds that heal alone."""

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = True) -> None:
        """Stop the workers; idempotent. Evaluations not yet started are cancelled."""
        if self._closed:
            return
        self._closed = True
        self._close(wait)

    def __enter__(self) -> ManagedExecutor:
        return self

    def __exit__(self, kind: type[BaseException] | None, *exc: object) -> None:
        # Interrupted (Ctrl-C, SIGTERM): the evaluations in flight are not wanted; stop now, not after them.
        self.shutdown(wait=not (kind is not None and issubclass(kind, KeyboardInterrupt)))

    @abc.abstractmethod
    def _submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any:
        """Start the call on a worker; return its future."""

    @abc.abstractmethod
    def _close(self, wait: bool) -> None:
        """Release the workers."""
