"""The optimizer protocol shared by every method, and the loop that drives it.

An optimizer is created for one problem, a budget (a number of evaluations) and a seed, and is driven by

    while not opt.stop():
        points = opt.ask()                 # a batch; never more than the budget left
        opt.tell(points, evaluate(points)) # results in the same order

``ask()`` counts the points it hands out against the budget at once, so a batch still running counts
(Nevergrad's convention). One batch is outstanding at a time: ``tell`` must receive exactly the points of
the last ``ask``. The base class tracks the best evaluation (see :func:`alliance.optim.problem.rank_key`)
and the best-so-far history for every method, so the ranking is identical across methods.

A *streaming* optimizer (``opt.streaming`` is True; the Alliance Algorithm with ``schedule="pipeline"``)
relaxes the one-batch rule, so that workers never wait for the slowest point of a batch:

    while not opt.stop():
        new = opt.ask()          # more points, possibly none, while earlier ones are still out
        ...                      # start evaluating new; wait for the oldest outstanding point(s)
        opt.tell(done, results)  # any number of the oldest outstanding points, in the order asked

``tell`` takes the outstanding points in the order they were asked (a prefix of them), never out of order,
and the optimizer takes them in one at a time, so what it asks next depends only on the results, not on
how they were grouped into ``tell`` calls or when they arrived: the run is the same with any executor and
any number of workers. An empty ``ask()`` with points outstanding means "tell me more first"; with none
outstanding, the run is over. :func:`drive` runs both kinds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, Protocol, TypeGuard

import numpy as np

from alliance.errors import ConfigError
from alliance.optim._checks import check_budget
from alliance.optim._rng import Seed, as_generator, fresh_seed
from alliance.optim.problem import Evaluation, Problem, excess, rank_key
from alliance.optim.result import Result

__all__ = [
    "MAX_BYTES_AT_ONCE",
    "MAX_POINTS_AT_ONCE",
    "Evaluator",
    "FailureStandIn",
    "Optimizer",
    "drive",
    "excesses",
    "executor_evaluator",
    "serial_evaluator",
]

#: The most points an optimizer may hold at once in one generation, iteration or batch (a GA population,
#: the AA's tribes, a batch), and the most memory their coordinates may take (count x dimension x 8 bytes).
#: Beyond either, a setting is a slip that would exhaust the memory before the first evaluation.
MAX_POINTS_AT_ONCE = 100_000
MAX_BYTES_AT_ONCE = 1 << 30  # 1 GiB

Evaluator = Callable[[list[np.ndarray]], list[Evaluation]]


class _StreamingEvaluator(Protocol):
    """An evaluator that can also stream (see :func:`drive`), as the harness's BatchEvaluator does."""

    def __call__(self, points: list[np.ndarray]) -> list[Evaluation]: ...  # pragma: no cover - protocol

    def start(self, points: list[np.ndarray]) -> None:  # pragma: no cover - protocol
        """Start evaluating ``points``; return at once."""
        ...

    def collect(self) -> tuple[list[np.ndarray], list[Evaluation]]:  # pragma: no cover - protocol
        """Wait for the oldest outstanding points; return them and their evaluations, in the order started."""
        ...


def _streams(evaluator: Evaluator) -> TypeGuard[_StreamingEvaluator]:
    return callable(getattr(evaluator, "start", None)) and callable(getattr(evaluator, "collect", None))


