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

The Dask kinds need the optional dask extra (``pip install "alliance[dask]"``: ``distributed``, and
``cryptography`` for the local cluster's credentials); without it they raise
:class:`~alliance.errors.ConfigError` saying so, and the other kinds work as before.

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

The package, one job per module:

- ``_protocols.py``: the :class:`Executor` and :class:`RecoverableExecutor` protocols, :func:`is_worker_loss`;
- ``_managed.py``: :class:`ManagedExecutor`, the base of the kinds; ``_serial.py``: :class:`SerialExecutor`;
  ``_pool.py``: :class:`ProcessPool`; ``_dask.py``: :class:`DaskLocalExecutor`, :class:`DaskRemoteExecutor`
  and :func:`parse_dask_address` (Dask is an optional extra, imported only there, when such an executor is
  built); ``_factory.py``: :func:`make_executor`;
- ``_adapters.py``: :func:`recoverable`, :class:`FuturesAdapter`, :class:`DaskClientAdapter`;
- ``_probe.py``: the bounded TCP/TLS look at a remote scheduler's handshake before Dask connects;
- ``_timeouts.py``: :class:`EvaluationTimeout` and the time limit of a call (a ``SIGALRM`` timer, or an
  exception raised into a thread through ctypes); ``_watchdog.py``: :func:`watch_driver`, which ends a worker
  whose driver is gone; ``_signals.py``: Ctrl-C kept to the driving process; ``_logs.py``: filters for
  Dask's shutdown noise;
- ``_host.py``: :func:`available_cores`, :func:`max_workers`, :func:`worker_id`.

Example:
    >>> with make_executor(workers=0) as executor:
    ...     executor.submit(pow, 2, 10).result()
    1024
"""

from alliance.harness.executors._adapters import DaskClientAdapter, FuturesAdapter, recoverable
from alliance.harness.executors._dask import (
    DASK_INSTALL,
    DASK_LOCAL_CONFIG,
    DaskExecutor,
    DaskLocalExecutor,
    DaskRemoteExecutor,
    parse_dask_address,
)
from alliance.harness.executors._factory import make_executor
from alliance.harness.executors._host import MAX_WORKERS, MAX_WORKERS_PER_CORE, available_cores, max_workers, worker_id
from alliance.harness.executors._managed import ManagedExecutor
from alliance.harness.executors._pool import ProcessPool
from alliance.harness.executors._protocols import Executor, RecoverableExecutor, is_worker_loss
from alliance.harness.executors._serial import SerialExecutor
from alliance.harness.executors._signals import _sigint_blocked as _sigint_blocked  # used by the tests
from alliance.harness.executors._timeouts import HARD_STOP_GRACE, EvaluationTimeout, check_eval_timeout
from alliance.harness.executors._timeouts import _call_timed as _call_timed  # used by the tests
from alliance.harness.executors._watchdog import ORPHAN_POLL_INTERVAL, watch_driver

__all__ = [
    "DASK_INSTALL",
    "DASK_LOCAL_CONFIG",
    "HARD_STOP_GRACE",
    "MAX_WORKERS",
    "MAX_WORKERS_PER_CORE",
    "ORPHAN_POLL_INTERVAL",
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
