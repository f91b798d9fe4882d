"""``alliance.harness.trace`` replays a recorded AA run exactly: its iterations, box, restarts and best are the
run's, and what it cannot trace is refused with an error that says why."""

from __future__ import annotations

import numpy as np
import pytest

from alliance import Evaluation, Problem
from alliance.errors import ConfigError, StorageError
from alliance.harness import InMemoryStorage, SQLiteStorage, summarize, trace_run
from alliance.harness.runner import run_recorded


def rastrigin(x: np.ndarray) -> tuple[float, list[float]]:
    value = float(10 * len(x) + ((x - 1.0) ** 2 - 10 * np.cos(2 * np.pi * (x - 1.0))).sum())
    return value, [float(x.sum())]


def falls_when_far(x: np.ndarray) -> Evaluation:
    """Rastrigin that says, as the walking task does, whether the episode fell (here: far from the optimum)."""
    value, resources = rastrigin(x)
    return Evaluation(value, tuple(resources), info={"fell": bool(np.abs(x - 1.0).max() > 2.0)})


PROBLEM = Problem([(-5.12, 5.12)] * 3, rastrigin, resource_limits=[2.0], name="rastrigin3")
ADAPTIVE = {"restart_below": 0.2, "patience": 2}


@pytest.mark.parametrize("method,options", [("alliance", {}), ("alliance-adaptive", ADAPTIVE)])
def test_the_replay_is_the_run(tmp_path, method, options):
    db = tmp_path / "records.sqlite"
    with SQLiteStorage(db) as storage:
        outcome = run_recorded(PROBLEM, method, 600, 3, options, storage, "r")
        trace = trace_run(storage, "r")
    result = outcome.result
    its = trace.iterations
    assert [it.evaluations for it in its] == list(result.evaluations_per_iteration)
    assert [it.iteration for it in its] == list(range(result.iterations))
    assert [it.first for it in its] == list(np.cumsum([0, *result.evaluations_per_iteration[:-1]]))
    assert trace.evaluations == trace.recorded == result.evaluations == 600
    assert trace.best == its[-1].best == result.objective
    assert trace.restarts == result.extra.get("restarts", 0)
    assert trace.fell_share is None and all(it.known_falls == 0 for it in its), "rastrigin says nothing of falls"
    if method == "alliance-adaptive":
        assert result.extra["restarts"] >= 1, "the test should see a restart"
        assert [it.side for it in its] == pytest.approx(result.extra["box_side"])
    else:
        assert [it.side for it in its] == pytest.approx([0.95**k for k in range(len(its))])


def test_the_best_so_far_is_the_run_s_history():
    storage = InMemoryStorage()
    result = run_recorded(PROBLEM, "alliance", 300, 1, {}, storage, "r").result
    trace = trace_run(storage, "r")
    history = dict(result.history)  # evaluations so far -> best feasible objective so far
    for it in trace.iterations:
        assert it.best == history.get(it.first + it.evaluations, np.inf)


def test_the_falls_are_counted_per_iteration_from_the_records_info():
    storage = InMemoryStorage()
    problem = Problem(PROBLEM.bounds, falls_when_far, resource_limits=[2.0], name="rastrigin3-falls")
    run_recorded(problem, "alliance", 200, 0, {}, storage, "r")
    records = storage.evaluations("r")
    trace = trace_run(storage, "r")
    for it in trace.iterations:
        part = records[it.first : it.first + it.evaluations]
        assert it.known_falls == it.evaluations
        assert it.fell == sum(r.evaluation.info["fell"] for r in part)
    assert trace.fell_share == sum(r.evaluation.info["fell"] for r in records) / len(records)
    assert 0 < trace.fell_share < 1, "the test should see both"


