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

**Divisible evaluations.** When the problem's function is divisible, with ``n_pieces`` (an int), ``piece(x, j)``
and ``join(x, pieces)`` (as :class:`~alliance.walk.robust.RobustWalkEvaluator`'s K episodes are), each of a
point's ``n_pieces`` pieces goes to the executor as work of its own, and the driver joins their results, in
piece order, into the point's evaluation once all are back: one point keeps several workers busy, even for a
sequential optimizer. The evaluation is the one ``problem.evaluate`` gives, since the function's own call is
``join(x, [piece(x, j) for j in range(n_pieces)])``; it is recorded as one record. A piece that raises makes
the point's evaluation failed with its message.

A divisible function may also come in *stages*: with a method ``more_pieces(x, results)``, once the pieces
asked so far are back (their results in piece order), it says how many more pieces the point needs (0: none,
join now); pieces ``len(results), len(results) + 1, ...`` then go to the executor in turn, ahead of later
points' pieces. The function's own call runs the same loop, so the evaluation is again the one
``problem.evaluate`` gives (:class:`~alliance.walk.robust.RobustWalkEvaluator`'s verification episodes are
such a second stage).

A worker that dies mid-evaluation does not end the run. Its evaluation is attempted once more, alone
(nothing else in flight, so that a second death can only be its own; a broken process pool loses every
evaluation it holds, the innocent ones included, and these pass their retry), and if that worker dies
too, the evaluation is recorded as failed: ``Evaluation.failure("worker died twice: ...")``. A local Dask
cluster reports a dead worker's tasks at once (``KilledWorker``, see ``DASK_LOCAL_CONFIG``) and they are
retried the same way.

An evaluation that runs past the executor's time limit (``make_executor(eval_timeout=S)``) fails its
future with :class:`~alliance.harness.executors.EvaluationTimeout`; it is recorded as failed with that
message (``"evaluation timed out after S s"``), not retried, and the run goes on. A resumed run is served
that failure, like any other recorded one. The limit holds for each piece of a divisible evaluation (a
robust problem's episode); a piece past it fails its point.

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
import pickle
import sys
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeGuard

import numpy as np

from alliance.errors import ConfigError, ExecutorError
from alliance.harness.executors import EvaluationTimeout, RecoverableExecutor, recoverable, worker_id
from alliance.harness.storage import Record, Storage, not_reproducible
from alliance.optim.problem import Evaluation, Problem

__all__ = ["COPY_PREFIX", "BatchEvaluator", "evaluate_with_worker"]

#: The worker column of a copied evaluation: this, then the index of the evaluation it copies.
COPY_PREFIX = "copy of "


def evaluate_with_worker(problem: Problem, point: np.ndarray) -> tuple[Evaluation, str]:
    """Evaluate ``point`` on ``problem`` and say where: ``(evaluation, "host:pid")``. Runs on a worker."""
    return problem.evaluate(point), worker_id()


class _PieceFailed:
    """What a piece that raised sends back in place of its result: the error's message."""

    def __init__(self, message: str) -> None:
        self.message = message


class _Divisible(Protocol):
    """The methods of a divisible evaluation function (the module docstring) besides its ``n_pieces``."""

    def piece(self, x: np.ndarray, j: int) -> Any:  # pragma: no cover - protocol
        """The result of piece ``j`` of the evaluation of ``x``."""
        ...

    def join(self, x: np.ndarray, pieces: list[Any]) -> Any:  # pragma: no cover - protocol
        """The function's value at ``x`` from its pieces' results, in piece order."""
        ...


def _divisible(function: Any) -> TypeGuard[_Divisible]:
    return callable(getattr(function, "piece", None)) and callable(getattr(function, "join", None))


def _pieces_of(problem: Problem) -> _Divisible:
    """The problem's function as the divisible function :func:`n_pieces` found it to be."""
    function = problem.function
    if not _divisible(function):  # cannot be: pieces are made only of a divisible function's evaluations
        raise TypeError(f"{type(function).__name__} is not divisible: it has no piece(x, j) and join(x, pieces)")
    return function


def evaluate_piece(problem: Problem, point: np.ndarray, j: int) -> tuple[Any, str, float]:
    """Compute piece ``j`` of ``point`` on a divisible problem: ``(result, "host:pid", seconds)``. Runs on a worker.

    An error of the piece comes back as data (a :class:`_PieceFailed`), as ``problem.evaluate`` makes an error
    of the function a failed evaluation.
    """
    function = _pieces_of(problem)
    start = time.perf_counter()
    try:
        result: Any = function.piece(point.copy(), j)
    except Exception as exc:  # the function's failure is data, not a crash
        result = _PieceFailed(f"piece {j}: {type(exc).__name__}: {exc}")
    return result, worker_id(), time.perf_counter() - start


def n_pieces(problem: Problem) -> int | None:
    """How many pieces each evaluation of ``problem`` divides into; ``None`` when it is not divisible."""
    function = problem.function
    count = getattr(function, "n_pieces", None)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        return None
    if not _divisible(function):
        return None
    return count


def _wait_any(futures: list[Any]) -> list[Any]:
    """Block until at least one future is done; return the done ones.

    ``concurrent.futures.wait`` only works with ``concurrent.futures.Future``; Dask futures have their
    own ``distributed.wait``; anything else with ``done()`` is polled.
    """
    if all(isinstance(f, concurrent.futures.Future) for f in futures):
        while True:  # in slices: a future cancelled by the pool's shutdown wakes no waiter, but reads as done
            finished, _ = concurrent.futures.wait(futures, timeout=0.25, return_when=concurrent.futures.FIRST_COMPLETED)
            if finished:
                return list(finished)
            cancelled = [f for f in futures if f.done()]
            if cancelled:
                return cancelled
    distributed = sys.modules.get("distributed")  # Dask futures exist only where Distributed (an extra) was imported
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
        executor: Any :class:`~alliance.harness.Executor` (``submit(fn, *args)`` returning a future with
            ``done()``/``result()``), for example from :func:`~alliance.harness.make_executor`; None
            evaluates serially here. It is used through its
            :class:`~alliance.harness.RecoverableExecutor` (:func:`~alliance.harness.recoverable`): the
            kinds of :func:`~alliance.harness.make_executor` survive dead workers; a plain
            ``ProcessPoolExecutor`` cannot be restarted once broken.
        storage: Where evaluations are recorded and resumed from; the run must already exist
            (:meth:`~alliance.harness.Storage.open_run`). None records nothing.
        run_name: The run, required with ``storage``.
        on_result: Called as ``on_result(index, point, evaluation)`` for every evaluation, served ones
            (first, in index order) and simulated ones (in completion order); the counters
            :attr:`replayed` and :attr:`simulated` already include it. For progress displays.

    Attributes:
        executor: The :class:`~alliance.harness.RecoverableExecutor` evaluations go through.
        index: Number of points handed back so far: the index of the oldest outstanding point.
        replayed: Evaluations served from the records.
        simulated: Evaluations computed (successfully or not) by this evaluator.
        copied: Evaluations of a deterministic problem's point asked again in the run, copied from its
            first successful evaluation instead of computed (recorded with ``seconds`` 0 and worker
            ``"copy of I"``, I its first index).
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
        self.problem = problem
        self.executor: RecoverableExecutor = recoverable(executor)
        self.storage = storage
        self.run_name = run_name
        self.on_result = on_result
        self.index = 0
        self.replayed = 0
        # points started and not yet handed back: index -> point; their evaluations once done
        self._points: dict[int, np.ndarray] = {}
        self._done: dict[int, Evaluation] = {}
        # units of work: (index, None) for a whole evaluation, (index, j) for piece j of a divisible one
        self._pieces = n_pieces(problem)
        self._parts: dict[int, dict[int, tuple[Any, str, float]]] = {}  # index -> piece -> (result, worker, s)
        self._expected: dict[int, int] = {}  # index -> the pieces asked so far (a staged function asks for more)
        more = getattr(problem.function, "more_pieces", None) if self._pieces is not None else None
        self._more: Callable[[np.ndarray, list[Any]], int] | None = more if callable(more) else None
        self._todo: deque[tuple[int, int | None]] = deque()
        self._suspects: deque[tuple[int, int | None]] = deque()  # lost once: retried one at a time, alone
        self._attempts: dict[tuple[int, int | None], int] = {}
        self._in_flight: dict[
            int, tuple[Any, tuple[int, int | None], int]
        ] = {}  # id(future) -> (future, unit, generation)
        self.simulated = 0
        self.lost_attempts = 0
        self._stored: dict[int, Record] = (
            storage.completed(run_name) if storage is not None and run_name is not None else {}
        )
        self.copied = 0
        # a deterministic problem's successful evaluations by point, each the first of its point
        self._known: dict[bytes, tuple[int, Evaluation]] | None = {} if problem.deterministic else None
        for index in sorted(self._stored) if self._known is not None else ():
            self._learn(index, self._stored[index].point_array, self._stored[index].evaluation)
        if self.executor.needs_pickling:
            try:
                pickle.dumps(problem)
            except Exception as exc:
                raise ConfigError(
                    f"the problem cannot be sent to worker processes ({type(exc).__name__}: {exc}); its evaluate "
                    "function must be picklable: a function defined at module level or an instance of a "
                    "module-level class, not a lambda or a nested function"
                ) from exc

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
                raise not_reproducible(self.run_name, index, record.point, point.tolist())
        for index, point in enumerate(arrays, first):
            self._points[index] = point
            record = self._stored.get(index)
            known = self._known.get(point.tobytes()) if self._known is not None and record is None else None
            if known is not None:
                self._done[index] = self._copy(index, point, *known)
                continue
            if record is None:
                if self._pieces is None:
                    self._todo.append((index, None))
                else:
                    self._parts[index] = {}
                    self._expected[index] = self._pieces
                    self._todo.extend((index, j) for j in range(self._pieces))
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

    def _submit(self, unit: tuple[int, int | None]) -> tuple[Any, int]:
        index, piece = unit
        point = self._points[index]
        call = (
            (evaluate_with_worker, self.problem, point)
            if piece is None
            else (evaluate_piece, self.problem, point, piece)
        )
        generation = self.executor.generation
        for _ in range(2):
            try:
                return self.executor.submit(*call), generation
            except Exception as exc:
                # A process pool refuses work once broken; nothing ran, so no attempt is counted.
                if not self.executor.attempts_lost(exc):
                    raise
                self._restart(generation, exc)
                generation = self.executor.generation
        raise ExecutorError(f"{self.executor!r} keeps refusing work after a restart")

    def _restart(self, generation: int, exc: BaseException) -> None:
        if self.executor.generation != generation:
            return  # already replaced after the loss of a sibling
        try:
            self.executor.restart()
        except ExecutorError as error:
            raise error from exc

    def _finish(self, index: int, point: np.ndarray, evaluation: Evaluation, worker: str) -> Evaluation:
        self.simulated += 1
        evaluation = self._record(index, point, evaluation, worker)
        if self._known is not None:
            self._learn(index, point, evaluation)
        if self.on_result is not None:
            self.on_result(index, point, evaluation)
        return evaluation

    def _learn(self, index: int, point: np.ndarray, evaluation: Evaluation) -> None:
        """Remember a deterministic problem's successful evaluation of ``point`` (a failure may be the
        worker's or a time limit's, not the point's, so it is never copied)."""
        if self._known is not None and not evaluation.failed:
            self._known.setdefault(np.asarray(point, dtype=float).tobytes(), (index, evaluation))

    def _record(self, index: int, point: np.ndarray, evaluation: Evaluation, worker: str) -> Evaluation:
        """Record ``evaluation`` at ``index`` when recording; return it as a resumed run will be served it."""
        if self.storage is None or self.run_name is None:  # given both or neither
            return evaluation
        record = self.storage.record(self.run_name, index, point, evaluation, worker)
        self._stored[index] = record
        return record.evaluation

    def _copy(self, index: int, point: np.ndarray, source: int, evaluation: Evaluation) -> Evaluation:
        """Record, at ``index``, the evaluation of the same point at ``source``: a deterministic problem's."""
        self.copied += 1
        copy = Evaluation(
            evaluation.objective,
            evaluation.resources,
            evaluation.status,
            evaluation.message,
            dict(evaluation.info),
            0.0,
        )
        copy = self._record(index, point, copy, f"{COPY_PREFIX}{source}")
        if self.on_result is not None:
            self.on_result(index, point, copy)
        return copy

    def _submit_waiting(self) -> None:
        if self._suspects:  # a suspect runs alone, so that its worker's death can only be its own
            if not self._in_flight:
                unit = self._suspects.popleft()
                future, generation = self._submit(unit)
                self._in_flight[id(future)] = (future, unit, generation)
            return
        limit = self.executor.max_in_flight
        while self._todo and (limit is None or len(self._in_flight) < limit):
            unit = self._todo.popleft()
            future, generation = self._submit(unit)
            self._in_flight[id(future)] = (future, unit, generation)

    def _step(self) -> None:
        """Submit what may run, wait for at least one unit of work to finish, record what finished."""
        self._submit_waiting()
        for future in _wait_any([entry[0] for entry in self._in_flight.values()]):
            _, unit, generation = self._in_flight.pop(id(future))
            index, piece = unit
            try:
                outcome = future.result()
            except EvaluationTimeout as exc:  # the evaluation's own outcome: recorded, not retried
                if piece is None:
                    outcome = (Evaluation.failure(str(exc), self.problem.n_resources, exc.seconds), exc.worker)
                else:
                    outcome = (_PieceFailed(f"piece {piece}: {exc}"), exc.worker, exc.seconds)
            except Exception as exc:
                lost = self.executor.attempts_lost(exc)
                if not lost:
                    raise
                self.lost_attempts += lost
                self._attempts[unit] = self._attempts.get(unit, 0) + lost
                self._restart(generation, exc)
                if self._attempts[unit] < 2:
                    self._suspects.append(unit)
                    continue
                message = f"worker died twice: {type(exc).__name__}: {exc}"
                if piece is None:
                    outcome = (Evaluation.failure(message, self.problem.n_resources), "")
                else:
                    outcome = (_PieceFailed(f"piece {piece}: {message}"), "", 0.0)
            self._attempts.pop(unit, None)
            if piece is None:
                evaluation, worker = outcome
                self._done[index] = self._finish(index, self._points[index], evaluation, worker)
                continue
            parts = self._parts[index]
            parts[piece] = outcome
            if len(parts) == self._expected[index] and not self._ask_more(index, parts):
                del self._parts[index], self._expected[index]
                evaluation, worker = self._join(index, parts)
                self._done[index] = self._finish(index, self._points[index], evaluation, worker)
        self._submit_waiting()  # keep the workers busy while the caller takes in what finished

    def _ask_more(self, index: int, parts: dict[int, tuple[Any, str, float]]) -> bool:
        """Queue the next stage of a staged divisible point, ahead of later points; whether there is one.

        No stage follows a failed piece, and an error of ``more_pieces`` (or a count that is not a whole
        number ≥ 0) is left for the join to report as the point's failure.
        """
        results = [parts[j][0] for j in range(len(parts))]
        if self._more is None or any(isinstance(r, _PieceFailed) for r in results):
            return False
        try:
            more = self._more(self._points[index].copy(), results)
        except Exception as exc:
            parts[len(parts)] = (_PieceFailed(f"more_pieces: {type(exc).__name__}: {exc}"), "", 0.0)
            return False
        if isinstance(more, bool) or not isinstance(more, int | np.integer) or more < 0:
            parts[len(parts)] = (_PieceFailed(f"more_pieces must return a whole number >= 0, got {more!r}"), "", 0.0)
            return False
        if more == 0:
            return False
        first = self._expected[index]
        self._expected[index] = first + int(more)
        self._todo.extendleft((index, j) for j in reversed(range(first, first + int(more))))
        return True

    def _join(self, index: int, parts: dict[int, tuple[Any, str, float]]) -> tuple[Evaluation, str]:
        """The evaluation of a divisible point from its pieces' results, and the workers that computed them."""
        results = [parts[j][0] for j in range(len(parts))]
        seconds = sum(parts[j][2] for j in range(len(parts)))
        workers = ",".join(sorted({parts[j][1] for j in range(len(parts)) if parts[j][1]}))
        n = self.problem.n_resources
        failed = [r.message for r in results if isinstance(r, _PieceFailed)]
        if failed:
            return Evaluation.failure("; ".join(failed), n, seconds), workers
        try:
            raw = _pieces_of(self.problem).join(self._points[index].copy(), results)
        except Exception as exc:  # as problem.evaluate: the function's failure is data
            return Evaluation.failure(f"{type(exc).__name__}: {exc}", n, seconds), workers
        return self.problem.coerce(raw, seconds), workers

    def _drop(self) -> None:
        for future, _, _ in self._in_flight.values():
            future.cancel()
        self._in_flight.clear()
        self._points.clear()
        self._done.clear()
        self._todo.clear()
        self._parts.clear()
        self._expected.clear()
        self._suspects.clear()
        self._attempts.clear()
