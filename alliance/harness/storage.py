"""Records of runs: every completed evaluation, written as it completes, so that a killed run loses nothing.

Contract of every :class:`Storage` (the test suite ``tests/harness/test_storage.py`` runs it against each
implementation):

- A *run* has a unique name and *settings*: a JSON-compatible mapping (method, options, seed, budget,
  problem name and version, limits, ...). Settings are stored canonically (through JSON: tuples become
  lists, NumPy scalars become Python numbers, ``inf``/``NaN`` are kept), so two settings are the same when
  their canonical forms are equal.
- :meth:`Storage.open_run` creates a run that does not exist, returns an existing run whose settings are
  the same (this is how a run resumes), and refuses, with :class:`~alliance.errors.StorageError` naming the
  keys that differ, a name that exists with other settings. A refused call changes nothing.
- :meth:`Storage.record` writes evaluation number ``index`` (0-based, in the order the optimizer asked for
  the points) in one transaction: when it returns, the record survives the process being killed. Writing
  the same index with the same point again is a no-op that returns the stored record (idempotent); a
  *different* point at a recorded index raises :class:`~alliance.errors.StorageError`, because it means the
  run is not reproducible.
- Points, objectives, resources and info are stored as numbers and JSON, never pickles; ``inf`` and
  ``NaN`` round-trip (JSON cannot hold them, so they are tagged as ``{"$float": "inf"}``), and floats
  round-trip exactly (``repr`` precision).
- :meth:`Storage.evaluations` lists a run's records by index; :meth:`Storage.completed` maps index to
  record. Every returned object is a fresh, frozen copy: changing it changes nothing stored.
- :meth:`Storage.set_status` marks a run ``"running"``, ``"finished"`` or ``"interrupted"`` and optionally
  stores its result (JSON-compatible, for example the best point and its evaluation).
- A storage is used by one process, the one that drives the optimizer (workers never touch it); calls from
  several threads of that process are serialized. :class:`SQLiteStorage` files may be *read* by other
  processes while a run writes them (WAL mode), for example ``alliance runs``.

Implementations: :class:`InMemoryStorage` (for tests and throw-away runs) and :class:`SQLiteStorage` (a
file; what the command line uses).

Example:
    >>> from alliance import Evaluation
    >>> storage = InMemoryStorage()
    >>> run = storage.open_run("demo", {"method": "aa", "seed": 1})
    >>> record = storage.record("demo", 0, [0.5, 0.25], Evaluation(1.5, (2.0,)))
    >>> storage.completed("demo")[0].evaluation.objective
    1.5
"""

from __future__ import annotations

import abc
import json
import math
import os
import sqlite3
import threading
import time
import urllib.parse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from alliance.errors import ConfigError, StorageError
from alliance.optim.problem import Evaluation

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
]

RUNNING = "running"
FINISHED = "finished"
INTERRUPTED = "interrupted"
RUN_STATUSES = (RUNNING, FINISHED, INTERRUPTED)

#: ``PRAGMA application_id`` of every records file: the bytes ``b"ALLI"``. A file with another id is not ours.
APPLICATION_ID = int.from_bytes(b"ALLI", "big")
#: ``PRAGMA user_version`` of the records files this version writes. Version history:
#: 1: tables ``runs`` and ``evaluations`` (point, resources and info as JSON).
SCHEMA_VERSION = 1

_SQLITE_HEADER = b"SQLite format 3\x00"
_MAX_NAME = 200


# --------------------------------------------------------------------------------------------- JSON


