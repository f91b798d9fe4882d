"""Uniform random search: every point independent and uniform in the bounds.

Batches of ``batch`` points are drawn row by row from one generator, so the sequence of points does not
depend on the batch size.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from alliance.optim._checks import check_batch
from alliance.optim._rng import Seed
from alliance.optim.base import Optimizer
from alliance.optim.problem import Evaluation, Problem

__all__ = ["RandomSearch"]


class RandomSearch(Optimizer):
    """Uniform random search.

    Args:
        problem: The problem.
        budget: Number of evaluations.
        seed: Seed.
        batch: Points per ask (for parallel evaluation); does not change the points drawn.

    Example:
        >>> from alliance import Problem
        >>> p = Problem([(0, 1)], lambda x: float(x[0]))
        >>> rs = RandomSearch(p, budget=10, seed=0)
        >>> len(rs.ask())
        10
    """

    method = "random"

    def __init__(self, problem: Problem, budget: int, seed: Seed = 0, batch: int = 100) -> None:
        super().__init__(problem, budget, seed)
        check_batch(batch)
        self._check_size(batch, "batch")
        self.batch = batch

    def _ask(self, limit: int) -> list[np.ndarray]:
        n = min(limit, self.batch)
        return list(self.rng.uniform(self.problem.lower, self.problem.upper, size=(n, self.problem.dim)))

    def _tell(self, points: list[np.ndarray], evaluations: list[Evaluation]) -> None:
        pass

    def configuration(self) -> dict[str, Any]:
        return {"batch": self.batch}

    def _result_extra(self) -> dict[str, Any]:
        return {"extra": {"batch": self.batch}}
