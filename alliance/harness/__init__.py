"""The harness: records of runs in SQLite, resume, and evaluation on a process pool or a Dask cluster.

- :mod:`alliance.harness.storage` (a package): :class:`Storage` (the contract), :class:`InMemoryStorage`,
  :class:`SQLiteStorage`, and the frozen :class:`Record` and :class:`RunInfo`;
- :mod:`alliance.harness.executors` (a package): the :class:`Executor` and :class:`RecoverableExecutor` protocols,
  :func:`make_executor` and its kinds (:class:`SerialExecutor`, :class:`ProcessPool`,
  :class:`DaskLocalExecutor`, :class:`DaskRemoteExecutor`: these two need the optional dask extra,
  ``pip install "alliance[dask]"``), :func:`recoverable`, which adapts any
  other executor, and :class:`EvaluationTimeout`, what an evaluation past ``eval_timeout`` raises;
- :mod:`alliance.harness.evaluator`: :class:`BatchEvaluator`, which feeds batches of points to an executor,
  records each result as it completes and serves recorded ones when a run resumes;
- :mod:`alliance.harness.trace`: :func:`trace_run`, what a recorded Alliance Algorithm run did iteration by
  iteration (:class:`RunTrace` of :class:`IterationTrace`), replayed exactly from its records, and
  :func:`summarize` (a :class:`RunSummary`).
"""

from alliance.harness.evaluator import BatchEvaluator, evaluate_with_worker
from alliance.harness.executors import (
    DaskLocalExecutor,
    DaskRemoteExecutor,
    EvaluationTimeout,
    Executor,
    ManagedExecutor,
    ProcessPool,
    RecoverableExecutor,
    SerialExecutor,
    available_cores,
    check_eval_timeout,
    make_executor,
    max_workers,
    parse_dask_address,
    recoverable,
    watch_driver,
)
from alliance.harness.storage import (
    APPLICATION_ID,
    FINISHED,
    INTERRUPTED,
    RUN_STATUSES,
    RUNNING,
    SCHEMA_VERSION,
    InMemoryStorage,
    Record,
    RunInfo,
    SQLiteStorage,
    Storage,
)
from alliance.harness.trace import TRACEABLE_METHODS, IterationTrace, RunSummary, RunTrace, summarize, trace_run

__all__ = [
    "APPLICATION_ID",
    "FINISHED",
    "INTERRUPTED",
    "RUNNING",
    "RUN_STATUSES",
    "SCHEMA_VERSION",
    "TRACEABLE_METHODS",
    "BatchEvaluator",
    "DaskLocalExecutor",
    "DaskRemoteExecutor",
    "EvaluationTimeout",
    "Executor",
    "InMemoryStorage",
    "IterationTrace",
    "ManagedExecutor",
    "ProcessPool",
    "Record",
    "RecoverableExecutor",
    "RunInfo",
    "RunSummary",
    "RunTrace",
    "SQLiteStorage",
    "SerialExecutor",
    "Storage",
    "available_cores",
    "check_eval_timeout",
    "evaluate_with_worker",
    "make_executor",
    "max_workers",
    "parse_dask_address",
    "recoverable",
    "summarize",
    "trace_run",
    "watch_driver",
]
