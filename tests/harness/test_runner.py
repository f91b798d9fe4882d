"""run_recorded: a recorded run, its resume, refusal of other settings, and the same result everywhere.

Cheap checks use the picklable sphere of ``alliance.harness._testing``; the executor check runs the
walking task (2 s episodes) on serial, process-pool and Dask local executors. The SIGKILL resume test of
a real subprocess is in ``test_cli_optimize.py``.
"""

from __future__ import annotations

import json
import math
import sqlite3

import numpy as np
import pytest

from alliance import ConfigError, Problem, StorageError, minimize
from alliance.harness import (
    FINISHED,
    INTERRUPTED,
    InMemoryStorage,
    SQLiteStorage,
    make_executor,
)
from alliance.harness._testing import Scripted, shifted_sphere
from alliance.harness.runner import run_recorded, run_settings
from alliance.optim.minimize import make_optimizer

BOUNDS = [(-1.0, 1.0)] * 3


def sphere(function=shifted_sphere):
    return Problem(BOUNDS, function, (2.0,), name="sphere", version="1")


def history(storage, name):
    """What a run's result depends on, record by record (not timings or worker ids)."""
    return [
        (r.index, r.point, r.objective, r.resources, r.status, r.message, dict(r.info))
        for r in storage.evaluations(name)
    ]


def _with_info(x):
    from alliance import Evaluation

    return Evaluation(*shifted_sphere(x), info={"first": float(x[0])})


class Stop(Exception):
    """Raised from on_result to interrupt a run after a number of evaluations."""


def stop_after(n):
    seen = []

    def on_result(index, point, evaluation):
        seen.append(index)
        if len(seen) >= n:
            raise Stop(f"stopped after {n}")

    return on_result


# --------------------------------------------------------------------------------------------- a run


PIPELINE = {"batch": 3, "schedule": "pipeline"}


@pytest.mark.parametrize(
    "method,options",
    [("alliance", {}), ("alliance", {"batch": 3}), ("alliance", PIPELINE), ("random", {}), ("cma", {})],
)
def test_a_recorded_run_gives_the_result_of_minimize(storage, method, options):
    problem = sphere()
    outcome = run_recorded(problem, method, 40, 7, options, storage, "r")
    assert outcome.result == minimize(problem, method, 40, 7, **options)
    assert (outcome.simulated, outcome.replayed, outcome.resumed) == (40, 0, False)
    info = storage.get_run("r")
    assert info.status == FINISHED and info.n_evaluations == 40
    configuration = make_optimizer(problem, method, 40, 7, **options).configuration()
    assert info.settings == run_settings(problem, method, 40, 7, options, configuration)
    assert info.settings["configuration"] and info.settings["configuration"] == configuration
    assert info.result["x"] == [float(v) for v in outcome.result.x]
    assert info.result["objective"] == outcome.result.objective
    assert [r.index for r in storage.evaluations("r")] == list(range(40))


def test_running_a_finished_run_again_simulates_nothing(storage):
    problem = sphere()
    first = run_recorded(problem, "alliance", 30, 1, {"batch": 2}, storage, "r")
    before = history(storage, "r")
    again = run_recorded(problem, "alliance", 30, 1, {"batch": 2}, storage, "r")
    assert again.result == first.result
    assert (again.simulated, again.replayed, again.resumed) == (0, 30, True)
    assert history(storage, "r") == before
    assert storage.get_run("r").status == FINISHED


def test_on_result_sees_every_evaluation_once(storage):
    seen = []
    run_recorded(sphere(), "alliance", 25, 0, {}, storage, "r", on_result=lambda i, x, e: seen.append((i, e.objective)))
    assert sorted(seen) == [(r.index, r.objective) for r in storage.evaluations("r")]


# --------------------------------------------------------------------------------------------- resume


