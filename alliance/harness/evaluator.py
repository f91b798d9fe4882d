"""Batch evaluation through an executor, with every result recorded as it completes and served on resume.

A :class:`BatchEvaluator` is called with consecutive batches of points, in the order the optimizer asked
for them, and numbers them ``0, 1, 2, ...`` across batches (the *index*). For each point:

1. If the storage holds a record at that index, the recorded point must equal the point (else the run is
   not reproducible: :class:`~alliance.errors.StorageError`) and the recorded evaluation is served
   without evaluating anything (counted in :attr:`BatchEvaluator.replayed`).
2. Otherwise ``problem.evaluate(point)`` is submitted to the executor (counted in
   :attr:`BatchEvaluator.simulated`). Results are collected as they complete, each recorded at once in
   its own transaction, so a run killed mid-batch loses only the evaluations still running.

The evaluations come back in the order of the points, whatever the executor, the number of workers and
the order of completion; since a problem is deterministic, the same points give the same list.

Besides being called with a batch, an evaluator *streams* (for a streaming optimizer, see
:func:`alliance.optim.base.drive`): :meth:`BatchEvaluator.start` queues more points while earlier ones
are running, and :meth:`BatchEvaluator.collect` waits for the oldest outstanding point and returns it
with every point after it that is done too, in order. Workers are kept busy by whatever is queued.

A worker that dies mid-evaluation does not end the run. Its evaluation is attempted once more, alone
(nothing else in flight, so that a second death can only be its own; a broken process pool loses every
evaluation it holds, the innocent ones included, and these pass their retry), and if that worker dies
too, the evaluation is recorded as failed: ``Evaluation.failure("worker died twice: ...")``. A local Dask
cluster reports a dead worker's tasks at once (``KilledWorker``, see ``DASK_LOCAL_CONFIG``) and they are
retried the same way.

Example:
    >>> import numpy as np
    >>> from alliance import Problem
    >>> from alliance.harness import InMemoryStorage
    >>> problem = Problem([(-1, 1)], lambda x: abs(float(x[0])))
    >>> storage = InMemoryStorage()
    >>> _ = storage.open_run("demo", {"seed": 0})
    >>> evaluate = BatchEvaluator(problem, storage=storage, run_name="demo")
    >>> [e.objective for e in evaluate([np.array([0.5]), np.array([-0.25])])]
    [0.5, 0.25]
    >>> resumed = BatchEvaluator(problem, storage=storage, run_name="demo")
    >>> [e.objective for e in resumed([np.array([0.5])])], resumed.replayed, resumed.simulated
    ([0.5], 1, 0)
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import pickle
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import numpy as np

from alliance.errors import ConfigError, ExecutorError, StorageError
from alliance.harness.executors import SerialExecutor, worker_id
from alliance.harness.storage import Record, Storage
from alliance.optim.problem import Evaluation, Problem

__all__ = ["BatchEvaluator", "evaluate_with_worker"]


def evaluate_with_worker(problem: Problem, point: np.ndarray) -> tuple[Evaluation, str]:
    """Evaluate ``point`` on ``problem`` and say where: ``(evaluation, "host:pid")``. Runs on a worker."""
    evaluation = problem.evaluate(point)
    if not isinstance(evaluation.info, dict):
        # Problem.coerce may hand back a read-only mappingproxy, which cannot be pickled back to us.
        evaluation = dataclasses.replace(evaluation, info=dict(evaluation.info))
    return evaluation, worker_id()


def _is_dask_client(executor: Any) -> bool:
    return type(executor).__module__.startswith("distributed") and type(executor).__name__ == "Client"


def _attempts_lost(executor: Any, exc: BaseException) -> int:
    method = getattr(executor, "attempts_lost", None)
    if method is not None:
        return int(method(exc))
    if isinstance(exc, BrokenProcessPool):
        return 1
    try:
        from distributed import KilledWorker
    except ImportError:  # pragma: no cover
        return 0
    return 1 if isinstance(exc, KilledWorker) else 0


def _wait_any(futures: list[Any]) -> list[Any]:
    """Block until at least one future is done; return the done ones.

    ``concurrent.futures.wait`` only works with ``concurrent.futures.Future``; Dask futures have their
    own ``distributed.wait``; anything else with ``done()`` is polled.
    """
    if all(isinstance(f, concurrent.futures.Future) for f in futures):
        done, _ = concurrent.futures.wait(futures, return_when=concurrent.futures.FIRST_COMPLETED)
        return list(done)
    try:
        import distributed
    except ImportError:  # pragma: no cover
        distributed = None
    if distributed is not None and all(isinstance(f, distributed.Future) for f in futures):
        distributed.wait(futures, return_when="FIRST_COMPLETED")
        return [f for f in futures if f.done()]
    delay = 0.0005
    while True:
        done = [f for f in futures if f.done()]
        if done:
            return done
        time.sleep(delay)
        delay = min(2 * delay, 0.05)


class BatchEvaluator:
    """Evaluate batches of points through an executor, recording and replaying them (see the module doc).

    Args:
        problem: The problem; it must be picklable unless the executor runs in this process.
        executor: Anything with ``submit(fn, *args)`` returning a future with ``done()``/``result()``,
            for example from :func:`~alliance.harness.make_executor`; None evaluates serially here. An
            executor with ``restart()`` (a :class:`~alliance.harness.ManagedExecutor`) survives a broken
            process pool; a plain ``ProcessPoolExecutor`` does not.
        storage: Where evaluations are recorded and resumed from; the run must already exist
            (:meth:`~alliance.harness.Storage.open_run`). None records nothing.
        run_name: The run, required with ``storage``.
        on_result: Called as ``on_result(index, point, evaluation)`` for every evaluation, served ones
            (first, in index order) and simulated ones (in completion order); the counters
            :attr:`replayed` and :attr:`simulated` already include it. For progress displays.

    Attributes:
        index: Number of points handed back so far: the index of the oldest outstanding point.
        replayed: Evaluations served from the records.
        simulated: Evaluations computed (successfully or not) by this evaluator.
        lost_attempts: Evaluation attempts lost to dead workers.

    Raises:
        ConfigError: If only one of ``storage`` and ``run_name`` is given, or the problem cannot be sent
            to the executor's workers.
        StorageError: If the run does not exist in the storage.
    """

    def __init__(
        self,
        problem: Problem,
        executor: Any = None,
        storage: Storage | None = None,
        run_name: str | None = None,
        on_result: Callable[[int, np.ndarray, Evaluation], None] | None = None,
    ) -> None:
        if (storage is None) != (run_name is None):
            raise ConfigError("give both storage and run_name to record evaluations, or neither")
        if executor is None:
            executor = SerialExecutor()
        if not callable(getattr(executor, "submit", None)):
            raise ConfigError(f"an executor needs a submit(fn, *args) method; got {type(executor).__name__}")
        self.problem = problem
        self.executor = executor
        self.storage = storage
        self.run_name = run_name
        self.on_result = on_result
        self.index = 0
        self.replayed = 0
        # points started and not yet handed back: index -> point; their evaluations once done
        self._points: dict[int, np.ndarray] = {}
        self._done: dict[int, Evaluation] = {}
        self._todo: deque[int] = deque()
        self._suspects: deque[int] = deque()  # lost once: retried one at a time, alone
        self._attempts: dict[int, int] = {}
        self._in_flight: dict[int, tuple[Any, int, int]] = {}  # id(future) -> (future, index, generation)
        self.simulated = 0
        self.lost_attempts = 0
        self._stored: dict[int, Record] = storage.completed(run_name) if storage is not None else {}
        self._pure_false = _is_dask_client(executor)
        if self._needs_pickling(executor):
            try:
                pickle.dumps(problem)
            except Exception as exc:  # noqa: BLE001 - PicklingError, AttributeError, TypeError, ...
                raise ConfigError(
                    f"the problem cannot be sent to worker processes ({type(exc).__name__}: {exc}); its evaluate "
                    "function must be picklable: a function defined at module level or an instance of a "
                    "module-level class, not a lambda or a nested function"
                ) from exc

    @staticmethod
    def _needs_pickling(executor: Any) -> bool:
        if isinstance(executor, SerialExecutor | concurrent.futures.ThreadPoolExecutor):
            return False
        if getattr(executor, "kind", None) == "dask" or _is_dask_client(executor):
            return False  # Dask uses cloudpickle, which handles lambdas too
        return not getattr(executor, "in_process", False)

    @property
    def recorded(self) -> int:
        """Number of evaluations in the storage for this run (those of earlier sessions included)."""
        return len(self._stored)

    @property
    def outstanding(self) -> int:
        """Points started and not yet handed back by :meth:`collect`."""
        return len(self._points)

    def __call__(self, points: Sequence[Any]) -> list[Evaluation]:
        """Evaluate the next batch of points; return their evaluations in the same order.

        If the call raises (or is interrupted), the index does not advance: calling again with the same
        points evaluates them again, serving those already recorded.

        Raises:
            StorageError: If a recorded point differs from the point asked at its index.
            ProblemError: If a point has the wrong length.
            ExecutorError: If a plain process pool breaks and cannot be restarted.
        """
        if self._points:
            raise ConfigError(f"{self.outstanding} streamed point(s) are outstanding: collect() them first")
        first = self.index
        self.start(points)
        results: list[Evaluation] = []
        try:
            while len(results) < len(points):
                results.extend(self.collect()[1])
        except BaseException:  # collect() has dropped what was outstanding
            self.index = first
            raise
        return results

    def start(self, points: Sequence[Any]) -> None:
        """Queue ``points`` after those outstanding; recorded ones are served at once, the others run.

        Raises:
            StorageError: If a recorded point differs from the point asked at its index (nothing queued).
            ProblemError: If a point has the wrong length (nothing queued).
        """
        arrays = [self.problem.check_point(p) for p in points]
        first = self.index + len(self._points)
        for index, point in enumerate(arrays, first):
            record = self._stored.get(index)
            if record is not None and not np.array_equal(record.point_array, point):
                raise StorageError(
                    f"run {self.run_name!r} is not reproducible: evaluation {index} was recorded at point "
                    f"{record.point_array.tolist()} but the optimizer now asks for {point.tolist()}; the "
                    "optimizer, its settings or the problem changed without the stored settings showing it. "
                    "Start a new run under another --name."
                )
        for index, point in enumerate(arrays, first):
            self._points[index] = point
            record = self._stored.get(index)
            if record is None:
                self._todo.append(index)
                continue
            self._done[index] = record.evaluation
            self.replayed += 1
            if self.on_result is not None:
                self.on_result(index, point, record.evaluation)

    def collect(self) -> tuple[list[np.ndarray], list[Evaluation]]:
        """Wait for the oldest outstanding point; return it and the done points right after it, in order.

        If this raises (or is interrupted), everything outstanding is dropped (running evaluations are
        cancelled, finished ones are in the records) and :attr:`index` stays at the oldest of them.

        Raises:
            ConfigError: If nothing is outstanding.
            ExecutorError: If a plain process pool breaks and cannot be restarted.
        """
        if not self._points:
            raise ConfigError("collect() with nothing outstanding: start() some points first")
        try:
            while self.index not in self._done:
                self._step()
        except BaseException:
            self._drop()
            raise
        points, evaluations = [], []
        while self.index in self._done:
            points.append(self._points.pop(self.index))
            evaluations.append(self._done.pop(self.index))
            self.index += 1
        return points, evaluations

    # -- evaluation ------------------------------------------------------------------------------

    def _submit(self, point: np.ndarray) -> tuple[Any, int]:
        generation = getattr(self.executor, "generation", 0)
        for _ in range(2):
            try:
                if self._pure_false:
                    future = self.executor.submit(evaluate_with_worker, self.problem, point, pure=False)
                else:
                    future = self.executor.submit(evaluate_with_worker, self.problem, point)
                return future, generation
            except Exception as exc:
                # A process pool refuses work once broken; nothing ran, so no attempt is counted.
                if not _attempts_lost(self.executor, exc):
                    raise
                self._restart(generation, exc)
                generation = getattr(self.executor, "generation", 0)
        raise ExecutorError(f"{self.executor!r} keeps refusing work after a restart")

    def _restart(self, generation: int, exc: BaseException) -> None:
        restart = getattr(self.executor, "restart", None)
        if restart is None:
            if isinstance(exc, BrokenProcessPool):
                raise ExecutorError(
                    f"a worker of the process pool died and the pool cannot be restarted ({exc}); "
                    "build the executor with alliance.harness.make_executor() to survive dead workers"
                ) from exc
            return
        if getattr(self.executor, "generation", 0) == generation:  # not yet replaced by a sibling's loss
            restart()

    def _finish(self, index: int, point: np.ndarray, evaluation: Evaluation, worker: str) -> Evaluation:
        self.simulated += 1
        if self.storage is not None:
            record = self.storage.record(self.run_name, index, point, evaluation, worker)
            self._stored[index] = record
            evaluation = record.evaluation  # exactly what a resumed run will be served
        if self.on_result is not None:
            self.on_result(index, point, evaluation)
        return evaluation

    def _submit_waiting(self) -> None:
        if self._suspects:  # a suspect runs alone, so that its worker's death can only be its own
            if not self._in_flight:
                index = self._suspects.popleft()
                future, generation = self._submit(self._points[index])
                self._in_flight[id(future)] = (future, index, generation)
            return
        limit = getattr(self.executor, "max_in_flight", None)
        while self._todo and (limit is None or len(self._in_flight) < limit):
            index = self._todo.popleft()
            future, generation = self._submit(self._points[index])
            self._in_flight[id(future)] = (future, index, generation)

    def _step(self) -> None:
        """Submit what may run, wait for at least one evaluation to finish, record what finished."""
        self._submit_waiting()
        for future in _wait_any([entry[0] for entry in self._in_flight.values()]):
            _, index, generation = self._in_flight.pop(id(future))
            try:
                evaluation, worker = future.result()
            except Exception as exc:
                lost = _attempts_lost(self.executor, exc)
                if not lost:
                    raise
                self.lost_attempts += lost
                self._attempts[index] = self._attempts.get(index, 0) + lost
                self._restart(generation, exc)
                if self._attempts[index] < 2:
                    self._suspects.append(index)
                    continue
                evaluation = Evaluation.failure(f"worker died twice: {type(exc).__name__}: {exc}", self.problem.n_resources)
                worker = ""
            self._attempts.pop(index, None)
            self._done[index] = self._finish(index, self._points[index], evaluation, worker)
        self._submit_waiting()  # keep the workers busy while the caller takes in what finished

    def _drop(self) -> None:
        for future, _, _ in self._in_flight.values():
            future.cancel()
        self._in_flight.clear()
        self._points.clear()
        self._done.clear()
        self._todo.clear()
        self._suspects.clear()
        self._attempts.clear()
