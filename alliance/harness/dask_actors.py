"""Evaluations on a Dask cluster without a scheduler round trip each: one evaluation actor per worker.

A Dask *task* costs several milliseconds of CPU, spread over the client, the scheduler and the worker
(``benchmarks/dask_overhead.py`` measures it against a process pool and against this module; figures
in docs/research/parallel.md), which is as long as a short walking episode. So :class:`ActorDispatcher` does not
submit evaluations as tasks. Each worker holds one *actor* (a ``distributed`` actor: an object living on
a worker, whose methods the client calls without a task: straight to the worker when the client has
``direct_to_workers=True``, as a local cluster's has, else relayed by the scheduler), and the client
sends each evaluation to the actor of a worker with room for it.

What the scheduler did for tasks, the dispatcher does for evaluations:

- **Dispatch.** A worker of ``nthreads`` threads holds at most ``nthreads + 1`` evaluations: one waits
  on the worker while the others run, so that no thread waits for a round trip; the rest wait in the
  client, in submission order, for the first worker with room, a worker with an idle thread first. So at
  most one evaluation per worker can wait behind a long one while another worker has room; the next
  ones go where there is room. (Without that one, a worker would wait for a round trip after each
  evaluation.)
- **Threads.** On the worker, an evaluation runs in the worker's thread pool, not in its event loop, so
  the worker keeps answering heartbeats during a long episode.
- **Lost workers.** A worker that dies (its process is killed) drops its connection. Each evaluation it
  held fails with :class:`~alliance.errors.WorkerLost`, which the evaluation code retries once on another
  worker, as for a broken process pool (:mod:`alliance.harness.evaluator`). The worker is dropped.
- **Departed workers.** A worker the scheduler no longer knows (it died idle, or while another client
  used it, or a call to it waits for a reply that will not come) is dropped at the next look, and the
  evaluations it held fail with :class:`~alliance.errors.WorkerLost`, so that nothing waits for it.
- **New workers.** Workers that join (a worker restarted by its nanny, a new machine) are found by
  asking the scheduler every ``refresh`` seconds, every 0.2 s while no worker is known, and at once after
  a loss; each gets an actor.

Arguments and results travel pickled (``pickle``, or ``cloudpickle`` for what ``pickle`` refuses, such as
a lambda), so an object that cannot be sent fails its own future at ``submit`` time, not the dispatcher.

Example:
    >>> from distributed import Client, LocalCluster
    >>> with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
    ...     with Client(cluster) as client:
    ...         dispatcher = ActorDispatcher(client)
    ...         print(dispatcher.submit(pow, 2, 10).result())
    ...         dispatcher.close()
    1024
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import pickle
import threading
import traceback
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from alliance.errors import ConfigError, ExecutorError, WorkerLost

__all__ = ["ActorDispatcher"]

_log = logging.getLogger(__name__)


def _dumps(value: Any) -> bytes:
    try:
        return pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    except (pickle.PicklingError, TypeError, AttributeError):
        import cloudpickle

        return cloudpickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)


class _Evaluations:
    """The actor on each worker: runs the calls it is sent in the worker's thread pool."""

    async def call(self, payload: bytes) -> bytes:
        """Run ``fn(*args)`` for the pickled ``(fn, args)``; return pickled ``(True, result)`` or ``(False, error)``."""
        from distributed import get_worker

        worker = get_worker()

        def run() -> tuple[bool, Any]:
            try:
                fn, args = pickle.loads(payload)
                return True, fn(*args)
            except Exception as exc:
                # The traceback does not travel with a pickled exception; its text does, as a note.
                exc.add_note(f"raised on Dask worker {worker.address}:\n{traceback.format_exc().rstrip()}")
                return False, exc

        outcome = await asyncio.get_running_loop().run_in_executor(worker.executors["default"], run)
        try:
            return _dumps(outcome)
        except Exception as exc:
            return _dumps((False, TypeError(f"the result of an evaluation cannot be pickled: {exc}")))

    def address(self) -> str:
        """The address of the worker holding this actor."""
        from distributed import get_worker

        return get_worker().address


