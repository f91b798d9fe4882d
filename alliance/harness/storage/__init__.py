"""Records of runs: every completed evaluation, written as it completes, so that a killed run loses nothing.

The contract every backend keeps is written on :class:`Storage` itself (``help(Storage)``). The package:

- :class:`Storage` (``_base.py``): the interface and its contract, and the errors every backend raises
  the same way (:func:`not_reproducible` for a point asked where another one is recorded);
- :class:`Record` and :class:`RunInfo` (``_records.py``): the frozen records a storage hands back;
- the JSON codec (``_codec.py``): points, evaluations, settings and results as JSON text, with one
  convention for ``inf`` and ``NaN`` (tagged as ``{"$float": "inf"}``); :func:`dumps` and :func:`loads`;
- :class:`InMemoryStorage` (``_memory.py``), for tests and throw-away runs, and :class:`SQLiteStorage`
  (``_sqlite.py``), a file: what the command line uses. Both store the same JSON text.

Example:
    >>> from alliance import Evaluation
    >>> storage = InMemoryStorage()
    >>> run = storage.open_run("demo", {"method": "aa", "seed": 1})
    >>> record = storage.record("demo", 0, [0.5, 0.25], Evaluation(1.5, (2.0,)))
    >>> storage.completed("demo")[0].evaluation.objective
    1.5
"""

from alliance.harness.storage._base import Storage, not_reproducible
from alliance.harness.storage._codec import dumps, loads
from alliance.harness.storage._memory import InMemoryStorage
from alliance.harness.storage._records import (
    FINISHED,
    INTERRUPTED,
    RUN_STATUSES,
    RUNNING,
    Record,
    RunInfo,
    check_new_name,
)
from alliance.harness.storage._sqlite import APPLICATION_ID, SCHEMA_VERSION, SQLiteStorage, check_records_path

__all__ = [
    "APPLICATION_ID",
    "FINISHED",
    "INTERRUPTED",
    "RUNNING",
    "RUN_STATUSES",
    "SCHEMA_VERSION",
    "InMemoryStorage",
    "Record",
    "RunInfo",
    "SQLiteStorage",
    "Storage",
    "check_new_name",
    "check_records_path",
    "dumps",
    "loads",
    "not_reproducible",
]
