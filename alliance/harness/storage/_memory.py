"""The in-memory backend: :class:`InMemoryStorage`, for tests and throw-away runs."""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Mapping
from typing import Any

from alliance.harness.storage._base import Storage, already_recorded, missing_run, settings_conflict
from alliance.harness.storage._codec import Row, canonical_settings, dumps, loads, make_row, row_to_record
from alliance.harness.storage._records import RUNNING, Record, RunInfo, check_new_name, check_status
from alliance.optim.problem import Evaluation

__all__ = ["InMemoryStorage"]

_HERE = f"{socket.gethostname()}:{os.getpid()}"  # who runs a running run: this process, the only one


class InMemoryStorage(Storage):
    """A storage that keeps everything in this process's memory, lost when it ends.

    It stores exactly what :class:`~alliance.harness.SQLiteStorage` stores (the same JSON text, the same
    rows), so both behave the same; see :class:`~alliance.harness.Storage` for the contract.

    Example:
        >>> storage = InMemoryStorage()
        >>> storage.open_run("demo", {"seed": 1}).n_evaluations
        0
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        # name -> {"settings": str, "status": str, "result": str | None, "created": float, "updated": float}
        self._runs: dict[str, dict[str, Any]] = {}
        self._rows: dict[str, dict[int, Row]] = {}

    def __repr__(self) -> str:
        return "InMemoryStorage()"

    def _info(self, name: str) -> RunInfo:
        run = self._runs[name]
        return RunInfo(
            name=name,
            settings=loads(run["settings"]),
            status=run["status"],
            result=loads(run["result"]),
            created=run["created"],
            updated=run["updated"],
            n_evaluations=len(self._rows[name]),
            holder=_HERE if run["status"] == RUNNING else "",
        )

    def _check_run(self, name: str) -> None:
        if name not in self._runs:
            raise missing_run(name, self, list(self._runs))

    def open_run(self, name: str, settings: Mapping[str, Any]) -> RunInfo:
        name = check_new_name(name)
        canonical = canonical_settings(settings)
        with self._lock:
            run = self._runs.get(name)
            if run is None:
                now = time.time()
                self._runs[name] = {
                    "settings": canonical,
                    "status": RUNNING,
                    "result": None,
                    "created": now,
                    "updated": now,
                }
                self._rows[name] = {}
            elif run["settings"] != canonical:
                conflict = settings_conflict(name, loads(run["settings"]), loads(canonical))
                if conflict is not None:
                    raise conflict
            return self._info(name)

    def record(self, run_name: str, index: int, point: Any, evaluation: Evaluation, worker: str = "") -> Record:
        now = time.time()
        row, fresh = make_row(run_name, index, point, evaluation, worker, now)
        with self._lock:
            self._check_run(run_name)
            rows = self._rows[run_name]
            existing = rows.get(row[0])
            if existing is None:
                rows[row[0]] = row
                self._runs[run_name]["updated"] = now
                return fresh
        return already_recorded(run_name, existing, fresh)

    def evaluations(self, run_name: str) -> list[Record]:
        with self._lock:
            self._check_run(run_name)
            rows = [self._rows[run_name][i] for i in sorted(self._rows[run_name])]
        return [row_to_record(run_name, row) for row in rows]

    def set_status(self, run_name: str, status: str, result: Any = None) -> RunInfo:
        check_status(status)
        encoded = None if result is None else dumps(result, "result")
        with self._lock:
            self._check_run(run_name)
            run = self._runs[run_name]
            run["status"] = status
            if encoded is not None:
                run["result"] = encoded
            run["updated"] = time.time()
            return self._info(run_name)

    def get_run(self, name: str) -> RunInfo | None:
        with self._lock:
            return self._info(name) if name in self._runs else None

    def runs(self) -> list[RunInfo]:
        with self._lock:
            return [self._info(name) for name in self._runs]  # dicts keep insertion (creation) order