@pytest.mark.parametrize(
    "method,options,stop",
    [("alliance", {}, 13), ("alliance", {"batch": 4}, 10), ("alliance", PIPELINE, 14), ("ga", {"population": 10}, 17)],
)
def test_an_interrupted_run_resumes_to_the_uninterrupted_result(tmp_path, method, options, stop):
    problem = sphere()
    with SQLiteStorage(tmp_path / "whole.sqlite") as whole:
        reference = run_recorded(problem, method, 50, 3, options, whole, "r")
        expected = history(whole, "r")
    with SQLiteStorage(tmp_path / "cut.sqlite") as cut:
        with pytest.raises(Stop):
            run_recorded(problem, method, 50, 3, options, cut, "r", on_result=stop_after(stop))
        info = cut.get_run("r")
        assert info.status == INTERRUPTED and info.result is None
        kept = cut.evaluations("r")
        assert len(kept) == stop
    with SQLiteStorage(tmp_path / "cut.sqlite") as cut:  # a new session, as after a restart
        resumed = run_recorded(problem, method, 50, 3, options, cut, "r")
        assert resumed.result == reference.result
        assert (resumed.simulated, resumed.replayed, resumed.resumed) == (50 - stop, stop, True)
        assert history(cut, "r") == expected
        # the records kept from before the interruption were served, not written again
        final = cut.completed("r")
        assert all(final[r.index] == r for r in kept)
        assert cut.get_run("r").status == FINISHED


def test_resume_counts_calls_no_completed_evaluation_is_simulated_twice(tmp_path):
    calls = tmp_path / "calls.txt"

    def simulated():
        return [tuple(float(v) for v in line.split()) for line in calls.read_text().splitlines()]

    problem = sphere(Scripted(calls_file=str(calls)))
    storage = InMemoryStorage()
    with pytest.raises(Stop):
        run_recorded(problem, "alliance", 40, 5, {"batch": 2}, storage, "r", on_result=stop_after(15))
    recorded = {r.point for r in storage.evaluations("r")}
    before = len(simulated())  # 15 recorded, plus at most the rest of the batch that was cut
    assert len(recorded) == 15 and 15 <= before <= 16
    outcome = run_recorded(problem, "alliance", 40, 5, {"batch": 2}, storage, "r")
    after = simulated()[before:]
    assert len(after) == outcome.simulated == 40 - 15
    assert not recorded & set(after)  # no recorded evaluation was simulated again


# --------------------------------------------------------------------------------------------- refusals


@pytest.mark.parametrize(
    "change",
    [
        {"budget": 31},
        {"seed": 2},
        {"method": "random", "options": {}},
        {"options": {"batch": 3}},
        {"problem": Problem(BOUNDS, shifted_sphere, (1.5,), name="sphere", version="1")},
        {"problem": Problem(BOUNDS, shifted_sphere, (2.0,), name="sphere", version="2")},
    ],
)
def test_other_settings_under_the_same_name_are_refused_and_nothing_is_touched(storage, change):
    args = {"problem": sphere(), "method": "alliance", "budget": 30, "seed": 1, "options": {"batch": 2}}
    with pytest.raises(Stop):
        run_recorded(**args, storage=storage, name="r", on_result=stop_after(12))
    info, records = storage.get_run("r"), history(storage, "r")
    with pytest.raises(StorageError, match="other settings") as caught:
        run_recorded(**{**args, **change}, storage=storage, name="r")
    assert "--name" in str(caught.value)
    assert storage.get_run("r") == info  # status, updated time, result: unchanged
    assert history(storage, "r") == records
    assert [r.name for r in storage.runs()] == ["r"]


@pytest.mark.parametrize(
    "method,budget,options,match",
    [
        ("nope", 10, {}, "unknown method"),
        ("alliance", 10, {"no_such_option": 1}, "no_such_option"),
        ("alliance", 0, {}, "budget"),
        ("alliance", -5, {}, "budget"),
        ("alliance", 10, {"batch": 0}, "batch"),
    ],
)
def test_bad_settings_raise_before_anything_is_recorded(storage, method, budget, options, match):
    with pytest.raises(ConfigError, match=match):
        run_recorded(sphere(), method, budget, 0, options, storage, "r")
    assert storage.runs() == []


def test_a_run_whose_every_evaluation_failed_stores_an_infinite_objective(storage):
    # One convention for non-finite numbers: the codec's tag, read back as a float (never None).
    failing = Problem(BOUNDS, Scripted(raise_above=-2.0), (2.0,), name="failing", version="1")
    outcome = run_recorded(failing, "random", 6, 0, {}, storage, "r")
    assert outcome.result.failed == 6 and outcome.result.objective == math.inf
    result = storage.get_run("r").result
    assert result["objective"] == math.inf and result["resources"] == [math.inf]
    assert result["info"] == {} and result["feasible"] is False


