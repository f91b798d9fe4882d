"""The SQLite backend's own guarantees: a file that is ours, versioned, durable, and left alone when it is not."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import textwrap

import pytest

from alliance import Evaluation, StorageError
from alliance.harness import APPLICATION_ID, SCHEMA_VERSION, SQLiteStorage

SETTINGS = {"method": "aa", "options": {"k": 2}, "seed": 7, "budget": 100, "problem": {"name": "walk", "version": "3"}}


def ok(objective, **info):
    return Evaluation(objective, (1.0,), info=info, seconds=0.125)


def test_sqlite_file_is_ours_wal_and_versioned(tmp_path):
    path = tmp_path / "runs.db"
    SQLiteStorage(path).close()
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert con.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
    assert con.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    con.close()


def test_sqlite_reopen_keeps_runs_and_records(tmp_path):
    path = tmp_path / "runs.db"
    with SQLiteStorage(path) as storage:
        storage.open_run("a", SETTINGS)
        storage.record("a", 0, [0.1, 0.2], ok(1.0, speed=0.3))
        storage.set_status("a", "interrupted")
    with SQLiteStorage(path) as storage:
        run = storage.open_run("a", SETTINGS)
        assert (run.status, run.n_evaluations) == ("interrupted", 1)
        assert storage.evaluations("a")[0].evaluation == ok(1.0)
        assert storage.evaluations("a")[0].info == {"speed": 0.3}


def test_sqlite_records_survive_sigkill(tmp_path):
    path = tmp_path / "runs.db"
    script = textwrap.dedent(
        f"""
        import os, signal
        from alliance import Evaluation
        from alliance.harness import SQLiteStorage
        storage = SQLiteStorage({str(path)!r})
        storage.open_run("a", {{"seed": 1}})
        for i in range(5):
            storage.record("a", i, [float(i)], Evaluation(float(i), ()))
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    completed = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60)
    assert completed.returncode == -9, completed.stderr.decode()
    with SQLiteStorage(path) as storage:
        assert [r.objective for r in storage.evaluations("a")] == [0.0, 1.0, 2.0, 3.0, 4.0]


def _unchanged(path, make_storage=SQLiteStorage):
    before = path.read_bytes()
    with pytest.raises(StorageError) as info:
        make_storage(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # no -wal / -shm left beside it
    return str(info.value)


def test_a_file_that_is_not_sqlite_is_refused_and_untouched(tmp_path):
    path = tmp_path / "notes.db"
    path.write_text("my thesis, chapter 3\n" * 100)
    message = _unchanged(path)
    assert "not an alliance records file" in message and "untouched" in message


def test_another_applications_database_is_refused_and_untouched(tmp_path):
    path = tmp_path / "other.db"
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE customers (name TEXT)")
    con.execute("INSERT INTO customers VALUES ('ada')")
    con.commit()
    con.close()
    message = _unchanged(path)
    assert "another application" in message and "customers" in message


def test_a_newer_schema_is_refused_and_untouched(tmp_path):
    path = tmp_path / "runs.db"
    with SQLiteStorage(path) as storage:
        storage.open_run("a", {})
    con = sqlite3.connect(path)
    con.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    con.execute("PRAGMA journal_mode = DELETE")  # fold the WAL in, so only the file itself remains
    con.close()
    message = _unchanged(path)
    assert "newer alliance" in message and f"schema {SCHEMA_VERSION + 1}" in message


def _records_file(path, n=200):
    with SQLiteStorage(path) as storage:
        storage.open_run("a", SETTINGS)
        for i in range(n):
            storage.record("a", i, [float(i)] * 8, ok(float(i), info_padding="x" * 50))
    con = sqlite3.connect(path)
    con.execute("PRAGMA journal_mode = DELETE")
    con.close()


def test_a_corrupted_file_is_refused_and_untouched(tmp_path):
    path = tmp_path / "runs.db"
    _records_file(path)
    data = bytearray(path.read_bytes())
    page = int.from_bytes(data[16:18], "big")
    assert len(data) >= 4 * page
    data[2 * page : 3 * page] = os.urandom(page)  # scribble over a page of the records
    path.write_bytes(bytes(data))
    message = _unchanged(path)
    assert "corrupted" in message and "untouched" in message


def test_a_truncated_file_is_refused_and_untouched(tmp_path):
    path = tmp_path / "runs.db"
    _records_file(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2 + 100])
    message = _unchanged(path)
    assert "corrupted" in message


def test_unusable_paths_give_a_clear_error(tmp_path):
    with pytest.raises(StorageError, match="does not exist"):
        SQLiteStorage(tmp_path / "missing" / "runs.db")
    with pytest.raises(StorageError, match="is a folder"):
        SQLiteStorage(tmp_path)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="permissions do not bind root")
def test_a_read_only_folder_gives_a_clear_error(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        with pytest.raises(StorageError, match="not writable"):
            SQLiteStorage(folder / "runs.db")
    finally:
        folder.chmod(0o700)


def test_an_empty_file_becomes_a_records_file(tmp_path):
    path = tmp_path / "runs.db"
    path.touch()
    with SQLiteStorage(path) as storage:
        storage.open_run("a", {})
    with SQLiteStorage(path) as storage:
        assert [r.name for r in storage.runs()] == ["a"]


def test_sqlite_storage_refuses_pickling(tmp_path):
    import pickle

    with SQLiteStorage(tmp_path / "runs.db") as storage, pytest.raises(TypeError, match="path"):
        pickle.dumps(storage)


def test_a_closed_storage_says_so(tmp_path):
    storage = SQLiteStorage(tmp_path / "runs.db")
    storage.close()
    with pytest.raises(StorageError, match="closed"):
        storage.runs()
