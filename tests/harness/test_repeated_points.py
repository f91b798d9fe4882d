"""A deterministic problem's point asked again in a run is copied from its first evaluation, not computed:
the same result and records (but for the timing columns), fewer simulations, exact resume; a problem that
is not declared deterministic, and a failed evaluation, are always computed again."""

from __future__ import annotations

import pytest

from alliance import Problem, ProblemError, minimize
from alliance.harness import InMemoryStorage, SQLiteStorage
from alliance.harness._testing import Scripted
from alliance.harness.runner import run_recorded


def sphere(calls_file: str, deterministic: bool = True, raise_above: float | None = None) -> Problem:
    return Problem(
        [(-1.0, 1.0)] * 3,
        Scripted(calls_file=calls_file, raise_above=raise_above),
        resource_limits=(2.5,),
        name="s",
        deterministic=deterministic,
    )


def calls(path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


def meaning(record):
    """What a record says about its point: everything but the timing columns."""
    e = record.evaluation
    return record.index, record.point, e.objective, e.resources, e.status, e.message, dict(e.info)


def test_the_paper_s_ga_simulates_each_distinct_point_once_and_records_every_evaluation(tmp_path):
    log = tmp_path / "calls.txt"
    problem = sphere(str(log))
    storage = InMemoryStorage()
    outcome = run_recorded(problem, "ga", 300, 3, {"reevaluate": True}, storage, "ga")
    records = storage.evaluations("ga")
    distinct = {tuple(r.point) for r in records}
    assert len(records) == 300 and calls(log) == outcome.simulated == len(distinct) < 300
    assert outcome.result == minimize(problem, "ga", 300, 3, reevaluate=True)
    assert outcome.copied == 300 - len(distinct) and outcome.replayed == 0
    first = {}
    for r in records:
        if r.worker.startswith("copy of "):
            source = int(r.worker.removeprefix("copy of "))
            assert meaning(records[source])[1:] == meaning(r)[1:] and r.evaluation.seconds == 0.0
            assert first[tuple(r.point)] == source
        else:
            assert tuple(r.point) not in first
            first[tuple(r.point)] = r.index
    assert sum(r.worker.startswith("copy of ") for r in records) == outcome.copied


def test_records_mean_the_same_with_and_without_copies_and_a_resume_is_exact(tmp_path):
    plain = InMemoryStorage()
    run_recorded(sphere(str(tmp_path / "a.txt"), deterministic=False), "ga", 240, 1, {"reevaluate": True}, plain, "ga")
    assert calls(tmp_path / "a.txt") == 240, "a problem not declared deterministic is computed every time"
    path = tmp_path / "runs.sqlite"
    with SQLiteStorage(path) as storage:
        full = run_recorded(sphere(str(tmp_path / "b.txt")), "ga", 240, 1, {"reevaluate": True}, storage, "ga")
        assert [meaning(r) for r in storage.evaluations("ga")] == [meaning(r) for r in plain.evaluations("ga")]
        kept = storage.evaluations("ga")
    import sqlite3

    con = sqlite3.connect(path)
    con.execute("DELETE FROM evaluations WHERE idx >= 130")
    con.execute("UPDATE runs SET status = 'interrupted'")
    con.commit()
    con.close()
    with SQLiteStorage(path) as storage:
        again = run_recorded(sphere(str(tmp_path / "c.txt")), "ga", 240, 1, {"reevaluate": True}, storage, "ga")
        assert again.result == full.result and again.replayed == 130
        assert again.simulated + again.copied == 110 and again.copied > 0
        assert [meaning(r) for r in storage.evaluations("ga")] == [meaning(r) for r in kept]


def test_a_failed_evaluation_is_computed_again_when_its_point_comes_back(tmp_path):
    log = tmp_path / "calls.txt"
    problem = sphere(str(log), raise_above=0.0)  # every point with x[0] > 0 fails
    storage = InMemoryStorage()
    outcome = run_recorded(problem, "ga", 240, 2, {"reevaluate": True}, storage, "ga")
    records = storage.evaluations("ga")
    failed = [r for r in records if r.evaluation.failed]
    assert failed and not any(r.worker.startswith("copy of ") for r in failed)
    assert calls(log) == outcome.simulated == 240 - outcome.copied


def test_deterministic_must_be_a_bool():
    with pytest.raises(ProblemError, match="deterministic must be True or False"):
        Problem([(0, 1)], lambda x: 0.0, deterministic="yes")


def test_the_walking_task_is_declared_deterministic():
    from alliance.walk import WalkTask

    assert WalkTask(duration=0.2).problem().deterministic
    assert WalkTask(duration=0.2).problem(episodes=2, fall_limit=0.5).deterministic
    assert not Problem([(0, 1)], lambda x: float(x[0])).deterministic
