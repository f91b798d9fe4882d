"""A records file is data from outside: a schema we did not create, malformed rows, forged leases, old versions.

Each planted change is refused with a message that names it, and the file is left byte for byte as it was.
"""

from __future__ import annotations

import hashlib
import math
import os
import sqlite3
import time

import pytest

from alliance import Evaluation, StorageError
from alliance.harness import SCHEMA_VERSION, SQLiteStorage
from alliance.harness.storage import _sqlite

SETTINGS = {
    "method": "random",
    "options": {},
    "seed": 0,
    "budget": 4,
    "problem": {"name": "p", "version": "1", "bounds": [[-1, 1], [-1, 1]], "names": None, "resource_limits": [2.0]},
}


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def make(path, n=3):
    with SQLiteStorage(path) as storage:
        storage.open_run("a", SETTINGS)
        for i in range(n):
            storage.record("a", i, [0.1 * i, 0.2], Evaluation(float(i), (1.0,), info={"k": i}))
        storage.set_status("a", "finished", result={"objective": 0.0})
    return path


def tamper(path, *statements, args=()):
    con = sqlite3.connect(path)
    for statement in statements:
        con.execute(statement, args) if args else con.execute(statement)
    con.commit()
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()


PLANTED = {
    "trigger": (
        "CREATE TRIGGER t AFTER INSERT ON evaluations BEGIN DELETE FROM evaluations WHERE idx < 2; END",
        "a trigger 't'",
    ),
    "view": ("CREATE VIEW v AS SELECT * FROM runs", "a view 'v'"),
    "index": ("CREATE INDEX i ON evaluations(objective)", "an index 'i'"),
    "column": ("ALTER TABLE runs ADD COLUMN extra TEXT", "table 'runs' with other columns"),
    "table": ("CREATE TABLE notes (x)", "a table 'notes'"),
}


@pytest.mark.parametrize("kind", sorted(PLANTED))
def test_a_schema_we_did_not_create_is_refused_and_left_as_it_was(tmp_path, kind):
    statement, named = PLANTED[kind]
    path = make(tmp_path / "runs.db")
    tamper(path, statement)
    before = digest(path)
    with pytest.raises(StorageError, match="holds what alliance never puts in a records file") as caught:
        SQLiteStorage(path)
    assert named in str(caught.value)
    assert digest(path) == before


def test_a_planted_trigger_never_runs(tmp_path):
    """The issue's case: a trigger deleting records during a resume. Refused at open, so it never fires."""
    path = make(tmp_path / "runs.db")
    tamper(path, PLANTED["trigger"][0])
    with pytest.raises(StorageError):
        SQLiteStorage(path).record("a", 3, [0.3, 0.2], Evaluation(3.0, (1.0,)))
    con = sqlite3.connect(path)
    assert con.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0] == 3
    con.close()


def test_connections_run_with_trusted_schema_off(tmp_path):
    with SQLiteStorage(tmp_path / "runs.db") as storage:
        assert storage._con.execute("PRAGMA trusted_schema").fetchone()[0] == 0


# --------------------------------------------------------------------------------------------- rows

