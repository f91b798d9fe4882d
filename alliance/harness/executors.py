"""Executors: where evaluations run. Serial, a local process pool, or a Dask cluster.

Two protocols say what an executor offers:

- :class:`Executor`: ``submit(fn, *args) -> future`` whose future has ``done()`` and ``result()`` (the
  executor protocol of ``concurrent.futures`` and Nevergrad). The evaluation code accepts any.
- :class:`RecoverableExecutor`: what the evaluation code (:class:`~alliance.harness.BatchEvaluator`)
  needs beyond it to live with dead workers: whether calls must be picklable, how many to keep in
  flight, how many attempts an error stands for, and a restart. :func:`recoverable` gives it for any
  executor: the executor itself if it offers it, else an adapter (:class:`FuturesAdapter` for a plain
  ``concurrent.futures`` executor, which cannot be restarted; :class:`DaskClientAdapter` for a
  ``distributed.Client``).

:func:`make_executor` builds the kinds this package supports, one :class:`ManagedExecutor` subclass each:

- ``workers=0``: :class:`SerialExecutor`, every evaluation in the calling process, at ``submit`` time.
  For debugging; a crash of the simulator crashes the run.
- ``workers=N`` (default: one per core this process may use): a :class:`ProcessPool` of ``N`` worker
  processes, ``workers=1`` included (a one-worker pool, so that a killed worker does not end the run and
  so that 1 and 2 workers are compared on equal terms). Workers are started with the ``"spawn"`` method:
  each begins with a fresh interpreter and imports what it needs, so no state (threads, an OpenGL or
  MuJoCo context, open files) is inherited from the parent by ``fork``. The cost is paid when the pool
  starts and after a worker dies: 1.3–1.5 s for two workers on two cores (``benchmarks/parallel.py``),
  mostly importing NumPy, MuJoCo and ``alliance`` and building the model in each worker (the peers'
  optimizer libraries are imported only by the methods that use them); ``start_method="forkserver"``
  measured the same, since its workers import the same modules. Against runs of minutes, this is noise.
- ``dask="local:N"``: a :class:`DaskLocalExecutor`, a ``distributed.LocalCluster`` of ``N`` single-threaded
  worker processes, listening on 127.0.0.1 only, secured with TLS and temporary credentials, with no
  dashboard, configured by :data:`DASK_LOCAL_CONFIG`.
- ``dask="tcp://HOST:PORT"`` (or ``tls://`` for a scheduler secured with TLS): a :class:`DaskRemoteExecutor`,
  a client of an existing Dask scheduler (``dask scheduler`` / ``dask worker``); an address that does not
  answer within ``connect_timeout`` seconds, or answers with bytes that are not Dask's, raises
  :class:`~alliance.errors.ExecutorError`.

Worker counts beyond :func:`max_workers` (8 per core, 256 in all) are refused. With ``eval_timeout=S``
an evaluation that runs past ``S`` seconds fails with :class:`EvaluationTimeout`, recorded as a failed
evaluation, and the run goes on.

With Dask, evaluations are not submitted as Dask tasks, which cost several milliseconds of CPU each, as
much as a short episode: an :class:`~alliance.harness.dask_actors.ActorDispatcher` sends them to one
actor per worker (straight to the worker for a local cluster, relayed by the scheduler for a remote
one) and balances them itself (docs/parallel.md).

A worker killed mid-evaluation surfaces as ``BrokenProcessPool`` (process pool: the whole pool breaks,
and :meth:`ProcessPool.restart` starts a new one) or as :class:`~alliance.errors.WorkerLost` (Dask:
the worker's connection dropped; the other workers go on, and a restarted or new worker is used once
the scheduler knows it). :meth:`RecoverableExecutor.attempts_lost` tells the evaluation code how many
attempts such an error stands for, so that each evaluation is attempted twice in all before it is
recorded as failed (see :mod:`alliance.harness.evaluator`).

Example:
    >>> with make_executor(workers=0) as executor:
    ...     executor.submit(pow, 2, 10).result()
    1024
"""

from __future__ import annotations

import abc
import asyncio
import contextlib
import functools
import logging
import multiprocessing
import os
import re
import signal
import socket
import ssl
import struct
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, ClassVar, Protocol, runtime_checkable

