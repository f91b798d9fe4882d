"""BatchEvaluator: same evaluations on every executor, recording, resume, and workers that die.

The Dask side of these checks lives in ``test_executors.py``, beside the one local cluster it starts.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
import multiprocessing

import numpy as np
import pytest

from alliance import ConfigError, Evaluation, ExecutorError, Problem, StorageError
from alliance.harness import BatchEvaluator, InMemoryStorage, SQLiteStorage, make_executor
from alliance.harness._testing import Scripted, shifted_sphere

BOUNDS = [(-1.0, 1.0)] * 3
LIMITS = (2.0,)


def problem(function=shifted_sphere):
    return Problem(BOUNDS, function, LIMITS, name="sphere", version="1")


def batches(seed=0, sizes=(4, 1, 6, 3)):
    rng = np.random.default_rng(seed)
    # x[0] stays below 0.9 so that only the points a test marks can trigger Scripted's kill
    return [rng.uniform([-1, -1, -1], [0.8, 1, 1], size=(n, 3)) for n in sizes]


def run_all(evaluator, point_batches):
    out = []
    for batch in point_batches:
        out.extend(evaluator(list(batch)))
    return out


def expected(point_batches):
    p = problem()
    return [p.evaluate(x) for batch in point_batches for x in batch]


def calls(path):
    if not path.exists():
        return []
    return [tuple(float(v) for v in line.split()) for line in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def pool():
    with make_executor(workers=2) as executor:
        yield executor


def test_serial_and_process_pool_give_identical_evaluations_in_order(pool):
    point_batches = batches()
    serial = run_all(BatchEvaluator(problem()), point_batches)
    evaluator = BatchEvaluator(problem(), pool)
    parallel = run_all(evaluator, point_batches)
    assert serial == parallel == expected(point_batches)
    assert [e.seconds >= 0 for e in parallel] == [True] * 14
    assert (evaluator.index, evaluator.simulated, evaluator.replayed) == (14, 14, 0)


def test_every_evaluation_is_recorded_with_its_index_point_and_worker(pool, tmp_path):
    point_batches = batches()
    with SQLiteStorage(tmp_path / "runs.db") as storage:
        storage.open_run("r", {"seed": 0})
        seen = []
        evaluator = BatchEvaluator(problem(), pool, storage, "r", on_result=lambda i, x, e: seen.append((i, e)))
        results = run_all(evaluator, point_batches)
        records = storage.evaluations("r")
    assert [r.index for r in records] == list(range(14))
    flat = [x for batch in point_batches for x in batch]
    assert all(r.point == tuple(x) for r, x in zip(records, flat))
    assert [r.evaluation for r in records] == results
    assert {r.worker.rsplit(":", 1)[1] for r in records} - {str(os.getpid())} != set()  # ran in worker processes
    assert sorted(seen, key=lambda s: s[0]) == list(enumerate(results))


def test_resume_serves_recorded_evaluations_without_simulating_them(tmp_path):
    point_batches = batches()
    log = tmp_path / "calls.log"
    counting = problem(Scripted(calls_file=str(log)))
    storage = InMemoryStorage()
    storage.open_run("r", {"seed": 0})
    first = BatchEvaluator(counting, storage=storage, run_name="r")
    first(list(point_batches[0]))
    first(list(point_batches[1]))  # "killed" here: 5 evaluations recorded
    assert len(calls(log)) == 5

    resumed = BatchEvaluator(counting, storage=storage, run_name="r")
    results = run_all(resumed, point_batches)
    assert results == expected(point_batches)
    assert (resumed.replayed, resumed.simulated) == (5, 9)
    assert len(calls(log)) == 14  # no evaluation simulated twice
    assert len(set(calls(log))) == 14
    assert [r.index for r in storage.evaluations("r")] == list(range(14))


def test_resume_across_processes_with_a_pool(pool, tmp_path):
    point_batches = batches()
    log = tmp_path / "calls.log"
    counting = problem(Scripted(calls_file=str(log)))
    path = tmp_path / "runs.db"
    with SQLiteStorage(path) as storage:
        storage.open_run("r", {"seed": 0})
        BatchEvaluator(counting, pool, storage, "r")(list(point_batches[0]))
    with SQLiteStorage(path) as storage:
        storage.open_run("r", {"seed": 0})
        resumed = BatchEvaluator(counting, pool, storage, "r")
        assert resumed.recorded == 4
        assert run_all(resumed, point_batches) == expected(point_batches)
    assert (resumed.replayed, resumed.simulated) == (4, 10)
    assert len(calls(log)) == 14


def test_a_different_point_at_a_recorded_index_is_refused(tmp_path):
    storage = InMemoryStorage()
    storage.open_run("r", {})
    BatchEvaluator(problem(), storage=storage, run_name="r")([np.zeros(3), np.ones(3) * 0.5])
    replay = BatchEvaluator(problem(), storage=storage, run_name="r")
    with pytest.raises(StorageError, match="not reproducible.*evaluation 1"):
        replay([np.zeros(3), np.ones(3) * 0.25])
    assert [r.point for r in storage.evaluations("r")] == [(0.0,) * 3, (0.5,) * 3]
    assert replay.index == 0


def test_an_error_in_a_batch_leaves_the_index_and_the_records_of_completed_points():
    storage = InMemoryStorage()
    storage.open_run("r", {})
    evaluator = BatchEvaluator(problem(), storage=storage, run_name="r")
    with pytest.raises(Exception, match="3 values"):
        evaluator([np.zeros(3), np.zeros(2)])
    assert evaluator.index == 0
    assert len(evaluator([np.zeros(3)])) == 1 and evaluator.index == 1


def test_failures_of_the_function_are_evaluations_not_crashes(pool):
    results = BatchEvaluator(problem(Scripted(raise_above=0.5)), pool)([np.zeros(3), np.full(3, 0.75)])
    assert not results[0].failed
    assert results[1].failed and "ValueError" in results[1].message


def test_a_worker_killed_once_is_retried_and_the_run_goes_on(tmp_path):
    point_batches = batches(sizes=(6,))
    point_batches[0][2, 0] = 0.95  # this one kills its worker, the first time only
    log = tmp_path / "calls.log"
    killer = problem(Scripted(calls_file=str(log), kill_above=0.9, kill_once_marker=str(tmp_path / "killed"), sleep=0.05))
    storage = InMemoryStorage()
    storage.open_run("r", {})
    with make_executor(workers=2) as executor:
        evaluator = BatchEvaluator(killer, executor, storage, "r")
        results = run_all(evaluator, point_batches)
        assert executor.generation >= 1  # the broken pool was replaced
        after = evaluator([np.zeros(3)])  # and the new one works
    assert results == expected(point_batches)
    assert not any(e.failed for e in results + after)
    assert evaluator.lost_attempts >= 1
    assert calls(log).count(tuple(point_batches[0][2])) == 2
    assert len(storage.evaluations("r")) == 7


def test_a_worker_killed_twice_records_a_failed_evaluation(tmp_path):
    point_batches = batches(sizes=(6, 2))
    point_batches[0][3, 0] = 0.95  # this one kills every worker that runs it
    log = tmp_path / "calls.log"
    killer = problem(Scripted(calls_file=str(log), kill_above=0.9, sleep=0.05))
    storage = InMemoryStorage()
    storage.open_run("r", {})
    with make_executor(workers=2) as executor:
        results = run_all(BatchEvaluator(killer, executor, storage, "r"), point_batches)
    want = expected(point_batches)
    assert results[3].failed and results[3].message.startswith("worker died twice")
    assert results[3].objective == np.inf and results[3].resources == (np.inf,)
    assert results[:3] + results[4:] == want[:3] + want[4:]  # evaluations lost with the pool were redone
    assert calls(log).count(tuple(point_batches[0][3])) == 2
    records = storage.evaluations("r")
    assert [r.index for r in records] == list(range(8)) and records[3].failed


def test_a_plain_process_pool_that_breaks_is_an_executor_error(tmp_path):
    killer = problem(Scripted(kill_above=0.9))
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as executor:
        with pytest.raises(ExecutorError, match="make_executor"):
            BatchEvaluator(killer, executor)([np.full(3, 0.95)])


def test_configuration_errors():
    with pytest.raises(ConfigError, match="run_name"):
        BatchEvaluator(problem(), storage=InMemoryStorage())
    with pytest.raises(StorageError, match="no run named"):
        BatchEvaluator(problem(), storage=InMemoryStorage(), run_name="missing")
    with pytest.raises(ConfigError, match="submit"):
        BatchEvaluator(problem(), executor=object())
    with make_executor(workers=1) as executor, pytest.raises(ConfigError, match="picklable"):
        BatchEvaluator(problem(lambda x: 0.0), executor)


def test_serial_executor_runs_in_this_process():
    storage = InMemoryStorage()
    storage.open_run("r", {})
    with make_executor(workers=0) as executor:
        BatchEvaluator(problem(lambda x: (0.0, [0.0])), executor, storage, "r")([np.zeros(3)])
    assert storage.evaluations("r")[0].worker.endswith(f":{os.getpid()}")
    assert storage.evaluations("r")[0].evaluation == Evaluation(0.0, (0.0,))


# --------------------------------------------------------------------------------------------- streaming


def stream_all(evaluator, point_batches):
    """Start each batch as soon as the previous collect returned; collect everything, in order."""
    out_points, out = [], []
    pending = list(point_batches)
    while pending or evaluator.outstanding:
        if pending:
            evaluator.start(list(pending.pop(0)))
        points, evaluations = evaluator.collect()
        assert points, "collect returns at least the oldest outstanding point"
        out_points += points
        out += evaluations
    return out_points, out


def test_streaming_hands_back_the_oldest_points_first_on_any_executor(pool, tmp_path):
    point_batches = batches(sizes=(5, 2, 7, 1, 3))
    flat = [x for batch in point_batches for x in batch]
    for executor in (None, pool):
        with SQLiteStorage(tmp_path / f"{executor is None}.sqlite") as storage:
            storage.open_run("r", {})
            evaluator = BatchEvaluator(problem(), executor, storage, "r")
            points, evaluations = stream_all(evaluator, point_batches)
            assert all(np.array_equal(a, b) for a, b in zip(points, flat)) and len(points) == len(flat)
            assert evaluations == expected(point_batches)
            assert evaluator.index == len(flat) and evaluator.outstanding == 0
            assert [r.index for r in storage.evaluations("r")] == list(range(len(flat)))


def test_streaming_resume_serves_recorded_points_and_runs_the_rest(tmp_path):
    point_batches = batches(sizes=(4, 4, 4))
    calls_file = tmp_path / "calls.txt"
    storage = InMemoryStorage()
    storage.open_run("r", {})
    BatchEvaluator(problem(), storage=storage, run_name="r")(list(point_batches[0]) + list(point_batches[1][:2]))
    counting = problem(Scripted(calls_file=str(calls_file)))
    resumed = BatchEvaluator(counting, storage=storage, run_name="r")
    _, evaluations = stream_all(resumed, point_batches)
    assert evaluations == expected(point_batches)
    assert (resumed.replayed, resumed.simulated) == (6, 6) and len(calls(calls_file)) == 6


def test_streaming_misuse_is_a_config_error(pool):
    evaluator = BatchEvaluator(problem(), pool)
    with pytest.raises(ConfigError, match="nothing outstanding"):
        evaluator.collect()
    evaluator.start([np.zeros(3), np.full(3, 0.5)])
    with pytest.raises(ConfigError, match="outstanding: collect"):
        evaluator([np.zeros(3)])
    while evaluator.outstanding:
        evaluator.collect()
    assert evaluator.index == 2


def test_a_batch_interrupted_part_way_can_be_called_again(tmp_path):
    storage = InMemoryStorage()
    storage.open_run("r", {})
    (batch,) = batches(sizes=(5,))
    seen = []

    def interrupt_at_third(index, point, evaluation):
        seen.append(index)
        if len(seen) == 3:
            raise KeyboardInterrupt

    evaluator = BatchEvaluator(problem(), storage=storage, run_name="r", on_result=interrupt_at_third)
    with pytest.raises(KeyboardInterrupt):
        evaluator(list(batch))
    assert evaluator.index == 0 and evaluator.outstanding == 0 and len(storage.evaluations("r")) == 3
    evaluator.on_result = None
    assert evaluator(list(batch)) == expected([batch])
    assert evaluator.index == 5 and evaluator.replayed == 3