class Optimizer:
    """Base class: budget accounting, best-so-far tracking and the result record.

    Subclasses implement ``_ask(limit) -> list of points`` (at most ``limit``; an empty list ends the run)
    and ``_tell(points, evaluations)``; they may add reasons to ``self._stop_reasons``. A subclass whose
    ``streaming`` is True is also asked while points are outstanding (an empty list then means "wait"),
    and its ``_tell`` receives the oldest outstanding points, in order.

    Args:
        problem: The problem to minimize.
        budget: Maximum number of evaluations.
        seed: Seed of the optimizer's random stream; ``None`` draws fresh entropy and records it as the
            result's ``seed``, so that any run can be repeated.
    """

    method = "base"
    #: Settings added to :meth:`configuration` after runs of this method were first recorded, each with the
    #: value that does what the method did before the setting existed. A recorded run whose stored
    #: configuration lacks such a setting resumes when the setting has that value (nothing changed), and is
    #: refused otherwise.
    added_settings: ClassVar[dict[str, Any]] = {}

    def __init__(self, problem: Problem, budget: int, seed: Seed = 0) -> None:
        if not isinstance(problem, Problem):
            raise ConfigError(f"expected an alliance.Problem, got {type(problem).__name__}")
        self.problem = problem
        self.budget = check_budget(budget)
        if seed is None:  # fresh entropy, kept so that the result says which seed reproduces it
            seed = fresh_seed()
        self.seed = seed
        self.rng = as_generator(seed)
        self._asked = 0
        self._told = 0
        self._pending: list[np.ndarray] | None = None  # outstanding points, oldest first
        self._stop_reasons: dict[str, Any] = {}
        self._best_key: tuple = (3, math.inf, math.inf)
        self._best_x: np.ndarray | None = None
        self._best_eval: Evaluation | None = None
        self._best_feasible = math.inf
        self._history: list[tuple[int, float]] = []
        self._failed = 0
        self._feasible_count = 0

    def _check_size(self, count: int, name: str, default: int | None = None, most: int = MAX_POINTS_AT_ONCE) -> None:
        """Refuse a count of points held at once that cannot fit the memory or (above its default) the budget.

        Args:
            count: The setting's value (a population, a number of tribes, a batch size).
            name: The setting's name, for the message.
            default: Its default; a count above it that exceeds the budget is refused, since its first
                generation (or iteration) alone would need more evaluations than the whole run (the default
                itself is accepted with any budget). None: the budget does not bound it (a batch is cut to
                the budget left).
            most: The largest count accepted, whatever the memory.

        Raises:
            ConfigError: Naming the setting, the limit and what to do.
        """
        if count > most:
            raise ConfigError(
                f"{name}={count} is beyond the limit of {most:,} for one generation, iteration or batch; use fewer"
            )
        nbytes = count * self.problem.dim * 8
        if nbytes > MAX_BYTES_AT_ONCE:
            raise ConfigError(
                f"{name}={count} points of {self.problem.dim} variables would take {nbytes / 2**30:.1f} GiB at once, beyond "
                f"the limit of {MAX_BYTES_AT_ONCE / 2**30:g} GiB; use at most {MAX_BYTES_AT_ONCE // (8 * self.problem.dim):,}"
            )
        if default is not None and count > default and count > self.budget:
            raise ConfigError(
                f"{name}={count} cannot fit the budget of {self.budget} evaluations: one generation (or iteration) alone needs "
                f"{count}; use at most {max(default, self.budget)}, or a larger budget"
            )

    # -- protocol -------------------------------------------------------------------------------------
    @property
    def streaming(self) -> bool:
        """Whether ``ask`` may be called with points outstanding and ``tell`` given the oldest of them."""
        return False

    @property
    def outstanding(self) -> int:
        """Points asked and not yet told."""
        return len(self._pending) if self._pending is not None else 0

    @property
    def remaining(self) -> int:
        """Evaluations left in the budget (points already asked count as spent)."""
        return self.budget - self._asked

    def ask(self) -> list[np.ndarray]:
        """The next batch of points to evaluate; empty when the run is over.

        A streaming optimizer may also be asked while points are outstanding; it then answers with the
        points it can already propose, possibly none.
        """
        if self._pending is not None and not self.streaming:
            raise ConfigError("tell() the results of the previous ask() before asking again")
        if self.stop():
            return []
        points = [self.problem.check_point(p).copy() for p in self._ask(self.remaining)]
        if len(points) > self.remaining:  # a defect of the subclass, never of the caller
            raise RuntimeError(f"{type(self).__name__} asked {len(points)} points with {self.remaining} left")
        if not points:
            if self._pending is None:
                self._stop_reasons.setdefault("converged", True)
            return []
        self._asked += len(points)
        self._pending = (self._pending or []) + points
        return [p.copy() for p in points]

    def tell(self, points: Sequence[Any], evaluations: Sequence[Any]) -> None:
        """Give the results of the last ``ask()``, in the same order.

        ``evaluations`` may hold :class:`Evaluation` records or anything the problem's evaluate function
        may return (a float, or ``(objective, resources)``). A streaming optimizer takes any number of its
        oldest outstanding points instead, in the order they were asked.
        """
        if self._pending is None:
            raise ConfigError("tell() without a preceding ask()")
        n = len(self._pending)
        if self.streaming:
            fits, expected = 0 < len(points) <= n, f"1 to {n} of the oldest outstanding points"
        else:
            fits, expected = len(points) == n, f"the {n} point(s) of the last ask()"
        if not fits or len(evaluations) != len(points):
            raise ConfigError(
                f"tell() expects {expected} and one evaluation each; "
                f"got {len(points)} point(s) and {len(evaluations)} evaluation(s)"
            )
        for given, asked in zip(points, self._pending):
            if given is asked or (
                type(given) is np.ndarray and given.dtype == asked.dtype and given.tobytes() == asked.tobytes()
            ):
                continue  # the points as asked (the common case), compared without array_equal's overhead
            if not np.array_equal(np.asarray(given, dtype=float), asked):
                raise ConfigError(
                    "tell() received points that differ from those of the last ask()"
                    if not self.streaming
                    else "tell() received points that are not the oldest outstanding ones, in the order asked"
                )
        done, rest = self._pending[: len(points)], self._pending[len(points) :]
        evals = [e if isinstance(e, Evaluation) else self.problem.coerce(e) for e in evaluations]
        self._pending = rest or None
        for point, evaluation in zip(done, evals):
            self._observe(point, evaluation)
        self._tell(done, evals)
        if self.remaining <= 0:
            self._stop_reasons.setdefault("budget", self.budget)

    def stop(self) -> dict[str, Any]:
        """Why the run has stopped, as ``{reason: value}``; empty while it goes on (points outstanding)."""
        if self._pending is not None and self.streaming:
            return {}
        if self.remaining <= 0 and self._pending is None:
            self._stop_reasons.setdefault("budget", self.budget)
        return dict(self._stop_reasons)

    @property
    def evaluations(self) -> int:
        """Evaluations told so far."""
        return self._told

    @property
    def best(self) -> tuple[np.ndarray | None, Evaluation | None]:
        """The best point so far and its evaluation."""
        return self._best_x, self._best_eval

    @property
    def result(self) -> Result:
        """The frozen result record of the run so far."""
        x = self._best_x if self._best_x is not None else np.full(self.problem.dim, np.nan)
        ev = self._best_eval or Evaluation.failure("nothing evaluated", self.problem.n_resources)
        return Result(
            method=self.method,
            x=x.copy(),
            objective=ev.objective,
            resources=ev.resources,
            feasible=self.problem.feasible(ev),
            evaluations=self._told,
            history=tuple(self._history),
            stop=self.stop(),
            seed=self.seed if not isinstance(self.seed, np.random.Generator) else None,
            failed=self._failed,
            feasible_count=self._feasible_count,
            info=dict(ev.info),
            **self._result_extra(),
        )

    # -- for subclasses -------------------------------------------------------------------------------
    def _ask(self, limit: int) -> list[np.ndarray]:
        raise NotImplementedError

    def _tell(self, points: list[np.ndarray], evaluations: list[Evaluation]) -> None:
        raise NotImplementedError

    def _result_extra(self) -> dict[str, Any]:
        return {}

    def configuration(self) -> dict[str, Any]:
        """Every setting that shapes this run besides the problem, seed and budget, defaults included.

        JSON-compatible. The harness stores it with a recorded run, so that resuming a run whose method's
        defaults have changed since (a newer version of the package) is refused instead of mixing two
        algorithms in one run.
        """
        return {}

    def _observe(self, point: np.ndarray, evaluation: Evaluation) -> None:
        self._told += 1
        key = rank_key(evaluation, self.problem.resource_limits)
        if evaluation.failed:
            self._failed += 1
        if key[0] == 0:
            self._feasible_count += 1
            self._best_feasible = min(self._best_feasible, evaluation.objective)
        if key < self._best_key:
            self._best_key, self._best_x, self._best_eval = key, point.copy(), evaluation
        self._history.append((self._told, self._best_feasible))


