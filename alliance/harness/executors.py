"""Executors: where evaluations run. Serial, a local process pool, or a Dask cluster.

The evaluation code accepts anything with ``submit(fn, *args) -> future`` whose future has ``done()``
and ``result()`` (the executor protocol of ``concurrent.futures`` and Nevergrad). :func:`make_executor`
builds the three kinds this package supports, wrapped in a :class:`ManagedExecutor` that also knows how
to recover from a worker that died:

- ``workers=0``: :class:`SerialExecutor`, every evaluation in the calling process, at ``submit`` time.
  For debugging; a crash of the simulator crashes the run.
- ``workers=N`` (default: one per core this process may use): a ``ProcessPoolExecutor`` of ``N`` worker
  processes, ``workers=1`` included (a one-worker pool, so that a killed worker does not end the run and
  so that 1 and 2 workers are compared on equal terms). Workers are started with the ``"spawn"`` method:
  each begins with a fresh interpreter and imports what it needs, so no state (threads, an OpenGL or
  MuJoCo context, open files) is inherited from the parent by ``fork``. The cost is paid when the pool
  starts and after a worker dies: 1.3–1.5 s for two workers on two cores (``benchmarks/parallel.py``),
  mostly importing NumPy, MuJoCo and ``alliance`` and building the model in each worker (the peers'
  optimizer libraries are imported only by the methods that use them); ``start_method="forkserver"``
  measured the same, since its workers import the same modules. Against runs of minutes, this is noise.
- ``dask="local:N"``: a ``distributed.LocalCluster`` of ``N`` single-threaded worker processes, listening
  on 127.0.0.1 only, with no dashboard, configured by :data:`DASK_LOCAL_CONFIG`.
- ``dask="tcp://HOST:PORT"``: a client of an existing Dask scheduler (``dask scheduler`` /
  ``dask worker``); an address that does not answer within ``connect_timeout`` seconds raises
  :class:`~alliance.errors.ExecutorError`.

With Dask, evaluations are not submitted as Dask tasks, which cost several milliseconds of CPU each, as
much as a short episode: an :class:`~alliance.harness.dask_actors.ActorDispatcher` sends them to one
actor per worker (straight to the worker for a local cluster, relayed by the scheduler for a remote
one) and balances them itself (docs/parallel.md).

A worker killed mid-evaluation surfaces as ``BrokenProcessPool`` (process pool: the whole pool breaks,
and :meth:`ManagedExecutor.restart` starts a new one) or as :class:`~alliance.errors.WorkerLost` (Dask:
the worker's connection dropped; the other workers go on, and a restarted or new worker is used once
the scheduler knows it). :meth:`ManagedExecutor.attempts_lost` tells the evaluation code how many
attempts such an error stands for, so that each evaluation is attempted twice in all before it is
recorded as failed (see :mod:`alliance.harness.evaluator`).

Example:
    >>> with make_executor(workers=0) as executor:
    ...     executor.submit(pow, 2, 10).result()
    1024
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing
import os
import re
import signal
import socket
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol, runtime_checkable

from alliance.errors import ConfigError, ExecutorError, WorkerLost
from alliance.harness.dask_actors import ActorDispatcher

__all__ = [
    "Executor",
    "ManagedExecutor",
    "SerialExecutor",
    "available_cores",
    "make_executor",
    "parse_dask_address",
    "worker_id",
]

#: Settings of a local Dask cluster: fewer background timers (profiler off, slower ticks and monitors).
#: On a machine whose cores all simulate, every millisecond the scheduler, nannies and workers spend is
#: taken from the episodes. (Evaluations do not go through the scheduler at all: see
#: :mod:`alliance.harness.dask_actors`.)
DASK_LOCAL_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}

_LOCAL = re.compile(r"local:(\d+)")
_TCP = re.compile(r"tcp://(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+):(\d+)")


@runtime_checkable
class Executor(Protocol):
    """What the evaluation code needs of an executor: ``submit(fn, *args)`` returning a future."""

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Any:  # pragma: no cover - protocol
        ...


def worker_id() -> str:
    """This process's identity as recorded with an evaluation: ``"host:pid"``."""
    return f"{socket.gethostname()}:{os.getpid()}"


def available_cores() -> int:
    """Number of cores this process may run on (its CPU affinity where the system tells, else all)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


class SerialExecutor:
    """Runs each function at ``submit`` time in the calling process; returns a completed future.

    An exception raised by the function is set on the future, as a pool would do.

    Example:
        >>> SerialExecutor().submit(divmod, 7, 2).result()
        (3, 1)
    """

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        """Call ``fn(*args, **kwargs)`` now; return a done future holding its result or exception."""
        future: Future = Future()
        try:
            result = fn(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 - the future carries it, as in a pool
            if isinstance(exc, KeyboardInterrupt | SystemExit):
                raise
            future.set_exception(exc)
        else:
            future.set_result(result)
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Nothing to release."""

    def __enter__(self) -> "SerialExecutor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()


