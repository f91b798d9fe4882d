"""What a recorded Alliance Algorithm run did, iteration by iteration, replayed from its records.

A recorded run (``alliance optimize``, ``alliance experiment``, :func:`~alliance.harness.runner.run_recorded`)
stores every point the optimizer asked for and its evaluation, but not the algorithm's state: not where an
iteration began, how large the box was, or when the adaptive AA restarted. :func:`trace_run` recovers them
by replaying the run: it builds the optimizer from the run's stored settings (method, options, seed, budget,
the problem's bounds and limits), asks it for points and tells it the recorded evaluations, in order. The
optimizers are deterministic given their seed and what they are told, so the replay makes the same decisions
the run made, and nothing is simulated. It is exact, and checked to be: every point the replay asks for must
equal the recorded one (to 1e-12), or the replay stops with an error, which is what records made by another
version of the method give.

Per iteration (:class:`IterationTrace`) it keeps the evaluations the iteration took, the box's largest side
as a fraction of the range, whether the iteration began with a restart (adaptive AA), the best feasible
objective so far, and, where the evaluations' ``info`` says so (the walking task's ``fell``), how many of
its episodes fell. :func:`summarize` condenses a run's trace (:class:`RunTrace`) into one
:class:`RunSummary`: its iterations, restarts, median evaluations per iteration, the box side at given
evaluations, its best and the iteration that found it. ``alliance trace`` prints both.

Example:
    >>> from alliance import Problem
    >>> from alliance.harness import InMemoryStorage
    >>> from alliance.harness.runner import run_recorded
    >>> problem = Problem([(-1.0, 1.0)] * 2, lambda x: float((x**2).sum()), name="sphere2")
    >>> storage = InMemoryStorage()
    >>> result = run_recorded(problem, "alliance", 120, 0, {}, storage, "demo").result
    >>> trace = trace_run(storage, "demo")
    >>> [it.evaluations for it in trace.iterations] == list(result.evaluations_per_iteration)
    True
    >>> trace.evaluations, trace.best == result.objective, trace.iterations[1].side
    (120, True, 0.95)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from alliance.errors import ConfigError, StorageError
from alliance.harness.storage import Record, Storage
from alliance.optim.alliance import AllianceAlgorithm
from alliance.optim.minimize import make_optimizer
from alliance.optim.problem import Evaluation, Problem

__all__ = ["TRACEABLE_METHODS", "IterationTrace", "RunSummary", "RunTrace", "summarize", "trace_run"]

#: The methods whose runs can be traced: the Alliance Algorithms, whose iterations and box these are.
TRACEABLE_METHODS = ("alliance", "alliance-adaptive")
#: The settings a run must have stored for its optimizer to be rebuilt, and those of its problem.
_NEEDED = ("budget", "seed", "options", "problem")
_NEEDED_OF_PROBLEM = ("bounds", "resource_limits", "names", "name", "version")
#: How many run names an error lists.
_LISTED = 10


@dataclass(frozen=True)
class IterationTrace:
    """One iteration of a replayed run.

    Attributes:
        iteration: The iteration's number (0 first).
        first: The index of its first evaluation in the run.
        evaluations: How many evaluations it took.
        side: The box's largest side, as a fraction of the range of that coordinate (1.0: the whole range).
        restart: Whether it began with a restart (the adaptive AA's ``restart_below``).
        best: The best feasible objective of the run up to the end of this iteration (``inf``: none yet).
        fell: How many of its evaluations fell (their ``info["fell"]`` true).
        known_falls: How many of its evaluations say whether they fell (0 when the problem does not).
    """

    iteration: int
    first: int
    evaluations: int
    side: float
    restart: bool
    best: float
    fell: int = 0
    known_falls: int = 0

    @property
    def fell_share(self) -> float | None:
        """The share of its evaluations that fell, or ``None`` when none says."""
        return self.fell / self.known_falls if self.known_falls else None


@dataclass(frozen=True)
class RunTrace:
    """A replayed run: its iterations, in order.

    Attributes:
        name: The run.
        method: Its method (one of :data:`TRACEABLE_METHODS`).
        iterations: What each iteration did.
        recorded: How many evaluations the run has recorded; more than :attr:`evaluations` when the records
            end inside a batch of points (an interrupted run), whose recorded part the replay cannot tell.
    """

    name: str
    method: str
    iterations: tuple[IterationTrace, ...]
    recorded: int

    @property
    def evaluations(self) -> int:
        """The evaluations replayed."""
        return sum(it.evaluations for it in self.iterations)

    @property
    def restarts(self) -> int:
        """The iterations that began with a restart."""
        return sum(it.restart for it in self.iterations)

    @property
    def best(self) -> float:
        """The run's best feasible objective (``inf``: none feasible, or nothing replayed)."""
        return self.iterations[-1].best if self.iterations else math.inf

    @property
    def fell_share(self) -> float | None:
        """The share of the run's evaluations that fell, or ``None`` when none says."""
        known = sum(it.known_falls for it in self.iterations)
        return sum(it.fell for it in self.iterations) / known if known else None

    def side_at(self, evaluation: int) -> float | None:
        """The box side of the iteration that holds the run's evaluation ``evaluation`` (0-based index); past
        the last, the last iteration's; ``None`` when nothing was replayed."""
        if not self.iterations:
            return None
        return next((it.side for it in reversed(self.iterations) if it.first <= evaluation), self.iterations[0].side)


@dataclass(frozen=True)
class RunSummary:
    """A replayed run in one line (:func:`summarize`).

    Attributes:
        name: The run.
        iterations: Its iterations.
        restarts: The iterations that began with a restart.
        first_restart: The index of the first evaluation after the first restart, or ``None`` without one.
        median_evaluations: The median evaluations per iteration (``None``: nothing replayed).
        sides: ``(evaluation, box side)`` at each of the evaluations asked for (:meth:`RunTrace.side_at`).
        best: The run's best feasible objective (``inf``: none).
        found: The first and last evaluation of the iteration that found the best (``None``: nothing replayed).
        fell_share: The share of the run's evaluations that fell, or ``None`` when none says.
    """

    name: str
    iterations: int
    restarts: int
    first_restart: int | None
    median_evaluations: float | None
    sides: tuple[tuple[int, float | None], ...]
    best: float
    found: tuple[int, int] | None
    fell_share: float | None


def trace_run(storage: Storage, name: str) -> RunTrace:
    """Replay the recorded Alliance Algorithm run ``name`` from ``storage`` (nothing is evaluated).

    Args:
        storage: The records (only read).
        name: A run of one of :data:`TRACEABLE_METHODS`.

    Returns:
        Its iterations. A run recorded before its optimizer asked for anything has none.

    Raises:
        ConfigError: If there is no run ``name`` (the message lists some that there are), or it is a run of
            another method, or not an optimizer run at all (an experiment's own record).
        StorageError: If the run's settings lack what rebuilds its optimizer, or the replay asks for a point
            other than the recorded one (records made by another version of the method).
    """
    info = storage.get_run(name)
    if info is None:
        raise ConfigError(f"no run named {name!r} in {getattr(storage, 'path', storage)}; {_some_runs(storage)}")
    settings = info.settings
    method = settings.get("method")
    if method not in TRACEABLE_METHODS:
        what = f"of method {method!r}" if method is not None else "not an optimizer run (its settings name no method)"
        raise ConfigError(
            f"run {name!r} is {what}; only runs of the Alliance Algorithm (methods "
            f"{' and '.join(map(repr, TRACEABLE_METHODS))}) can be traced"
        )
    missing = [key for key in _NEEDED if key not in settings]
    if missing:
        raise StorageError(
            f"run {name!r} has no {', '.join(missing)} in its stored settings, which the replay "
            "needs to rebuild its optimizer"
        )
    problem = _problem(name, settings["problem"])
    optimizer = make_optimizer(problem, method, settings["budget"], settings["seed"], **settings["options"])
    if not isinstance(optimizer, AllianceAlgorithm):  # cannot be: the method was checked above
        raise StorageError(f"run {name!r}: method {method!r} did not build an Alliance Algorithm")
    records = storage.completed(name)
    return RunTrace(name, method, tuple(_replay(optimizer, problem, records, name)), len(records))


def summarize(trace: RunTrace, marks: Sequence[int] = (500, 1000, 2000)) -> RunSummary:
    """A run's trace in one line: iterations, restarts, evaluations per iteration, the box at ``marks``, its best.

    Args:
        trace: What :func:`trace_run` gave.
        marks: The evaluations at which to give the box side.

    Returns:
        The summary.

    Example:
        >>> it = IterationTrace(0, 0, 12, 1.0, False, 3.5)
        >>> s = summarize(RunTrace("r", "alliance", (it, IterationTrace(1, 12, 8, 0.95, False, 2.0)), 20), marks=(15,))
        >>> s.iterations, s.median_evaluations, s.sides, s.found
        (2, 10.0, ((15, 0.95),), (12, 19))
    """
    its = trace.iterations
    restarts = [it.first for it in its if it.restart]
    found = next((it for it in its if it.best == trace.best), None)
    return RunSummary(
        name=trace.name,
        iterations=len(its),
        restarts=len(restarts),
        first_restart=restarts[0] if restarts else None,
        median_evaluations=float(np.median([it.evaluations for it in its])) if its else None,
        sides=tuple((mark, trace.side_at(mark)) for mark in marks),
        best=trace.best,
        found=(found.first, found.first + found.evaluations - 1) if found is not None else None,
        fell_share=trace.fell_share,
    )


def _some_runs(storage: Storage) -> str:
    names = [info.name for info in storage.runs()]
    if not names:
        return "it holds no runs"
    more = f" and {len(names) - _LISTED} more" if len(names) > _LISTED else ""
    return f"runs: {', '.join(map(repr, names[:_LISTED]))}{more}"


def _never_called(x: np.ndarray) -> float:
    raise AssertionError("a replay evaluates nothing")


def _problem(name: str, stored: Any) -> Problem:
    """The run's problem as its settings describe it, with a function that is never called."""
    missing = [key for key in _NEEDED_OF_PROBLEM if not isinstance(stored, dict) or key not in stored]
    if missing:
        raise StorageError(
            f"run {name!r} has no {', '.join(missing)} in its stored problem, which the replay needs to rebuild it"
        )
    return Problem(
        stored["bounds"],
        _never_called,
        stored["resource_limits"],
        stored["names"],
        name=stored["name"],
        version=stored["version"],
    )


def _replay(
    optimizer: AllianceAlgorithm, problem: Problem, records: dict[int, Record], name: str
) -> list[IterationTrace]:
    """Ask ``optimizer`` for points and tell it the recorded evaluations until they or its budget end."""
    full = problem.upper - problem.lower
    done: list[IterationTrace] = []
    current: dict[str, Any] | None = None  # the iteration being replayed, as IterationTrace's fields
    best, index, restarts = math.inf, 0, 0
    while not optimizer.stop() and index in records:
        points = optimizer.ask()
        if not points:
            break
        if current is None or optimizer.iteration != current["iteration"]:
            if current is not None:
                done.append(IterationTrace(**current))
            now = optimizer.restarts
            current = {
                "iteration": optimizer.iteration,
                "first": index,
                "evaluations": 0,
                "best": best,
                "side": float(np.max(optimizer.box_side / full)),
                "restart": now > restarts,
                "fell": 0,
                "known_falls": 0,
            }
            restarts = now
        evaluations = _recorded(records, points, index, name)
        if evaluations is None:  # the records end inside this batch
            break
        index += len(points)
        optimizer.tell(points, evaluations)
        for evaluation in evaluations:
            current["evaluations"] += 1
            if problem.feasible(evaluation) and evaluation.objective < best:
                best = evaluation.objective
            fell = evaluation.info.get("fell")
            if fell is not None:
                current["known_falls"] += 1
                current["fell"] += bool(fell)
        current["best"] = best
    if current is not None and current["evaluations"]:
        done.append(IterationTrace(**current))
    return done


def _recorded(records: dict[int, Record], points: list[np.ndarray], first: int, name: str) -> list[Evaluation] | None:
    """The recorded evaluations of ``points`` (asked from index ``first``), or ``None`` if some are not recorded.

    Raises:
        StorageError: If a point differs from the one recorded at its index.
    """
    evaluations = []
    for index, point in enumerate(points, start=first):
        record = records.get(index)
        if record is None:
            return None
        if not np.allclose(record.point, point, rtol=0, atol=1e-12):
            raise StorageError(
                f"the replay of run {name!r} asks for another point at evaluation {index} than the "
                "one recorded: the records were not made by this version of the method, so its "
                "iterations cannot be recovered"
            )
        evaluations.append(record.evaluation)
    return evaluations
