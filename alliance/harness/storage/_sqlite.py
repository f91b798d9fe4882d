"""The SQLite backend: :class:`SQLiteStorage`, a records file (standard library ``sqlite3``, WAL journal)."""

from __future__ import annotations

import os
import sqlite3
import threading
import time
import urllib.parse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from alliance.errors import StorageError
from alliance.harness.storage._base import Storage, already_recorded, missing_run, settings_conflict
from alliance.harness.storage._codec import (
    EVALUATION_COLUMNS as _EVAL_COLUMNS,
    canonical_settings,
    dumps,
    loads,
    make_row,
    row_to_record,
)
from alliance.harness.storage._records import RUNNING, Record, RunInfo, check_name, check_status
from alliance.optim.problem import Evaluation

__all__ = ["APPLICATION_ID", "SCHEMA_VERSION", "SQLiteStorage", "check_records_path"]

#: ``PRAGMA application_id`` of every records file: the bytes ``b"ALLI"``. A file with another id is not ours.
APPLICATION_ID = int.from_bytes(b"ALLI", "big")
#: ``PRAGMA user_version`` of the records files this version writes. Version history:
#: 1: tables ``runs`` and ``evaluations`` (point, resources and info as JSON).
SCHEMA_VERSION = 1

_SQLITE_HEADER = b"SQLite format 3\x00"

_SCHEMA = (
    """CREATE TABLE runs (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL UNIQUE,
        settings TEXT NOT NULL,          -- canonical JSON
        status TEXT NOT NULL,
        result TEXT,                     -- JSON or NULL
        created REAL NOT NULL,           -- Unix time, s
        updated REAL NOT NULL
    )""",
    """CREATE TABLE evaluations (
        run_id INTEGER NOT NULL REFERENCES runs(id) ON DELETE CASCADE,
        idx INTEGER NOT NULL,            -- 0-based position in the optimizer's order of asking
        point TEXT NOT NULL,             -- JSON list of floats
        objective REAL,                  -- NULL means NaN
        resources TEXT NOT NULL,         -- JSON list of floats
        status TEXT NOT NULL,            -- ok | failed
        message TEXT NOT NULL,
        info TEXT NOT NULL,              -- JSON object
        seconds REAL NOT NULL,           -- wall time of the evaluation, s
        worker TEXT NOT NULL,            -- host:pid
        written REAL NOT NULL,           -- Unix time, s
        PRIMARY KEY (run_id, idx)
    ) WITHOUT ROWID""",
)
_TABLES = {"runs", "evaluations"}


def check_records_path(path: str | os.PathLike[str]) -> bool:
    """Check that a records file can be created or opened there, touching nothing.

    Args:
        path: The records file.

    Returns:
        Whether the file is still to be created (it does not exist).

    Raises:
        StorageError: If the path is a folder, its folder does not exist or is not writable, or the file
            (or its folder) cannot be read and written.
    """
    path = Path(path)
    if path.is_dir():
        raise StorageError(f"records file {path} is a folder; give the path of a file, e.g. {path / 'runs.db'}")
    if not path.exists():
        parent = path.parent
        if not parent.is_dir():
            raise StorageError(f"cannot create records file {path}: folder {parent} does not exist; create it first")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise StorageError(f"cannot create records file {path}: folder {parent} is not writable")
        return True
    if not os.access(path, os.R_OK):
        raise StorageError(f"records file {path} is not readable (check its permissions)")
    if not os.access(path, os.W_OK) or not os.access(path.parent, os.W_OK | os.X_OK):
        raise StorageError(
            f"records file {path} (or its folder) is read-only; SQLite needs to write both. "
            "Copy it somewhere writable or use another --db"
        )
    return False


