"""A recorded, resumable optimization run: the optimizer, the executor and the storage put together.

A run is identified by its name in a storage and defined by its *settings* (method, options, seed,
budget, problem name and version, bounds, limits); the executor is not part of them, because it does not
change the result. :func:`run_recorded`:

1. opens the run (a new one, or the existing one with identical settings; different settings under the
   same name are refused before anything is written);
2. replays the optimizer from its seed; each evaluation already in the records is served from them (a
   deterministic optimizer asks for the same points again), the others are evaluated on the executor and
   recorded as each completes;
3. marks the run ``finished`` with its best, or ``interrupted`` if it was stopped (Ctrl-C, an error), in
   which case the same call resumes it.

A resumed run therefore ends in exactly the result an uninterrupted run gives, and no completed evaluation
is simulated twice.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from alliance.errors import ConfigError, StorageError
from alliance.harness.evaluator import BatchEvaluator
from alliance.harness.storage import FINISHED, INTERRUPTED, RUNNING, RunInfo, Storage
from alliance.optim.base import drive
from alliance.optim.minimize import make_optimizer
from alliance.optim.problem import Evaluation, Problem
from alliance.optim.result import Result

__all__ = ["RunOutcome", "RunPlan", "result_summary", "run_recorded", "run_settings"]


def run_settings(
    problem: Problem,
    method: str,
    budget: int,
    seed: int,
    options: Mapping[str, Any],
    configuration: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The settings that define a run's result, as stored with it.

    ``configuration`` is the optimizer's :meth:`~alliance.optim.base.Optimizer.configuration` (every setting,
    its defaults included): stored under ``"configuration"``, so that a run resumed after the method's
    defaults changed is refused. A run recorded before configurations were stored is resumed as before.
    The problem's ``engine`` (the walking task's: the MuJoCo version) is stored under ``"problem"``, so that a
    run recorded under another engine is refused too; a run recorded before engines were stored is resumed.
    """
    settings: dict[str, Any] = {
        "method": method,
        "options": dict(options),
        "seed": int(seed),
        "budget": int(budget),
        "problem": {
            "name": problem.name,
            "version": problem.version,
            "bounds": problem.bounds.tolist(),
            "names": list(problem.names) if problem.names else None,
            "resource_limits": list(problem.resource_limits),
        },
    }
    if problem.engine is not None:
        settings["problem"]["engine"] = problem.engine
    if configuration is not None:
        settings["configuration"] = dict(configuration)
    return settings


def settings_for(stored: RunInfo | None, settings: dict[str, Any], added: Mapping[str, Any]) -> dict[str, Any]:
    """The settings to open a run with: ``settings``, less the settings of ``added`` (see
    :attr:`~alliance.optim.base.Optimizer.added_settings`) that the stored run's configuration predates and
    that have the value that reproduces it, so that such a run resumes as it was recorded."""
    if stored is None or not added or not isinstance(stored.settings.get("configuration"), dict):
        return settings
    old, new = stored.settings["configuration"], settings.get("configuration", {})
    keep = {k: v for k, v in new.items() if k in old or k not in added or v != added[k]}
    return {**settings, "configuration": keep} if len(keep) < len(new) else settings


def result_summary(problem: Problem, result: Result) -> dict[str, Any]:
    """A summary of a result, stored with the finished run.

    Non-finite numbers stay floats (an objective of ``inf`` when every evaluation failed): the storage's
    codec stores them tagged and reads them back as floats, like every other non-finite value.

    Args:
        problem: The problem the result is of (for the variables' names).
        result: The result.

    Returns:
        A JSON-compatible dict: the best point (``x`` and ``params`` by name), its objective, resources
        and ``info``, and the run's counts and stopping reasons.
    """
    names = problem.names or tuple(f"x{i}" for i in range(problem.dim))
    return {
        "x": [float(v) for v in result.x],
        "params": {n: float(v) for n, v in zip(names, result.x)},
        "objective": float(result.objective),
        "resources": [float(r) for r in result.resources],
        "info": dict(result.info),
        "feasible": result.feasible,
        "evaluations": result.evaluations,
        "failed": result.failed,
        "feasible_count": result.feasible_count,
        "iterations": result.iterations,
        "stop": {k: v for k, v in result.stop.items()},
    }


