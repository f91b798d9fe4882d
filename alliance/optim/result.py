"""The frozen result record that every optimizer returns."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Result"]


@dataclass(frozen=True, eq=False)
class Result:
    """What an optimization run found.

    Attributes:
        method: The method name given to :func:`alliance.minimize`.
        x: Best point: the best feasible point ever evaluated, or the least infeasible if none was.
        objective: Its objective (``inf`` if every evaluation failed).
        resources: Its resource consumptions.
        feasible: Whether ``x`` respects every limit.
        evaluations: Number of evaluations performed (never more than the budget).
        history: ``(cumulative evaluations, best feasible objective so far)`` after every evaluation;
            the best is ``inf`` until a feasible point is found.
        stop: Why the run stopped, as a mapping of reason to value (e.g. ``{"budget": 2000}``).
        seed: The seed the run used (the entropy drawn when it was given ``None``; ``None`` when it was given
            a ``numpy.random.Generator``).
        failed: Number of failed evaluations.
        feasible_count: Number of feasible evaluations.
        iterations: Iterations run (Alliance Algorithm), else ``None``.
        evaluations_per_iteration: Evaluations each iteration took (Alliance Algorithm), else ``()``.
        extra: Method-specific details.
        info: The ``info`` of the best point's evaluation (for the walking task: speed, energy, fell,
            fall time), so that nobody has to look the best point up in the records; ``{}`` if none.
    """

    method: str
    x: np.ndarray
    objective: float
    resources: tuple[float, ...]
    feasible: bool
    evaluations: int
    history: tuple[tuple[int, float], ...]
    stop: dict[str, Any]
    seed: Any = None
    failed: int = 0
    feasible_count: int = 0
    iterations: int | None = None
    evaluations_per_iteration: tuple[int, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)
    info: Mapping[str, Any] = field(default_factory=dict)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Result):
            return NotImplemented
        return (
            self.method == other.method
            and np.array_equal(self.x, other.x)
            and self.objective == other.objective
            and self.resources == other.resources
            and self.feasible == other.feasible
            and self.evaluations == other.evaluations
            and self.history == other.history
            and self.stop == other.stop
            and self.iterations == other.iterations
            and self.evaluations_per_iteration == other.evaluations_per_iteration
        )

    __hash__ = None  # type: ignore[assignment]  # typeshed has object.__hash__ a method; None marks it unhashable

    @property
    def best_history(self) -> np.ndarray:
        """The history as a ``(evaluations, 2)`` float array, for plotting."""
        return np.array(self.history, dtype=float).reshape(-1, 2)
