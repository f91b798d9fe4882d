"""The Dask dispatcher: evaluations sent to one actor per worker, errors, cancellation, lost and new workers.

The session's local cluster of two single-threaded worker processes (``conftest.py``) serves the module
(what every executor must do, Dask's included, is ``test_executor_contract.py``). The test that kills a
worker waits for the cluster to heal, so that it leaves the cluster as it found it.
"""

from __future__ import annotations

import os
import threading
import time

import pytest

from alliance import ConfigError, ExecutorError, WorkerLost
from alliance.harness._testing import pid_after
from alliance.harness.dask_actors import ActorDispatcher


@pytest.fixture
def cluster(dask_local):
    return dask_local


@pytest.fixture
def dispatcher(cluster):
    dispatcher = ActorDispatcher(cluster.client, refresh=0.5)
    yield dispatcher
    dispatcher.close()


def test_every_worker_gets_an_actor_and_calls_run_on_the_workers(dispatcher):
    assert dispatcher.workers == 2
    futures = [dispatcher.submit(pid_after, 0.05) for _ in range(8)]
    pids = {future.result(timeout=30) for future in futures}
    assert os.getpid() not in pids and len(pids) == 2
    assert dispatcher.submit(lambda x: x + 1, 41).result(timeout=30) == 42  # what pickle refuses, cloudpickle sends


def test_an_evaluation_error_is_its_own_and_keeps_the_worker(dispatcher, cluster):
    with pytest.raises(ZeroDivisionError) as info:
        dispatcher.submit(divmod, 1, 0).result(timeout=30)
    assert "raised on Dask worker tls://127.0.0.1:" in info.value.__notes__[0]  # where, with its traceback
    failed = dispatcher.submit(pid_after, 0.0, None, False, "disk full")
    with pytest.raises(OSError, match="disk full") as info:
        failed.result(timeout=30)
    assert not isinstance(info.value, WorkerLost) and cluster.attempts_lost(info.value) == 0
    assert dispatcher.workers == 2


def test_what_cannot_be_pickled_fails_its_own_future_at_once(dispatcher):
    future = dispatcher.submit(pow, threading.Lock(), 2)
    assert future.done() and future.exception() is not None
    assert dispatcher.submit(pow, 2, 10).result(timeout=30) == 1024


def _gated():
    """A call for the workers, ``gated(folder, key, go)``: it creates ``folder/key.started``, then waits until
    ``folder/go`` exists (at most two minutes) and returns its process id, so that a test, not a clock, says
    when each call ends. (Made here, not at module level, so that it travels by value to the workers.)"""

    def gated(folder, key, go):
        import os
        from pathlib import Path

        Path(folder, f"{key}.started").touch()
        deadline = time.monotonic() + 120
        while not Path(folder, go).exists():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{key} was never let go")
            time.sleep(0.005)
        return os.getpid()

    return gated


def test_a_worker_holds_one_evaluation_waiting_and_the_rest_go_where_there_is_room(dispatcher, tmp_path, wait_for):
    # Both workers busy with a held call; of eight short calls, one waits on each worker and the rest here.
    # Once the second held call ends, the short ones run on its worker as it has room; only the one waiting
    # on the worker of the first held call stays behind it, and runs there when that call ends.
    gated, folder = _gated(), str(tmp_path)
    try:
        first = dispatcher.submit(gated, folder, "first", "first.go")
        second = dispatcher.submit(gated, folder, "second", "second.go")
        assert wait_for(lambda: (tmp_path / "first.started").exists() and (tmp_path / "second.started").exists())
        short = [dispatcher.submit(pid_after, 0.0) for _ in range(8)]
        (tmp_path / "second.go").touch()
        second_pid = second.result(timeout=60)
        assert wait_for(lambda: sum(f.done() for f in short) == 7), "seven short calls go where there is room"
        behind = [f for f in short if not f.done()]
        assert len(behind) == 1 and not first.done(), "one waits on the busy worker, behind its call"
        assert {f.result(timeout=0) for f in short if f.done()} == {second_pid}
    finally:
        (tmp_path / "first.go").touch()
        (tmp_path / "second.go").touch()
    first_pid = first.result(timeout=60)
    assert first_pid != second_pid and behind[0].result(timeout=60) == first_pid


def test_cancelled_calls_that_were_still_queued_never_run(dispatcher, tmp_path, wait_for):
    gated, folder = _gated(), str(tmp_path)
    try:
        futures = [dispatcher.submit(gated, folder, f"call{i}", "go") for i in range(10)]
        # two run, one on each worker, and two wait on them: four are sent, the other six wait here
        assert wait_for(lambda: len(list(tmp_path.glob("*.started"))) == 2 and sum(f.running() for f in futures) == 4)
        cancelled = [f for f in futures if f.cancel()]
        assert len(cancelled) == 6 and not any(f.cancelled() for f in futures if f not in cancelled)
    finally:
        (tmp_path / "go").touch()
    sent = [f"call{i}" for i, f in enumerate(futures) if f not in cancelled]
    assert all(isinstance(f.result(timeout=60), int) for f in futures if f not in cancelled)
    # a call still queued would run before later ones: two more calls, one a worker, done, and still none of
    # the cancelled ones has started
    assert all(
        isinstance(f.result(timeout=60), int)
        for f in [dispatcher.submit(gated, folder, f"last{i}", "go") for i in range(2)]
    )
    started = sorted(path.name.removesuffix(".started") for path in tmp_path.glob("*.started"))
    assert started == sorted([*sent, "last0", "last1"])


def test_a_killed_worker_fails_its_calls_with_worker_lost_and_its_successor_is_used(dispatcher, cluster, wait_for):
    before = {f.result(timeout=30) for f in [dispatcher.submit(pid_after, 0.05) for _ in range(6)]}
    doomed = dispatcher.submit(pid_after, 0.2, None, True)
    with pytest.raises(WorkerLost, match="was lost") as info:
        doomed.result(timeout=60)
    assert cluster.attempts_lost(info.value) == 1
    assert dispatcher.submit(pid_after, 0.0).result(timeout=60) in before  # the survivor works on
    # the nanny restarts the worker; the dispatcher finds it and sends it work
    assert wait_for(lambda: dispatcher.workers == 2)
    assert wait_for(lambda: len(cluster.client.scheduler_info(n_workers=-1)["workers"]) == 2)
    after = {f.result(timeout=30) for f in [dispatcher.submit(pid_after, 0.05) for _ in range(8)]}
    assert len(after) == 2 and after != before


def test_a_closed_dispatcher_refuses_work(cluster, tmp_path, wait_for):
    dispatcher = ActorDispatcher(cluster.client)
    gated, folder = _gated(), str(tmp_path)
    try:
        queued = [dispatcher.submit(gated, folder, f"call{i}", "go") for i in range(8)]
        # two run, one on each worker, and two wait on them (one each): sent, so running for their futures
        assert wait_for(lambda: len(list(tmp_path.glob("*.started"))) == 2 and sum(f.running() for f in queued) == 4)
        dispatcher.close()
    finally:
        (tmp_path / "go").touch()
    # nothing is left hanging: the four still queued here are cancelled, the four sent to the workers fail
    assert all(f.done() for f in queued)
    assert sum(f.cancelled() for f in queued) == 4
    running = [f for f in queued if not f.cancelled()]
    assert len(running) == 4 and all(isinstance(f.exception(), ExecutorError) for f in running)
    with pytest.raises(ExecutorError, match="closed"):
        dispatcher.submit(pow, 2, 2)
    with pytest.raises(ConfigError, match="refresh"):
        ActorDispatcher(cluster.client, refresh=0)
