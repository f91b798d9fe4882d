"""The executor chosen on the command line (``--workers``, ``--dask``, ``--eval-timeout``): :func:`make_executor`."""

from __future__ import annotations

from alliance.errors import ConfigError
from alliance.harness.executors._dask import DaskLocalExecutor, DaskRemoteExecutor, parse_dask_address
from alliance.harness.executors._host import available_cores
from alliance.harness.executors._managed import ManagedExecutor
from alliance.harness.executors._pool import ProcessPool
from alliance.harness.executors._serial import SerialExecutor
from alliance.harness.executors._timeouts import check_eval_timeout

__all__ = ["make_executor"]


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
