"""The local process pool: :class:`ProcessPool`, a ``ProcessPoolExecutor`` replaced by a fresh one when a worker
dies, whose workers ignore Ctrl-C and end themselves when their driver is gone."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from alliance.errors import ConfigError
from alliance.harness.executors._host import _check_worker_limit
from alliance.harness.executors._managed import ManagedExecutor
from alliance.harness.executors._signals import _sigint_blocked
from alliance.harness.executors._timeouts import mark_pool_worker
from alliance.harness.executors._watchdog import watch_driver

__all__ = ["ProcessPool"]


class ProcessPool(ManagedExecutor):
    """A ``concurrent.futures.ProcessPoolExecutor`` that is replaced by a fresh one when a worker dies.

    A broken pool loses every evaluation it holds, so it is fed a little more than one evaluation per
    worker (:attr:`max_in_flight` is twice the number of workers). Workers ignore Ctrl-C: it is the
    driving process's to handle. Each worker watches its driver (every :data:`ORPHAN_POLL_INTERVAL`
    seconds) and exits when the driver is gone, killed with SIGKILL included; nothing else would end it,
    since a worker holds both ends of the pipe it takes its work from. Multiprocessing's resource tracker
    then exits too: it lives until the last process holding its pipe, the workers, has ended.

    One pool may serve several runs at once (threads of one process): :meth:`restart` replaces a broken
    pool once, however many runs saw it break.

    Args:
        workers: Number of worker processes, from 1 to :func:`max_workers`.
        start_method: Multiprocessing start method (``"spawn"``, ``"forkserver"``, ...).
        eval_timeout: Seconds an evaluation may run (see :class:`ManagedExecutor`); None for no limit.

    Raises:
        ConfigError: On a bad worker count or time limit, or an unknown start method.
    """

    kind = "process"
    _hard_stop = True

    def __init__(self, workers: int, start_method: str = "spawn", eval_timeout: float | None = None) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError(f"a process pool needs an integer >= 1 of workers, got {workers!r}")
        _check_worker_limit(workers, "worker processes")
        methods = multiprocessing.get_all_start_methods()
        if start_method not in methods:
            raise ConfigError(f"start_method must be one of {', '.join(methods)} here, got {start_method!r}")
        plural = "es" if workers != 1 else ""
        super().__init__(workers, f"process pool: {workers} worker process{plural} ({start_method})", eval_timeout)
        self.start_method = start_method
        self.max_in_flight = 2 * workers
        self._lock = threading.Lock()  # one restart at a time, and none during shutdown
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context(self.start_method),
            initializer=_init_pool_worker,
            initargs=(os.getpid(),),
        )

    def _submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        while True:
            pool = self._pool
            try:
                if len(getattr(pool, "_processes", None) or ()) < self.workers:
                    # This submit may start a worker (the pool starts them on demand): with SIGINT blocked in
                    # this thread meanwhile, the worker starts with it blocked (the mask is inherited across
                    # fork and exec), so that Ctrl-C during its start-up (its imports, before the initializer
                    # runs) cannot print a KeyboardInterrupt traceback from it. Blocked, not ignored: a Ctrl-C
                    # in that moment is delivered to the driver right after, not lost.
                    with _sigint_blocked():
                        return pool.submit(fn, *args, **kwargs)
                return pool.submit(fn, *args, **kwargs)
            except BrokenProcessPool:
                raise
            except RuntimeError:  # "cannot schedule new futures after shutdown"
                if pool is self._pool or self._closed:
                    raise
                # replaced by another thread's restart meanwhile: submit to the new pool

    def restart(self) -> None:
        """Replace a broken pool by a fresh one (a new :attr:`generation`).

        Thread-safe, and once per broken pool: a caller that comes after another thread replaced it (both
        saw the same pool break) finds the new pool healthy and leaves it.
        """
        with self._lock:
            if self._closed or not getattr(self._pool, "_broken", True):
                return
            old = self._pool
            self._pool = self._new_pool()
            self.generation += 1
        old.shutdown(wait=False, cancel_futures=True)

    def _close(self, wait: bool) -> None:
        """Shut the pool down; without ``wait`` (the driver was interrupted) end its workers rather than wait.

        A worker still starting (spawn: unpickling its queues) when the driver releases the queues' semaphores
        would die on a missing semaphore with a traceback on the terminal, and a worker waiting for work can
        keep the pool's manager joining it for ever. So the pool is first closed to new work (no submit can
        start another worker after that), then every worker is sent SIGTERM, which a worker does not handle:
        it dies silently, starting, idle or busy, and the manager and the workers are joined.
        """
        with self._lock:
            pool = self._pool
        if wait:
            pool.shutdown(wait=True, cancel_futures=True)
            return
        processes = getattr(pool, "_processes", None) or {}  # the pool's own dict: complete once shut down
        manager = getattr(pool, "_executor_manager_thread", None)
        pool.shutdown(wait=False, cancel_futures=True)
        workers = list(processes.values())
        for process in workers:
            _end(process, "terminate")
        if manager is not None:
            manager.join(timeout=5.0)
        for process in workers:
            try:
                process.join(timeout=1.0)
            except (OSError, ValueError, AssertionError):
                pass
            if process.is_alive():
                _end(process, "kill")


def _end(process: Any, how: str) -> None:
    """``process.terminate()`` or ``.kill()``, for a process that may be gone already."""
    try:
        getattr(process, how)()
    except (OSError, ValueError, AttributeError):
        pass


def _init_pool_worker(driver: int) -> None:
    """Initializer of pool workers: ignore Ctrl-C, and exit when the driving process ``driver`` is gone.

    A terminal delivers Ctrl-C (SIGINT) to the whole foreground process group, workers included. A worker
    that took it would die with a ``KeyboardInterrupt`` traceback (one per idle worker) and break the pool
    while the driver is still recording; ignoring it lets the driver stop cleanly, shut the pool down and
    report how to resume.

    A driver killed with SIGKILL shuts nothing down, and a worker waiting for work would wait for ever
    (it holds both ends of its work pipe, so it never reads an end of file). A daemon thread looks at its
    parent every :data:`ORPHAN_POLL_INTERVAL` seconds and ends the process once the parent has changed
    (the worker was re-parented) or the driver no longer exists. (Not ``PR_SET_PDEATHSIG``: it fires when
    the *thread* that started the worker ends, and pools are restarted from any thread.)
    """
    mark_pool_worker()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked while it started (a pending one is dropped)
    watch_driver(driver)
