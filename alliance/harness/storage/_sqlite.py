"""The SQLite backend: :class:`SQLiteStorage`, a records file (standard library ``sqlite3``, WAL journal).

A records file comes from outside the process, so it is treated as untrusted data:

- before anything is written, an existing file is inspected read-only; a file that is not ours, newer,
  corrupted, or whose schema holds anything this module did not create (a trigger, a view, an extra
  index, table or column) is refused and left byte for byte as it was;
- connections run with SQLite's defensive settings (``PRAGMA trusted_schema = OFF``, and
  ``SQLITE_DBCONFIG_DEFENSIVE`` where the Python build offers ``Connection.setconfig``);
- every row is checked as it is read (:mod:`alliance.harness.storage._validate`): a malformed one is
  reported as a damaged file naming the run and the row, and never used.

A run that a storage is running is *held* by it: a row of the ``leases`` table names the owner (host, pid)
and carries a heartbeat that a background thread renews every :data:`HEARTBEAT_INTERVAL` seconds (the
manner of Optuna's RDB heartbeat). Another process cannot run the same run meanwhile; a run whose owner
died (its pid is gone, on this host, or its heartbeat is older than :data:`LEASE_TIMEOUT`) reads as
``interrupted``, and may be resumed at once.
"""

from __future__ import annotations

import os
import secrets
import socket
import sqlite3
import stat
import threading
import time
import urllib.parse
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from alliance.errors import StorageError
from alliance.harness.storage._base import Storage, already_recorded, missing_run, settings_conflict
from alliance.harness.storage._codec import EVALUATION_COLUMNS as _EVAL_COLUMNS
from alliance.harness.storage._codec import (
    canonical_settings,
    dumps,
    loads,
    make_row,
    row_to_record,
)
from alliance.harness.storage._records import (
    INTERRUPTED,
    RUNNING,
    Record,
    RunInfo,
    check_name,
    check_new_name,
    check_status,
)
from alliance.harness.storage._validate import Damaged, check_run_row, run_limits
from alliance.optim.problem import Evaluation

__all__ = [
    "APPLICATION_ID",
    "HEARTBEAT_INTERVAL",
    "LEASE_TIMEOUT",
    "SCHEMA_VERSION",
    "SQLiteStorage",
    "check_records_path",
]

#: ``PRAGMA application_id`` of every records file: the bytes ``b"ALLI"``. A file with another id is not ours.
APPLICATION_ID = int.from_bytes(b"ALLI", "big")
#: ``PRAGMA user_version`` of the records files this version writes. Version history:
#: 1: tables ``runs`` and ``evaluations`` (point, resources and info as JSON).
#: 2: table ``leases`` added (which process runs a run, and its heartbeat); a version-1 file is migrated
#:    when it is opened (the table is added, nothing else changes).
SCHEMA_VERSION = 2
#: Seconds between two heartbeats of a run being run.
HEARTBEAT_INTERVAL = 10.0
#: Seconds without a heartbeat after which a run's owner is taken for dead (on another host; on this
#: host a dead pid is seen at once).
LEASE_TIMEOUT = 60.0

_SQLITE_HEADER = b"SQLite format 3\x00"
_HOST = socket.gethostname()

# The version-1 statements, kept word for word: a file's schema is checked against them.
_RUNS = """CREATE TABLE runs (
        id INTEGER PRIMARY KEY,
        name TEXT NOT NULL UNIQUE,
        settings TEXT NOT NULL,          -- canonical JSON
        status TEXT NOT NULL,
        result TEXT,                     -- JSON or NULL
        created REAL NOT NULL,           -- Unix time, s
        updated REAL NOT NULL
    )"""
_EVALUATIONS = """CREATE TABLE evaluations (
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
    ) WITHOUT ROWID"""
_LEASES = """CREATE TABLE leases (
        run_id INTEGER PRIMARY KEY REFERENCES runs(id) ON DELETE CASCADE,
        owner TEXT NOT NULL,             -- host:pid:token of the storage running the run
        host TEXT NOT NULL,
        pid INTEGER NOT NULL,
        heartbeat REAL NOT NULL          -- Unix time, s; renewed every HEARTBEAT_INTERVAL
    )"""
_SCHEMA = (_RUNS, _EVALUATIONS, _LEASES)