def test_the_summary_condenses_the_trace():
    storage = InMemoryStorage()
    run_recorded(PROBLEM, "alliance-adaptive", 600, 3, ADAPTIVE, storage, "r")
    trace = trace_run(storage, "r")
    summary = summarize(trace, marks=(0, 300, 10_000))
    restarted = [it for it in trace.iterations if it.restart]
    assert summary.name == "r" and summary.iterations == len(trace.iterations)
    assert summary.restarts == len(restarted) >= 1 and summary.first_restart == restarted[0].first
    assert summary.median_evaluations == np.median([it.evaluations for it in trace.iterations])
    holding_300 = next(it for it in trace.iterations if it.first <= 300 < it.first + it.evaluations)
    assert summary.sides == ((0, 1.0), (300, holding_300.side), (10_000, trace.iterations[-1].side))
    finder = next(it for it in trace.iterations if it.best == trace.best)
    assert summary.best == trace.best and summary.found == (finder.first, finder.first + finder.evaluations - 1)
    assert summary.fell_share is None


def test_records_that_end_inside_a_batch_are_traced_up_to_it():
    storage = InMemoryStorage()
    run_recorded(PROBLEM, "alliance", 200, 0, {}, storage, "whole")
    full = trace_run(storage, "whole")
    settings = storage.get_run("whole").settings
    cut = full.iterations[2].first + 1  # inside the batch of iteration 2's new tribes, asked together
    storage.open_run("cut", settings)
    for record in storage.evaluations("whole")[:cut]:
        storage.record("cut", record.index, record.point, record.evaluation)
    trace = trace_run(storage, "cut")
    assert trace.recorded == cut and trace.evaluations == full.iterations[2].first
    assert trace.iterations == full.iterations[:2]


def test_a_run_without_records_has_no_iterations():
    storage = InMemoryStorage()
    run_recorded(PROBLEM, "alliance", 50, 0, {}, storage, "r")
    storage.open_run("empty", storage.get_run("r").settings)
    trace = trace_run(storage, "empty")
    assert trace.iterations == () and trace.evaluations == trace.recorded == 0 and trace.best == np.inf
    summary = summarize(trace)
    assert summary.iterations == 0 and summary.median_evaluations is None and summary.found is None
    assert all(side is None for _, side in summary.sides)


def test_what_cannot_be_traced_is_refused_saying_why():
    storage = InMemoryStorage()
    for k in range(12):
        run_recorded(PROBLEM, "random", 5, k, {}, storage, f"rs{k}")
    with pytest.raises(ConfigError, match=r"no run named 'nope' .*; runs: 'rs0', 'rs1', .*'rs9' and 2 more$"):
        trace_run(storage, "nope")
    with pytest.raises(ConfigError, match=r"run 'rs0' is of method 'random'; .*'alliance' and 'alliance-adaptive'"):
        trace_run(storage, "rs0")
    storage.open_run("experiment:paper", {"kind": "experiment", "arms": ["alliance"]})
    with pytest.raises(ConfigError, match="not an optimizer run"):
        trace_run(storage, "experiment:paper")
    storage.open_run("bare", {"method": "alliance", "seed": 0})
    with pytest.raises(StorageError, match="no budget, options, problem in its stored settings"):
        trace_run(storage, "bare")
    storage.open_run(
        "no bounds",
        {
            "method": "alliance",
            "seed": 0,
            "budget": 10,
            "options": {},
            "problem": {"name": "p", "version": "1", "names": None, "resource_limits": []},
        },
    )
    with pytest.raises(StorageError, match="run 'no bounds' has no bounds in its stored problem"):
        trace_run(storage, "no bounds")
    with pytest.raises(ConfigError, match="it holds no runs"):
        trace_run(InMemoryStorage(), "r")


def test_records_another_version_made_are_refused_not_misread():
    storage = InMemoryStorage()
    run_recorded(PROBLEM, "alliance", 100, 0, {}, storage, "r")
    storage.open_run("other seed", {**storage.get_run("r").settings, "seed": 1})
    for record in storage.evaluations("r"):
        storage.record("other seed", record.index, record.point, record.evaluation)
    with pytest.raises(StorageError, match=r"asks for another point at evaluation 0 .* not made by this version"):
        trace_run(storage, "other seed")
