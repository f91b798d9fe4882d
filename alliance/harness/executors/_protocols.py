"""The executor protocols, and which errors of a future mean that its worker died.

- :class:`Executor`: ``submit(fn, *args) -> future`` (the protocol of ``concurrent.futures`` and Nevergrad);
- :class:`RecoverableExecutor`: what the evaluation code needs beyond it to live with dead workers;
- :func:`is_worker_loss`: whether an error from a future is the loss of the worker that ran it.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol, runtime_checkable

from alliance.errors import WorkerLost

__all__ = ["Executor", "RecoverableExecutor", "is_worker_loss"]


@runtime_checkable
class Executor(Protocol):
    """What every executor offers: ``submit(fn, *args)`` returning a future.

    The future has ``done()``, ``result()`` and ``cancel()``, as a ``concurrent.futures.Future`` (or a
    Dask future) has. ``concurrent.futures`` pools, a ``distributed.Client`` and every
    :class:`ManagedExecutor` are executors.
    """

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Any:  # pragma: no cover - protocol
        """Start ``fn(*args)``; return its future."""
        ...


@runtime_checkable
class RecoverableExecutor(Executor, Protocol):
    """What the evaluation code needs of an executor beyond ``submit``: how to live with dead workers.

    :class:`~alliance.harness.BatchEvaluator` takes any :class:`Executor` and, through
    :func:`recoverable`, talks to it only through this protocol: every :class:`ManagedExecutor` implements
    it, and :class:`FuturesAdapter` and :class:`DaskClientAdapter` implement it for a plain
    ``concurrent.futures`` executor and a ``distributed.Client``.

    Attributes:
        needs_pickling: Whether what is submitted must be picklable by :mod:`pickle` (False when it runs
            in this process, or when the executor sends it with cloudpickle, as Dask does).
        max_in_flight: How many evaluations to keep submitted at once; None for no limit.
        generation: Increases at each :meth:`restart`: futures of an earlier generation belong to
            workers that are gone.
    """

    # Read-only here: an executor may hold them as class constants (a kind's ``needs_pickling``) or as
    # attributes set per instance, and the evaluation code only reads them.
    @property
    def needs_pickling(self) -> bool: ...  # pragma: no cover - protocol

    @property
    def max_in_flight(self) -> int | None: ...  # pragma: no cover - protocol

    @property
    def generation(self) -> int: ...  # pragma: no cover - protocol

    def attempts_lost(self, exc: BaseException) -> int:  # pragma: no cover - protocol
        """How many evaluation attempts the error ``exc`` from a future stands for: 0 if it is the
        evaluation's own error, 1 if the worker running it died (worth one retry)."""
        ...

    def restart(self) -> None:  # pragma: no cover - protocol
        """Make the executor usable again after a worker died (a no-op for one that heals alone).

        Raises:
            ExecutorError: If it cannot be made usable again.
        """
        ...


def is_worker_loss(exc: BaseException) -> bool:
    """Whether an error from a future means that the worker running it died, not that the call failed.

    A process pool raises ``BrokenProcessPool``, the Dask dispatcher :class:`~alliance.errors.WorkerLost`,
    and Dask's scheduler ``KilledWorker``.
    """
    return isinstance(exc, BrokenProcessPool | WorkerLost) or _is_killed_worker(exc)


def _is_killed_worker(exc: BaseException) -> bool:
    # Only a process that imported Distributed can hold its KilledWorker: no import of the (optional, slow to
    # import) package to classify the error of a process pool.
    distributed = sys.modules.get("distributed")
    killed_worker = getattr(distributed, "KilledWorker", None)
    return killed_worker is not None and isinstance(exc, killed_worker)