def _normal(sql: str | None) -> str:
    return " ".join((sql or "").split())


def _expected_schema(version: int) -> dict[tuple[str, str], str | None]:
    """What ``sqlite_master`` holds in a file of that version: (type, name) -> normalized SQL."""
    expected: dict[tuple[str, str], str | None] = {
        ("table", "runs"): _normal(_RUNS),
        ("table", "evaluations"): _normal(_EVALUATIONS),
        ("index", "sqlite_autoindex_runs_1"): None,  # of the UNIQUE name; SQLite writes no SQL for it
    }
    if version >= 2:
        expected[("table", "leases")] = _normal(_LEASES)
    return expected


def check_records_path(path: str | os.PathLike[str]) -> bool:
    """Check that a records file can be created or opened there, touching nothing.

    Args:
        path: The records file.

    Returns:
        Whether the file is still to be created (it does not exist).

    Raises:
        StorageError: If the path is empty, would be read by SQLite as a URI (``file:...``), is a
            folder, a FIFO, a device or a socket, its folder does not exist or is not writable, the name is
            too long, or the file (or its folder) cannot be read and written.
    """
    text = os.fspath(path)
    if not str(text).strip():
        raise StorageError("the records file path is empty; give the path of a file, e.g. --db runs.sqlite")
    if str(text)[:5].lower() == "file:":
        raise StorageError(
            f"records file {text!r} would be read by SQLite as a URI (it starts with 'file:'); "
            f"give a plain path, e.g. ./{text}"
        )
    path = Path(text)
    try:
        if path.is_dir():
            raise StorageError(f"records file {path} is a folder; give the path of a file, e.g. {path / 'runs.db'}")
        if not path.exists():
            parent = path.parent
            if not parent.is_dir():
                raise StorageError(
                    f"cannot create records file {path}: folder {parent} does not exist; create it first"
                )
            if not os.access(parent, os.W_OK | os.X_OK):
                raise StorageError(f"cannot create records file {path}: folder {parent} is not writable")
            if len(os.fsencode(path.name)) > _name_max(parent):
                raise StorageError(f"cannot create records file {path}: the file name is too long for its folder")
            return True
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise StorageError(f"cannot use records file {path}: {exc.strerror or exc}") from exc
    if not stat.S_ISREG(mode):
        kind = (
            "a FIFO"
            if stat.S_ISFIFO(mode)
            else "a device"
            if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else ("a socket" if stat.S_ISSOCK(mode) else "not a regular file")
        )
        raise StorageError(f"records file {path} is {kind}; give the path of a regular file, e.g. runs.sqlite")
    if not os.access(path, os.R_OK):
        raise StorageError(f"records file {path} is not readable (check its permissions)")
    if not os.access(path, os.W_OK) or not os.access(path.parent, os.W_OK | os.X_OK):
        raise StorageError(
            f"records file {path} (or its folder) is read-only; SQLite needs to write both. "
            "Copy it somewhere writable or use another --db"
        )
    return False


def _name_max(folder: Path) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def _harden(con: sqlite3.Connection) -> None:
    """SQLite's defensive settings: no function or virtual table called from the file's schema, and, where
    the build offers it, no way for SQL to corrupt the file on purpose."""
    con.execute("PRAGMA trusted_schema = OFF")
    flag = getattr(sqlite3, "SQLITE_DBCONFIG_DEFENSIVE", None)
    if flag is not None and hasattr(con, "setconfig"):
        con.setconfig(flag, True)


def _pid_alive(pid: int) -> bool:
    if os.name == "nt":  # os.kill(pid, 0) would send Ctrl-C there: rely on the heartbeat alone
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    except (OverflowError, ValueError):
        return False
    return True


def _write_error(path: Path, exc: sqlite3.Error) -> StorageError:
    """The error for a failed write, saying what to do; a full disk or a size limit says so."""
    code = getattr(exc, "sqlite_errorcode", None)
    text = str(exc)
    kept = "the records written so far are kept: make room and run the same command again to resume"
    if code == sqlite3.SQLITE_FULL or "full" in text:
        return StorageError(
            f"cannot write records file {path}: no space left on the device, or the file is too large for the "
            f"file-size limit (ulimit -f); {kept}"
        )
    if (code is not None and code & 0xFF == sqlite3.SQLITE_IOERR) or "I/O error" in text:
        return StorageError(
            f"cannot write records file {path}: disk I/O error (no space left on the device, the file too large "
            f"for the file-size limit, ulimit -f, or a failing disk); {kept}"
        )
    return StorageError(f"cannot write records file {path}: {exc}")


