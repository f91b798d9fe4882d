"""The storage contract of :class:`alliance.harness.Storage`, one suite run against every backend.

The ``storage`` fixture (``tests/harness/conftest.py``) gives each backend in turn; no test skips one.
"""

from __future__ import annotations

import math
import sys
import threading

import numpy as np
import pytest

from alliance import ConfigError, Evaluation, StorageError
from alliance.harness import Record, RunInfo

SETTINGS = {
    "method": "aa",
    "options": {"k": 2, "alliances": 10},
    "seed": 7,
    "budget": 100,
    "problem": {"name": "walk", "version": "3"},
    "limits": [40.0],
}


def ok(objective, resources=(1.0,), **info):
    return Evaluation(objective, tuple(resources), info=info, seconds=0.125)


# --------------------------------------------------------------------------------------------- contract


def test_open_run_creates_then_resumes_with_identical_settings(storage):
    run = storage.open_run("a", SETTINGS)
    assert isinstance(run, RunInfo)
    assert (run.name, run.status, run.n_evaluations) == ("a", "running", 0)
    assert run.settings == SETTINGS
    storage.record("a", 0, [0.1, 0.2], ok(1.0))
    resumed = storage.open_run("a", dict(SETTINGS))
    assert resumed.n_evaluations == 1
    assert resumed.created == run.created


def test_settings_are_canonical_tuples_and_numpy_scalars_match_lists_and_numbers(storage):
    storage.open_run("a", {"limits": (40.0,), "seed": np.int64(7), "x": np.float64(0.5)})
    run = storage.open_run("a", {"x": 0.5, "seed": 7, "limits": [40.0]})
    assert run.settings == {"limits": [40.0], "seed": 7, "x": 0.5}


def test_open_run_with_other_settings_is_refused_naming_the_keys_and_changes_nothing(storage):
    storage.open_run("a", SETTINGS)
    storage.record("a", 0, [0.1, 0.2], ok(1.0))
    other = {**SETTINGS, "seed": 8, "options": {"k": 4, "alliances": 10}}
    with pytest.raises(StorageError) as info:
        storage.open_run("a", other)
    message = str(info.value)
    assert "seed" in message and "options.k" in message and "alliances" not in message
    assert "--name" in message
    assert storage.get_run("a").settings == SETTINGS
    assert len(storage.evaluations("a")) == 1


def test_a_missing_or_extra_settings_key_is_a_difference(storage):
    storage.open_run("a", {"seed": 1})
    with pytest.raises(StorageError, match="budget"):
        storage.open_run("a", {"seed": 1, "budget": 10})


def test_record_round_trips_every_field(storage):
    storage.open_run("a", SETTINGS)
    point = [0.1, 1 / 3, -2.5e-300, 123456.789]
    evaluation = Evaluation(
        0.30000000000000004, (17.25, 0.5), info={"speed": 0.2, "fell": False, "parts": [1, 2]}, seconds=0.1234
    )
    written = storage.record("a", 0, np.array(point), evaluation, worker="host:42")
    (record,) = storage.evaluations("a")
    assert record == written
    assert record.run_name == "a" and record.index == 0
    assert record.point == tuple(point)  # exact: floats round-trip at full precision
    assert record.evaluation == evaluation
    assert record.evaluation.info == {"speed": 0.2, "fell": False, "parts": [1, 2]}
    assert record.seconds == 0.1234 and record.worker == "host:42"
    assert record.written > 0
    np.testing.assert_array_equal(record.point_array, point)


def test_inf_and_nan_round_trip(storage):
    storage.open_run("a", {"limits": [math.inf]})
    assert storage.get_run("a").settings == {"limits": [math.inf]}
    failed = Evaluation.failure("boom", 2, seconds=0.5)
    storage.record("a", 0, [0.0], failed)
    storage.record("a", 1, [1.0], Evaluation(-math.inf, (math.inf, -math.inf), info={"x": math.nan}))
    storage.record("a", 2, [2.0], Evaluation(math.nan, (0.0, 0.0)))
    first, second, third = storage.evaluations("a")
    assert first.evaluation == failed and first.failed and first.message == "boom"
    assert first.resources == (math.inf, math.inf)
    assert second.objective == -math.inf and second.resources == (math.inf, -math.inf)
    assert math.isnan(second.info["x"])
    assert math.isnan(third.objective)


@pytest.mark.parametrize(
    "info",
    [
        {"speed": 0.25, "fell": True, "steps": 3, "note": "ok", "gone": None},  # flat and plain: the fast path
        {"speed": np.float64(0.25), "steps": np.int64(3), "fell": np.bool_(True)},  # NumPy scalars
        {"trace": [0.5, [1, 2]], "nested": {"b": 1.5, "a": -math.inf}},  # nested, non-finite
    ],
    ids=["plain", "numpy", "nested"],
)
def test_the_returned_record_is_what_reading_it_back_gives(storage, info):
    storage.open_run("a", {})
    returned = storage.record("a", 0, np.array([0.1, 1 / 3]), Evaluation(2.5, (1e-300, 7.0), info=info))
    (read,) = storage.evaluations("a")
    assert returned == read
    assert read.point == (0.1, 1 / 3) and read.resources == (1e-300, 7.0)
    assert read.info == {k: (v.item() if isinstance(v, np.generic) else v) for k, v in info.items()}


def test_evaluations_are_ordered_by_index_whatever_the_order_written(storage):
    storage.open_run("a", {})
    for index in (3, 0, 2, 1):
        storage.record("a", index, [float(index)], ok(float(index)))
    assert [r.index for r in storage.evaluations("a")] == [0, 1, 2, 3]
    assert [r.objective for r in storage.evaluations("a")] == [0.0, 1.0, 2.0, 3.0]
    completed = storage.completed("a")
    assert sorted(completed) == [0, 1, 2, 3] and completed[2].point == (2.0,)


