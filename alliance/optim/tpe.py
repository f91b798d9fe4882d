"""Optuna's TPE sampler, with the limits given through its ``constraints_func``.

Each asked trial suggests ``x{i}`` uniformly bounded by the problem's box. Before ``study.tell`` the
trial's constraint values ``r_i - L_i`` (``<= 0`` feasible, Optuna's convention) are stored as a user
attribute that ``constraints_func`` reads back: TPE then prefers feasible trials and ranks infeasible ones
by their violation. Failed evaluations are told as failed trials (TPE ignores them). ``batch`` trials are
asked at once (TPE's constant liar handles the pending ones). The study is in memory; Optuna's logging is
lowered to warnings.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import optuna

from alliance.optim._checks import check_batch
from alliance.optim._rng import Seed, seed_int
from alliance.optim.base import Optimizer, excesses
from alliance.optim.problem import Evaluation, Problem

__all__ = ["OptunaTPE"]

_CONSTRAINTS = "alliance_constraints"


def _constraints(trial: optuna.trial.FrozenTrial) -> list[float]:
    return trial.user_attrs[_CONSTRAINTS]


class OptunaTPE(Optimizer):
    """Optuna's TPE behind the package's protocol.

    Args:
        problem: The problem.
        budget: Number of evaluations.
        seed: Seed.
        batch: Trials asked at once.
        n_startup_trials: Random trials before TPE starts modelling (Optuna's default 10).

    Example:
        >>> from alliance import Problem
        >>> p = Problem([(-5, 5)] * 2, lambda x: float(x @ x))
        >>> len(OptunaTPE(p, budget=5, seed=0).ask())
        1
    """

    method = "optuna"

    def __init__(
        self, problem: Problem, budget: int, seed: Seed = 0, batch: int = 1, n_startup_trials: int = 10
    ) -> None:
        super().__init__(problem, budget, seed)
        check_batch(batch)
        self._check_size(batch, "batch")
        self.batch, self.n_startup_trials = batch, n_startup_trials
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sampler = optuna.samplers.TPESampler(
                seed=seed_int(self.rng),
                n_startup_trials=n_startup_trials,
                constraints_func=_constraints if problem.n_resources else None,
            )
            self._study = optuna.create_study(direction="minimize", sampler=sampler)
        self._trials: list[optuna.trial.Trial] = []

    def _ask(self, limit: int) -> list[np.ndarray]:
        self._trials, points = [], []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(min(limit, self.batch)):
                trial = self._study.ask()
                points.append(
                    np.array([trial.suggest_float(f"x{i}", lo, hi) for i, (lo, hi) in enumerate(self.problem.bounds)])
                )
                self._trials.append(trial)
        return points

    def _tell(self, points: list[np.ndarray], evaluations: list[Evaluation]) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for trial, evaluation in zip(self._trials, evaluations):
                if evaluation.failed:
                    self._study.tell(trial, state=optuna.trial.TrialState.FAIL)
                    continue
                trial.set_user_attr(_CONSTRAINTS, excesses(evaluation, self.problem.resource_limits))
                self._study.tell(trial, evaluation.objective)

    def configuration(self) -> dict[str, Any]:
        return {"batch": self.batch, "n_startup_trials": self.n_startup_trials}

    def _result_extra(self) -> dict[str, Any]:
        return {"extra": {"batch": self.batch}}
