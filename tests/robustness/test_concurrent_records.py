"""Records under concurrency and faults, with real processes: two processes creating one records file, two on
the same run, a killed run, and a file-size limit (``ulimit -f``) reached part-way, then an exact resume.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
import urllib.parse

from alliance.harness import SQLiteStorage

PYTHON = [sys.executable, "-m", "alliance.cli"]


def cli(*args, cwd, limit_bytes=None, timeout=180):
    """The command line in a subprocess; with ``limit_bytes``, under that file-size limit (``ulimit -f``)."""

    def limited():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return subprocess.run(
        [*PYTHON, *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=limited if limit_bytes is not None else None,
    )


def count(db) -> int:
    uri = "file:" + urllib.parse.quote(str(db.resolve())) + "?mode=ro"
    con = sqlite3.connect(uri, uri=True, timeout=5)
    try:
        return con.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
    except sqlite3.Error:
        return 0
    finally:
        con.close()


# --------------------------------------------------------------------------------------------- creation

CREATE = textwrap.dedent(
    """
    import os, sys, time
    from alliance import Evaluation
    from alliance.harness import SQLiteStorage
    folder, name, other, n = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    inspect = SQLiteStorage._inspect

    def inspect_then_wait(self):
        # Both processes must have looked at the file and found it new before either creates it: the race
        # itself, however late one of them starts. Each says what it found, then waits for the other.
        version = inspect(self)
        with open(f"{folder}/{name}-{self.path.name}.tmp", "w") as mark:
            mark.write(repr(version))
        os.replace(f"{folder}/{name}-{self.path.name}.tmp", f"{folder}/{name}-{self.path.name}.found")
        deadline = time.monotonic() + 120
        while not os.path.exists(f"{folder}/{other}-{self.path.name}.found"):
            if time.monotonic() > deadline:
                sys.exit(f"{other} never looked at {self.path.name}")
            time.sleep(0.005)
        return version

    SQLiteStorage._inspect = inspect_then_wait
    for i in range(n):
        with SQLiteStorage(f"{folder}/runs{i}.sqlite") as storage:
            storage.open_run(name, {"seed": i})
            storage.record(name, 0, [float(i)], Evaluation(float(i), ()))
            storage.set_status(name, "finished")
    """
)


def test_two_processes_creating_one_records_file_at_once_both_succeed(tmp_path):
    n = 8
    names = ("left", "right")
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", CREATE, str(tmp_path), name, other, str(n)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, other in (names, names[::-1])
    ]
    for proc in procs:
        _out, err = proc.communicate(timeout=180)
        assert proc.returncode == 0, err
    for i in range(n):
        found = {name: (tmp_path / f"{name}-runs{i}.sqlite.found").read_text() for name in names}
        assert found == {"left": "None", "right": "None"}, f"both found runs{i}.sqlite new before it was created"
        with SQLiteStorage(tmp_path / f"runs{i}.sqlite") as storage:
            assert sorted(r.name for r in storage.runs()) == ["left", "right"]
            assert all(r.n_evaluations == 1 and r.status == "finished" for r in storage.runs())


def test_two_optimize_commands_creating_one_records_file_both_succeed(tmp_path):
    db = tmp_path / "shared.sqlite"
    common = [
        "optimize",
        "--problem",
        "paper",
        "--method",
        "random",
        "--budget",
        "3",
        "--workers",
        "0",
        "--db",
        db,
        "--quiet",
    ]
    procs = [
        subprocess.Popen(
            [*PYTHON, *map(str, common), "--name", name],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name in ("one", "two")
    ]
    for proc in procs:
        _out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    with SQLiteStorage(db) as storage:
        assert {(r.name, r.n_evaluations, r.status) for r in storage.runs()} == {
            ("one", 3, "finished"),
            ("two", 3, "finished"),
        }


# --------------------------------------------------------------------------------------------- the same run


def test_a_run_held_by_a_live_process_is_refused_and_a_killed_one_reads_interrupted(tmp_path):
    db = tmp_path / "runs.sqlite"
    command = [
        "optimize",
        "--problem",
        "paper",
        "--method",
        "random",
        "--budget",
        "400",
        "--workers",
        "0",
        "--db",
        db,
        "--name",
        "shared",
        "--quiet",
    ]
    first = subprocess.Popen(
        [*PYTHON, *map(str, command)], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 60
        while (not db.exists() or count(db) < 2) and time.monotonic() < deadline:
            assert first.poll() is None, first.communicate()
            time.sleep(0.05)
        before = count(db)
        second = cli(*command, cwd=tmp_path)
        assert second.returncode == 2
        assert second.stderr.count("\n") == 1 and "Traceback" not in second.stderr
        assert "'shared'" in second.stderr and "being run by another process" in second.stderr, second.stderr
        assert f"pid {first.pid}" in second.stderr or f":{first.pid}" in second.stderr
        assert first.poll() is None  # the first one runs on, untouched
        listed = cli("runs", "--db", db, cwd=tmp_path)
        assert listed.returncode == 0, listed.stderr
        assert "running" in next(line for line in listed.stdout.splitlines() if line.startswith("shared"))
    finally:
        first.send_signal(signal.SIGKILL)
        first.communicate(timeout=30)
    assert count(db) >= before
    listed = cli("runs", "--db", db, cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    row = next(line for line in listed.stdout.splitlines() if line.startswith("shared"))
    assert "interrupted" in row and "running" not in row
    with SQLiteStorage(db) as storage:  # free again: another process may take it over at once
        assert storage.set_status("shared", "running").status == "running"


# --------------------------------------------------------------------------------------------- a full disk


def test_a_file_size_limit_says_so_keeps_the_records_and_the_resume_is_exact(tmp_path):
    """``ulimit -f`` stands in for a full disk: SQLite's write fails part-way (SIGXFSZ is ignored by the
    command, so the write raises EFBIG instead of killing it); the records written stay, and the same command
    without the limit ends in exactly the uninterrupted run."""
    cut, whole = tmp_path / "cut.sqlite", tmp_path / "whole.sqlite"
    run = [
        "optimize",
        "--problem",
        "paper",
        "--method",
        "random",
        "--budget",
        "40",
        "--seed",
        "2",
        "--workers",
        "0",
        "--quiet",
        "--name",
        "r",
    ]
    limited = cli(*run, "--db", cut, "--output", tmp_path / "cut.json", cwd=tmp_path, limit_bytes=96 * 1024)
    assert limited.returncode == 2, (limited.returncode, limited.stderr)
    assert limited.stderr.count("\n") == 1 and "Traceback" not in limited.stderr, limited.stderr
    assert str(cut) in limited.stderr and "no space left" in limited.stderr and "too large" in limited.stderr
    kept = count(cut)
    assert 0 < kept < 40, kept
    assert not (tmp_path / "cut.json").exists()

    resumed = cli(*run, "--db", cut, "--output", tmp_path / "cut.json", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"({40 - kept} simulated now, {kept} from the records)" in resumed.stdout
    reference = cli(*run, "--db", whole, "--output", tmp_path / "whole.json", cwd=tmp_path)
    assert reference.returncode == 0, reference.stderr

    def history(db):
        with SQLiteStorage(db) as storage:
            return [
                (r.index, r.point, r.objective, r.resources, r.status, dict(r.info)) for r in storage.evaluations("r")
            ]

    assert history(cut) == history(whole)
    assert json.loads((tmp_path / "cut.json").read_text()) == json.loads((tmp_path / "whole.json").read_text())
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]  # no half-written output left behind
