"""BatchEvaluator: what it records, resume across sessions, refusals, streaming, interruptions.

What it must do on every kind of executor (results in order, resume, dead workers) is checked once per
kind in ``test_executor_contract.py``; the fixtures come from ``conftest.py``.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from alliance import ConfigError, Evaluation, ExecutorError, StorageError
from alliance.harness import BatchEvaluator, InMemoryStorage, SQLiteStorage, make_executor
from alliance.harness._testing import Scripted


def test_every_evaluation_is_recorded_with_its_index_point_and_worker(pool, tmp_path, sphere, batches, run_all):
    point_batches = batches()
    with SQLiteStorage(tmp_path / "runs.db") as storage:
        storage.open_run("r", {"seed": 0})
        seen = []
        evaluator = BatchEvaluator(sphere(), pool, storage, "r", on_result=lambda i, x, e: seen.append((i, e)))
        results = run_all(evaluator, point_batches)
        records = storage.evaluations("r")
    assert [r.index for r in records] == list(range(14))
    flat = [x for batch in point_batches for x in batch]
    assert all(r.point == tuple(x) for r, x in zip(records, flat))
    assert [r.evaluation for r in records] == results
    assert {r.worker.rsplit(":", 1)[1] for r in records} - {str(os.getpid())} != set()  # ran in worker processes
    assert sorted(seen, key=lambda s: s[0]) == list(enumerate(results))


def test_resume_across_processes_with_a_pool(pool, tmp_path, sphere, batches, run_all, expected, read_calls):
    point_batches = batches()
    log = tmp_path / "calls.log"
    counting = sphere(Scripted(calls_file=str(log)))
    path = tmp_path / "runs.db"
    with SQLiteStorage(path) as storage:
        storage.open_run("r", {"seed": 0})
        BatchEvaluator(counting, pool, storage, "r")(list(point_batches[0]))
    with SQLiteStorage(path) as storage:
        storage.open_run("r", {"seed": 0})
        resumed = BatchEvaluator(counting, pool, storage, "r")
        assert resumed.recorded == 4
        assert run_all(resumed, point_batches) == expected(sphere(), point_batches)
    assert (resumed.replayed, resumed.simulated) == (4, 10)
    assert len(read_calls(log)) == 14


def test_a_different_point_at_a_recorded_index_is_refused(tmp_path, sphere):
    storage = InMemoryStorage()
    storage.open_run("r", {})
    BatchEvaluator(sphere(), storage=storage, run_name="r")([np.zeros(3), np.ones(3) * 0.5])
    replay = BatchEvaluator(sphere(), storage=storage, run_name="r")
    with pytest.raises(StorageError, match="not reproducible.*evaluation 1"):
        replay([np.zeros(3), np.ones(3) * 0.25])
    assert [r.point for r in storage.evaluations("r")] == [(0.0,) * 3, (0.5,) * 3]
    assert replay.index == 0


def test_an_error_in_a_batch_leaves_the_index_and_the_records_of_completed_points(sphere):
    storage = InMemoryStorage()
    storage.open_run("r", {})
    evaluator = BatchEvaluator(sphere(), storage=storage, run_name="r")
    with pytest.raises(Exception, match="3 values"):
        evaluator([np.zeros(3), np.zeros(2)])
    assert evaluator.index == 0
    assert len(evaluator([np.zeros(3)])) == 1 and evaluator.index == 1


def test_a_plain_process_pool_that_breaks_is_an_executor_error(tmp_path, sphere):
    killer = sphere(Scripted(kill_above=0.9))
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as executor:
        with pytest.raises(ExecutorError, match="make_executor"):
            BatchEvaluator(killer, executor)([np.full(3, 0.95)])


def test_configuration_errors(sphere):
    with pytest.raises(ConfigError, match="run_name"):
        BatchEvaluator(sphere(), storage=InMemoryStorage())
    with pytest.raises(StorageError, match="no run named"):
        BatchEvaluator(sphere(), storage=InMemoryStorage(), run_name="missing")
    with pytest.raises(ConfigError, match="submit"):
        BatchEvaluator(sphere(), executor=object())
    with make_executor(workers=1) as executor, pytest.raises(ConfigError, match="picklable"):
        BatchEvaluator(sphere(lambda x: 0.0), executor)


def test_serial_executor_runs_in_this_process(sphere):
    storage = InMemoryStorage()
    storage.open_run("r", {})
    with make_executor(workers=0) as executor:
        BatchEvaluator(sphere(lambda x: (0.0, [0.0])), executor, storage, "r")([np.zeros(3)])
    assert storage.evaluations("r")[0].worker.endswith(f":{os.getpid()}")
    assert storage.evaluations("r")[0].evaluation == Evaluation(0.0, (0.0,))


# --------------------------------------------------------------------------------------------- streaming


def test_streaming_resume_serves_recorded_points_and_runs_the_rest(
    tmp_path, sphere, batches, expected, read_calls, stream_all
):
    point_batches = batches(sizes=(4, 4, 4))
    calls_file = tmp_path / "calls.txt"
    storage = InMemoryStorage()
    storage.open_run("r", {})
    BatchEvaluator(sphere(), storage=storage, run_name="r")(list(point_batches[0]) + list(point_batches[1][:2]))
    counting = sphere(Scripted(calls_file=str(calls_file)))
    resumed = BatchEvaluator(counting, storage=storage, run_name="r")
    _, evaluations = stream_all(resumed, point_batches)
    assert evaluations == expected(sphere(), point_batches)
    assert (resumed.replayed, resumed.simulated) == (6, 6) and len(read_calls(calls_file)) == 6


def test_streaming_misuse_is_a_config_error(pool, sphere):
    evaluator = BatchEvaluator(sphere(), pool)
    with pytest.raises(ConfigError, match="nothing outstanding"):
        evaluator.collect()
    evaluator.start([np.zeros(3), np.full(3, 0.5)])
    with pytest.raises(ConfigError, match="outstanding: collect"):
        evaluator([np.zeros(3)])
    while evaluator.outstanding:
        evaluator.collect()
    assert evaluator.index == 2


def test_a_batch_interrupted_part_way_can_be_called_again(tmp_path, sphere, batches, expected):
    storage = InMemoryStorage()
    storage.open_run("r", {})
    (batch,) = batches(sizes=(5,))
    seen = []

    def interrupt_at_third(index, point, evaluation):
        seen.append(index)
        if len(seen) == 3:
            raise KeyboardInterrupt

    evaluator = BatchEvaluator(sphere(), storage=storage, run_name="r", on_result=interrupt_at_third)
    with pytest.raises(KeyboardInterrupt):
        evaluator(list(batch))
    assert evaluator.index == 0 and evaluator.outstanding == 0 and len(storage.evaluations("r")) == 3
    evaluator.on_result = None
    assert evaluator(list(batch)) == expected(sphere(), [batch])
    assert evaluator.index == 5 and evaluator.replayed == 3