@dataclass(frozen=True)
class RunOutcome:
    """What :func:`run_recorded` did.

    Attributes:
        name: The run's name.
        result: The optimizer's result.
        replayed: Evaluations served from the records.
        simulated: Evaluations computed in this call.
        resumed: Whether the run existed before this call.
        copied: Evaluations of a deterministic problem's repeated points, copied in this call from the
            point's first evaluation instead of computed (:attr:`BatchEvaluator.copied`).
    """

    name: str
    result: Result
    replayed: int
    simulated: int
    resumed: bool
    copied: int = 0


class RunPlan:
    """A run's settings, validated once: the optimizer is built (and so every option checked) at creation.

    Build the plan before touching any file or starting any worker, so that a bad method, option or
    budget is refused with nothing written; then :meth:`run` it once.

    Args:
        problem: The problem.
        method: Any method of :func:`alliance.minimize`.
        budget: Evaluations.
        seed: Seed.
        options: The method's options (JSON-compatible values, since they are stored).

    Attributes:
        settings: What is stored with the run (:func:`run_settings`).

    Raises:
        ConfigError: On a bad method, option or budget.
    """

    def __init__(self, problem: Problem, method: str, budget: int, seed: int, options: Mapping[str, Any]) -> None:
        self.problem = problem
        self._optimizer: Any = make_optimizer(problem, method, budget, seed, **dict(options))
        self.settings = run_settings(problem, method, budget, seed, options, self._optimizer.configuration())
        self._added = dict(getattr(self._optimizer, "added_settings", {}))

    def run(
        self,
        storage: Storage,
        name: str,
        executor: Any = None,
        on_result: Callable[[int, np.ndarray, Evaluation], None] | None = None,
    ) -> RunOutcome:
        """Run (or resume) the named run, recording every evaluation (see the module docstring).

        Args:
            storage: Where the records go.
            name: The run's name.
            executor: Any executor (:func:`~alliance.harness.recoverable`); ``None`` evaluates here.
            on_result: Called after each evaluation (recorded or served) with ``(index, point, evaluation)``.

        Returns:
            The :class:`RunOutcome`.

        Raises:
            ConfigError: If the plan was run already (an optimizer runs once).
            StorageError: If the name is taken by a run with other settings, or is being run by another
                process (nothing is touched), or the records file cannot be written (a full disk: what
                was recorded stays, and the same call resumes).
        """
        optimizer, self._optimizer = self._optimizer, None
        if optimizer is None:
            raise ConfigError("this RunPlan was run already; make a new one to run again")
        stored = storage.get_run(name)
        existed = stored is not None
        storage.open_run(name, settings_for(stored, self.settings, self._added))
        storage.set_status(name, RUNNING)
        evaluator = BatchEvaluator(self.problem, executor, storage=storage, run_name=name, on_result=on_result)
        try:
            result = drive(optimizer, evaluator)
        except BaseException:
            try:
                storage.set_status(name, INTERRUPTED)
            except StorageError:
                pass  # a full disk: the error that stopped the run says so; the run reads as interrupted anyway
            raise
        storage.set_status(name, FINISHED, result=result_summary(self.problem, result))
        return RunOutcome(name, result, evaluator.replayed, evaluator.simulated, existed, evaluator.copied)


def run_recorded(
    problem: Problem,
    method: str,
    budget: int,
    seed: int,
    options: Mapping[str, Any],
    storage: Storage,
    name: str,
    executor: Any = None,
    on_result: Callable[[int, np.ndarray, Evaluation], None] | None = None,
) -> RunOutcome:
    """Run (or resume) the named run, recording every evaluation.

    Args:
        problem: The problem.
        method: Any method of :func:`alliance.minimize`.
        budget: Evaluations.
        seed: Seed.
        options: The method's options (JSON-compatible values, since they are stored).
        storage: Where the records go.
        name: The run's name.
        executor: Anything with ``submit``; ``None`` evaluates in this process.
        on_result: Called after each evaluation (recorded or served) with ``(index, point, evaluation)``.

    Returns:
        The :class:`RunOutcome`.

    Raises:
        ConfigError: On a bad method, option or budget (nothing is recorded).
        StorageError: If the name is taken by a run with other settings (nothing is touched).

    Example:
        >>> from alliance import Problem
        >>> from alliance.harness import InMemoryStorage
        >>> p = Problem([(-1, 1)] * 2, lambda x: float(x @ x))
        >>> store = InMemoryStorage()
        >>> first = run_recorded(p, "random", 20, 0, {}, store, "demo")
        >>> again = run_recorded(p, "random", 20, 0, {}, store, "demo")
        >>> again.result == first.result, again.simulated, again.replayed
        (True, 0, 20)
    """
    return RunPlan(problem, method, budget, seed, options).run(storage, name, executor, on_result)
