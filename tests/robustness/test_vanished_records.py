"""A run whose records file vanishes says so: it stops with one line and a non-zero exit, never "finished".

SQLite goes on writing into a file that was deleted, or whose folder was removed, for as long as it holds it
open; the run would end "finished ... in FILE" with nothing there. Each row starts a real ``alliance`` command
(a subprocess), waits until its records hold an evaluation, then takes the file away one way (deleted, its
folder removed, another file renamed over it) and checks what the command says. The storage itself is
checked too: :meth:`~alliance.harness.SQLiteStorage.check_present` on each of the ways.
"""

from __future__ import annotations

import os
import re
import shutil
import sqlite3
import subprocess
import sys
import time

import pytest

from alliance.errors import StorageError
from alliance.harness import SQLiteStorage
from alliance.optim.problem import Evaluation

LONG_OPTIMIZE = ["optimize", "--problem", "paper", "--budget", "5000", "--workers", "1", "--quiet", "--name", "long"]
LONG_EXPERIMENT = ["experiment", "paper-unconstrained", "--seeds", "1", "--budget", "5000", "--arms", "alliance"]
LONG_EXPERIMENT += ["--workers", "1", "--quiet"]


def delete(db):
    for side in ("", "-wal", "-shm"):
        if os.path.exists(f"{db}{side}"):
            os.remove(f"{db}{side}")


def remove_folder(db):
    shutil.rmtree(os.path.dirname(db))


def replace(db):
    other = f"{db}.other"
    with sqlite3.connect(other) as con:
        con.execute("CREATE TABLE t (x)")
    os.replace(other, db)


WAYS = [("deleted", delete, "was deleted"), ("folder removed", remove_folder, "was deleted (or its folder removed)")]
WAYS += [("replaced", replace, "was replaced by another file")]


def recorded(db) -> int:
    """Evaluations in the records file so far (0 while it is being created)."""
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1) as con:
            return con.execute("SELECT count(*) FROM evaluations").fetchone()[0]
    except sqlite3.Error:
        return 0


@pytest.mark.parametrize("argv", [LONG_OPTIMIZE, LONG_EXPERIMENT], ids=["optimize", "experiment"])
@pytest.mark.parametrize("way,message", [w[1:] for w in WAYS], ids=[w[0] for w in WAYS])
def test_a_run_whose_records_vanish_stops_with_one_line_and_a_nonzero_exit(tmp_path, argv, way, message):
    folder = tmp_path / "records"
    folder.mkdir()
    db = str(folder / "runs.sqlite")
    command = [sys.executable, "-m", "alliance.cli", *argv, "--db", db]
    process = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while recorded(db) < 1:
            assert process.poll() is None and time.monotonic() < deadline, "the run ended before it recorded"
            time.sleep(0.05)
        way(db)
        out, err = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    lines = [line for line in err.splitlines() if line.strip()]
    assert process.returncode == 2, (out, err)
    assert len(lines) == 1 and message in lines[0] and "stopped" in lines[0], lines
    assert "finished" not in out and "Traceback" not in err


@pytest.mark.parametrize("way,message", [w[1:] for w in WAYS], ids=[w[0] for w in WAYS])
def test_the_storage_notices_its_file_gone_at_the_next_status_or_record(tmp_path, way, message):
    folder = tmp_path / "records"
    folder.mkdir()
    db = str(folder / "runs.sqlite")
    storage = SQLiteStorage(db)
    try:
        storage.open_run("r", {"seed": 1})
        storage.record("r", 0, (0.0,), Evaluation(1.0))
        storage.check_present()  # there: nothing said
        way(db)
        with pytest.raises(StorageError, match=re.escape(message)):
            storage.set_status("r", "finished")
        with pytest.raises(StorageError, match=re.escape(message)):
            storage.check_present()
    finally:
        storage.close()