@dataclass(eq=False)
class _Slot:
    """A worker as the dispatcher sees it: its actor, how many evaluations it may hold, how many it holds."""

    address: str
    actor: Any
    creation: Any  # the actor's Dask future; while we hold it, the actor lives
    threads: int
    busy: int = 0

    @property
    def capacity(self) -> int:
        """Evaluations it may hold: one per thread, and one waiting for the first thread to free up."""
        return self.threads + 1

    def preference(self) -> tuple[bool, int]:
        """Sort key: a worker with an idle thread first, then the most room."""
        return self.busy < self.threads, self.capacity - self.busy


@dataclass(eq=False)
class _Call:
    payload: bytes
    future: concurrent.futures.Future
    slot: _Slot | None = None  # the worker it was sent to


class ActorDispatcher:
    """Sends evaluations to one actor per Dask worker; ``submit`` returns a ``concurrent.futures.Future``.

    Args:
        client: A connected ``distributed.Client``.
        refresh: Seconds between two looks for workers that joined.
        start_timeout: Seconds to wait for an actor to be created on a worker.

    Raises:
        ConfigError: If ``refresh`` is not positive.
    """

    def __init__(self, client: Any, *, refresh: float = 5.0, start_timeout: float = 30.0) -> None:
        if not refresh > 0:
            raise ConfigError(f"refresh must be > 0 seconds, got {refresh!r}")
        self.client = client
        self.refresh = float(refresh)
        self.start_timeout = float(start_timeout)
        self._lock = threading.Lock()
        self._slots: dict[str, _Slot] = {}
        self._queue: deque[_Call] = deque()
        self._running: dict[asyncio.Task, _Call] = {}  # holding the tasks also keeps them from being collected
        self._closed = False
        self._wake = threading.Event()
        self._discover()
        self._watcher = threading.Thread(target=self._watch, name="alliance-dask-workers", daemon=True)
        self._watcher.start()

    # ------------------------------------------------------------------ any thread

    @property
    def workers(self) -> int:
        """Number of workers that have an actor now."""
        with self._lock:
            return len(self._slots)

    @property
    def addresses(self) -> frozenset[str]:
        """The addresses of the workers that have an actor now."""
        with self._lock:
            return frozenset(self._slots)

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> concurrent.futures.Future:
        """Queue ``fn(*args)`` for the first worker with room; return its future.

        An ``fn`` or argument that cannot be pickled fails the returned future at once.
        """
        if self._closed:
            raise ExecutorError("the Dask dispatcher was closed")
        future: concurrent.futures.Future = concurrent.futures.Future()
        try:
            payload = _dumps((fn, args))
        except Exception as exc:
            future.set_exception(exc)
            return future
        self.client.loop.add_callback(self._enqueue, _Call(payload, future))
        return future

    def close(self) -> None:
        """Cancel the evaluations not yet sent, fail those running, stop looking for workers, release the actors."""
        if self._closed:
            return
        self._closed = True
        self._wake.set()
        self._watcher.join(timeout=10)
        with self._lock:
            slots, self._slots = list(self._slots.values()), {}
            queued, self._queue = list(self._queue), deque()
            running = list(self._running.values())
        for call in queued:
            call.future.cancel()
        for call in running:
            _settle(call.future, ExecutorError("the Dask dispatcher was closed while this evaluation ran"))
        for slot in slots:
            _release(slot.creation)

    # ------------------------------------------------------------------ the watcher thread

    def _watch(self) -> None:
        while not self._closed:
            with self._lock:
                empty = not self._slots
            self._wake.wait(0.2 if empty else self.refresh)  # woken at once after a loss, and by close()
            self._wake.clear()
            if self._closed:
                return
            try:
                self._discover()
            except Exception as exc:
                _log.debug("looking for Dask workers failed: %s", exc)

    def _discover(self) -> None:
        """Give an actor to every worker the scheduler knows that has none, and forget the workers it no
        longer knows (runs outside the event loop)."""
        # Bounded: a scheduler that stopped answering must not hang the run (nor the watcher for ever).
        identity = self.client.sync(self.client.scheduler.identity, n_workers=-1, callback_timeout=self.start_timeout)
        workers = identity["workers"]
        with self._lock:
            new = {address: info for address, info in workers.items() if address not in self._slots}
            # A worker that died idle (or while only another client used it) had no call of ours to
            # fail, and a call to an actor whose worker died may wait for a reply that never comes: a
            # worker the scheduler no longer knows is lost, and the calls it held fail.
            gone = [slot for address, slot in self._slots.items() if address not in workers]
        for slot in gone:
            self._lose(slot)
            self.client.loop.add_callback(self._abandon, slot)
        for address, info in new.items():
            if self._closed:
                return
            creation = self.client.submit(
                _Evaluations,
                actor=True,
                workers=[address],
                # Loose: if the worker dies, Dask re-creates the actor on another one, and a call waiting on
                # the dead worker then fails at once instead of waiting for it forever.
                allow_other_workers=True,
                pure=False,
                key=f"alliance-evaluations-{uuid.uuid4().hex}",
            )
            try:
                actor = creation.result(timeout=self.start_timeout)
                where = actor.address().result(timeout=self.start_timeout)
            except Exception as exc:
                _log.debug("no evaluation actor on %s: %s", address, exc)
                _release(creation)
                continue
            slot = _Slot(where, actor, creation, threads=max(1, int(info.get("nthreads", 1))))
            with self._lock:
                if self._closed or where in self._slots:
                    _release(creation)
                    continue
                self._slots[where] = slot
            self.client.loop.add_callback(self._dispatch)

    # ------------------------------------------------------------------ the event loop

    def _enqueue(self, call: _Call) -> None:
        with self._lock:
            queued = not self._closed
            if queued:
                self._queue.append(call)
        if not queued:  # submitted just before close()
            call.future.cancel()
            return
        self._dispatch()

    def _dispatch(self) -> None:
        """Send queued calls, oldest first, each to the best worker with room (:meth:`_Slot.preference`)."""
        while True:
            with self._lock:
                free = [slot for slot in self._slots.values() if slot.busy < slot.capacity]
                if not free:
                    return
                call = None
                while self._queue and call is None:
                    head = self._queue.popleft()
                    if head.future.set_running_or_notify_cancel():  # False: cancelled while queued
                        call = head
                if call is None:
                    return
                slot = max(free, key=_Slot.preference)
                slot.busy += 1
                call.slot = slot
                task = asyncio.get_running_loop().create_task(self._run(slot, call))
                self._running[task] = call
            task.add_done_callback(self._finished)

    def _finished(self, task: asyncio.Task) -> None:
        with self._lock:
            self._running.pop(task, None)

    async def _run(self, slot: _Slot, call: _Call) -> None:
        try:
            try:
                reply = await slot.actor.call(call.payload)
            except (OSError, RuntimeError) as exc:  # the connection dropped: the worker is gone
                self._lose(slot)
                _settle(call.future, WorkerLost(f"Dask worker {slot.address} was lost: {type(exc).__name__}: {exc}"))
                return
            except Exception as exc:
                _settle(call.future, exc)
                return
            try:
                ok, value = pickle.loads(reply)
            except Exception as exc:
                _settle(call.future, exc)
            else:
                _settle(call.future, value, ok)
        finally:
            with self._lock:
                slot.busy -= 1
            if not self._closed:
                self._dispatch()

    def _abandon(self, slot: _Slot) -> None:
        """Fail the calls still running on a lost worker with WorkerLost (in the event loop)."""
        with self._lock:
            stranded = [(task, call) for task, call in self._running.items() if call.slot is slot]
        for task, call in stranded:
            _settle(call.future, WorkerLost(f"Dask worker {slot.address} was lost: the scheduler no longer knows it"))
            task.cancel()

    def _lose(self, slot: _Slot) -> None:
        with self._lock:
            if self._slots.get(slot.address) is not slot:
                return  # lost already (another of its calls), or the dispatcher closed
            del self._slots[slot.address]
        _release(slot.creation)
        self._wake.set()


def _settle(future: concurrent.futures.Future, value: Any, ok: bool = False) -> None:
    """Set a result (``ok``) or an exception on ``future``, unless it is settled already (closed meanwhile)."""
    try:
        if ok:
            future.set_result(value)
        else:
            future.set_exception(value)
    except concurrent.futures.InvalidStateError:
        pass


def _release(creation: Any) -> None:
    try:
        creation.release()
    except Exception:
        pass
