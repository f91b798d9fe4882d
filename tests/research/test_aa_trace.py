"""``research/aa_trace.py`` replays a recorded AA run exactly: its iterations, restarts and best are the run's."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "research"))

import aa_trace  # noqa: E402

from alliance import Problem  # noqa: E402
from alliance.harness.runner import run_recorded  # noqa: E402
from alliance.harness.storage import SQLiteStorage  # noqa: E402


def rastrigin(x: np.ndarray) -> tuple[float, list[float]]:
    value = float(10 * len(x) + ((x - 1.0) ** 2 - 10 * np.cos(2 * np.pi * (x - 1.0))).sum())
    return value, [float(x.sum())]


PROBLEM = Problem([(-5.12, 5.12)] * 3, rastrigin, resource_limits=[2.0], name="rastrigin3")


@pytest.mark.parametrize("method,options", [("alliance", {}), ("alliance-adaptive", {"restart_below": 0.2, "patience": 2})])
def test_the_replay_is_the_run(tmp_path, method, options):
    db = tmp_path / "records.sqlite"
    with SQLiteStorage(db) as storage:
        outcome = run_recorded(PROBLEM, method, 600, 3, options, storage, "r")
        rows = aa_trace.replay(storage, "r")
    result = outcome.result
    assert [r["evaluations"] for r in rows] == list(result.evaluations_per_iteration)
    assert sum(r["evaluations"] for r in rows) == result.evaluations == 600
    assert rows[-1]["best"] == result.objective
    assert sum(r["restart"] for r in rows) == result.extra.get("restarts", 0)
    if method == "alliance-adaptive":
        assert result.extra["restarts"] >= 1, "the test should see a restart"
        assert [r["side"] for r in rows] == pytest.approx(result.extra["box_side"])
    else:
        assert [r["side"] for r in rows] == pytest.approx([0.95**k for k in range(len(rows))])


def test_the_command_prints_a_table_and_refuses_what_it_cannot_trace(tmp_path, capsys):
    db = tmp_path / "records.sqlite"
    with SQLiteStorage(db) as storage:
        run_recorded(PROBLEM, "alliance", 200, 0, {}, storage, "aa")
        run_recorded(PROBLEM, "random", 20, 0, {}, storage, "rs")
    assert aa_trace.main(["--db", str(db), "--run", "aa"]) == 0
    out = capsys.readouterr().out
    assert "| 0 | 0 |" in out and "200 evaluations" in out
    with pytest.raises(SystemExit, match="method 'random'"):
        aa_trace.main(["--db", str(db), "--run", "rs"])
    with pytest.raises(SystemExit, match="no run named 'nope'"):
        aa_trace.main(["--db", str(db), "--run", "nope"])
    assert aa_trace.main(["--db", str(tmp_path / "missing.sqlite"), "--run", "aa"]) == 2
    assert "no records file" in capsys.readouterr().err


def test_the_summary_is_one_line_per_run(tmp_path, capsys):
    db = tmp_path / "records.sqlite"
    with SQLiteStorage(db) as storage:
        for seed in (0, 1):
            run_recorded(PROBLEM, "alliance-adaptive", 300, seed, {}, storage, f"s{seed}")
    assert aa_trace.main(["--db", str(db), "--run", "s0", "--run", "s1", "--summary"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| s")]
    assert [line.split(" | ")[0] for line in lines] == ["| s0", "| s1"]
