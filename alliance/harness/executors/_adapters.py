"""Any executor as a :class:`~alliance.harness.executors.RecoverableExecutor`: :func:`recoverable`, and the
adapters of a plain ``concurrent.futures`` executor (:class:`FuturesAdapter`) and of a ``distributed.Client``
(:class:`DaskClientAdapter`)."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from alliance.errors import ConfigError, ExecutorError
from alliance.harness.executors._managed import ManagedExecutor
from alliance.harness.executors._protocols import RecoverableExecutor, is_worker_loss
from alliance.harness.executors._serial import SerialExecutor

__all__ = ["DaskClientAdapter", "FuturesAdapter", "recoverable"]


class FuturesAdapter:
    """The :class:`RecoverableExecutor` of any plain ``concurrent.futures``-style executor.

    Such an executor cannot be restarted: when its workers die (a ``ProcessPoolExecutor`` breaks),
    :meth:`restart` raises :class:`~alliance.errors.ExecutorError` saying to use :func:`make_executor`.
    A ``ThreadPoolExecutor`` runs in this process, so nothing needs to be picklable.

    Args:
        executor: Anything with ``submit(fn, *args)`` returning a future with ``done()``/``result()``.
    """

    max_in_flight = None
    generation = 0

    def __init__(self, executor: Any) -> None:
        self.executor = executor
        self.needs_pickling = not isinstance(executor, ThreadPoolExecutor)

    def __repr__(self) -> str:
        return f"FuturesAdapter({self.executor!r})"

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Any:
        """Start ``fn(*args)`` on the executor; return its future."""
        return self.executor.submit(fn, *args)

    def attempts_lost(self, exc: BaseException) -> int:
        """1 if ``exc`` is the loss of a worker (see :func:`is_worker_loss`), else 0."""
        return 1 if is_worker_loss(exc) else 0

    def restart(self) -> None:
        """Refuse: a plain executor cannot be restarted.

        Raises:
            ExecutorError: Always.
        """
        raise ExecutorError(
            f"a worker of {type(self.executor).__name__} died and it cannot be restarted; build the executor "
            "with alliance.harness.make_executor() to survive dead workers"
        )


class DaskClientAdapter(FuturesAdapter):
    """The :class:`RecoverableExecutor` of a plain ``distributed.Client``: plain Dask tasks.

    Tasks are submitted with ``pure=False`` (each evaluation is run, never taken from Dask's cache of
    identical calls); the scheduler reschedules a dead worker's tasks, so :meth:`restart` has nothing to do.
    """

    needs_pickling = False

    def __init__(self, client: Any) -> None:
        self.executor = client

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Any:
        """Submit ``fn(*args)`` as a Dask task; return its Dask future."""
        return self.executor.submit(fn, *args, pure=False)

    def restart(self) -> None:
        """Nothing to do: Dask's scheduler replaces dead workers' tasks itself."""


def recoverable(executor: Any) -> RecoverableExecutor:
    """The :class:`RecoverableExecutor` to evaluate through, for any executor.

    Args:
        executor: None (evaluate in this process), a :class:`RecoverableExecutor` (every
            :class:`ManagedExecutor`), a ``distributed.Client``, or anything with ``submit``.

    Returns:
        ``executor`` itself if it is recoverable; a :class:`SerialExecutor` for None; otherwise its
        adapter (:class:`DaskClientAdapter`, :class:`FuturesAdapter`).

    Raises:
        ConfigError: If ``executor`` has no ``submit`` method.
    """
    if executor is None:
        return SerialExecutor()
    if isinstance(executor, ManagedExecutor | FuturesAdapter):
        return executor
    if not callable(getattr(executor, "submit", None)):
        raise ConfigError(f"an executor needs a submit(fn, *args) method; got {type(executor).__name__}")
    if type(executor).__module__.startswith("distributed") and type(executor).__name__ == "Client":
        return DaskClientAdapter(executor)
    if isinstance(executor, RecoverableExecutor):
        return executor
    return FuturesAdapter(executor)