def test_the_stored_result_carries_the_best_evaluations_info(storage):
    from alliance import Evaluation

    problem = Problem(BOUNDS, _with_info, (2.0,), name="info", version="1")
    outcome = run_recorded(problem, "alliance", 20, 0, {}, storage, "r")
    best = next(r for r in storage.evaluations("r") if r.point == tuple(outcome.result.x))
    assert outcome.result.info == best.info == storage.get_run("r").result["info"]
    assert isinstance(best.evaluation, Evaluation)


def test_an_evaluation_error_marks_the_run_interrupted_and_keeps_its_records(storage):
    from alliance import ProblemError

    problem = Problem(BOUNDS, lambda x: "not a number", (2.0,), name="bad", version="1")
    with pytest.raises((ProblemError, ConfigError, TypeError, ValueError)):
        run_recorded(problem, "random", 10, 0, {}, storage, "r")
    assert storage.get_run("r").status == INTERRUPTED


# --------------------------------------------------------------------------------------------- executors


def test_walking_same_seed_same_result_serial_pool_and_dask():
    from alliance.walk import WalkTask

    problem = WalkTask(duration=2.0).problem()
    runs = {"batch": (24, {"batch": 2}), "pipeline": (40, {"batch": 4, "schedule": "pipeline"})}
    outcomes, histories = {}, {}
    for label, kwargs in [
        ("serial", {"workers": 0}),
        ("pool-1", {"workers": 1}),
        ("pool-2", {"workers": 2}),
        ("dask-2", {"dask": "local:2"}),
    ]:
        with make_executor(**kwargs) as executor:
            for run, (budget, options) in runs.items():
                storage = InMemoryStorage()
                outcomes[label, run] = run_recorded(
                    problem, "alliance", budget, 11, options, storage, "walk", executor=executor
                )
                histories[label, run] = history(storage, "walk")
                if label != "serial":
                    workers = {r.worker for r in storage.evaluations("walk")}
                    assert len(workers) >= 1 and all(w.count(":") == 1 for w in workers)
    for label, run in outcomes:
        assert outcomes[label, run].result == outcomes["serial", run].result, (label, run)
        assert histories[label, run] == histories["serial", run], (label, run)
    for run, (budget, _) in runs.items():
        assert len(histories["serial", run]) == budget
        assert np.isfinite(outcomes["serial", run].result.objective)


def test_a_run_resumed_after_its_method_s_defaults_changed_is_refused_and_left_as_it_was(tmp_path):
    problem = sphere()
    path = tmp_path / "runs.sqlite"
    with SQLiteStorage(path) as storage:
        storage.open_run(
            "r",
            {
                **run_settings(problem, "alliance-adaptive", 40, 7, {}),
                "configuration": {
                    **make_optimizer(problem, "alliance-adaptive", 40, 7).configuration(),
                    "restart_below": 0.05,
                },
            },
        )  # as an older version's defaults
    before = path.read_bytes()
    with SQLiteStorage(path) as storage:
        with pytest.raises(StorageError) as caught:
            run_recorded(problem, "alliance-adaptive", 40, 7, {}, storage, "r")
    message = str(caught.value)
    assert "configuration.restart_below: stored 0.05, given 0.02" in message and "defaults must have changed" in message
    assert path.read_bytes() == before


def _as_if_recorded_by_an_older_version(path, edit, keep):
    """Rewrite run 'r' of ``path``: its stored settings changed by ``edit`` (as an older version stored them),
    interrupted after its first ``keep`` evaluations."""
    con = sqlite3.connect(path)
    (text,) = con.execute("SELECT settings FROM runs WHERE name = 'r'").fetchone()
    settings = json.loads(text)
    edit(settings)
    con.execute(
        "UPDATE runs SET settings = ?, status = 'interrupted' WHERE name = 'r'",
        (json.dumps(settings, sort_keys=True, separators=(",", ":")),),
    )
    con.execute("DELETE FROM evaluations WHERE idx >= ?", (keep,))
    con.commit()
    con.close()