DAMAGE = {
    "invalid UTF-8 in the point": (
        "UPDATE evaluations SET point = CAST(X'5B31FF5D' AS TEXT) WHERE idx = 1",
        "evaluation 1",
        "UTF-8",
    ),
    "broken JSON": ("UPDATE evaluations SET info = '{\"k\": ' WHERE idx = 2", "evaluation 2", "not valid JSON"),
    "deeply nested JSON": (
        f"UPDATE evaluations SET info = '{'[' * 50000}{']' * 50000}' WHERE idx = 0",
        "evaluation 0",
        "nested too deeply",
    ),
    "a text objective": ("UPDATE evaluations SET objective = 'fast' WHERE idx = 1", "evaluation 1", "the objective"),
    "a blob for text": ("UPDATE evaluations SET message = X'0102' WHERE idx = 1", "evaluation 1", "the message"),
    "an unknown status": ("UPDATE evaluations SET status = 'great' WHERE idx = 2", "evaluation 2", "the status"),
    "too many resources": (
        "UPDATE evaluations SET resources = '[1.0,2.0]' WHERE idx = 0",
        "evaluation 0",
        "expected 1",
    ),
    "a point of the wrong size": ("UPDATE evaluations SET point = '[0.5]' WHERE idx = 0", "evaluation 0", "expected 2"),
    "a row beyond the budget": (
        "UPDATE evaluations SET idx = 9 WHERE idx = 2",
        "evaluation 9",
        "beyond the run's budget of 4",
    ),
    "a string in the resources": (
        "UPDATE evaluations SET resources = '[\"1\"]' WHERE idx = 0",
        "evaluation 0",
        "list of numbers",
    ),
    "an unknown run status": ("UPDATE runs SET status = 'done'", "run 'a'", "the status"),
    "settings that are not an object": ("UPDATE runs SET settings = '[1]'", "run 'a'", "a JSON object"),
    "a broken result": ("UPDATE runs SET result = '{'", "run 'a'", "the result"),
    "an unknown float tag": (
        'UPDATE evaluations SET info = \'{"k": {"$float": "huge"}}\' WHERE idx = 1',
        "evaluation 1",
        "unknown float tag",
    ),
    "an unknown float tag, its key escaped": (
        'UPDATE evaluations SET info = \'{"k": {"\\u0024float": "huge"}}\' WHERE idx = 1',
        "evaluation 1",
        "unknown float tag",
    ),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_malformed_rows_are_a_damaged_file_naming_run_and_row(tmp_path, case):
    statement, where, detail = DAMAGE[case]
    path = make(tmp_path / "runs.db")
    tamper(path, statement)
    before = digest(path)
    with SQLiteStorage(path) as storage:
        with pytest.raises(StorageError) as caught:
            storage.runs()
            storage.evaluations("a")
    message = str(caught.value)
    assert "is damaged" in message and where in message and detail in message, message
    assert digest(path) == before


def test_a_status_we_never_write_is_refused_when_writing_too(tmp_path):
    with SQLiteStorage(tmp_path / "runs.db") as storage:
        storage.open_run("a", SETTINGS)
        with pytest.raises(ValueError, match="status"):
            storage.record("a", 0, [0.1, 0.2], Evaluation(1.0, (1.0,), status="maybe"))


# --------------------------------------------------------------------------------------------- versions


def test_a_version_1_file_is_migrated_and_keeps_its_records(tmp_path):
    path = tmp_path / "v1.db"
    con = sqlite3.connect(path)
    con.execute(_sqlite._RUNS)
    con.execute(_sqlite._EVALUATIONS)
    con.execute(f"PRAGMA application_id = {_sqlite.APPLICATION_ID}")
    con.execute("PRAGMA user_version = 1")
    con.execute("INSERT INTO runs VALUES (1, 'old', '{\"seed\":1}', 'running', NULL, 1.0, 1.0)")
    con.execute("INSERT INTO evaluations VALUES (1, 0, '[0.5]', 2.5, '[]', 'ok', '', '{}', 0.1, 'h:1', 1.0)")
    con.commit()
    con.close()
    with SQLiteStorage(path) as storage:
        info = storage.get_run("old")
        assert info.status == "interrupted"  # it said running, and nobody holds it
        assert [r.objective for r in storage.evaluations("old")] == [2.5]
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 2
    con.close()


# --------------------------------------------------------------------------------------------- leases


def lease(path, host, pid, beat):
    tamper(path, "INSERT OR REPLACE INTO leases VALUES (1, ?, ?, ?, ?)", args=(f"{host}:{pid}:x", host, pid, beat))


def test_a_live_lease_of_another_host_holds_the_run_until_its_heartbeat_is_stale(tmp_path):
    path = make(tmp_path / "runs.db")
    tamper(path, "UPDATE runs SET status = 'running'")
    lease(path, "elsewhere", 4242, time.time())
    with SQLiteStorage(path) as storage:
        assert storage.get_run("a").status == "running" and storage.get_run("a").holder == "elsewhere:4242"
        with pytest.raises(StorageError, match="being run by another process"):
            storage.set_status("a", "running")
    lease(path, "elsewhere", 4242, time.time() - _sqlite.LEASE_TIMEOUT - 1)
    with SQLiteStorage(path) as storage:
        assert storage.get_run("a").status == "interrupted" and storage.get_run("a").holder == ""
        assert storage.set_status("a", "running").holder.endswith(f":{os.getpid()}")


@pytest.mark.parametrize("pid", [2**40, -5, 0], ids=["huge", "negative", "zero"])
def test_a_forged_lease_does_not_hold_a_run(tmp_path, pid):
    path = make(tmp_path / "runs.db")
    tamper(path, "UPDATE runs SET status = 'running'")
    lease(path, _sqlite._HOST, pid, time.time() + 1e9)  # from the future, of no process
    with SQLiteStorage(path) as storage:
        assert storage.get_run("a").status == "interrupted"
        storage.set_status("a", "running")


def test_the_heartbeat_is_renewed_while_the_run_is_held(tmp_path, monkeypatch):
    monkeypatch.setattr(_sqlite, "HEARTBEAT_INTERVAL", 0.05)
    path = tmp_path / "runs.db"
    with SQLiteStorage(path) as storage:
        storage.open_run("a", SETTINGS)
        read = lambda: sqlite3.connect(path).execute("SELECT heartbeat FROM leases").fetchone()[0]  # noqa: E731
        first = read()
        deadline = time.monotonic() + 30
        while read() == first and time.monotonic() < deadline:
            time.sleep(0.02)
        assert read() > first
    assert sqlite3.connect(path).execute("SELECT COUNT(*) FROM leases").fetchone()[0] == 0  # given up at close


def test_a_tagged_float_reads_back_as_a_float_however_its_key_is_spelled(tmp_path):
    path = make(tmp_path / "runs.db")
    tamper(path, "UPDATE evaluations SET info = ? WHERE idx = 0", args=('{"k": {"\\u0024float": "-inf"}}',))
    tamper(path, "UPDATE evaluations SET info = ? WHERE idx = 1", args=('{"k": {"$float": "inf"}}',))
    with SQLiteStorage(path) as storage:
        infos = [dict(record.evaluation.info) for record in storage.evaluations("a")]
    assert infos[:2] == [{"k": -math.inf}, {"k": math.inf}]
