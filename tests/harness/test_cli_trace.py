"""``alliance trace``: the table is the run's iterations, ``--summary`` and ``--every`` print what they say, what
cannot be traced is a one-line error with exit status 2, and the records file is only read.

The command is run in this process through :func:`alliance.cli.main`, the code path of the installed command.
"""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

from alliance import Problem
from alliance.cli import main
from alliance.harness import SQLiteStorage, summarize, trace_run
from alliance.harness.runner import run_recorded


def rastrigin(x: np.ndarray) -> tuple[float, list[float]]:
    value = float(10 * len(x) + ((x - 1.0) ** 2 - 10 * np.cos(2 * np.pi * (x - 1.0))).sum())
    return value, [float(x.sum())]


PROBLEM = Problem([(-5.12, 5.12)] * 3, rastrigin, resource_limits=[2.0], name="rastrigin3")


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    """A records file with a paper's AA run, two adaptive AA runs that restart, and a random search; with the
    results the runs gave."""
    db = tmp_path_factory.mktemp("trace") / "records.sqlite"
    with SQLiteStorage(db) as storage:
        results = {"aa": run_recorded(PROBLEM, "alliance", 400, 0, {}, storage, "aa").result}
        for seed in (0, 1):
            name = f"ad{seed}"
            results[name] = run_recorded(
                PROBLEM, "alliance-adaptive", 600, seed, {"restart_below": 0.2, "patience": 2}, storage, name
            ).result
        run_recorded(PROBLEM, "random", 20, 0, {}, storage, "rs")
    return db, results


def _rows(out: str) -> list[list[str]]:
    """The cells of the table rows of ``out`` (not the header or the rule)."""
    lines = [
        line for line in out.splitlines() if re.match(r"\| \S", line) and not line.startswith(("| iteration", "| run"))
    ]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines]


def test_the_table_s_rows_are_the_run_s_iterations(records, capsys):
    db, results = records
    assert main(["trace", "--db", str(db), "ad0"]) == 0
    out = capsys.readouterr().out
    rows = _rows(out)
    result = results["ad0"]
    assert [int(r[0]) for r in rows] == list(range(result.iterations))
    assert [int(r[2]) for r in rows] == list(result.evaluations_per_iteration)
    assert [float(r[3]) for r in rows] == pytest.approx(result.extra["box_side"], abs=5e-5)
    assert sum(r[4] == "yes" for r in rows) == result.extra["restarts"] >= 1
    assert float(rows[-1][5]) == pytest.approx(result.objective, rel=1e-3)
    assert out.startswith("### ad0\n")
    assert f"{result.iterations} iterations, 600 evaluations, {result.extra['restarts']} restart" in out


def test_every_n_th_iteration_keeps_the_restarts_and_the_last(records, capsys):
    db, _ = records
    with SQLiteStorage(db) as storage:
        trace = trace_run(storage, "ad0")
    assert main(["trace", "--db", str(db), "--every", "4", "ad0"]) == 0
    printed = [int(r[0]) for r in _rows(capsys.readouterr().out)]
    last = len(trace.iterations) - 1
    assert printed == [it.iteration for k, it in enumerate(trace.iterations) if k % 4 == 0 or it.restart or k == last]
    assert len(printed) < len(trace.iterations)


def test_several_runs_each_get_their_table(records, capsys):
    db, results = records
    assert main(["trace", "--db", str(db), "aa", "ad1"]) == 0
    out = capsys.readouterr().out
    assert re.findall(r"^### (\S+)$", out, re.MULTILINE) == ["aa", "ad1"]
    assert len(_rows(out)) == results["aa"].iterations + results["ad1"].iterations


def test_the_summary_is_one_line_per_run(records, capsys):
    db, _ = records
    assert main(["trace", "--db", str(db), "--summary", "ad0", "ad1", "aa"]) == 0
    rows = _rows(capsys.readouterr().out)
    assert [r[0] for r in rows] == ["ad0", "ad1", "aa"]
    with SQLiteStorage(db) as storage:
        for row in rows:
            s = summarize(trace_run(storage, row[0]))
            assert int(row[1]) == s.iterations
            assert row[2] == f"{s.restarts}" + (f" ({s.first_restart})" if s.first_restart is not None else "")
            assert float(row[3]) == round(s.median_evaluations)
            assert [float(c) for c in row[4:7]] == pytest.approx([side for _, side in s.sides], abs=5e-4)
            assert row[8] == f"{s.found[0]}–{s.found[1]}" and row[9] == "–"


@pytest.mark.parametrize(
    "name,message",
    [
        ("nope", "no run named 'nope' in .*records.sqlite; runs: 'aa', 'ad0', 'ad1', 'rs'"),
        (
            "rs",
            r"run 'rs' is of method 'random'; only runs of the Alliance Algorithm \(methods 'alliance' and "
            r"'alliance-adaptive'\) can be traced",
        ),
    ],
)
def test_what_cannot_be_traced_is_one_line_and_status_2(records, capsys, name, message):
    db, _ = records
    assert main(["trace", "--db", str(db), "aa", name]) == 2
    captured = capsys.readouterr()
    assert captured.out == "", "nothing is printed before every run is known to trace"
    assert re.fullmatch(f"alliance trace: error: {message}\n", captured.err)


def test_every_below_one_is_refused(records, capsys):
    db, _ = records
    assert main(["trace", "--db", str(db), "--every", "0", "aa"]) == 2
    assert capsys.readouterr().err == "alliance trace: error: --every must be a whole number >= 1, got 0\n"


def test_a_missing_records_file_is_an_error_and_is_not_created(tmp_path, capsys):
    db = tmp_path / "missing.sqlite"
    assert main(["trace", "--db", str(db), "aa"]) == 2
    err = capsys.readouterr().err
    assert err == f"alliance trace: error: no records file at {db} (run `alliance optimize` first, or give --db)\n"
    assert list(tmp_path.iterdir()) == []


def test_the_records_file_is_only_read(records, capsys):
    db, _ = records
    before = db.read_bytes(), os.stat(db).st_mtime_ns, sorted(p.name for p in db.parent.iterdir())
    assert main(["trace", "--db", str(db), "aa", "ad0"]) == 0
    assert main(["trace", "--db", str(db), "--summary", "ad1"]) == 0
    assert (db.read_bytes(), os.stat(db).st_mtime_ns, sorted(p.name for p in db.parent.iterdir())) == before
    capsys.readouterr()
