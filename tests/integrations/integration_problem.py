"""A small constrained problem shared by the integration tests, with a recorder of the points evaluated.

(A module of its own, not conftest.py: every test folder has a conftest, and only one of them can be the
module named ``conftest``.)
"""

import numpy as np

LIMIT = 2.0
DIM = 3
BOUNDS = [(-5.0, 5.0)] * DIM


def objective(x: np.ndarray) -> float:
    return float(((x - 1.5) ** 2).sum())


def resource(x: np.ndarray) -> float:
    """Feasible when <= LIMIT: about half the box is feasible, and the unconstrained optimum is not."""
    return float(x.sum())


def evaluate(x: np.ndarray) -> tuple[float, list[float]]:
    return objective(x), [resource(x)]


class Recorder:
    """Wraps ``evaluate`` and keeps every point it is called with, in order."""

    def __init__(self) -> None:
        self.points: list[np.ndarray] = []

    def __call__(self, x: np.ndarray) -> tuple[float, list[float]]:
        self.points.append(np.array(x, dtype=float))
        return evaluate(x)


def recorded_minimize(budget: int, seed: int, method: str = "alliance", **options):
    """The points :func:`alliance.minimize` evaluates on the problem, in order, and its result."""
    from alliance import Problem, minimize

    rec = Recorder()
    result = minimize(Problem(BOUNDS, rec, resource_limits=[LIMIT]), method=method, budget=budget, seed=seed, **options)
    return np.array(rec.points), result
