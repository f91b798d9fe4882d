"""Executors: building them from command-line values, the process pool, and a Dask local cluster.

One local cluster serves every Dask check (it takes seconds to start), including BatchEvaluator's.
"""

from __future__ import annotations

import os
import socket
from concurrent.futures import Future

import numpy as np
import pytest

from alliance import ConfigError, ExecutorError, Problem
from alliance.harness import (
    BatchEvaluator,
    InMemoryStorage,
    SerialExecutor,
    available_cores,
    make_executor,
    parse_dask_address,
)
from alliance.harness._testing import Scripted, shifted_sphere

BOUNDS = [(-1.0, 1.0)] * 3


def problem(function=shifted_sphere):
    return Problem(BOUNDS, function, (2.0,), name="sphere", version="1")


def points(n, seed=0):
    return list(np.random.default_rng(seed).uniform([-1, -1, -1], [0.8, 1, 1], size=(n, 3)))


def calls(path):
    return [tuple(float(v) for v in line.split()) for line in path.read_text().splitlines()] if path.exists() else []


# --------------------------------------------------------------------------------------------- building


@pytest.mark.parametrize(
    "spec", ["local:0", "local:-1", "local:x", "foo", "", "tcp://", "tcp://host", "tcp://h:0", "tcp://h:99999", "http://h:1"]
)
def test_malformed_dask_addresses_are_config_errors(spec):
    with pytest.raises(ConfigError, match="local:N|1-65535|at least 1"):
        make_executor(dask=spec)


def test_dask_addresses_parse():
    assert parse_dask_address("local:3") == ("local", 3)
    assert parse_dask_address("tcp://10.0.0.5:8786") == ("tcp", "tcp://10.0.0.5:8786")
    assert parse_dask_address("tcp://scheduler.cluster:8786") == ("tcp", "tcp://scheduler.cluster:8786")


@pytest.mark.parametrize("workers", [-1, 1.5, "2", True])
def test_bad_worker_counts_are_config_errors(workers):
    with pytest.raises(ConfigError, match="workers"):
        make_executor(workers=workers)


def test_workers_and_dask_together_are_refused():
    with pytest.raises(ConfigError, match="not both"):
        make_executor(workers=2, dask="local:2")


def test_a_dask_scheduler_that_does_not_answer_is_an_executor_error():
    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    with pytest.raises(ExecutorError, match=f"no Dask scheduler answered at tcp://127.0.0.1:{port}"):
        make_executor(dask=f"tcp://127.0.0.1:{port}", connect_timeout=0.5)


def test_serial_executor_returns_done_futures_holding_results_or_errors():
    executor = SerialExecutor()
    future = executor.submit(divmod, 7, 2)
    assert isinstance(future, Future) and future.done() and future.result() == (3, 1)
    failed = executor.submit(divmod, 1, 0)
    assert failed.done() and isinstance(failed.exception(), ZeroDivisionError)
    with make_executor(workers=0) as managed:
        assert managed.kind == "serial" and managed.in_process
        assert "serial" in managed.description
        assert managed.submit(os.getpid).result() == os.getpid()


def test_the_default_pool_has_one_worker_per_core_and_runs_elsewhere():
    with make_executor() as executor:
        assert executor.kind == "process" and executor.workers == available_cores()
        assert f"{available_cores()} worker" in executor.description
        assert executor.submit(os.getpid).result() != os.getpid()
    with make_executor(workers=1) as executor:
        assert executor.workers == 1 and "1 worker process " in executor.description


def test_restart_replaces_a_broken_pool():
    with make_executor(workers=1) as executor:
        doomed = executor.submit(Scripted(kill_above=0.0), np.ones(3))
        with pytest.raises(Exception) as info:
            doomed.result()
        assert executor.attempts_lost(info.value) == 1
        executor.restart()
        assert executor.generation == 1
        assert executor.submit(shifted_sphere, np.zeros(3)).result() == shifted_sphere(np.zeros(3))
    with pytest.raises(ExecutorError, match="shut down"):
        executor.submit(os.getpid)


# --------------------------------------------------------------------------------------------- Dask


@pytest.fixture(scope="module")
def dask_local():
    with make_executor(dask="local:2") as executor:
        yield executor


def test_the_local_cluster_listens_on_loopback_only(dask_local):
    assert dask_local.kind == "dask" and dask_local.workers == 2
    assert "Dask local cluster: 2 worker processes" in dask_local.description
    info = dask_local.client.scheduler_info(n_workers=-1)
    assert info["address"].startswith("tcp://127.0.0.1:")
    assert len(info["workers"]) == 2
    assert all(address.startswith("tcp://127.0.0.1:") for address in info["workers"])
    assert all(w["nthreads"] == 1 for w in info["workers"].values())
    # no dashboard; the scheduler's HTTP endpoints (health, metrics) listen on loopback too
    assert dask_local.cluster.scheduler.http_server.address == "127.0.0.1"


def test_dask_gives_the_same_evaluations_as_serial(dask_local):
    # (serial against a process pool: test_evaluator.py)
    batches = [points(5, seed=1), points(3, seed=2)]
    serial = BatchEvaluator(problem())
    on_dask = BatchEvaluator(problem(), dask_local)
    want = [e for b in batches for e in serial(b)]
    assert [e for b in batches for e in on_dask(b)] == want
    assert (on_dask.index, on_dask.simulated) == (8, 8)


def test_joining_a_running_scheduler(dask_local):
    address = dask_local.client.scheduler.address
    with make_executor(dask=address) as remote:
        assert remote.kind == "dask" and remote.workers == 2
        assert address in remote.description
        batch = points(4, seed=3)
        assert BatchEvaluator(problem(), remote)(batch) == BatchEvaluator(problem())(batch)
        from distributed import KilledWorker

        killed = KilledWorker("task", "worker", 1)
        assert remote.attempts_lost(killed) == 1  # we retry: the scheduler's own limit is unknown
    assert dask_local.attempts_lost(killed) == 1  # the scheduler does not retry: we do, alone


def test_a_dask_worker_killed_once_is_retried(dask_local, tmp_path):
    batch = points(4, seed=4)
    batch[1][0] = 0.95
    log = tmp_path / "calls.log"
    killer = problem(Scripted(calls_file=str(log), kill_above=0.9, kill_once_marker=str(tmp_path / "killed")))
    storage = InMemoryStorage()
    storage.open_run("r", {})
    results = BatchEvaluator(killer, dask_local, storage, "r")(batch)
    assert results == BatchEvaluator(problem())(batch)
    assert calls(log).count(tuple(batch[1])) == 2
    assert len(storage.evaluations("r")) == 4


def test_a_dask_worker_killed_twice_records_a_failed_evaluation(dask_local, tmp_path):
    batch = points(4, seed=5)
    batch[2][0] = 0.95
    log = tmp_path / "calls.log"
    killer = problem(Scripted(calls_file=str(log), kill_above=0.9))
    storage = InMemoryStorage()
    storage.open_run("r", {})
    evaluator = BatchEvaluator(killer, dask_local, storage, "r")
    results = evaluator(batch)
    want = BatchEvaluator(problem())(batch)
    assert results[2].failed and results[2].message.startswith("worker died twice")
    assert results[:2] + results[3:] == want[:2] + want[3:]
    assert calls(log).count(tuple(batch[2])) == 2
    assert [r.index for r in storage.evaluations("r")] == [0, 1, 2, 3]
    # the cluster heals: later evaluations run as usual
    assert evaluator(points(2, seed=6)) == BatchEvaluator(problem())(points(2, seed=6))