def test_a_run_recorded_before_configurations_were_stored_resumes_exactly(tmp_path):
    problem = sphere()
    path = tmp_path / "runs.sqlite"
    with SQLiteStorage(path) as storage:
        first = run_recorded(problem, "alliance", 40, 7, {}, storage, "r")
        expected = history(storage, "r")
    _as_if_recorded_by_an_older_version(path, lambda s: s.pop("configuration"), keep=25)
    with SQLiteStorage(path) as storage:
        kept = storage.evaluations("r")
        again = run_recorded(problem, "alliance", 40, 7, {}, storage, "r")
        assert again.result == first.result and (again.replayed, again.simulated) == (25, 15)
        assert history(storage, "r") == expected, "the resumed run's records are the uninterrupted run's"
        final = storage.completed("r")
        assert len(kept) == 25 and all(final[r.index] == r for r in kept), "the kept records are served as they were"
        assert storage.get_run("r").status == FINISHED
        assert "configuration" not in storage.get_run("r").settings


@pytest.mark.parametrize("options,resumes", [({}, True), ({"boundary": "clip"}, False)])
def test_a_run_recorded_before_a_setting_was_added_resumes_only_at_its_old_value(tmp_path, options, resumes):
    problem = sphere()
    path = tmp_path / "runs.sqlite"
    with SQLiteStorage(path) as storage:
        first = run_recorded(problem, "alliance-adaptive", 60, 7, {}, storage, "r")
    _as_if_recorded_by_an_older_version(path, lambda s: s["configuration"].pop("boundary"), keep=30)
    before = path.read_bytes()
    with SQLiteStorage(path) as storage:
        if not resumes:
            with pytest.raises(StorageError, match="other settings"):
                run_recorded(problem, "alliance-adaptive", 60, 7, options, storage, "r")
        else:
            again = run_recorded(problem, "alliance-adaptive", 60, 7, options, storage, "r")
            assert again.result == first.result and (again.replayed, again.simulated) == (30, 30)
            assert "boundary" not in storage.get_run("r").settings["configuration"], "the run stays as it was recorded"
    if not resumes:
        assert path.read_bytes() == before


def _engined(engine):
    base = sphere()
    return Problem(
        base.bounds, base.function, base.resource_limits, name=base.name, version=base.version, engine=engine
    )


def test_a_run_recorded_under_another_engine_is_refused_and_left_as_it_was(tmp_path):
    path = tmp_path / "runs.sqlite"
    with SQLiteStorage(path) as storage:
        run_recorded(_engined("physics 1.0"), "alliance", 40, 7, {}, storage, "r")
        assert storage.get_run("r").settings["problem"]["engine"] == "physics 1.0"
    before = path.read_bytes()
    with SQLiteStorage(path) as storage:
        with pytest.raises(StorageError) as caught:
            run_recorded(_engined("physics 1.1"), "alliance", 40, 7, {}, storage, "r")
    message = str(caught.value)
    assert 'problem.engine: stored "physics 1.0", given "physics 1.1"' in message
    assert "install that version to resume it" in message
    assert path.read_bytes() == before


def test_a_run_recorded_before_engines_were_stored_resumes_exactly(tmp_path):
    path = tmp_path / "runs.sqlite"
    with SQLiteStorage(path) as storage:
        first = run_recorded(_engined("physics 1.0"), "alliance", 40, 7, {}, storage, "r")
        expected = history(storage, "r")
    _as_if_recorded_by_an_older_version(path, lambda s: s["problem"].pop("engine"), keep=25)
    with SQLiteStorage(path) as storage:
        kept = storage.evaluations("r")
        again = run_recorded(_engined("physics 1.0"), "alliance", 40, 7, {}, storage, "r")
        assert again.result == first.result and (again.replayed, again.simulated) == (25, 15)
        assert history(storage, "r") == expected, "the resumed run's records are the uninterrupted run's"
        final = storage.completed("r")
        assert len(kept) == 25 and all(final[r.index] == r for r in kept), "the kept records are served as they were"
        assert storage.get_run("r").status == FINISHED
        assert "engine" not in storage.get_run("r").settings["problem"], "the run stays as it was recorded"