#: How often :meth:`SQLiteStorage.record` checks that the records file is still there, s.
_PRESENCE_INTERVAL = 1.0


def _identity(path: str) -> tuple[int, int]:
    """The (device, inode) of a file: which file a path names."""
    info = os.stat(path)
    return info.st_dev, info.st_ino


class SQLiteStorage(Storage):
    """Runs and evaluations in an SQLite file (standard library ``sqlite3``; WAL journal).

    Every :meth:`record` is its own committed transaction (a single ``INSERT`` in autocommit mode), with
    ``synchronous=NORMAL``: a record survives the process being killed (SIGKILL, Ctrl-C, a crash) the
    moment :meth:`record` returns; a power cut may lose the last few records but never corrupts the file.
    A full disk or a file-size limit raises :class:`~alliance.errors.StorageError` saying so; what was
    written before stays.

    The file is identified by ``PRAGMA application_id`` (:data:`APPLICATION_ID`) and versioned by
    ``PRAGMA user_version`` (:data:`SCHEMA_VERSION`). Before anything is written, an existing file is
    inspected read-only; a file that is not ours, that has a newer schema, that is corrupted, or whose
    schema holds anything we did not create, raises :class:`~alliance.errors.StorageError` and is left
    byte for byte as it was. Rows are checked as they are read: a malformed one raises
    :class:`~alliance.errors.StorageError` naming the run and the row.

    Several processes may open one file: two that create it at the same moment both succeed. A run is
    held by the storage that created it or set it ``running`` (a lease with a heartbeat, see the module
    docstring) until it sets another status or is closed: another process's :meth:`set_status` on it
    raises :class:`~alliance.errors.StorageError`, and a run whose owner died reads as ``interrupted``.
    Calls from one process's threads are serialized. A storage cannot be pickled: workers never need it.

    Args:
        path: The records file; created (with its tables) if it does not exist.

    Raises:
        StorageError: If the file is not ours, newer, corrupted, holds a schema we did not create, or
            cannot be created or written (folder missing or read-only, a FIFO, a device).

    Example:
        >>> import tempfile, os
        >>> folder = tempfile.mkdtemp()
        >>> with SQLiteStorage(os.path.join(folder, "runs.db")) as storage:
        ...     storage.open_run("demo", {"seed": 1}).n_evaluations
        0
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._abspath = os.path.abspath(self.path)
        self._lock = threading.RLock()
        self._ids: dict[str, int] = {}
        self._limits: dict[int, tuple] = {}
        self._con: sqlite3.Connection | None = None
        self._token = f"{_HOST}:{os.getpid()}:{secrets.token_hex(6)}"
        self._beating: threading.Thread | None = None
        self._stop_beating = threading.Event()
        version = self._inspect()
        self._con = self._connect()
        try:
            self._prepare(version)
            self._identity = _identity(self._abspath)
        except BaseException:
            self._con.close()
            self._con = None
            raise
        self._checked = time.monotonic()

    def __repr__(self) -> str:
        return f"SQLiteStorage({str(self.path)!r})"

    def __getstate__(self) -> Any:
        raise TypeError(
            "SQLiteStorage cannot be pickled: only the process that drives the optimizer records "
            "evaluations; pass the file's path instead if another process must read it"
        )

    # -- opening -----------------------------------------------------------------------------------

    def _inspect(self) -> int | None:
        """Check an existing file read-only; return its schema version, None if it is new (absent or empty)."""
        path = self.path
        if check_records_path(path):
            return None
        size = path.stat().st_size
        if size == 0:
            return None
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
            _harden(con)
        except sqlite3.Error as exc:
            raise StorageError(f"cannot open records file {path}: {exc}") from exc
        try:
            return self._check_ours(con, quick_check=True)
        except sqlite3.DatabaseError as exc:
            raise StorageError(
                f"{path} is corrupted or not a records file ({exc}); it was left untouched. "
                "Restore it from a backup or use another --db path."
            ) from exc
        finally:
            con.close()

    def _check_ours(self, con: sqlite3.Connection, quick_check: bool = False) -> int | None:
        """The file's schema version if it is an alliance records file; None if it is an empty database."""
        path = self.path
        application_id = con.execute("PRAGMA application_id").fetchone()[0]
        version = con.execute("PRAGMA user_version").fetchone()[0]
        entries = con.execute("SELECT type, name, sql FROM sqlite_master").fetchall()
        tables = {name for kind, name, _ in entries if kind == "table"}
        if application_id != APPLICATION_ID:
            if not entries and application_id == 0:
                return None  # an empty SQLite database: nothing to lose, make it ours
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
        expected = _expected_schema(version)
        if version < 1 or not {name for kind, name in expected if kind == "table"} <= tables:
            raise StorageError(
                f"{path} is a damaged alliance records file (schema {version}, tables: "
                f"{', '.join(sorted(tables)) or 'none'}); it was left untouched. Use another --db path."
            )
        foreign = []
        for kind, name, sql in entries:
            if kind == "table" and name.startswith("sqlite_stat"):
                continue  # ANALYZE's statistics: SQLite's own, harmless
            if (kind, name) not in expected:
                foreign.append(f"{'an' if kind[0] in 'aeiou' else 'a'} {kind} {name!r}")
            elif expected[(kind, name)] is not None and _normal(sql) != expected[(kind, name)]:
                foreign.append(f"table {name!r} with other columns or constraints than alliance creates")
        if foreign:
            raise StorageError(
                f"{path} holds what alliance never puts in a records file ({', '.join(foreign[:5])}); a trigger, "
                "view, index or column added by someone else could change the records behind our back, so the "
                "file was left untouched. Use another --db path, or copy the runs out with the sqlite3 shell."
            )
        if quick_check:
            problems = [row[0] for row in con.execute("PRAGMA quick_check(5)")]
            if problems != ["ok"]:
                raise StorageError(
                    f"{path} is corrupted ({'; '.join(problems)}); it was left untouched. "
                    "Restore it from a backup or use another --db path."
                )
        return version

    def _connect(self) -> sqlite3.Connection:
        try:
            # Autocommit mode: transactions are opened explicitly (BEGIN IMMEDIATE) where they are needed.
            # The absolute path: a relative name like "file:x" could otherwise be read as a URI.
            con = sqlite3.connect(os.path.abspath(self.path), timeout=30, isolation_level=None, check_same_thread=False)
            _harden(con)
        except sqlite3.Error as exc:
            raise StorageError(f"cannot open records file {self.path}: {exc}") from exc
        return con

    def _prepare(self, version: int | None) -> None:
        con = self._con
        assert con is not None
        try:
            deadline = time.monotonic() + 30.0  # as the connection's busy timeout
            while True:  # another process creating the file holds it for a moment (longer on a loaded machine)
                try:
                    mode = con.execute("PRAGMA journal_mode = WAL").fetchone()[0]
                    break
                except sqlite3.OperationalError as exc:
                    if "locked" not in str(exc) or time.monotonic() > deadline:
                        raise
                    time.sleep(0.05)
            if str(mode).lower() != "wal":
                raise StorageError(
                    f"records file {self.path} cannot use SQLite's WAL journal (got {mode!r}); "
                    "put it on a local disk rather than a network share"
                )
            con.execute("PRAGMA synchronous = NORMAL")
            con.execute("PRAGMA foreign_keys = ON")
        except sqlite3.Error as exc:
            raise StorageError(f"cannot use records file {self.path}: {exc}") from exc
        if version != SCHEMA_VERSION:  # new, being created by another process too, or to migrate
            self._transaction(con, lambda: self._set_up(con))

    def _set_up(self, con: sqlite3.Connection) -> None:
        """Create the schema, or check the one another process created meanwhile, or migrate ours."""
        version = self._check_ours(con)
        if version is None:
            for statement in _SCHEMA:
                con.execute(statement)
            con.execute(f"PRAGMA application_id = {APPLICATION_ID}")
        elif version == 1:
            con.execute(_LEASES)
        con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    # -- helpers -----------------------------------------------------------------------------------

    def _connection(self) -> sqlite3.Connection:
        if self._con is None:
            raise StorageError(f"{self} is closed")
        return self._con

    def check_present(self) -> None:
        """Raise unless the records file is still where it was opened, the same file, and writable.

        SQLite goes on writing into a file that was deleted, or whose folder was removed, as long as it is
        open: nothing would tell the run that its records are gone. :meth:`record` calls this at most once a
        second and :meth:`set_status` always, so that a run never reports success into a file that is not there.

        Raises:
            StorageError: The file is gone (or its folder), was replaced by another file, or became read-only.
        """
        self._checked = time.monotonic()
        try:
            now = _identity(self._abspath)
        except FileNotFoundError:
            problem = "was deleted (or its folder removed)"
        except OSError as exc:
            problem = f"can no longer be reached ({exc.strerror or exc})"
        else:
            if now == self._identity:
                if os.access(self._abspath, os.W_OK):
                    return
                problem = "became read-only"
            else:
                problem = "was replaced by another file"
        raise StorageError(
            f"records file {self.path} {problem} while the run went on; stopped, rather than record into a file "
            "nobody can open. The same command starts over, or resumes with --db naming where the file is now"
        )

    def _damaged(self, where: str, detail: str) -> StorageError:
        return StorageError(
            f"{self.path} is damaged: {where}: {detail}. Nothing of it was used and the file was left as it is; "
            "restore it from a backup, or record into another --db."
        )

    def _read(self, con: sqlite3.Connection, query: str, args: tuple, where: str) -> list[tuple]:
        """The rows of a query; text that is not UTF-8 or a corrupted page becomes a damaged-file error."""
        try:
            return con.execute(query, args).fetchall()
        except sqlite3.OperationalError as exc:
            if "decode" not in str(exc):
                raise StorageError(f"cannot read records file {self.path}: {exc}") from exc
            raise self._damaged(self._bad_text(con, query, args, where), "text that is not UTF-8") from None
        except sqlite3.DatabaseError as exc:
            raise StorageError(f"{self.path} is corrupted ({exc}); restore it from a backup") from exc

    def _bad_text(self, con: sqlite3.Connection, query: str, args: tuple, where: str) -> str:
        """Which row of a query holds text that is not UTF-8 (its first column names it)."""
        factory = con.text_factory
        con.text_factory = bytes
        try:
            for row in con.execute(query, args):
                for value in row:
                    if isinstance(value, bytes):
                        try:
                            value.decode("utf-8")
                        except UnicodeDecodeError:
                            first = row[0].decode("utf-8", "replace") if isinstance(row[0], bytes) else row[0]
                            return f"{where} {first!r}"
        finally:
            con.text_factory = factory
        return where

    def _run_id(self, con: sqlite3.Connection, name: str) -> int:
        run_id = self._ids.get(name)
        if run_id is None:
            row = con.execute("SELECT id FROM runs WHERE name = ?", (name,)).fetchone()
            if row is None:
                raise self._missing(name)
            run_id = self._ids[name] = int(row[0])
        return run_id

    def _run_limits(self, con: sqlite3.Connection, run_id: int, name: str) -> tuple:
        limits = self._limits.get(run_id)
        if limits is None:
            self._info_rows(con, "WHERE r.id = ?", (run_id,))  # checks the run's own row
            (settings,) = self._read(con, "SELECT settings FROM runs WHERE id = ?", (run_id,), f"run {name!r}")[0]
            limits = self._limits[run_id] = run_limits(check_run_row((name, settings, RUNNING, None, 0.0, 0.0))[1])
        return limits

    def _info_rows(self, con: sqlite3.Connection, where: str = "", args: tuple = ()) -> list[RunInfo]:
        rows = self._read(
            con,
            "SELECT r.name, r.settings, r.status, r.result, r.created, r.updated, "
            "(SELECT COUNT(*) FROM evaluations e WHERE e.run_id = r.id), "
            "(SELECT MAX(CASE WHEN typeof(written) IN ('real', 'integer') THEN written END) "
            "FROM evaluations e WHERE e.run_id = r.id), "  # a damaged row is reported when it is read
            "l.owner, l.host, l.pid, l.heartbeat "
            f"FROM runs r LEFT JOIN leases l ON l.run_id = r.id {where} ORDER BY r.id",
            args,
            "run",
        )
        now = time.time()
        out = []
        for row in rows:
            try:
                name, settings, status, result, created, updated = check_run_row(row[:6])
                check_name(name)
            except Damaged as exc:
                raise self._damaged(f"run {row[0]!r}", str(exc)) from None
            except ValueError as exc:
                raise self._damaged(f"run {row[0]!r}", f"the name is not one alliance writes ({exc})") from None
            count, last, owner, host, pid, beat = row[6:]
            holder = ""
            if owner is not None and self._holds(owner, host, pid, beat, now):
                holder = f"{host}:{pid}"
            if status == RUNNING and not holder:
                status = INTERRUPTED  # nobody is running it: its process died, or closed without saying
            out.append(
                RunInfo(
                    name=name,
                    settings=settings,
                    status=status,
                    result=result,
                    created=created,
                    updated=max(updated, float(last or 0.0)),
                    n_evaluations=int(count),
                    holder=holder,
                )
            )
        return out

    def _holds(self, owner: Any, host: Any, pid: Any, beat: Any, now: float) -> bool:
        """Whether a lease is live: ours, or of a process that is alive and beating."""
        if owner == self._token:
            return True
        if (
            isinstance(beat, bool)
            or not isinstance(beat, int | float)
            or not -LEASE_TIMEOUT <= now - beat <= LEASE_TIMEOUT
        ):
            return False  # stale, or from the future (a forged or broken row)
        if isinstance(pid, bool) or not isinstance(pid, int) or not 0 < pid < 1 << 22:  # Linux's pid_max at most
            return False
        return _pid_alive(pid) if host == _HOST else True

    def _check_free(self, con: sqlite3.Connection, run_id: int, name: str) -> None:
        row = con.execute("SELECT owner, host, pid, heartbeat FROM leases WHERE run_id = ?", (run_id,)).fetchone()
        if row is None or row[0] == self._token:
            return
        owner, host, pid, beat = row
        if self._holds(owner, host, pid, beat, time.time()):
            raise StorageError(
                f"run {name!r} in {self.path} is being run by another process (pid {pid} on {host}, last "
                f"heartbeat {max(0.0, time.time() - beat):.0f} s ago); nothing was changed. Wait for it to end or "
                f"stop it, or start a new run under another --name. A run whose process died is free at once on "
                f"this host, elsewhere {LEASE_TIMEOUT:.0f} s after its last heartbeat."
            )

    def _claim(self, con: sqlite3.Connection, run_id: int) -> None:
        con.execute(
            "INSERT OR REPLACE INTO leases (run_id, owner, host, pid, heartbeat) VALUES (?, ?, ?, ?, ?)",
            (run_id, self._token, _HOST, os.getpid(), time.time()),
        )
        if self._beating is None:
            self._beating = threading.Thread(target=self._beat, name=f"heartbeat of {self.path.name}", daemon=True)
            self._beating.start()

    def _beat(self) -> None:
        while not self._stop_beating.wait(HEARTBEAT_INTERVAL):
            with self._lock:
                if self._con is None:
                    return
                try:
                    self._con.execute("UPDATE leases SET heartbeat = ? WHERE owner = ?", (time.time(), self._token))
                except sqlite3.Error:
                    pass  # a full disk: the lease goes stale and the run reads as interrupted, as it then is

    def _transaction(self, con: sqlite3.Connection, work: Callable[[], Any]) -> Any:
        try:
            con.execute("BEGIN IMMEDIATE")
            try:
                out = work()
                con.execute("COMMIT")
            except BaseException:
                con.execute("ROLLBACK")
                raise
        except sqlite3.Error as exc:
            raise _write_error(self.path, exc) from exc
        return out

    # -- the interface -----------------------------------------------------------------------------

    def open_run(self, name: str, settings: Mapping[str, Any]) -> RunInfo:
        name = check_new_name(name)
        canonical = canonical_settings(settings)
        with self._lock:
            con = self._connection()

            def work() -> None:
                row = con.execute("SELECT id, settings FROM runs WHERE name = ?", (name,)).fetchone()
                if row is None:
                    now = time.time()
                    run_id = con.execute(
                        "INSERT INTO runs (name, settings, status, result, created, updated) VALUES (?, ?, ?, NULL, ?, ?)",
                        (name, canonical, RUNNING, now, now),
                    ).lastrowid
                    if run_id is None:  # sqlite3 sets it after every INSERT of a row
                        raise StorageError(f"SQLite gave the new run {name!r} in {self.path} no row id")
                    self._claim(con, run_id)  # a new run is running, held by its creator
                elif row[1] != canonical:
                    try:
                        stored = check_run_row((name, row[1], RUNNING, None, 0.0, 0.0))[1]
                    except Damaged as exc:
                        raise self._damaged(f"run {name!r}", str(exc)) from None
                    conflict = settings_conflict(name, stored, loads(canonical))
                    if conflict is not None:
                        raise conflict

            self._transaction(con, work)
            return self._info_rows(con, "WHERE r.name = ?", (name,))[0]

    def record(self, run_name: str, index: int, point: Any, evaluation: Evaluation, worker: str = "") -> Record:
        row, fresh = make_row(run_name, index, point, evaluation, worker, time.time())
        with self._lock:
            con = self._connection()
            if time.monotonic() - self._checked >= _PRESENCE_INTERVAL:
                self.check_present()
            run_id = self._run_id(con, run_name)
            limits = self._run_limits(con, run_id, run_name)
            try:
                # One statement is one transaction of its own (autocommit): the row is committed, or
                # nothing is written, when execute() returns.
                inserted = con.execute(
                    f"INSERT INTO evaluations (run_id, {_EVAL_COLUMNS}) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) "
                    "ON CONFLICT (run_id, idx) DO NOTHING",
                    (run_id, *row),
                ).rowcount
            except sqlite3.Error as exc:
                raise _write_error(self.path, exc) from exc
            if inserted:
                return fresh
            existing = self._read(
                con,
                f"SELECT {_EVAL_COLUMNS} FROM evaluations WHERE run_id = ? AND idx = ?",
                (run_id, row[0]),
                f"run {run_name!r}, evaluation",
            )[0]
        try:
            return already_recorded(run_name, existing, fresh, limits)
        except Damaged as exc:
            raise self._damaged(f"run {run_name!r}, evaluation {row[0]}", str(exc)) from None

    def evaluations(self, run_name: str) -> list[Record]:
        with self._lock:
            con = self._connection()
            run_id = self._run_id(con, run_name)
            limits = self._run_limits(con, run_id, run_name)
            rows = self._read(
                con,
                f"SELECT {_EVAL_COLUMNS} FROM evaluations WHERE run_id = ? ORDER BY idx",
                (run_id,),
                f"run {run_name!r}, evaluation",
            )
        records = []
        for row in rows:
            try:
                records.append(row_to_record(run_name, row, limits))
            except Damaged as exc:
                raise self._damaged(f"run {run_name!r}, evaluation {row[0]!r}", str(exc)) from None
        return records

    def set_status(self, run_name: str, status: str, result: Any = None) -> RunInfo:
        check_status(status)
        encoded = None if result is None else dumps(result, "result")
        with self._lock:
            con = self._connection()
            self.check_present()
            run_id = self._run_id(con, run_name)

            def work() -> None:
                self._check_free(con, run_id, run_name)
                if status == RUNNING:
                    self._claim(con, run_id)
                else:
                    con.execute("DELETE FROM leases WHERE run_id = ?", (run_id,))  # ours, or a dead one's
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
        names = [
            row[0] for row in self._read(self._connection(), "SELECT name FROM runs ORDER BY id LIMIT 10", (), "run")
        ]
        return missing_run(name, self.path, names)

    def close(self) -> None:
        """Give up the runs this storage holds and close the file (SQLite folds the WAL back into it when
        the last connection closes). A run still ``running`` then reads as ``interrupted``."""
        self._stop_beating.set()
        with self._lock:
            if self._con is not None:
                try:
                    self._con.execute("DELETE FROM leases WHERE owner = ?", (self._token,))
                except sqlite3.Error:
                    pass  # a full disk: the lease is dead with this process anyway
                self._con.close()
                self._con = None
        if self._beating is not None and self._beating is not threading.current_thread():
            self._beating.join(timeout=5)