def test_record_is_idempotent_for_the_same_point(storage):
    storage.open_run("a", {})
    first = storage.record("a", 0, [0.5], ok(1.0))
    again = storage.record("a", 0, [0.5], ok(99.0))
    assert again == first and again.objective == 1.0
    assert len(storage.evaluations("a")) == 1


def test_a_different_point_at_a_recorded_index_means_nondeterminism(storage):
    storage.open_run("a", {})
    storage.record("a", 0, [0.5], ok(1.0))
    with pytest.raises(StorageError, match="not reproducible"):
        storage.record("a", 0, [0.25], ok(1.0))
    assert storage.evaluations("a")[0].point == (0.5,)


def test_runs_are_separate(storage):
    storage.open_run("a", {"seed": 1})
    storage.open_run("b", {"seed": 2})
    storage.record("a", 0, [0.5], ok(1.0))
    storage.record("b", 0, [0.75], ok(2.0))
    assert [r.name for r in storage.runs()] == ["a", "b"]
    assert storage.evaluations("a")[0].point == (0.5,)
    assert storage.evaluations("b")[0].point == (0.75,)
    assert [r.n_evaluations for r in storage.runs()] == [1, 1]


def test_set_status_and_result(storage):
    storage.open_run("a", {})
    assert storage.set_status("a", "interrupted").status == "interrupted"
    best = {"point": [0.1, 0.2], "objective": -1.5, "resources": [math.inf]}
    run = storage.set_status("a", "finished", result=best)
    assert run.status == "finished" and run.result == best
    assert storage.get_run("a").result == best
    assert storage.set_status("a", "running").result == best  # result=None keeps the stored one
    with pytest.raises(ConfigError, match="finished"):
        storage.set_status("a", "done")


def test_missing_runs(storage):
    assert storage.get_run("nope") is None
    storage.open_run("a", {})
    for call in (
        lambda: storage.record("nope", 0, [0.0], ok(1.0)),
        lambda: storage.evaluations("nope"),
        lambda: storage.completed("nope"),
        lambda: storage.set_status("nope", "finished"),
    ):
        with pytest.raises(StorageError, match="no run named 'nope'.*'a'"):
            call()


def test_returned_objects_are_copies(storage):
    storage.open_run("a", {"options": {"k": 1}})
    storage.record("a", 0, [0.5], ok(1.0, speed=1))
    storage.get_run("a").settings["options"]["k"] = 5
    storage.evaluations("a")[0].info["speed"] = 9
    assert storage.get_run("a").settings == {"options": {"k": 1}}
    assert storage.evaluations("a")[0].info == {"speed": 1}


def test_bad_input_is_refused(storage):
    with pytest.raises(ConfigError, match="run name"):
        storage.open_run("", {})
    with pytest.raises(ConfigError, match="JSON"):
        storage.open_run("a", {"f": object()})
    assert storage.runs() == []
    storage.open_run("a", {})
    with pytest.raises(ConfigError, match="index"):
        storage.record("a", -1, [0.0], ok(1.0))
    with pytest.raises(ConfigError, match="info"):
        storage.record("a", 0, [0.0], Evaluation(1.0, (), info={"obj": object()}))
    assert storage.evaluations("a") == []


def test_record_is_frozen(storage):
    storage.open_run("a", {})
    record = storage.record("a", 0, [0.5], ok(1.0))
    with pytest.raises(AttributeError):
        record.objective = 2.0  # type: ignore[misc]
    assert isinstance(record, Record)


def test_calls_from_several_threads_are_serialized(storage):
    # Eight threads record the same indices at once, each with its own objective: serialized, each index is
    # written once and every thread gets back that one record (the idempotent answer), never its own copy.
    storage.open_run("a", {})
    n_threads, n_indices = 8, 30
    barrier = threading.Barrier(n_threads)
    returned: dict[int, list] = {i: [] for i in range(n_indices)}
    errors: list[BaseException] = []

    def work(thread: int) -> None:
        try:
            barrier.wait()
            for index in range(n_indices):
                returned[index].append(storage.record("a", index, [float(index)], ok(float(thread))))
                assert storage.open_run("a", {}).n_evaluations >= index + 1
        except BaseException as exc:
            errors.append(exc)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as possible, to give a race every chance
    try:
        threads = [threading.Thread(target=work, args=(t,)) for t in range(n_threads)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        sys.setswitchinterval(interval)
    assert errors == []
    stored = storage.evaluations("a")
    assert [r.index for r in stored] == list(range(n_indices))
    for record in stored:
        assert returned[record.index] == [record] * n_threads
    assert storage.get_run("a").n_evaluations == n_indices


def test_a_run_is_held_by_the_storage_running_it(storage):
    import os

    created = storage.open_run("a", SETTINGS)
    assert created.status == "running" and created.holder.endswith(f":{os.getpid()}")
    done = storage.set_status("a", "finished")
    assert (done.status, done.holder) == ("finished", "")
    again = storage.set_status("a", "running")
    assert (again.status, again.holder) == ("running", created.holder)
    assert storage.get_run("a").holder == created.holder


def test_names_of_spaces_and_statuses_we_do_not_write_are_refused(storage):
    for name in (" ", "   ", " a", "a "):
        with pytest.raises(ConfigError, match="spaces"):
            storage.open_run(name, SETTINGS)
    storage.open_run("a", SETTINGS)
    with pytest.raises(ConfigError, match="status"):
        storage.record("a", 0, [0.1, 0.2], Evaluation(1.0, (1.0,), status="timeout"))
    assert storage.evaluations("a") == [] and [r.name for r in storage.runs()] == ["a"]
