"""The Dask executors: a local cluster started for the run (:class:`DaskLocalExecutor`) or a client of a running
scheduler (:class:`DaskRemoteExecutor`), both sending evaluations to one actor per worker.

Dask (the ``distributed`` package, with ``cryptography`` for the local cluster's TLS credentials) is an optional
extra, imported only when such an executor is built; without it, building one raises
:class:`~alliance.errors.ConfigError` saying how to install it (``pip install "alliance[dask]"``).
"""

from __future__ import annotations

import functools
import logging
import re
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from alliance.errors import ConfigError, ExecutorError
from alliance.harness.dask_actors import ActorDispatcher
from alliance.harness.executors._host import _check_worker_limit
from alliance.harness.executors._logs import _DROP_CANCELLED, _quiet_loggers
from alliance.harness.executors._managed import ManagedExecutor
from alliance.harness.executors._probe import _probe_scheduler
from alliance.harness.executors._signals import _sigint_ignored
from alliance.harness.executors._timeouts import check_eval_timeout

__all__ = [
    "DASK_INSTALL",
    "DASK_LOCAL_CONFIG",
    "DaskExecutor",
    "DaskLocalExecutor",
    "DaskRemoteExecutor",
    "parse_dask_address",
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
_TCP = re.compile(r"(tcp|tls)://(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+):(\d+)")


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


#: How to install the optional Dask executors.
DASK_INSTALL = 'pip install "alliance[dask]"'


def _require_dask(what: str) -> None:
    """Check that Dask can be imported before ``what`` is built.

    Raises:
        ConfigError: If ``distributed`` or ``dask`` cannot be imported, saying to install the dask extra.
    """
    try:
        import dask.config  # noqa: F401
        import distributed  # noqa: F401
    except ImportError as exc:
        raise ConfigError(
            f"{what} needs Dask, an optional extra that is not installed ({exc}); install it: {DASK_INSTALL}"
        ) from exc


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
        except Exception as exc:
            with _quiet_loggers("tornado.application", "distributed"):
                client.close()
                if cluster is not None:
                    cluster.close()
            raise ExecutorError(
                f"could not place evaluation actors on the Dask workers of {description}: {exc}"
            ) from exc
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
        ConfigError: On a bad worker count, or if Dask or ``cryptography`` (the dask extra) is not installed.
        ExecutorError: If the cluster cannot start.
    """

    def __init__(self, n_workers: int, eval_timeout: float | None = None, dashboard_address: str | None = None) -> None:
        _require_dask("a local Dask cluster (dask='local:N')")
        if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
            raise ConfigError(f"a local Dask cluster needs an integer >= 1 of workers, got {n_workers!r}")
        _check_worker_limit(n_workers, "workers of a local Dask cluster")
        check_eval_timeout(eval_timeout)
        security = _temporary_security()
        cluster = _start_local_cluster(n_workers, security, dashboard_address)
        client = _connect_local_client(cluster, security)
        plural = "es" if n_workers != 1 else ""
        description = f"Dask local cluster: {n_workers} worker process{plural} (scheduler {cluster.scheduler_address})"
        super().__init__(n_workers, description, client, cluster, eval_timeout)


def _temporary_security() -> Any:
    """TLS credentials made for one local cluster (``Security.temporary()``).

    Raises:
        ConfigError: If they cannot be made: the ``cryptography`` package (of the dask extra) is missing.
    """
    from distributed.security import Security

    try:
        return Security.temporary()
    except ImportError as exc:
        raise ConfigError(
            f"a local Dask cluster is secured with TLS, and making its credentials needs the cryptography "
            f"package ({exc}); install the dask extra: {DASK_INSTALL}"
        ) from exc


def _start_local_cluster(n_workers: int, security: Any, dashboard_address: str | None) -> Any:
    """Start the ``LocalCluster`` of a :class:`DaskLocalExecutor`: loopback only, TLS, Ctrl-C ignored by its
    workers, a dashboard only at ``dashboard_address``.

    Raises:
        ExecutorError: If it does not start.
    """
    import dask.config
    from distributed import LocalCluster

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
    except Exception as exc:
        raise ExecutorError(f"could not start a local Dask cluster of {n_workers} workers: {exc}") from exc
    if dashboard_address is None:
        cluster.scheduler.http_server.stop()
    return cluster


def _connect_local_client(cluster: Any, security: Any) -> Any:
    """A client of the local ``cluster`` that talks to its workers directly, with the workers' plugins set up.

    Raises:
        ExecutorError: If it cannot connect or set the workers up (the cluster is closed first).
    """
    from distributed import Client

    try:
        # Direct: the actors' calls go from this process to the workers, not relayed by the scheduler.
        client = Client(cluster, direct_to_workers=True, security=security)
    except Exception as exc:
        cluster.close()
        raise ExecutorError(f"could not connect to the local Dask cluster: {exc}") from exc
    try:
        from alliance.harness._dask_plugins import QuietWorkerClose

        client.register_plugin(QuietWorkerClose(), name=QuietWorkerClose.name)
    except Exception as exc:
        client.close()
        cluster.close()
        raise ExecutorError(f"could not set up the workers of the local Dask cluster: {exc}") from exc
    return client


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
        ConfigError: On a bad time limit, or if Dask (the dask extra) is not installed.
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
        _require_dask(f"a Dask scheduler's client ({address})")
        from distributed import Client
        from distributed.security import Security

        check_eval_timeout(eval_timeout)
        if (
            isinstance(connect_timeout, bool)
            or not isinstance(connect_timeout, int | float)
            or not 0 < connect_timeout < float("inf")
        ):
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
        except Exception as exc:
            raise ExecutorError(f"no Dask scheduler answered at {address}: {exc}") from exc
        try:
            n_workers = len(client.sync(client.scheduler.ncores, callback_timeout=connect_timeout))
        except Exception as exc:
            with _quiet_loggers("tornado.application", "distributed"):
                client.close()
            raise ExecutorError(
                f"the Dask scheduler at {address} did not say its workers within {connect_timeout:g} s: {exc}"
            ) from exc
        description = f"Dask scheduler at {address}: {n_workers} worker(s) connected"
        super().__init__(n_workers, description, client, eval_timeout=eval_timeout)
