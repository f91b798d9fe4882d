r"""CMA-ES from pycma, in normalized coordinates, with pycma's own constraint handling.

Variables are mapped to :math:`z = (x - \ell)/(u - \ell) \in [0, 1]^d`; pycma runs with ``bounds=[0, 1]``
(its ``BoundTransform``), ``sigma0`` (default 0.3) and a starting mean drawn uniformly from the box with the
optimizer's seed, or, given ``x0`` (a warm start, in the problem's units), :math:`z_0 = (x_0 - \ell)/(u - \ell)`.
With resource limits, constraints :math:`g_i = r_i - L_i \le 0` go to ``cma.ConstrainedFitnessAL`` (pycma's
augmented Lagrangian), whose multipliers are updated after every generation; objective and constraints come
from one evaluation (looked up, never recomputed).

When pycma's own termination criteria fire before the budget is spent, a new run starts from a fresh
random mean (plain restarts; from ``x0`` again when one is given, as ``cma.fmin`` restarts), so the whole
budget is used. A last generation cut short by the budget is
evaluated but not told to pycma. pycma draws from :mod:`numpy.random`; it runs inside a private copy of
that global state.
"""

from __future__ import annotations

import contextlib
import math
import os
import warnings
from typing import Any, ClassVar

import cma
import numpy as np

from alliance.errors import ConfigError
from alliance.optim._checks import check_start
from alliance.optim._rng import IsolatedGlobalRNG, Seed, seed_int
from alliance.optim.base import FailureStandIn, Optimizer, excesses
from alliance.optim.problem import Evaluation, Problem

__all__ = ["CMAES"]

#: The folder, in the working folder, where pycma's loggers write by default.
_PYCMA_LOG_FOLDER = "outcmaes"


