"""Random malformed content written into a real records file: every command refuses it cleanly or works.

Hypothesis picks a table, a row, a column and a value from what a damaged or forged file may hold (text
that is not UTF-8, broken or deeply nested JSON, text where numbers belong, blobs, huge integers, statuses
we never write, more resources than the problem has, rows beyond the budget, forged leases). Then
``alliance runs``, ``alliance runs NAME`` and the resume (``alliance optimize`` again) each must either
work (exit 0) or refuse in one line with exit status 2 and no traceback; a refusal leaves the records file
byte for byte as it was, and nothing read from a damaged row reaches the output.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sqlite3

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from alliance.cli import main

NAME = "fuzzed"
RUN = [
    "optimize",
    "--problem",
    "paper",
    "--method",
    "random",
    "--budget",
    "4",
    "--workers",
    "0",
    "--quiet",
    "--name",
    NAME,
    "--db",
    "runs.sqlite",
    "--output",
    "best.json",
]

EVALUATION_COLUMNS = [
    "idx",
    "point",
    "objective",
    "resources",
    "status",
    "message",
    "info",
    "seconds",
    "worker",
    "written",
]
RUN_COLUMNS = ["name", "settings", "status", "result", "created", "updated"]

#: Values as (SQL expression, parameter): what a damaged or forged file may hold.
VALUES = st.sampled_from(
    [
        ("CAST(? AS TEXT)", b"[0.5,\xff\xfe]"),  # text that is not UTF-8
        ("CAST(? AS TEXT)", b"\xc3\x28"),
        ("?", ("nested", 5000)),  # deeper than Python's recursion
        ("?", ("nested", 70)),  # deeper than we ever write
        ("?", '{"a": '),  # broken JSON
        ("?", "fast"),  # text where a number belongs
        ("?", ""),
        ("?", "[]"),
        ("?", '["1", "2"]'),
        ("?", "[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]"),  # too many values
        ("?", '{"$float": "huge"}'),
        ("?", '{"$float": "nan"}'),
        ("?", "{}"),
        ("?", "null"),
        ("?", "true"),
        ("?", b"\x00\x01blob"),  # a blob
        ("?", 2**62),
        ("?", -1),
        ("?", 3),
        ("?", 1e308),
        ("?", 0.5),
        ("?", "ok"),
        ("?", "failed"),
        ("?", "running"),
        ("?", "weird"),
        ("?", "\x1b[31mred\x1b[0m"),  # terminal escapes
        ("?", None),
    ]
)


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    """A records file with one finished walking run of 4 episodes (made once)."""
    folder = tmp_path_factory.mktemp("fuzz")
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        assert main(RUN) == 0
    finally:
        os.chdir(cwd)
    os.remove(folder / "best.json")
    return folder / "runs.sqlite"


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def damage(path, table: str, column: str, row: int, value: tuple) -> bool:
    """Write the value into the file; False if SQLite itself refuses it (a NOT NULL or key constraint)."""
    expression, parameter = value
    if isinstance(parameter, tuple):  # ("nested", depth): built here, so that a failing example prints short
        parameter = "[" * parameter[1] + "]" * parameter[1]
    con = sqlite3.connect(path)
    try:
        if table == "leases":
            con.execute("INSERT OR REPLACE INTO leases VALUES (1, 'x', 'h', 1, 0)")
            con.execute(f"UPDATE leases SET {column} = {expression}", (parameter,))
        elif table == "runs":
            con.execute(f"UPDATE runs SET {column} = {expression}", (parameter,))
        else:
            con.execute(f"UPDATE evaluations SET {column} = {expression} WHERE idx = ?", (parameter, row))
        con.commit()
    except sqlite3.IntegrityError:
        con.rollback()
        return False
    finally:
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        con.close()
    return True


def command(argv, capsys) -> tuple[int, str, str]:
    try:
        status = main(argv)
    except SystemExit as exc:
        status = exc.code
    out, err = capsys.readouterr()
    return status, out, err


TARGETS = st.one_of(
    st.tuples(st.just("evaluations"), st.sampled_from(EVALUATION_COLUMNS)),
    st.tuples(st.just("runs"), st.sampled_from(RUN_COLUMNS)),
    st.tuples(st.just("leases"), st.sampled_from(["owner", "host", "pid", "heartbeat"])),
)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(target=TARGETS, row=st.integers(0, 3), value=VALUES)
def test_every_command_refuses_malformed_records_cleanly_or_works(
    template, tmp_path, monkeypatch, capsys, target, row, value
):
    here = tmp_path / f"case-{os.urandom(4).hex()}"
    here.mkdir()
    db = here / "runs.sqlite"
    shutil.copy(template, db)
    if not damage(db, *target, row, value):
        return
    monkeypatch.chdir(here)
    for argv in (["runs", "--db", "runs.sqlite"], ["runs", NAME, "--db", "runs.sqlite"], RUN):
        before = digest(db)
        status, out, err = command(argv, capsys)
        assert status in (0, 2), (argv, status, err)
        assert "Traceback" not in err and "\x1b" not in out + err, (argv, err)
        if status == 2:
            assert err.count("\n") == 1 and err.startswith(f"alliance {argv[0]}: error: "), (argv, err)
            assert digest(db) == before, argv
            assert not (here / "best.json").exists()
        elif argv is RUN:
            best = json.loads((here / "best.json").read_text())
            assert best["run"] == NAME and best["evaluations"] == 4 and len(best["params"]) == 9