def _encode(value: Any, where: str) -> Any:
    """``value`` as plain JSON types, non-finite floats tagged, or ConfigError naming ``where``."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int | np.integer) and not isinstance(value, np.bool_):
        return int(value)
    if isinstance(value, float | np.floating):
        number = float(value)
        if math.isfinite(number):
            return number
        return {"$float": "nan" if math.isnan(number) else ("inf" if number > 0 else "-inf")}
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        return [_encode(v, f"{where}[{i}]") for i, v in enumerate(value.tolist())]
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise ConfigError(f"{where} must have string keys (JSON), got key {key!r}")
            out[key] = _encode(item, f"{where}.{key}")
        return out
    if isinstance(value, list | tuple):
        return [_encode(v, f"{where}[{i}]") for i, v in enumerate(value)]
    raise ConfigError(
        f"{where} must be JSON-compatible (numbers, strings, booleans, None, lists, dicts), "
        f"got {type(value).__name__}: {value!r}"
    )


def _decode(value: Any) -> Any:
    if isinstance(value, dict):
        if len(value) == 1 and "$float" in value:
            return float(value["$float"])
        return {k: _decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v) for v in value]
    return value


def _dumps(value: Any, where: str) -> str:
    return _dumps_encoded(_encode(value, where))


def _dumps_encoded(encoded: Any) -> str:
    return json.dumps(encoded, sort_keys=True, allow_nan=False, separators=(",", ":"))


def _floats_json(values: tuple[float, ...], where: str) -> str:
    """A tuple of floats as JSON; the common all-finite case without the general encoder.

    ``float.__repr__`` is what :mod:`json` writes for a finite float, so both paths give the same text.
    """
    if all(math.isfinite(v) for v in values):
        return "[" + ",".join(map(float.__repr__, values)) + "]"
    return _dumps(values, where)


_PLAIN_TYPES = (str, int, bool, type(None))


def _info_json(info: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """An evaluation's info as JSON text, and the dict that reading it back gives.

    The common case, a flat dict of strings, Python ints, booleans, None and finite Python floats (what
    the walking task reports), is written directly; anything else goes through :func:`_encode`, which
    converts NumPy scalars and tags non-finite floats. Both give the same text for the same content.
    """
    info = dict(info)
    plain = all(
        type(key) is str and (type(value) in _PLAIN_TYPES or (type(value) is float and math.isfinite(value)))
        for key, value in info.items()
    )
    encoded = info if plain else _encode(info, "info")
    return _dumps_encoded(encoded), (info if plain else _decode(encoded))


def _loads(text: str | None) -> Any:
    return None if text is None else _decode(json.loads(text))


def _diff(stored: Any, asked: Any, path: str = "") -> list[str]:
    """Dotted keys at which two canonical settings differ."""
    if isinstance(stored, dict) and isinstance(asked, dict):
        keys = sorted(set(stored) | set(asked))
        out: list[str] = []
        for key in keys:
            sub = f"{path}.{key}" if path else key
            if key not in stored or key not in asked:
                out.append(sub)
            else:
                out.extend(_diff(stored[key], asked[key], sub))
        return out
    same = stored == asked or (_is_nan(stored) and _is_nan(asked))
    if isinstance(stored, list) and isinstance(asked, list) and len(stored) == len(asked):
        same = all(not _diff(a, b) for a, b in zip(stored, asked))
    return [] if same else [path or "(settings)"]


def _is_nan(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)


def _short(value: Any) -> str:
    text = json.dumps(_encode(value, "value"), sort_keys=True)
    return text if len(text) <= 60 else text[:57] + "..."


def _lookup(settings: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(settings, dict) or part not in settings:
            return "(absent)"
        settings = settings[part]
    return settings


def _check_name(name: Any) -> str:
    if not isinstance(name, str) or not name or len(name) > _MAX_NAME or not name.isprintable():
        raise ConfigError(f"a run name must be a non-empty printable string of at most {_MAX_NAME} characters, got {name!r}")
    return name


def _check_status(status: Any) -> str:
    if status not in RUN_STATUSES:
        raise ConfigError(f"a run status must be one of {', '.join(RUN_STATUSES)}; got {status!r}")
    return status


def _point_json(point: Any) -> tuple[str, tuple[float, ...]]:
    try:
        array = np.asarray(point, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"a point must be a sequence of numbers, got {point!r}") from exc
    if array.ndim != 1:
        raise ConfigError(f"a point must be one-dimensional, got shape {array.shape}")
    values = tuple(array.tolist())
    return _floats_json(values, "point"), values


def _same_point(a: Sequence[float], b: Sequence[float]) -> bool:
    return len(a) == len(b) and bool(np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True))


def _format_point(point: Sequence[float]) -> str:
    text = "[" + ", ".join(f"{v:.17g}" for v in point[:6]) + (", ..." if len(point) > 6 else "") + "]"
    return text


# --------------------------------------------------------------------------------------------- records


@dataclass(frozen=True)
class RunInfo:
    """A run as stored.

    Attributes:
        name: Unique name of the run.
        settings: Canonical settings (a fresh dict: changing it changes nothing stored).
        status: ``"running"``, ``"finished"`` or ``"interrupted"``.
        result: What :meth:`Storage.set_status` stored last as the result (JSON-compatible), or None.
        created: When the run was created, Unix time (s).
        updated: When the run last changed (status or a new record), Unix time (s).
        n_evaluations: Number of recorded evaluations.
    """

    name: str
    settings: dict[str, Any]
    status: str = RUNNING
    result: Any = None
    created: float = 0.0
    updated: float = 0.0
    n_evaluations: int = 0

    def __post_init__(self) -> None:
        _check_name(self.name)
        _check_status(self.status)
        if not isinstance(self.settings, dict):
            raise ConfigError(f"settings must be a dict, got {type(self.settings).__name__}")
        if self.n_evaluations < 0:
            raise ConfigError(f"n_evaluations must be >= 0, got {self.n_evaluations}")


@dataclass(frozen=True)
class Record:
    """One recorded evaluation.

    Attributes:
        run_name: Run it belongs to.
        index: Its 0-based position in the order the optimizer asked for points.
        point: The point evaluated.
        objective: Objective value (``inf`` for a failed evaluation).
        resources: Consumption of each resource.
        status: ``"ok"`` or ``"failed"``.
        message: Why it failed (empty when it did not).
        info: Extra details returned by the evaluation function.
        seconds: Wall time of the evaluation, s.
        worker: Who evaluated it (``"host:pid"``), empty when unknown.
        written: When it was written, Unix time (s).
    """

    run_name: str
    index: int
    point: tuple[float, ...]
    objective: float
    resources: tuple[float, ...] = ()
    status: str = "ok"
    message: str = ""
    info: Mapping[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    worker: str = ""
    written: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.index, bool) or not isinstance(self.index, int) or self.index < 0:
            raise ConfigError(f"a record index must be an integer >= 0, got {self.index!r}")
        if not isinstance(self.point, tuple) or not isinstance(self.resources, tuple):
            raise ConfigError("Record.point and Record.resources must be tuples of floats")

    @property
    def evaluation(self) -> Evaluation:
        """The recorded evaluation, equal to the one that was recorded (info and seconds included)."""
        return Evaluation(self.objective, self.resources, self.status, self.message, dict(self.info), self.seconds)

    @property
    def point_array(self) -> np.ndarray:
        """The point as a float vector."""
        return np.array(self.point, dtype=float)

    @property
    def failed(self) -> bool:
        """Whether the evaluation failed."""
        return self.status != "ok"


# Columns of one evaluation row, shared by both implementations so that they decode identically.
_Row = tuple  # (index, point_json, objective, resources_json, status, message, info_json, seconds, worker, written)


def _make_row(
    run_name: str, index: int, point: Any, evaluation: Evaluation, worker: str, written: float
) -> tuple[_Row, Record]:
    """The row to store, and the record that reading it back will give (built without reading it back)."""
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or index < 0:
        raise ConfigError(f"an evaluation index must be an integer >= 0, got {index!r}")
    if not isinstance(evaluation, Evaluation):
        raise ConfigError(f"expected an alliance.Evaluation, got {type(evaluation).__name__}")
    point_json, values = _point_json(point)
    objective = float(evaluation.objective)
    resources = tuple(float(r) for r in evaluation.resources)
    info_json, info = _info_json(evaluation.info)
    row = (
        int(index),
        point_json,
        None if math.isnan(objective) else objective,  # SQLite stores NaN as NULL anyway; say so explicitly
        _floats_json(resources, "resources"),
        str(evaluation.status),
        str(evaluation.message),
        info_json,
        float(evaluation.seconds),
        str(worker),
        float(written),
    )
    record = Record(
        run_name=run_name,
        index=row[0],
        point=values,
        objective=objective,
        resources=resources,
        status=row[4],
        message=row[5],
        info=info,
        seconds=row[7],
        worker=row[8],
        written=row[9],
    )
    return row, record


def _row_to_record(run_name: str, row: _Row) -> Record:
    index, point, objective, resources, status, message, info, seconds, worker, written = row
    return Record(
        run_name=run_name,
        index=int(index),
        point=tuple(float(v) for v in _loads(point)),
        objective=math.nan if objective is None else float(objective),
        resources=tuple(float(v) for v in _loads(resources)),
        status=status,
        message=message,
        info=_loads(info),
        seconds=float(seconds),
        worker=worker,
        written=float(written),
    )


def _not_reproducible(run_name: str, index: int, stored: Sequence[float], asked: Sequence[float]) -> StorageError:
    return StorageError(
        f"run {run_name!r} is not reproducible: evaluation {index} was recorded at point {_format_point(stored)} "
        f"but is now asked at {_format_point(asked)}; the optimizer, its settings or the problem changed "
        "without the stored settings showing it. Start a new run under another --name."
    )


def _conflict(name: str, stored: dict, asked: dict) -> StorageError:
    keys = _diff(stored, asked)
    detail = "; ".join(f"{k}: stored {_short(_lookup(stored, k))}, given {_short(_lookup(asked, k))}" for k in keys[:8])
    more = f" (and {len(keys) - 8} more)" if len(keys) > 8 else ""
    return StorageError(
        f"run {name!r} already exists with other settings ({detail}{more}); nothing was changed. "
        "Resume it with the same settings, or start a new run under another --name."
    )


def _canonical_settings(settings: Any) -> str:
    if not isinstance(settings, Mapping):
        raise ConfigError(f"run settings must be a mapping (JSON object), got {type(settings).__name__}")
    return _dumps(settings, "settings")


# --------------------------------------------------------------------------------------------- interface


class Storage(abc.ABC):
    """Where runs and their evaluations are kept. See the module docstring for the contract.

    A storage is a context manager: ``with SQLiteStorage(path) as storage: ...`` closes it at the end.
    """

    @abc.abstractmethod
    def open_run(self, name: str, settings: Mapping[str, Any]) -> RunInfo:
        """Create run ``name`` with ``settings``, or return it if it exists with the same settings.

        Args:
            name: Unique name of the run.
            settings: JSON-compatible settings that define the run's result.

        Returns:
            The run; ``n_evaluations`` tells whether it is new (0) or resumed.

        Raises:
            StorageError: If a run of that name exists with other settings (the message names the keys
                that differ); nothing is changed.
            ConfigError: If the name is empty or the settings are not JSON-compatible.
        """

    @abc.abstractmethod
    def record(self, run_name: str, index: int, point: Any, evaluation: Evaluation, worker: str = "") -> Record:
        """Write evaluation number ``index`` of a run, in one transaction.

        Args:
            run_name: An existing run.
            index: 0-based position of the point in the order the optimizer asked for points.
            point: The point evaluated (a sequence of numbers).
            evaluation: Its evaluation.
            worker: Who evaluated it, for example ``"host:pid"``.

        Returns:
            The stored record; if ``index`` was already recorded with the same point, the record
            stored first (nothing is written).

        Raises:
            StorageError: If the run does not exist, or ``index`` was recorded with a different point.
            ConfigError: If the index is negative or the evaluation's info is not JSON-compatible.
        """

    @abc.abstractmethod
    def evaluations(self, run_name: str) -> list[Record]:
        """Every record of a run, ordered by index. Raises StorageError if the run does not exist."""

    def completed(self, run_name: str) -> dict[int, Record]:
        """Records of a run by index. Raises StorageError if the run does not exist."""
        return {record.index: record for record in self.evaluations(run_name)}

    @abc.abstractmethod
    def set_status(self, run_name: str, status: str, result: Any = None) -> RunInfo:
        """Set a run's status and, unless ``result`` is None, its result (JSON-compatible).

        Raises:
            StorageError: If the run does not exist.
            ConfigError: If the status is not one of ``running``, ``finished``, ``interrupted``, or the
                result is not JSON-compatible.
        """

    @abc.abstractmethod
    def get_run(self, name: str) -> RunInfo | None:
        """The run called ``name``, or None if there is none."""

    @abc.abstractmethod
    def runs(self) -> list[RunInfo]:
        """Every run, in the order they were created."""

    def close(self) -> None:
        """Release the storage's resources; it must not be used afterwards."""

    def __enter__(self) -> "Storage":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------- in memory