class CMAES(Optimizer):
    """CMA-ES (pycma) with restarts and augmented-Lagrangian constraints.

    Args:
        problem: The problem.
        budget: Number of evaluations.
        seed: Seed.
        sigma0: Initial step size as a fraction of each variable's range.
        popsize: Population size (pycma's default ``4 + 3 ln d`` when None).
        cma_options: Further options passed to ``cma.CMAEvolutionStrategy``.
        x0: Optional starting mean, in the problem's units (a warm start from a known point, such as a gait;
            pair it with a smaller ``sigma0`` to search near it); ``None``: drawn uniformly from the box.

    Raises:
        ConfigError: On a problem of one variable (pycma does not support 1-D), a ``sigma0`` outside
            (0, 1] or not a number (a boolean is not), or a ``popsize`` that is not an integer >= 2.

    Example:
        >>> from alliance import Problem
        >>> p = Problem([(-5, 5)] * 3, lambda x: float(x @ x))
        >>> es = CMAES(p, budget=100, seed=0)
        >>> len(es.ask())
        7
    """

    method = "cma"
    added_settings: ClassVar[dict[str, Any]] = {"x0": None}

    def __init__(
        self,
        problem: Problem,
        budget: int,
        seed: Seed = 0,
        sigma0: float = 0.3,
        popsize: int | None = None,
        cma_options: dict[str, Any] | None = None,
        x0: Any = None,
    ) -> None:
        super().__init__(problem, budget, seed)
        if problem.dim < 2:
            raise ConfigError(
                f"CMA-ES needs at least 2 variables; this problem has {problem.dim} (pycma does not support 1-D "
                "optimization: it may bail out or work poorly). Use method alliance, ga, random or optuna instead"
            )
        if isinstance(sigma0, bool) or not isinstance(sigma0, int | float) or not 0 < sigma0 <= 1:
            raise ConfigError(f"sigma0 must be a fraction of the range in (0, 1], got {sigma0!r}")
        if popsize is not None and (isinstance(popsize, bool) or not isinstance(popsize, int) or popsize < 2):
            raise ConfigError(f"popsize must be an integer >= 2 or None, got {popsize!r}")
        if cma_options is not None and not isinstance(cma_options, dict):
            raise ConfigError(f"cma_options must be a dict of pycma options, got {cma_options!r}")
        if popsize is not None:
            self._check_size(popsize, "popsize", 4 + int(3 * math.log(problem.dim)))
        self.sigma0, self.popsize = float(sigma0), popsize
        self.cma_options = dict(cma_options or {})
        self._span = problem.upper - problem.lower
        self.x0 = None if x0 is None else check_start(x0, problem.lower, problem.upper)
        self._stand_in = FailureStandIn()
        self._lookup: dict[bytes, Evaluation] = {}
        self.restarts = -1
        self._es: cma.CMAEvolutionStrategy | None = None
        self._al: cma.ConstrainedFitnessAL | None = None
        self._asked_z: list[np.ndarray] = []

    def _new_run(self) -> cma.CMAEvolutionStrategy:
        """Start a new (restarted) run of pycma; return its strategy, also kept as ``self._es``."""
        self.restarts += 1
        seed = seed_int(self.rng)
        options = {"bounds": [0.0, 1.0], "seed": seed, "verbose": -9, "verb_log": 0, "verb_disp": 0}
        if self.popsize is not None:
            options["popsize"] = self.popsize
        options.update(self.cma_options)
        if self.x0 is None:
            x0 = self.rng.uniform(0.0, 1.0, size=self.problem.dim)
        else:
            x0 = (self.x0 - self.problem.lower) / self._span
        self._random = IsolatedGlobalRNG(seed)
        with self._random, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                self._es = cma.CMAEvolutionStrategy(x0, self.sigma0, options)
            except Exception as exc:
                raise ConfigError(f"pycma rejected the options {self.cma_options}: {exc}") from exc
            if self.problem.n_resources:
                # logging=0: pycma would otherwise write outcmaes/._outauglagf*.logdata into the working folder;
                # its AugmentedLagrangian still makes that folder when it is built, so it is built here and the
                # folder removed again when it made it (empty: nothing is logged)
                made = not os.path.exists(_PYCMA_LOG_FOLDER)
                self._al = cma.ConstrainedFitnessAL(
                    self._objective, self._constraints, dimension=self.problem.dim, logging=0
                )
                self._al.al  # noqa: B018  (builds it)
                if made:
                    with contextlib.suppress(OSError):  # not empty, or not there: leave it
                        os.rmdir(_PYCMA_LOG_FOLDER)
        return self._es

    def _objective(self, z: np.ndarray) -> float:
        return self._stand_in.objective(self._lookup[np.asarray(z, dtype=float).tobytes()])

    def _constraints(self, z: np.ndarray) -> list[float]:
        return excesses(self._lookup[np.asarray(z, dtype=float).tobytes()], self.problem.resource_limits)

    def _ask(self, limit: int) -> list[np.ndarray]:
        es = self._es
        if es is None or es.stop():
            es = self._new_run()
        with self._random, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._asked_z = [np.asarray(z, dtype=float) for z in es.ask()]
        return [self.problem.lower + z * self._span for z in self._asked_z[:limit]]

    def _tell(self, points: list[np.ndarray], evaluations: list[Evaluation]) -> None:
        if len(evaluations) < len(self._asked_z):
            return  # the budget cut this generation short
        es = self._es
        if es is None:  # the base class tells only what was asked, and asking starts a run
            raise RuntimeError("CMA-ES was told evaluations before it asked for points")
        self._lookup = {z.tobytes(): e for z, e in zip(self._asked_z, evaluations)}
        with self._random, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if self._al is not None:
                values = [self._al(z) for z in self._asked_z]
                es.tell(self._asked_z, values)
                self._al.update(es)
            else:
                es.tell(self._asked_z, [self._stand_in.objective(e) for e in evaluations])

    def configuration(self) -> dict[str, Any]:
        return {
            "sigma0": self.sigma0,
            "popsize": self.popsize,
            "cma_options": dict(self.cma_options),
            "x0": None if self.x0 is None else self.x0.tolist(),
        }

    def _result_extra(self) -> dict[str, Any]:
        return {"extra": {"restarts": max(self.restarts, 0), "sigma0": self.sigma0, "popsize": self.popsize}}