from alliance.errors import ConfigError, ExecutorError, WorkerLost
from alliance.harness.dask_actors import ActorDispatcher

__all__ = [
    "DaskClientAdapter",
    "DaskExecutor",
    "DaskLocalExecutor",
    "DaskRemoteExecutor",
    "EvaluationTimeout",
    "Executor",
    "FuturesAdapter",
    "ManagedExecutor",
    "ProcessPool",
    "RecoverableExecutor",
    "SerialExecutor",
    "available_cores",
    "check_eval_timeout",
    "is_worker_loss",
    "make_executor",
    "max_workers",
    "parse_dask_address",
    "recoverable",
    "watch_driver",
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

#: The most workers :func:`make_executor` starts per core of this machine, and in all. Beyond them the
#: processes (40-85 MB each) only compete for the cores, and a slip (``--workers 2000``) would fill the memory.
MAX_WORKERS_PER_CORE = 8
MAX_WORKERS = 256

#: Seconds between two looks of a pool worker at its driver: a worker outlives a killed driver by at most this.
ORPHAN_POLL_INTERVAL = 0.5

#: Seconds a process-pool worker is given, after its evaluation's time limit, to stop by itself (the limit
#: interrupts Python code; code stuck in a C call does not see it) before it exits and the pool is restarted.
HARD_STOP_GRACE = 5.0

#: Most bytes of the first message a Dask scheduler sends (its handshake: a few hundred bytes): a peer whose
#: first frame header announces more is not speaking Dask's protocol.
_HANDSHAKE_MAX_BYTES = 1 << 20

_LOCAL = re.compile(r"local:(\d+)")
_TCP = re.compile(r"(tcp|tls)://(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+):(\d+)")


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

    needs_pickling: bool
    max_in_flight: int | None
    generation: int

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


def worker_id() -> str:
    """This process's identity as recorded with an evaluation: ``"host:pid"``."""
    return f"{socket.gethostname()}:{os.getpid()}"


def available_cores() -> int:
    """Number of cores this process may run on (its CPU affinity where the system tells, else all)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def max_workers() -> int:
    """The most workers :func:`make_executor` starts here: :data:`MAX_WORKERS_PER_CORE` per available core,
    at most :data:`MAX_WORKERS`."""
    return min(MAX_WORKERS, MAX_WORKERS_PER_CORE * available_cores())


def _check_worker_limit(n: int, what: str) -> None:
    limit = max_workers()
    if n > limit:
        raise ConfigError(
            f"{n} {what} is beyond the limit of {limit} on this machine ({MAX_WORKERS_PER_CORE} per core for its "
            f"{available_cores()} core(s), at most {MAX_WORKERS}); more only compete for the cores: use at most {limit}"
        )


def check_eval_timeout(seconds: Any) -> float | None:
    """An evaluation time limit: None (no limit) or a positive, finite number of seconds.

    Raises:
        ConfigError: On anything else (a bool, a string, zero, a negative number, infinity, NaN).
    """
    if seconds is None:
        return None
    if isinstance(seconds, bool) or not isinstance(seconds, int | float):
        raise ConfigError(f"eval_timeout must be a number of seconds or None, got {seconds!r}")
    if not (seconds > 0 and seconds < float("inf")):
        raise ConfigError(f"eval_timeout must be a positive, finite number of seconds, got {seconds!r}")
    return float(seconds)


def parse_dask_address(spec: str) -> tuple[str, Any]:
    """Parse a ``--dask`` value: ``("local", n_workers)``, or ``("tcp", address)`` for
    ``tcp://HOST:PORT`` and ``tls://HOST:PORT`` (a scheduler secured with TLS, see docs/parallel.md).

    Raises:
        ConfigError: If the value is none of ``local:N`` with ``1 <= N <=`` :func:`max_workers`,
            ``tcp://HOST:PORT`` and ``tls://HOST:PORT``.
    """
    if not isinstance(spec, str):
        raise ConfigError(f"a Dask address must be a string like 'local:4' or 'tcp://HOST:8786', got {spec!r}")
    text = spec.strip()
    match = _LOCAL.fullmatch(text)
    if match:
        n = int(match.group(1))
        if n < 1:
            raise ConfigError(f"a local Dask cluster needs at least 1 worker: 'local:N' with N >= 1, got {spec!r}")
        _check_worker_limit(n, "workers of a local Dask cluster")
        return "local", n
    match = _TCP.fullmatch(text)
    if match:
        port = int(match.group(3))
        if not 1 <= port <= 65535:
            raise ConfigError(f"the port of a Dask scheduler address must be 1-65535, got {port} in {spec!r}")
        return "tcp", text
    raise ConfigError(
        f"expected a Dask address 'local:N' (start a local cluster of N workers) or 'tcp://HOST:PORT' "
        f"(join a running scheduler; 'tls://HOST:PORT' for one secured with TLS), got {spec!r}"
    )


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

    def restart(self) -> None:
        """Make the executor usable after a worker died; a no-op for the kinds that heal alone."""

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = True) -> None:
        """Stop the workers; idempotent. Evaluations not yet started are cancelled."""
        if self._closed:
            return
        self._closed = True
        self._close(wait)

    def __enter__(self) -> "ManagedExecutor":
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    @abc.abstractmethod
    def _submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Any:
        """Start the call on a worker; return its future."""

    @abc.abstractmethod
    def _close(self, wait: bool) -> None:
        """Release the workers."""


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
        except BaseException as exc:  # noqa: BLE001 - the future carries it, as in a pool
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


class ProcessPool(ManagedExecutor):
    """A ``concurrent.futures.ProcessPoolExecutor`` that is replaced by a fresh one when a worker dies.

    A broken pool loses every evaluation it holds, so it is fed a little more than one evaluation per
    worker (:attr:`max_in_flight` is twice the number of workers). Workers ignore Ctrl-C: it is the
    driving process's to handle. Each worker watches its driver (every :data:`ORPHAN_POLL_INTERVAL`
    seconds) and exits when the driver is gone, killed with SIGKILL included; nothing else would end it,
    since a worker holds both ends of the pipe it takes its work from. Multiprocessing's resource tracker
    then exits too: it lives until the last process holding its pipe, the workers, has ended.

    One pool may serve several runs at once (threads of one process): :meth:`restart` replaces a broken
    pool once, however many runs saw it break.

    Args:
        workers: Number of worker processes, from 1 to :func:`max_workers`.
        start_method: Multiprocessing start method (``"spawn"``, ``"forkserver"``, ...).
        eval_timeout: Seconds an evaluation may run (see :class:`ManagedExecutor`); None for no limit.

    Raises:
        ConfigError: On a bad worker count or time limit, or an unknown start method.
    """

    kind = "process"
    _hard_stop = True

    def __init__(self, workers: int, start_method: str = "spawn", eval_timeout: float | None = None) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError(f"a process pool needs an integer >= 1 of workers, got {workers!r}")
        _check_worker_limit(workers, "worker processes")
        methods = multiprocessing.get_all_start_methods()
        if start_method not in methods:
            raise ConfigError(f"start_method must be one of {', '.join(methods)} here, got {start_method!r}")
        plural = "es" if workers != 1 else ""
        super().__init__(workers, f"process pool: {workers} worker process{plural} ({start_method})", eval_timeout)
        self.start_method = start_method
        self.max_in_flight = 2 * workers
        self._lock = threading.Lock()  # one restart at a time, and none during shutdown
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context(self.start_method),
            initializer=_init_pool_worker,
            initargs=(os.getpid(),),
        )

    def _submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        while True:
            pool = self._pool
            try:
                if len(getattr(pool, "_processes", None) or ()) < self.workers:
                    # This submit may start a worker (the pool starts them on demand): with SIGINT blocked in
                    # this thread meanwhile, the worker starts with it blocked (the mask is inherited across
                    # fork and exec), so that Ctrl-C during its start-up (its imports, before the initializer
                    # runs) cannot print a KeyboardInterrupt traceback from it. Blocked, not ignored: a Ctrl-C
                    # in that moment is delivered to the driver right after, not lost.
                    with _sigint_blocked():
                        return pool.submit(fn, *args, **kwargs)
                return pool.submit(fn, *args, **kwargs)
            except BrokenProcessPool:
                raise
            except RuntimeError:  # "cannot schedule new futures after shutdown"
                if pool is self._pool or self._closed:
                    raise
                # replaced by another thread's restart meanwhile: submit to the new pool

    def restart(self) -> None:
        """Replace a broken pool by a fresh one (a new :attr:`generation`).

        Thread-safe, and once per broken pool: a caller that comes after another thread replaced it (both
        saw the same pool break) finds the new pool healthy and leaves it.
        """
        with self._lock:
            if self._closed or not getattr(self._pool, "_broken", True):
                return
            old = self._pool
            self._pool = self._new_pool()
            self.generation += 1
        old.shutdown(wait=False, cancel_futures=True)

    def _close(self, wait: bool) -> None:
        with self._lock:
            pool = self._pool
        pool.shutdown(wait=wait, cancel_futures=True)


class DaskExecutor(ManagedExecutor):
    """Base of the Dask kinds: evaluations go to one actor per worker (:class:`ActorDispatcher`).

    A dead worker's evaluations fail with :class:`~alliance.errors.WorkerLost`; the other workers go on,
    and a restarted or new worker is used once the scheduler knows it, so :meth:`restart` has nothing to
    do. What is submitted travels with cloudpickle when pickle refuses it.

    Args:
        workers: Number of workers at start.
        description: What runs the evaluations.
        client: A connected ``distributed.Client``; closed with the executor.
        cluster: The ``distributed.LocalCluster`` this executor started, closed with it; None otherwise.
        eval_timeout: Seconds an evaluation may run (see :class:`ManagedExecutor`); None for no limit.

    Raises:
        ExecutorError: If the evaluation actors cannot be placed on the workers (the client and the
            cluster are closed first).
    """

    kind = "dask"
    needs_pickling = False

    def __init__(
        self, workers: int, description: str, client: Any, cluster: Any = None, eval_timeout: float | None = None
    ) -> None:
        super().__init__(workers, description, eval_timeout)
        self.client = client
        self.cluster = cluster
        try:
            self._dispatcher = ActorDispatcher(client)
        except Exception as exc:  # noqa: BLE001 - any failure to set up is reported the same way
            with _quiet_loggers("tornado.application", "distributed"):
                client.close()
                if cluster is not None:
                    cluster.close()
            raise ExecutorError(f"could not place evaluation actors on the Dask workers of {description}: {exc}") from exc
        logging.getLogger("tornado.application").addFilter(_DROP_CANCELLED)

    def _submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        return self._dispatcher.submit(functools.partial(fn, **kwargs) if kwargs else fn, *args)

    def _close(self, wait: bool) -> None:
        # Tasks cancelled by an interrupted run make Tornado and Distributed log CancelledError
        # tracebacks while the client closes: noise about futures we no longer want.
        with _quiet_loggers("tornado.application", "distributed"):
            try:
                self._dispatcher.close()
                self.client.close()
            finally:
                if self.cluster is not None:
                    self.cluster.close()
                logging.getLogger("tornado.application").removeFilter(_DROP_CANCELLED)


class DaskLocalExecutor(DaskExecutor):
    """A ``distributed.LocalCluster`` of single-threaded worker processes started for this run.

    It listens on 127.0.0.1 only, and only to whoever holds its credentials: scheduler, workers and
    client talk TLS with temporary credentials made for this cluster (Dask's
    ``Security.temporary()``, a fresh certificate authority in this process's memory), so another local
    process can neither join it nor send its workers code to run. It has no dashboard unless asked for:
    the scheduler's HTTP server is stopped once the cluster runs, and the workers' serve nothing. It is
    configured by :data:`DASK_LOCAL_CONFIG`; the client talks to the workers directly. Its workers ignore
    Ctrl-C, and do not log the heartbeat that their own closing cuts short.

    Args:
        n_workers: Number of worker processes, from 1 to :func:`max_workers`.
        eval_timeout: Seconds an evaluation may run (see :class:`ManagedExecutor`); None for no limit.
        dashboard_address: Where the scheduler's dashboard listens (``"127.0.0.1:8787"``; it needs bokeh);
            None for no dashboard.

    Raises:
        ConfigError: On a bad worker count.
        ExecutorError: If the cluster cannot start, or the TLS credentials cannot be made (the
            ``cryptography`` package is missing).
    """

    def __init__(self, n_workers: int, eval_timeout: float | None = None, dashboard_address: str | None = None) -> None:
        import dask.config
        from distributed import Client, LocalCluster
        from distributed.security import Security

        if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
            raise ConfigError(f"a local Dask cluster needs an integer >= 1 of workers, got {n_workers!r}")
        _check_worker_limit(n_workers, "workers of a local Dask cluster")
        check_eval_timeout(eval_timeout)
        try:
            security = Security.temporary()
        except ImportError as exc:
            raise ExecutorError(
                f"a local Dask cluster is secured with TLS, and making its credentials needs the cryptography "
                f"package ({exc}); install it: pip install cryptography"
            ) from exc
        config = dict(DASK_LOCAL_CONFIG)
        options: dict[str, Any] = {"dashboard_address": dashboard_address}
        if dashboard_address is None:
            # Dask's scheduler serves its HTTP routes (scheduler info, a proxy to the workers) on port
            # 8787 even with the dashboard off; the workers serve metrics. No routes, and a loopback port
            # of the system's choosing until the scheduler's server is stopped below.
            config["distributed.scheduler.http.routes"] = []
            config["distributed.worker.http.routes"] = []
            options["scheduler_kwargs"] = {"dashboard": False, "dashboard_address": "127.0.0.1:0"}
        try:
            # The scheduler runs in this process and reads its settings when it is created.
            with dask.config.set(config), _sigint_ignored():
                cluster = LocalCluster(
                    n_workers=n_workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    security=security,
                    **options,
                )
        except Exception as exc:  # noqa: BLE001 - any failure to start is reported the same way
            raise ExecutorError(f"could not start a local Dask cluster of {n_workers} workers: {exc}") from exc
        if dashboard_address is None:
            cluster.scheduler.http_server.stop()
        try:
            # Direct: the actors' calls go from this process to the workers, not relayed by the scheduler.
            client = Client(cluster, direct_to_workers=True, security=security)
        except Exception as exc:  # noqa: BLE001
            cluster.close()
            raise ExecutorError(f"could not connect to the local Dask cluster: {exc}") from exc
        try:
            from alliance.harness._dask_plugins import QuietWorkerClose

            client.register_plugin(QuietWorkerClose(), name=QuietWorkerClose.name)
        except Exception as exc:  # noqa: BLE001
            client.close()
            cluster.close()
            raise ExecutorError(f"could not set up the workers of the local Dask cluster: {exc}") from exc
        plural = "es" if n_workers != 1 else ""
        description = f"Dask local cluster: {n_workers} worker process{plural} (scheduler {cluster.scheduler_address})"
        super().__init__(n_workers, description, client, cluster, eval_timeout)


class DaskRemoteExecutor(DaskExecutor):
    """A client of a running Dask scheduler (``dask scheduler`` / ``dask worker``); the actors' calls are
    relayed by the scheduler.

    Every wait on the network is bounded: the peer must send the first bytes of Dask's handshake within
    ``connect_timeout`` seconds, and they must look like Dask's (so that a peer that accepts the
    connection and then says nothing, or speaks another protocol, is an error within seconds, not a hang or
    an attempt to allocate what its bytes announce), before Dask's client connects with the same timeout.

    Args:
        address: ``"tcp://HOST:PORT"``, or ``"tls://HOST:PORT"`` for a scheduler secured with TLS.
        connect_timeout: Seconds to wait for the scheduler to answer.
        eval_timeout: Seconds an evaluation may run (see :class:`ManagedExecutor`); None for no limit.
        security: A ``distributed.security.Security`` with the TLS credentials; None takes Dask's
            configuration (``distributed.comm.tls.*``, see docs/parallel.md).

    Raises:
        ConfigError: On a bad time limit.
        ExecutorError: If no scheduler answers in time, the peer is not a Dask scheduler, or ``tls://``
            has no credentials.
    """

    def __init__(
        self,
        address: str,
        connect_timeout: float = 5.0,
        eval_timeout: float | None = None,
        security: Any = None,
    ) -> None:
        from distributed import Client
        from distributed.security import Security

        check_eval_timeout(eval_timeout)
        if isinstance(connect_timeout, bool) or not isinstance(connect_timeout, int | float) or not 0 < connect_timeout < float("inf"):
            raise ConfigError(f"connect_timeout must be a positive, finite number of seconds, got {connect_timeout!r}")
        if security is None:
            security = Security()  # from Dask's configuration
        context = None
        if address.startswith("tls://"):
            context = security.get_connection_args("client").get("ssl_context")
            if context is None:
                raise ExecutorError(
                    f"{address} is a TLS address, and no TLS credentials are configured: set distributed.comm.tls.ca-file, "
                    "distributed.comm.tls.client.cert and .key in Dask's configuration (docs/parallel.md)"
                )
        _probe_scheduler(address, connect_timeout, context)
        try:
            client = Client(address, timeout=connect_timeout, security=security)
        except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ... all mean "did not answer"
            raise ExecutorError(f"no Dask scheduler answered at {address}: {exc}") from exc
        try:
            n_workers = len(client.sync(client.scheduler.ncores, callback_timeout=connect_timeout))
        except Exception as exc:  # noqa: BLE001
            with _quiet_loggers("tornado.application", "distributed"):
                client.close()
            raise ExecutorError(f"the Dask scheduler at {address} did not say its workers within {connect_timeout:g} s: {exc}") from exc
        description = f"Dask scheduler at {address}: {n_workers} worker(s) connected"
        super().__init__(n_workers, description, client, eval_timeout=eval_timeout)


def _probe_scheduler(address: str, timeout: float, context: ssl.SSLContext | None) -> None:
    """Check, within ``timeout`` seconds, that a Dask scheduler answers at ``address``.

    A Dask server sends its handshake as soon as it accepts a connection: a little-endian 8-byte length,
    then that many bytes of frames holding a small dict (compression, pickle protocol). Dask's own client
    waits for it without a time limit, and allocates whatever the length announces; the probe reads it
    within the timeout (after the TLS handshake for ``tls://``) and decodes it without unpickling.

    Raises:
        ExecutorError: If nothing listens, the handshake does not come within the timeout, or it is not
            Dask's.
    """
    from distributed.protocol import loads
    from distributed.protocol.utils import unpack_frames

    host, _, port = address.split("://", 1)[1].rpartition(":")
    host = host.strip("[]")
    deadline = time.monotonic() + timeout
    not_dask = (
        f"the peer at {address} does not speak Dask's protocol: what it sent is no Dask handshake; check the "
        "address (a Dask scheduler listens on 8786 by default)"
    )
    try:
        with socket.create_connection((host, int(port)), timeout=timeout) as raw:
            stream = context.wrap_socket(raw, server_hostname=host) if context is not None else raw
            with stream:
                (length,) = struct.unpack("<Q", _receive(stream, 8, deadline, address))
                if not 0 < length <= _HANDSHAKE_MAX_BYTES:
                    raise ExecutorError(not_dask)
                payload = _receive(stream, length, deadline, address)
    except TimeoutError as exc:
        raise ExecutorError(
            f"no Dask scheduler answered at {address} within {timeout:g} s: the peer accepted the connection but sent "
            "no Dask handshake (not a Dask scheduler, or one that hangs; for one secured with TLS, use tls://)"
        ) from exc
    except ssl.SSLError as exc:
        raise ExecutorError(f"the TLS handshake with the Dask scheduler at {address} failed: {exc}") from exc
    except OSError as exc:
        raise ExecutorError(f"no Dask scheduler answered at {address}: {exc}") from exc
    try:
        frames, missing = unpack_frames(payload, partial=True)
        handshake = loads(frames, deserialize=False) if not missing else None
    except Exception:  # noqa: BLE001 - whatever the bytes break in the decoder: not Dask's
        handshake = None
    if not (isinstance(handshake, dict) and "pickle-protocol" in handshake):
        raise ExecutorError(not_dask)


def _receive(stream: socket.socket, n: int, deadline: float, address: str) -> bytes:
    """Exactly ``n`` bytes from ``stream`` before ``deadline`` (``time.monotonic()``)."""
    data = b""
    while len(data) < n:
        stream.settimeout(max(0.01, deadline - time.monotonic()))
        chunk = stream.recv(n - len(data))
        if not chunk:
            raise ExecutorError(
                f"the peer at {address} closed the connection without a Dask handshake: not a Dask scheduler "
                "(for a scheduler secured with TLS, use tls://)"
            )
        data += chunk
    return data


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


def _init_pool_worker(driver: int) -> None:
    """Initializer of pool workers: ignore Ctrl-C, and exit when the driving process ``driver`` is gone.

    A terminal delivers Ctrl-C (SIGINT) to the whole foreground process group, workers included. A worker
    that took it would die with a ``KeyboardInterrupt`` traceback (one per idle worker) and break the pool
    while the driver is still recording; ignoring it lets the driver stop cleanly, shut the pool down and
    report how to resume.

    A driver killed with SIGKILL shuts nothing down, and a worker waiting for work would wait for ever
    (it holds both ends of its work pipe, so it never reads an end of file). A daemon thread looks at its
    parent every :data:`ORPHAN_POLL_INTERVAL` seconds and ends the process once the parent has changed
    (the worker was re-parented) or the driver no longer exists. (Not ``PR_SET_PDEATHSIG``: it fires when
    the *thread* that started the worker ends, and pools are restarted from any thread.)
    """
    global _IN_POOL_WORKER
    _IN_POOL_WORKER = True
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked while it started (a pending one is dropped)
    watch_driver(driver)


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
    threading.Thread(target=_exit_with_driver, args=(parent if driver is None else driver, parent),
                     name="alliance-orphan-watch", daemon=True).start()


#: Set in the workers of a :class:`ProcessPool` by their initializer.
_IN_POOL_WORKER = False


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

    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread), ctypes.py_object(exc) if exc is not None else None)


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
    eval_timeout: float | None = None,
    dashboard_address: str | None = None,
) -> ManagedExecutor:
    """Build the executor chosen on the command line (``--workers`` or ``--dask``).

    Args:
        workers: ``0`` for serial evaluation in this process; ``N >= 1`` for a pool of ``N`` worker
            processes; None for one worker per available core. Not together with ``dask``.
        dask: ``"local:N"`` to start a local Dask cluster of ``N`` workers (loopback only), or
            ``"tcp://HOST:PORT"`` to join a running scheduler.
        start_method: Multiprocessing start method of a process pool (``"spawn"``, ``"forkserver"``).
        connect_timeout: Seconds to wait for a remote Dask scheduler to answer.
        eval_timeout: Seconds one evaluation may run; one that runs longer fails with
            :class:`EvaluationTimeout`, which :class:`~alliance.harness.BatchEvaluator` records as a failed
            evaluation (``"evaluation timed out after S s"``). None (default): no limit.
        dashboard_address: With ``dask="local:N"``: where its dashboard listens (e.g.
            ``"127.0.0.1:8787"``); None (default): no dashboard.

    Returns:
        A :class:`ManagedExecutor`; use it as a context manager so its workers stop at the end.

    Raises:
        ConfigError: On a bad worker count (more than :func:`max_workers` included), a malformed Dask
            address, a bad time limit, or both ``workers`` and ``dask``.
        ExecutorError: If the Dask scheduler does not answer or the local cluster cannot start.

    Example:
        >>> with make_executor(workers=2) as executor:
        ...     print(executor.description)  # doctest: +ELLIPSIS
        process pool: 2 worker processes (spawn)
    """
    if workers is not None and dask is not None:
        raise ConfigError("choose either a number of workers or a Dask cluster, not both (--workers or --dask)")
    eval_timeout = check_eval_timeout(eval_timeout)
    if dashboard_address is not None and not (dask or "").strip().startswith("local:"):
        raise ConfigError("a dashboard is started only with a local Dask cluster (dask='local:N')")
    if dask is not None:
        kind, target = parse_dask_address(dask)
        if kind == "local":
            return DaskLocalExecutor(target, eval_timeout, dashboard_address)
        return DaskRemoteExecutor(target, connect_timeout, eval_timeout)
    if workers is None:
        workers = available_cores()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ConfigError(f"workers must be an integer >= 0 (0: serial in this process), got {workers!r}")
    if workers == 0:
        return SerialExecutor(eval_timeout)
    return ProcessPool(workers, start_method, eval_timeout)