class InMemoryStorage(Storage):
    """A storage that keeps everything in this process's memory, lost when it ends.

    It stores exactly what :class:`SQLiteStorage` stores (the same JSON), so both behave the same.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        # name -> {"settings": str, "status": str, "result": str | None, "created": float, "updated": float}
        self._runs: dict[str, dict[str, Any]] = {}
        self._rows: dict[str, dict[int, _Row]] = {}

    def __repr__(self) -> str:
        return "InMemoryStorage()"

    def _info(self, name: str) -> RunInfo:
        run = self._runs[name]
        return RunInfo(
            name=name,
            settings=_loads(run["settings"]),
            status=run["status"],
            result=_loads(run["result"]),
            created=run["created"],
            updated=run["updated"],
            n_evaluations=len(self._rows[name]),
        )

    def open_run(self, name: str, settings: Mapping[str, Any]) -> RunInfo:
        name = _check_name(name)
        canonical = _canonical_settings(settings)
        with self._lock:
            run = self._runs.get(name)
            if run is None:
                now = time.time()
                self._runs[name] = {"settings": canonical, "status": RUNNING, "result": None, "created": now, "updated": now}
                self._rows[name] = {}
            elif run["settings"] != canonical:
                stored, asked = _loads(run["settings"]), _loads(canonical)
                if _diff(stored, asked):
                    raise _conflict(name, stored, asked)
            return self._info(name)

    def record(self, run_name: str, index: int, point: Any, evaluation: Evaluation, worker: str = "") -> Record:
        now = time.time()
        row, fresh = _make_row(run_name, index, point, evaluation, worker, now)
        with self._lock:
            if run_name not in self._runs:
                raise self._missing(run_name)
            rows = self._rows[run_name]
            existing = rows.get(row[0])
            if existing is not None:
                stored = _row_to_record(run_name, existing)
                if not _same_point(stored.point, fresh.point):
                    raise _not_reproducible(run_name, row[0], stored.point, fresh.point)
                return stored
            rows[row[0]] = row
            self._runs[run_name]["updated"] = now
        return fresh

    def evaluations(self, run_name: str) -> list[Record]:
        with self._lock:
            if run_name not in self._runs:
                raise self._missing(run_name)
            rows = [self._rows[run_name][i] for i in sorted(self._rows[run_name])]
        return [_row_to_record(run_name, row) for row in rows]

    def set_status(self, run_name: str, status: str, result: Any = None) -> RunInfo:
        _check_status(status)
        encoded = None if result is None else _dumps(result, "result")
        with self._lock:
            if run_name not in self._runs:
                raise self._missing(run_name)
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

    def _missing(self, name: str) -> StorageError:
        known = ", ".join(repr(n) for n in list(self._runs)[:10]) or "none"
        return StorageError(f"no run named {name!r} in {self}; runs: {known}. Create it with open_run() first.")


# --------------------------------------------------------------------------------------------- SQLite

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
_EVAL_COLUMNS = "idx, point, objective, resources, status, message, info, seconds, worker, written"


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
                settings=_loads(settings),
                status=status,
                result=_loads(result),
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
        name = _check_name(name)
        canonical = _canonical_settings(settings)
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
                    stored, asked = _loads(row[0]), _loads(canonical)
                    if _diff(stored, asked):
                        raise _conflict(name, stored, asked)

            self._transaction(con, work)
            return self._info_rows(con, "WHERE r.name = ?", (name,))[0]

    def record(self, run_name: str, index: int, point: Any, evaluation: Evaluation, worker: str = "") -> Record:
        row, fresh = _make_row(run_name, index, point, evaluation, worker, time.time())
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
        stored = _row_to_record(run_name, existing)
        if not _same_point(stored.point, fresh.point):
            raise _not_reproducible(run_name, row[0], stored.point, fresh.point)
        return stored

    def evaluations(self, run_name: str) -> list[Record]:
        with self._lock:
            con = self._connection()
            run_id = self._run_id(con, run_name)
            rows = con.execute(
                f"SELECT {_EVAL_COLUMNS} FROM evaluations WHERE run_id = ? ORDER BY idx", (run_id,)
            ).fetchall()
        return [_row_to_record(run_name, row) for row in rows]

    def set_status(self, run_name: str, status: str, result: Any = None) -> RunInfo:
        _check_status(status)
        encoded = None if result is None else _dumps(result, "result")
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
        known = ", ".join(repr(n) for n in names) or "none"
        return StorageError(f"no run named {name!r} in {self.path}; runs: {known}. Create it with open_run() first.")

    def close(self) -> None:
        """Close the file (SQLite folds the WAL back into it when the last connection closes)."""
        with self._lock:
            if self._con is not None:
                self._con.close()
                self._con = None