def parse_dask_address(spec: str) -> tuple[str, Any]:
    """Parse a ``--dask`` value: ``("local", n_workers)`` or ``("tcp", "tcp://HOST:PORT")``.

    Raises:
        ConfigError: If the value is neither ``local:N`` with ``N >= 1`` nor ``tcp://HOST:PORT``.
    """
    if not isinstance(spec, str):
        raise ConfigError(f"a Dask address must be a string like 'local:4' or 'tcp://HOST:8786', got {spec!r}")
    text = spec.strip()
    match = _LOCAL.fullmatch(text)
    if match:
        n = int(match.group(1))
        if n < 1:
            raise ConfigError(f"a local Dask cluster needs at least 1 worker: 'local:N' with N >= 1, got {spec!r}")
        return "local", n
    match = _TCP.fullmatch(text)
    if match:
        port = int(match.group(2))
        if not 1 <= port <= 65535:
            raise ConfigError(f"the port of a Dask scheduler address must be 1-65535, got {port} in {spec!r}")
        return "tcp", text
    raise ConfigError(
        f"expected a Dask address 'local:N' (start a local cluster of N workers) or 'tcp://HOST:PORT' "
        f"(join a running scheduler), got {spec!r}"
    )


class ManagedExecutor:
    """An executor made by :func:`make_executor`: ``submit`` plus a description, restart and shutdown.

    Attributes:
        kind: ``"serial"``, ``"process"`` or ``"dask"``.
        workers: Number of workers (for a remote Dask scheduler, the number connected at start).
        description: One line saying what runs the evaluations, for progress displays and logs.
        max_in_flight: How many evaluations the evaluation code should keep submitted at once (None: no
            limit). A broken process pool loses every evaluation it holds, so the pool is fed a little
            more than one per worker; the Dask dispatcher keeps its own queue.
        generation: Increases by one at each :meth:`restart`; futures of an earlier generation belong to
            a pool that is gone.
        client: The ``distributed.Client`` for Dask, else None.
        cluster: The ``distributed.LocalCluster`` this executor started, else None.
    """

    def __init__(
        self,
        kind: str,
        workers: int,
        description: str,
        *,
        start_method: str = "spawn",
        client: Any = None,
        cluster: Any = None,
    ) -> None:
        self.kind = kind
        self.workers = workers
        self.description = description
        self.start_method = start_method
        self.client = client
        self.cluster = cluster
        self.generation = 0
        self.max_in_flight: int | None = 2 * workers if kind == "process" else None
        self._closed = False
        self._pool: Any = self._new_pool()
        if kind == "dask":
            logging.getLogger("tornado.application").addFilter(_DROP_CANCELLED)

    def _new_pool(self) -> Any:
        if self.kind == "serial":
            return SerialExecutor()
        if self.kind == "dask":
            return ActorDispatcher(self.client)
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context(self.start_method),
            initializer=_ignore_sigint,
        )

    def __repr__(self) -> str:
        return f"ManagedExecutor({self.description!r})"

    @property
    def in_process(self) -> bool:
        """Whether evaluations run in this process (nothing needs to be picklable)."""
        return self.kind == "serial"

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Any:
        """Start ``fn(*args)`` on a worker; return its future (``done()``, ``result()``).

        Raises:
            ExecutorError: If the executor was shut down.
        """
        if self._closed:
            raise ExecutorError(f"{self.description} was shut down; make a new executor")
        return self._pool.submit(fn, *args)

    def attempts_lost(self, exc: BaseException) -> int:
        """How many evaluation attempts the error ``exc`` from a future stands for.

        Returns:
            0 if ``exc`` is not the loss of a worker (the error belongs to the evaluation itself); 1 if
            the worker running it died (worth one retry).
        """
        return 1 if isinstance(exc, BrokenProcessPool | WorkerLost) or _is_killed_worker(exc) else 0

    def restart(self) -> None:
        """Replace a broken process pool by a fresh one (a no-op for serial and Dask, which heal alone)."""
        if self.kind != "process" or self._closed:
            return
        old = self._pool
        self._pool = self._new_pool()
        self.generation += 1
        old.shutdown(wait=False, cancel_futures=True)

    def shutdown(self, wait: bool = True) -> None:
        """Stop the workers (and a local Dask cluster); idempotent."""
        if self._closed:
            return
        self._closed = True
        if self.kind == "dask":
            # Tasks cancelled by an interrupted run make Tornado and Distributed log CancelledError
            # tracebacks while the client closes: noise about futures we no longer want.
            with _quiet_loggers("tornado.application", "distributed"):
                try:
                    self._pool.close()
                    self.client.close()
                finally:
                    if self.cluster is not None:
                        self.cluster.close()
                    logging.getLogger("tornado.application").removeFilter(_DROP_CANCELLED)
        else:
            self._pool.shutdown(wait=wait, cancel_futures=True)

    def __enter__(self) -> "ManagedExecutor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()


