"""Executors: building each kind from command-line values, and what is particular to each kind.

What every kind must do (results in order, resume, dead workers, ``minimize(executor=...)``) is one
suite run over every kind: ``test_executor_contract.py``. The session's one local Dask cluster comes
from ``conftest.py``.
"""

from __future__ import annotations

import os
import socket
import threading
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool

import numpy as np
import pytest

from alliance import ConfigError, ExecutorError
from alliance.harness import (
    DaskLocalExecutor,
    DaskRemoteExecutor,
    ProcessPool,
    SerialExecutor,
    available_cores,
    make_executor,
    parse_dask_address,
)
from alliance.harness._testing import Scripted, shifted_sphere

# --------------------------------------------------------------------------------------------- building


@pytest.mark.parametrize(
    "spec",
    ["local:0", "local:-1", "local:x", "foo", "", "tcp://", "tcp://host", "tcp://h:0", "tcp://h:99999", "http://h:1"],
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
        assert isinstance(managed, SerialExecutor) and managed.kind == "serial" and managed.in_process
        assert "serial" in managed.description
        assert managed.submit(os.getpid).result() == os.getpid()


def test_the_default_pool_has_one_worker_per_core_and_runs_elsewhere():
    with make_executor() as executor:
        assert (
            isinstance(executor, ProcessPool) and executor.kind == "process" and executor.workers == available_cores()
        )
        assert f"{available_cores()} worker" in executor.description
        assert executor.submit(os.getpid).result() != os.getpid()
    with make_executor(workers=1) as executor:
        assert executor.workers == 1 and "1 worker process " in executor.description


def test_restart_replaces_a_broken_pool():
    with make_executor(workers=1) as executor:
        doomed = executor.submit(Scripted(kill_above=0.0), np.ones(3))
        with pytest.raises(BrokenProcessPool) as info:
            doomed.result()
        assert executor.attempts_lost(info.value) == 1
        executor.restart()
        assert executor.generation == 1
        assert executor.submit(shifted_sphere, np.zeros(3)).result() == shifted_sphere(np.zeros(3))
    with pytest.raises(ExecutorError, match="shut down"):
        executor.submit(os.getpid)


def test_concurrent_restarts_of_one_broken_pool_replace_it_once():
    # runs sharing a pool (experiment arms in threads) all see the same break and all ask for a restart
    with make_executor(workers=1) as executor:
        with pytest.raises(BrokenProcessPool) as info:
            executor.submit(Scripted(kill_above=0.0), np.ones(3)).result()
        assert executor.attempts_lost(info.value) == 1
        start = threading.Barrier(8)

        def restart():
            start.wait()
            executor.restart()

        threads = [threading.Thread(target=restart) for _ in range(8)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(60)
        assert executor.generation == 1, "the broken pool was replaced more than once (or never)"
        futures = [executor.submit(shifted_sphere, np.zeros(3)) for _ in range(4)]
        assert [f.result(timeout=60) for f in futures] == [shifted_sphere(np.zeros(3))] * 4
        executor.restart()  # a healthy pool is left as it is
        assert executor.generation == 1


# --------------------------------------------------------------------------------------------- Dask


def test_the_local_cluster_listens_on_loopback_only(dask_local):
    assert isinstance(dask_local, DaskLocalExecutor) and dask_local.kind == "dask" and dask_local.workers == 2
    assert "Dask local cluster: 2 worker processes" in dask_local.description
    info = dask_local.client.scheduler_info(n_workers=-1)
    assert info["address"].startswith("tls://127.0.0.1:")  # TLS: see tests/robustness/test_dask_security.py
    assert len(info["workers"]) == 2
    assert all(address.startswith("tls://127.0.0.1:") for address in info["workers"])
    assert all(w["nthreads"] == 1 for w in info["workers"].values())


def test_joining_a_running_scheduler(dask_local):
    # (its evaluations, resume and dead workers: test_executor_contract.py)
    address = dask_local.client.scheduler.address
    with DaskRemoteExecutor(address, security=dask_local.cluster.security) as remote:
        assert isinstance(remote, DaskRemoteExecutor) and remote.kind == "dask" and remote.workers == 2
        assert address in remote.description
        assert remote.cluster is None and remote.submit(pow, 2, 10).result(timeout=30) == 1024
        from distributed import KilledWorker

        killed = KilledWorker("task", "worker", 1)
        assert remote.attempts_lost(killed) == 1  # we retry: the scheduler's own limit is unknown
    assert dask_local.attempts_lost(killed) == 1  # the scheduler does not retry: we do, alone


def test_a_process_started_while_sigint_is_blocked_starts_with_it_blocked_and_the_ctrl_c_is_not_lost():
    import signal
    import subprocess
    import sys
    import time

    from alliance.harness.executors import _sigint_blocked

    status = "print(open('/proc/self/status').read().split('SigBlk:')[1].split()[0])"
    # Python's own Ctrl-C handler, also when the tests run as a background job (which inherits SIGINT ignored)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            with _sigint_blocked():
                child = subprocess.Popen([sys.executable, "-c", status], stdout=subprocess.PIPE, text=True)
                os.kill(os.getpid(), signal.SIGINT)  # taken by another thread at once, or by this one after
            for _ in range(200):
                time.sleep(0.01)
            pytest.fail("the Ctrl-C was lost")  # pragma: no cover
    finally:
        signal.signal(signal.SIGINT, previous)
    blocked = int(child.communicate(timeout=30)[0], 16)
    assert blocked & (1 << (signal.SIGINT - 1))  # the child started with SIGINT blocked, as pool workers do


def test_a_local_dask_worker_drops_only_the_heartbeat_its_own_closing_cuts_short(dask_local):
    """On each worker of a real local cluster (the executor registers the plugin): a running worker's failed
    heartbeat is still logged; once it is closing, that one error is dropped and no other."""

    def check(dask_worker):
        import logging

        from distributed.core import Status

        from alliance.harness._dask_plugins import QuietWorkerClose

        logger = logging.getLogger("distributed.worker")

        def kept(message):
            return bool(logger.filter(logger.makeRecord(logger.name, logging.ERROR, __file__, 0, message, (), None)))

        heartbeat = "Failed to communicate with scheduler during heartbeat."
        seen = {"registered": QuietWorkerClose.name in dask_worker.plugins, "running": kept(heartbeat)}
        # The status is set under the property, which would tell the scheduler; nothing else on this worker
        # runs meanwhile, since this function holds its event loop.
        running, dask_worker._status = dask_worker._status, Status.closing
        try:
            seen["closing"] = kept(heartbeat)
            seen["other"] = kept("Unexpected exception during heartbeat. Closing worker.")
        finally:
            dask_worker._status = running
        seen["again"] = kept(heartbeat)
        return seen

    answers = dask_local.client.run(check)
    assert len(answers) == 2
    for address, seen in answers.items():
        assert seen == {"registered": True, "running": True, "closing": False, "other": True, "again": True}, address
