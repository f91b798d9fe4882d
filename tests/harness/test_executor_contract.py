"""The executor contract, one suite run over every kind of executor (Optuna's storage tests, for executors).

Every kind: the serial executor, a process pool, a Dask local cluster, a client of a running Dask
scheduler, and the adapters of a plain ``ThreadPoolExecutor``, ``ProcessPoolExecutor`` and
``distributed.Client``. Each gives the evaluations of a serial run, in order, batch by batch and
streamed; resumes from the records without simulating anything twice; keeps an evaluation's own error
as a failed evaluation; and runs ``minimize(executor=...)`` to the result of ``minimize()``.

Every kind whose workers are other processes and that :func:`~alliance.harness.make_executor` builds
(process pool, Dask local, Dask remote) also survives dead workers: an evaluation whose worker died is
retried once, alone, and recorded as failed after a second death; the executor works on afterwards.
The serial executor has no worker but this process, and a plain pool cannot be restarted
(``test_evaluator.py`` checks that it says so), so they are not in that part.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

from alliance import minimize
from alliance.harness import (
    BatchEvaluator,
    DaskRemoteExecutor,
    InMemoryStorage,
    RecoverableExecutor,
    make_executor,
    recoverable,
)
from alliance.harness._testing import Scripted

ALL_KINDS = ["serial", "process", "dask-local", "dask-remote", "threads-plain", "processes-plain", "dask-client-plain"]
RECOVERABLE_KINDS = ["process", "dask-local", "dask-remote"]


@pytest.fixture(scope="module")
def dask_remote(dask_local):
    # the local cluster talks TLS with its own temporary credentials: a client joins it with them
    with DaskRemoteExecutor(dask_local.client.scheduler.address, security=dask_local.cluster.security) as executor:
        yield executor


@pytest.fixture(scope="module")
def plain_processes():
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as executor:
        yield executor


def _executor(request, kind):
    if kind == "serial":
        return make_executor(workers=0)
    if kind == "process":
        return request.getfixturevalue("pool")
    if kind == "dask-local":
        return request.getfixturevalue("dask_local")
    if kind == "dask-remote":
        return request.getfixturevalue("dask_remote")
    if kind == "threads-plain":
        return ThreadPoolExecutor(2)
    if kind == "processes-plain":
        return request.getfixturevalue("plain_processes")
    return request.getfixturevalue("dask_local").client  # a plain distributed.Client: Dask tasks


@pytest.fixture(params=ALL_KINDS)
def executor(request):
    """Every kind of executor in turn."""
    return _executor(request, request.param)


@pytest.fixture(params=RECOVERABLE_KINDS)
def recovering(request, healed):
    """Every kind of executor that survives dead workers; a Dask cluster is healed again afterwards."""
    executor = _executor(request, request.param)
    yield executor
    if request.param.startswith("dask"):  # both clients of the cluster see the workers as they are now
        both = request.getfixturevalue("dask_local"), request.getfixturevalue("dask_remote")
        assert healed(*both), "the Dask cluster did not get its two workers back"


# --------------------------------------------------------------------------------------------- every kind


def test_it_offers_the_recoverable_protocol(executor):
    adapted = recoverable(executor)
    assert isinstance(adapted, RecoverableExecutor)
    assert recoverable(adapted) is adapted
    assert isinstance(adapted.needs_pickling, bool) and adapted.generation == 0


def test_results_come_back_in_the_order_of_the_points(executor, sphere, storage, batches, run_all, expected):
    point_batches = batches()
    storage.open_run("r", {})
    evaluator = BatchEvaluator(sphere(), executor, storage, "r")
    results = run_all(evaluator, point_batches)
    assert results == expected(sphere(), point_batches)
    assert (evaluator.index, evaluator.simulated, evaluator.replayed) == (14, 14, 0)
    records = storage.evaluations("r")
    flat = [x for batch in point_batches for x in batch]
    assert [r.index for r in records] == list(range(14))
    assert all(r.point == tuple(x) for r, x in zip(records, flat))
    assert [r.evaluation for r in records] == results
    assert all(r.worker.count(":") == 1 for r in records)  # host:pid of whoever evaluated it


def test_streamed_points_come_back_oldest_first(executor, sphere, storage, batches, expected, stream_all):
    point_batches = batches(sizes=(5, 2, 7, 1, 3))
    flat = [x for batch in point_batches for x in batch]
    storage.open_run("r", {})
    evaluator = BatchEvaluator(sphere(), executor, storage, "r")
    points, evaluations = stream_all(evaluator, point_batches)
    assert len(points) == len(flat) and all(np.array_equal(a, b) for a, b in zip(points, flat))
    assert evaluations == expected(sphere(), point_batches)
    assert evaluator.index == len(flat) and evaluator.outstanding == 0
    assert [r.index for r in storage.evaluations("r")] == list(range(len(flat)))


def test_each_evaluation_says_how_long_it_took(executor, sphere, storage):
    storage.open_run("r", {})
    results = BatchEvaluator(sphere(Scripted(sleep=0.02)), executor, storage, "r")([np.zeros(3), np.full(3, 0.5)])
    assert all(e.seconds >= 0.02 for e in results)  # the evaluation's own wall time, sleep included
    assert [r.seconds for r in storage.evaluations("r")] == [e.seconds for e in results]


def test_resume_serves_the_records_and_simulates_only_the_rest(
    executor, sphere, storage, tmp_path, read_calls, batches, run_all, expected
):
    point_batches = batches()
    log = tmp_path / "calls.log"
    counting = sphere(Scripted(calls_file=str(log)))
    storage.open_run("r", {"seed": 0})
    BatchEvaluator(counting, executor, storage, "r")(list(point_batches[0]) + list(point_batches[1]))  # "killed" here
    assert len(read_calls(log)) == 5
    resumed = BatchEvaluator(counting, executor, storage, "r")
    assert resumed.recorded == 5
    assert run_all(resumed, point_batches) == expected(sphere(), point_batches)
    assert (resumed.replayed, resumed.simulated) == (5, 9)
    assert len(read_calls(log)) == 14 and len(set(read_calls(log))) == 14  # nothing simulated twice
    assert [r.index for r in storage.evaluations("r")] == list(range(14))


def test_an_evaluation_error_is_a_failed_evaluation_not_a_lost_worker(executor, sphere):
    evaluator = BatchEvaluator(sphere(Scripted(raise_above=0.5)), executor)
    results = evaluator([np.zeros(3), np.full(3, 0.75)])
    assert not results[0].failed
    assert results[1].failed and "ValueError" in results[1].message
    assert evaluator.lost_attempts == 0


@pytest.mark.parametrize(
    "method,options",
    [("alliance", {"batch": 4}), ("alliance", {"batch": 3, "schedule": "pipeline"}), ("random", {"batch": 7})],
)
def test_minimize_with_the_executor_gives_the_serial_result(executor, sphere, method, options):
    problem = sphere()
    assert minimize(problem, method, 40, 3, executor=executor, **options) == minimize(problem, method, 40, 3, **options)


# --------------------------------------------------------------------------------------------- dead workers


def test_a_worker_killed_once_is_retried_and_the_run_goes_on(
    recovering, sphere, tmp_path, read_calls, batches, run_all, expected
):
    point_batches = batches(sizes=(6,))
    point_batches[0][2, 0] = 0.95  # this one kills its worker, the first time only
    log = tmp_path / "calls.log"
    killer = sphere(
        Scripted(calls_file=str(log), kill_above=0.9, kill_once_marker=str(tmp_path / "killed"), sleep=0.05)
    )
    storage = InMemoryStorage()
    storage.open_run("r", {})
    evaluator = BatchEvaluator(killer, recovering, storage, "r")
    generation = recovering.generation
    results = run_all(evaluator, point_batches)
    after = evaluator([np.zeros(3)])  # and the executor works on
    assert results == expected(sphere(), point_batches)
    assert not any(e.failed for e in results + after)
    assert evaluator.lost_attempts >= 1
    assert read_calls(log).count(tuple(point_batches[0][2])) == 2
    assert len(storage.evaluations("r")) == 7
    if recovering.kind == "process":
        assert recovering.generation > generation  # the broken pool was replaced


def test_a_worker_killed_twice_records_a_failed_evaluation(
    recovering, sphere, tmp_path, read_calls, batches, run_all, expected
):
    point_batches = batches(sizes=(6, 2))
    point_batches[0][3, 0] = 0.95  # this one kills every worker that runs it
    log = tmp_path / "calls.log"
    killer = sphere(Scripted(calls_file=str(log), kill_above=0.9, sleep=0.05))
    storage = InMemoryStorage()
    storage.open_run("r", {})
    evaluator = BatchEvaluator(killer, recovering, storage, "r")
    results = run_all(evaluator, point_batches)
    want = expected(sphere(), point_batches)
    assert results[3].failed and results[3].message.startswith("worker died twice")
    assert results[3].objective == np.inf and results[3].resources == (np.inf,)
    assert results[:3] + results[4:] == want[:3] + want[4:]  # evaluations lost with their worker were redone
    assert read_calls(log).count(tuple(point_batches[0][3])) == 2
    records = storage.evaluations("r")
    assert [r.index for r in records] == list(range(8)) and records[3].failed
    later = batches(seed=6, sizes=(2,))
    assert run_all(evaluator, later) == expected(sphere(), later)  # the executor works on
