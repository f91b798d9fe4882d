"""The harness: records of runs in SQLite, resume, and evaluation on a process pool or a Dask cluster.

- :mod:`alliance.harness.storage`: :class:`Storage` (the contract), :class:`InMemoryStorage`,
  :class:`SQLiteStorage`, and the frozen :class:`Record` and :class:`RunInfo`;
- :mod:`alliance.harness.executors`: :func:`make_executor` (serial, process pool, Dask) and
  :class:`SerialExecutor`;
- :mod:`alliance.harness.evaluator`: :class:`BatchEvaluator`, which feeds batches of points to an executor,
  records each result as it completes and serves recorded ones when a run resumes.
"""

from alliance.harness.evaluator import BatchEvaluator, evaluate_with_worker
from alliance.harness.executors import (
    Executor,
    ManagedExecutor,
    SerialExecutor,
    available_cores,
    make_executor,
    parse_dask_address,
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

__all__ = [
    "APPLICATION_ID",
    "FINISHED",
    "INTERRUPTED",
    "RUNNING",
    "RUN_STATUSES",
    "SCHEMA_VERSION",
    "BatchEvaluator",
    "Executor",
    "InMemoryStorage",
    "ManagedExecutor",
    "Record",
    "RunInfo",
    "SQLiteStorage",
    "SerialExecutor",
    "Storage",
    "available_cores",
    "evaluate_with_worker",
    "make_executor",
    "parse_dask_address",
]