def _ignore_sigint() -> None:
    """Initializer of pool workers: Ctrl-C is the driving process's to handle, not theirs.

    A terminal delivers Ctrl-C (SIGINT) to the whole foreground process group, workers included. A worker
    that took it would die with a ``KeyboardInterrupt`` traceback (one per idle worker) and break the pool
    while the driver is still recording; ignoring it lets the driver stop cleanly, shut the pool down and
    report how to resume.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)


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


class _DropCancelled(logging.Filter):
    """Drops Tornado's log records of a cancelled task: futures of an interrupted run, cancelled on purpose."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        return not isinstance(exc, asyncio.CancelledError)


_DROP_CANCELLED = _DropCancelled()


@contextlib.contextmanager
def _quiet_loggers(*names: str) -> Iterator[None]:
    """Silence the named loggers (below CRITICAL) for the duration of the block."""
    loggers = [logging.getLogger(name) for name in names]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


def _is_killed_worker(exc: BaseException) -> bool:
    try:
        from distributed import KilledWorker
    except ImportError:  # pragma: no cover - distributed is a dependency
        return False
    return isinstance(exc, KilledWorker)


def make_executor(
    workers: int | None = None,
    dask: str | None = None,
    *,
    start_method: str = "spawn",
    connect_timeout: float = 5.0,
) -> ManagedExecutor:
    """Build the executor chosen on the command line (``--workers`` or ``--dask``).

    Args:
        workers: ``0`` for serial evaluation in this process; ``N >= 1`` for a pool of ``N`` worker
            processes; None for one worker per available core. Not together with ``dask``.
        dask: ``"local:N"`` to start a local Dask cluster of ``N`` workers (loopback only), or
            ``"tcp://HOST:PORT"`` to join a running scheduler.
        start_method: Multiprocessing start method of a process pool (``"spawn"``, ``"forkserver"``).
        connect_timeout: Seconds to wait for a remote Dask scheduler to answer.

    Returns:
        A :class:`ManagedExecutor`; use it as a context manager so its workers stop at the end.

    Raises:
        ConfigError: On a bad worker count, a malformed Dask address, or both ``workers`` and ``dask``.
        ExecutorError: If the Dask scheduler does not answer or the local cluster cannot start.

    Example:
        >>> with make_executor(workers=2) as executor:
        ...     print(executor.description)  # doctest: +ELLIPSIS
        process pool: 2 worker processes (spawn)
    """
    if workers is not None and dask is not None:
        raise ConfigError("choose either a number of workers or a Dask cluster, not both (--workers or --dask)")
    if dask is not None:
        kind, target = parse_dask_address(dask)
        return _local_dask(target) if kind == "local" else _remote_dask(target, connect_timeout)
    if workers is None:
        workers = available_cores()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ConfigError(f"workers must be an integer >= 0 (0: serial in this process), got {workers!r}")
    if workers == 0:
        return ManagedExecutor("serial", 1, "serial: in this process")
    methods = multiprocessing.get_all_start_methods()
    if start_method not in methods:
        raise ConfigError(f"start_method must be one of {', '.join(methods)} here, got {start_method!r}")
    plural = "es" if workers != 1 else ""
    return ManagedExecutor(
        "process", workers, f"process pool: {workers} worker process{plural} ({start_method})", start_method=start_method
    )


def _local_dask(n_workers: int) -> ManagedExecutor:
    import dask.config
    from distributed import Client, LocalCluster

    try:
        # The scheduler runs in this process and reads its settings when it is created.
        with dask.config.set(DASK_LOCAL_CONFIG), _sigint_ignored():
            cluster = LocalCluster(
                n_workers=n_workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            )
    except Exception as exc:  # noqa: BLE001 - any failure to start is reported the same way
        raise ExecutorError(f"could not start a local Dask cluster of {n_workers} workers: {exc}") from exc
    try:
        # Direct: the actors' calls go from this process to the workers, not relayed by the scheduler.
        client = Client(cluster, direct_to_workers=True)
    except Exception as exc:  # noqa: BLE001
        cluster.close()
        raise ExecutorError(f"could not connect to the local Dask cluster: {exc}") from exc
    plural = "es" if n_workers != 1 else ""
    description = f"Dask local cluster: {n_workers} worker process{plural} (scheduler {cluster.scheduler_address})"
    return _dask_executor(n_workers, description, client, cluster)


def _remote_dask(address: str, connect_timeout: float) -> ManagedExecutor:
    from distributed import Client

    try:
        client = Client(address, timeout=connect_timeout)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ... all mean "did not answer"
        raise ExecutorError(f"no Dask scheduler answered at {address}: {exc}") from exc
    n_workers = len(client.nthreads())
    description = f"Dask scheduler at {address}: {n_workers} worker(s) connected"
    return _dask_executor(n_workers, description, client, None)


def _dask_executor(n_workers: int, description: str, client: Any, cluster: Any) -> ManagedExecutor:
    """The executor of a connected client; if its evaluation actors cannot be placed, close what was started."""
    try:
        return ManagedExecutor("dask", n_workers, description, client=client, cluster=cluster)
    except Exception as exc:  # noqa: BLE001 - any failure to set up is reported the same way
        with _quiet_loggers("tornado.application", "distributed"):
            client.close()
            if cluster is not None:
                cluster.close()
        raise ExecutorError(f"could not place evaluation actors on the Dask workers of {description}: {exc}") from exc