def serial_evaluator(problem: Problem) -> Evaluator:
    """Evaluate a batch one point after the other in this process."""

    def evaluate(points: list[np.ndarray]) -> list[Evaluation]:
        return [problem.evaluate(p) for p in points]

    return evaluate


def executor_evaluator(problem: Problem, executor: Any) -> Evaluator:
    """Evaluate a batch through anything with ``submit(fn, *args)`` returning a future with ``result()``."""
    if not callable(getattr(executor, "submit", None)):
        raise ConfigError(f"an executor needs a submit(fn, *args) method; {type(executor).__name__} has none")

    def evaluate(points: list[np.ndarray]) -> list[Evaluation]:
        futures = [executor.submit(problem.evaluate, p) for p in points]
        return [f.result() for f in futures]

    return evaluate


def drive(optimizer: Optimizer, evaluator: Evaluator) -> Result:
    """Run ``optimizer`` to its end, evaluating each batch with ``evaluator``.

    An evaluator with ``start(points)`` and ``collect() -> (points, evaluations)`` (the harness's
    :class:`~alliance.harness.BatchEvaluator`) streams a streaming optimizer: new points are started as
    soon as the optimizer proposes them, and ``collect`` hands back the oldest outstanding ones as soon
    as they are done. Any other evaluator, or an optimizer that does not stream, goes batch by batch.
    """
    if optimizer.streaming and _streams(evaluator):
        while not optimizer.stop():
            points = optimizer.ask()
            if points:
                evaluator.start(points)
            elif not optimizer.outstanding:
                break
            optimizer.tell(*evaluator.collect())
        return optimizer.result
    while not optimizer.stop():
        points = optimizer.ask()
        if not points:
            break
        optimizer.tell(points, evaluator(points))
    return optimizer.result


class FailureStandIn:
    """Finite stand-ins for failed evaluations, for libraries that cannot take ``inf`` or NaN.

    A failed evaluation is told as the worst finite objective seen so far plus ``max(1, |worst|)``
    (``1e12`` before any finite one), so it ranks below every real evaluation without overflowing the
    library's arithmetic.
    """

    def __init__(self) -> None:
        self.worst = -math.inf

    def objective(self, evaluation: Evaluation) -> float:
        """The objective to tell the library for ``evaluation``."""
        if not evaluation.failed and math.isfinite(evaluation.objective):
            self.worst = max(self.worst, evaluation.objective)
            return evaluation.objective
        if self.worst == -math.inf:
            return 1e12
        return self.worst + max(1.0, abs(self.worst))


def excesses(evaluation: Evaluation, limits: Sequence[float], failed_value: float = 1e12) -> list[float]:
    """``resources - limits`` per resource (``<= 0`` is feasible); ``failed_value`` for a failed evaluation."""
    if evaluation.failed:
        return [failed_value] * len(limits)
    return [excess(r, L) for r, L in zip(evaluation.resources, limits)]