class SQLiteStorage(Storage):
    """Runs and evaluations in an SQLite file (standard library ``sqlite3``; WAL journal).

    Every :meth:`record` is its own committed transaction (a single ``INSERT`` in autocommit mode), with
    ``synchronous=NORMAL``: a record survives the process being killed (SIGKILL, Ctrl-C, a crash) the
    moment :meth:`record` returns; a power cut may lose the last few records but never corrupts the file.

    The file is identified by ``PRAGMA application_id`` (:data:`APPLICATION_ID`) and versioned by
    ``PRAGMA user_version`` (:data:`SCHEMA_VERSION`). Before anything is written, an existing file is
    inspected read-only; a file that is not ours, that has a newer schema, or that is corrupted raises
    :class:`~alliance.errors.StorageError` and is left byte for byte as it was.

    One process writes a file (the one that drives the optimizer); calls from its threads are serialized.
    Other processes may read it meanwhile. A storage cannot be pickled: workers never need it.

    Args:
        path: The records file; created (with its tables) if it does not exist.

    Raises:
        StorageError: If the file is not ours, newer, corrupted, or cannot be created or written (folder
            missing or read-only).

    Example:
        >>> import tempfile, os
        >>> folder = tempfile.mkdtemp()
        >>> with SQLiteStorage(os.path.join(folder, "runs.db")) as storage:
        ...     storage.open_run("demo", {"seed": 1}).n_evaluations
        0
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._lock = threading.RLock()
        self._ids: dict[str, int] = {}
        self._con: sqlite3.Connection | None = None
        fresh = self._inspect()
        self._con = self._connect()
        try:
            self._prepare(fresh)
        except BaseException:
            self._con.close()
            self._con = None
            raise

    def __repr__(self) -> str:
        return f"SQLiteStorage({str(self.path)!r})"

    def __getstate__(self) -> Any:
        raise TypeError(
            "SQLiteStorage cannot be pickled: only the process that drives the optimizer records "
            "evaluations; pass the file's path instead if another process must read it"
        )

    # -- opening -----------------------------------------------------------------------------------

    def _inspect(self) -> bool:
        """Check an existing file read-only; return whether the file is new (absent or empty)."""
        path = self.path
        if check_records_path(path):
            return True
        size = path.stat().st_size
        if size == 0:
            return True
        with open(path, "rb") as handle:
            header = handle.read(100)
        if not header.startswith(_SQLITE_HEADER):
            raise StorageError(
                f"{path} is not an alliance records file (not an SQLite database); it was left untouched. "
                "Use another --db path."
            )
        page_size = int.from_bytes(header[16:18], "big")
        page_size = 65536 if page_size == 1 else page_size
        if len(header) < 100 or page_size < 512 or size % page_size:
            raise StorageError(
                f"{path} is corrupted (truncated: {size} bytes is not a whole number of {page_size}-byte pages); "
                "it was left untouched. Restore it from a backup or use another --db path."
            )
        uri = "file:" + urllib.parse.quote(str(path.resolve())) + "?mode=ro"
        try:
            con = sqlite3.connect(uri, uri=True, timeout=10)
        except sqlite3.Error as exc:
            raise StorageError(f"cannot open records file {path}: {exc}") from exc
        try:
            application_id = con.execute("PRAGMA application_id").fetchone()[0]
            version = con.execute("PRAGMA user_version").fetchone()[0]
            tables = {row[0] for row in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if application_id != APPLICATION_ID:
                if not tables and application_id == 0:
                    return True  # an empty SQLite database: nothing to lose, make it ours
                raise StorageError(
                    f"{path} is an SQLite database of another application (application_id {application_id:#x}, "
                    f"tables: {', '.join(sorted(tables)) or 'none'}), not alliance records; it was left untouched. "
                    "Use another --db path."
                )
            if version > SCHEMA_VERSION:
                raise StorageError(
                    f"{path} was written by a newer alliance (records schema {version}; this version reads up to "
                    f"{SCHEMA_VERSION}); it was left untouched. Upgrade alliance, or use another --db path."
                )
            if version < 1 or not _TABLES <= tables:
                raise StorageError(
                    f"{path} is a damaged alliance records file (schema {version}, tables: "
                    f"{', '.join(sorted(tables)) or 'none'}); it was left untouched. Use another --db path."
                )
            problems = [row[0] for row in con.execute("PRAGMA quick_check(5)")]
            if problems != ["ok"]:
                raise StorageError(
                    f"{path} is corrupted ({'; '.join(problems)}); it was left untouched. "
                    "Restore it from a backup or use another --db path."
                )
        except sqlite3.DatabaseError as exc:
            raise StorageError(
                f"{path} is corrupted or not a records file ({exc}); it was left untouched. "
                "Restore it from a backup or use another --db path."
            ) from exc
        finally:
            con.close()
        return False

    def _connect(self) -> sqlite3.Connection:
        try:
            # Autocommit mode: transactions are opened explicitly (BEGIN IMMEDIATE) where they are needed.
            con = sqlite3.connect(str(self.path), timeout=30, isolation_level=None, check_same_thread=False)
        except sqlite3.Error as exc:
            raise StorageError(f"cannot open records file {self.path}: {exc}") from exc
        return con

    def _prepare(self, fresh: bool) -> None:
        con = self._con
        assert con is not None
        try:
            mode = con.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise StorageError(
                    f"records file {self.path} cannot use SQLite's WAL journal (got {mode!r}); "
                    "put it on a local disk rather than a network share"
                )
            con.execute("PRAGMA synchronous = NORMAL")
            con.execute("PRAGMA foreign_keys = ON")
        except sqlite3.Error as exc:
            raise StorageError(f"cannot use records file {self.path}: {exc}") from exc
        if fresh:
            self._transaction(con, lambda: self._create_schema(con))

    def _create_schema(self, con: sqlite3.Connection) -> None:
        tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if tables:  # someone else created it between our inspection and now
            raise StorageError(f"records file {self.path} was created by another process meanwhile; retry")
        for statement in _SCHEMA:
            con.execute(statement)
        con.execute(f"PRAGMA application_id = {APPLICATION_ID}")
        con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    # -- helpers -----------------------------------------------------------------------------------

    def _connection(self) -> sqlite3.Connection:
        if self._con is None:
            raise StorageError(f"{self} is closed")
        return self._con

    def _run_id(self, con: sqlite3.Connection, name: str) -> int:
        run_id = self._ids.get(name)
        if run_id is None:
            row = con.execute("SELECT id FROM runs WHERE name = ?", (name,)).fetchone()
            if row is None:
                raise self._missing(name)
            run_id = self._ids[name] = int(row[0])
        return run_id

    def _info_rows(self, con: sqlite3.Connection, where: str = "", args: tuple = ()) -> list[RunInfo]:
        rows = con.execute(
            "SELECT r.name, r.settings, r.status, r.result, r.created, r.updated, "
            "(SELECT COUNT(*) FROM evaluations e WHERE e.run_id = r.id), "
            "(SELECT MAX(written) FROM evaluations e WHERE e.run_id = r.id) "
            f"FROM runs r {where} ORDER BY r.id",
            args,
        ).fetchall()
        return [
            RunInfo(
                name=name,
                settings=loads(settings),
                status=status,
                result=loads(result),
                created=float(created),
                updated=max(float(updated), float(last or 0.0)),
                n_evaluations=int(count),
            )
            for name, settings, status, result, created, updated, count, last in rows
        ]

    def _transaction(self, con: sqlite3.Connection, work: Any) -> Any:
        try:
            con.execute("BEGIN IMMEDIATE")
            try:
                out = work()
                con.execute("COMMIT")
            except BaseException:
                con.execute("ROLLBACK")
                raise
        except sqlite3.Error as exc:
            raise StorageError(f"cannot write records file {self.path}: {exc}") from exc
        return out

    # -- the interface -----------------------------------------------------------------------------

    def open_run(self, name: str, settings: Mapping[str, Any]) -> RunInfo:
        name = check_name(name)
        canonical = canonical_settings(settings)
        with self._lock:
            con = self._connection()

            def work() -> None:
                row = con.execute("SELECT settings FROM runs WHERE name = ?", (name,)).fetchone()
                if row is None:
                    now = time.time()
                    con.execute(
                        "INSERT INTO runs (name, settings, status, result, created, updated) VALUES (?, ?, ?, NULL, ?, ?)",
                        (name, canonical, RUNNING, now, now),
                    )
                elif row[0] != canonical:
                    conflict = settings_conflict(name, loads(row[0]), loads(canonical))
                    if conflict is not None:
                        raise conflict

            self._transaction(con, work)
            return self._info_rows(con, "WHERE r.name = ?", (name,))[0]

    def record(self, run_name: str, index: int, point: Any, evaluation: Evaluation, worker: str = "") -> Record:
        row, fresh = make_row(run_name, index, point, evaluation, worker, time.time())
        with self._lock:
            con = self._connection()
            run_id = self._run_id(con, run_name)

            try:
                # One statement is one transaction of its own (autocommit): the row is committed, or
                # nothing is written, when execute() returns.
                inserted = con.execute(
                    f"INSERT INTO evaluations (run_id, {_EVAL_COLUMNS}) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) "
                    "ON CONFLICT (run_id, idx) DO NOTHING",
                    (run_id, *row),
                ).rowcount
                if inserted:
                    return fresh
                existing = con.execute(
                    f"SELECT {_EVAL_COLUMNS} FROM evaluations WHERE run_id = ? AND idx = ?", (run_id, row[0])
                ).fetchone()
            except sqlite3.Error as exc:
                raise StorageError(f"cannot write records file {self.path}: {exc}") from exc
        return already_recorded(run_name, existing, fresh)

    def evaluations(self, run_name: str) -> list[Record]:
        with self._lock:
            con = self._connection()
            run_id = self._run_id(con, run_name)
            rows = con.execute(
                f"SELECT {_EVAL_COLUMNS} FROM evaluations WHERE run_id = ? ORDER BY idx", (run_id,)
            ).fetchall()
        return [row_to_record(run_name, row) for row in rows]

    def set_status(self, run_name: str, status: str, result: Any = None) -> RunInfo:
        check_status(status)
        encoded = None if result is None else dumps(result, "result")
        with self._lock:
            con = self._connection()
            run_id = self._run_id(con, run_name)

            def work() -> None:
                if encoded is None:
                    con.execute("UPDATE runs SET status = ?, updated = ? WHERE id = ?", (status, time.time(), run_id))
                else:
                    con.execute(
                        "UPDATE runs SET status = ?, result = ?, updated = ? WHERE id = ?",
                        (status, encoded, time.time(), run_id),
                    )

            self._transaction(con, work)
            return self._info_rows(con, "WHERE r.id = ?", (run_id,))[0]

    def get_run(self, name: str) -> RunInfo | None:
        with self._lock:
            found = self._info_rows(self._connection(), "WHERE r.name = ?", (name,))
        return found[0] if found else None

    def runs(self) -> list[RunInfo]:
        with self._lock:
            return self._info_rows(self._connection())

    def _missing(self, name: str) -> StorageError:
        names = [row[0] for row in self._connection().execute("SELECT name FROM runs ORDER BY id LIMIT 10")]
        return missing_run(name, self.path, names)

    def close(self) -> None:
        """Close the file (SQLite folds the WAL back into it when the last connection closes)."""
        with self._lock:
            if self._con is not None:
                self._con.close()
                self._con = None
