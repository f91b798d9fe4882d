"""Problems: box bounds, one objective to minimize, and resources with hard limits.

A problem is evaluated one point at a time. One call yields both the objective and the resource
consumptions (one simulation gives both). A point ``x`` is *feasible* when ``resources[i] <= limits[i]``
for every resource ``i``. Evaluations that raise, or return a NaN, an infinite objective or a resource of
``-inf``, are *failed*: they count as evaluations, are infeasible and rank worst (objective ``+inf``), and
never stop a run. (An objective of ``-inf`` would otherwise be the best point of every run, whatever it
is; a resource of ``+inf`` is a consumption over any limit, and stays one.)

Ranking of evaluations, used by every optimizer's best-so-far tracking (:func:`rank_key`):

    feasible before infeasible; among feasible, lower objective first; among infeasible, lower
    violation ``v = sum_i max(0, r_i - L_i) / max(|L_i|, 1e-12)`` first, then lower objective.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from alliance.errors import EvaluationShapeError, ProblemError

__all__ = ["Evaluation", "Problem", "excess", "rank_key"]

OK = "ok"
FAILED = "failed"


@dataclass(frozen=True)
class Evaluation:
    """The outcome of evaluating one point.

    Attributes:
        objective: Value to minimize; ``inf`` for a failed evaluation.
        resources: Consumption of each resource, in the order of the problem's limits.
        status: ``"ok"`` or ``"failed"``.
        message: Why it failed (empty when it did not).
        info: Extra JSON-compatible details from the evaluation function (for example speed, fell).
        seconds: Wall time of the evaluation call, s. Not part of equality: two runs of the same
            point are the same evaluation however long they took.
    """

    objective: float
    resources: tuple[float, ...] = ()
    status: str = OK
    message: str = ""
    info: Mapping[str, Any] = field(default_factory=dict, compare=False)
    seconds: float = field(default=0.0, compare=False)

    @property
    def failed(self) -> bool:
        """Whether the evaluation failed (raised, returned NaN or an infinite objective, or the simulator diverged)."""
        return self.status != OK

    @classmethod
    def failure(cls, message: str, n_resources: int, seconds: float = 0.0) -> Evaluation:
        """A failed evaluation: infinite objective and resources, with the reason."""
        return cls(
            objective=math.inf,
            resources=(math.inf,) * n_resources,
            status=FAILED,
            message=message,
            seconds=seconds,
        )


#: Exact types that are real numbers without further checks: the common returns of an evaluation function.
_PLAIN_REALS = frozenset({float, int, np.float64})


def _is_number(value: Any) -> bool:
    """A real number (Python's or NumPy's), not a bool and not a string: ``True`` must not pass for 1."""
    if type(value) in _PLAIN_REALS:  # ``type(True)`` is bool, so a bool never takes this path
        return True
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def _resource_values(resources: Any) -> tuple[float, ...]:
    """``resources`` flattened to floats; :class:`TypeError` or :class:`ValueError` if one is not a real number.

    A flat tuple or list of floats, or a real-valued NumPy array, takes a fast path; anything else is
    checked element by element (so a bool, a string or ``None`` among them is refused).
    """
    if isinstance(resources, np.ndarray) and resources.dtype.kind in "iuf":
        return tuple(resources.astype(float, copy=False).reshape(-1).tolist())
    if type(resources) is tuple or type(resources) is list:
        kinds = set(map(type, resources))
        if kinds <= {float}:
            return tuple(resources)
        if kinds <= {float, np.float64}:
            return tuple(map(float, resources))
    if isinstance(resources, str | bytes) or not all(
        _is_number(v) for v in np.asarray(resources, dtype=object).reshape(-1)
    ):
        raise TypeError("not numbers")
    return tuple(np.asarray(resources, dtype=float).reshape(-1).tolist())


def excess(used: float, limit: float) -> float:
    """How far a consumption is over its limit: ``used - limit`` (``<= 0`` within it), ``inf`` for NaN.

    The one formula every ranking and every peer's constraint is built on.
    """
    return math.inf if math.isnan(used) else float(used - limit)


def _violation(resources: Sequence[float], limits: Sequence[float]) -> float:
    """``v`` of the module docstring; :func:`excess` written out, since every ranking calls it."""
    total = 0.0
    for used, limit in zip(resources, limits):
        if used > limit:
            total += (used - limit) / max(abs(limit), 1e-12)
        elif used != used:  # NaN: an infinite excess, as excess() has it
            total += math.inf / max(abs(limit), 1e-12)
    return total


def rank_key(evaluation: Evaluation, limits: Sequence[float]) -> tuple[int, float, float]:
    """Sort key under which the best evaluation comes first (see the module docstring)."""
    violation = _violation(evaluation.resources, limits)
    if evaluation.failed:
        return (2, math.inf, math.inf)
    if violation == 0.0:
        return (0, evaluation.objective, 0.0)
    return (1, violation, evaluation.objective)


class Problem:
    """A box-bounded problem with one objective to minimize and optional hard resource limits.

    Args:
        bounds: ``(d, 2)`` array-like of ``(low, high)`` per variable, with ``low < high``, finite.
        evaluate: Callable taking a 1-D NumPy array of length ``d`` and returning a float, a pair
            ``(objective, resources)`` with one resource per limit, or an :class:`Evaluation`.
            It must be picklable to run in a process pool or on a cluster.
        resource_limits: Upper limit of each resource; ``()`` for an unconstrained problem.
        names: Optional name of each variable.
        name: Name of the problem, stored with records.
        version: Version of the problem's definition, stored with records so that results obtained with
            a different definition are never mixed up.
        deterministic: Whether the same point always gives the same evaluation (a simulation with no
            randomness of its own, as the walking task's). A recorded run then simulates a point asked
            again (the paper's GA evaluates every individual in every generation) only once, and records
            the copy; the result is the same either way.
        engine: The software that computes the function, with its version (the walking task's:
            ``"mujoco 4.0.1"``), or ``None``. It is stored with a run's settings, so that a run recorded under
            another engine, whose evaluations may differ in the last digits, is not resumed with this one.

    Raises:
        ProblemError: On malformed bounds, limits or names.

    Example:
        >>> import numpy as np
        >>> p = Problem([(-1, 1), (-1, 1)], lambda x: float(x @ x), resource_limits=())
        >>> p.evaluate(np.array([0.5, 0.0])).objective
        0.25
    """

    def __init__(
        self,
        bounds: Any,
        evaluate: Callable[[np.ndarray], Any],
        resource_limits: Sequence[float] = (),
        names: Sequence[str] | None = None,
        *,
        name: str = "problem",
        version: str = "1",
        deterministic: bool = False,
        engine: str | None = None,
    ) -> None:
        try:
            raw = np.array(bounds, dtype=object) if not isinstance(bounds, np.ndarray) else bounds
            if raw.dtype.kind not in "iuf" and not all(_is_number(v) for v in raw.reshape(-1)):
                raise TypeError("not numbers")
            array = np.array(bounds, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ProblemError(f"bounds must be a (d, 2) array of numbers (low, high), got {bounds!r}") from exc
        if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] == 0:
            raise ProblemError(
                f"bounds must have shape (d, 2) with d >= 1, one (low, high) pair per variable; got shape {array.shape}"
            )
        if not np.all(np.isfinite(array)):
            bad = int(np.flatnonzero(~np.all(np.isfinite(array), axis=1))[0])
            raise ProblemError(f"bounds must be finite; variable {bad} has {tuple(array[bad])}")
        low, high = array[:, 0], array[:, 1]
        if np.any(low >= high):
            bad = int(np.flatnonzero(low >= high)[0])
            raise ProblemError(f"bounds need low < high; variable {bad} has low={low[bad]:g}, high={high[bad]:g}")
        with np.errstate(over="ignore"):
            width = high - low
        if not np.all(np.isfinite(width)):  # every sampler draws low + u * (high - low)
            bad = int(np.flatnonzero(~np.isfinite(width))[0])
            raise ProblemError(
                f"bounds: variable {bad}'s range, high - low = {high[bad]:g} - {low[bad]:g}, is beyond the largest float "
                "(1.8e308), which no sampler can draw from; rescale the variable"
            )
        if not callable(evaluate):
            raise ProblemError(f"evaluate must be callable, got {type(evaluate).__name__}")
        try:
            if isinstance(resource_limits, str | bytes) or not all(_is_number(v) for v in resource_limits):
                raise TypeError("not numbers")
            limits = tuple(float(v) for v in resource_limits)
        except (TypeError, ValueError) as exc:
            raise ProblemError(f"resource_limits must be a sequence of numbers, got {resource_limits!r}") from exc
        if any(math.isnan(v) for v in limits):
            raise ProblemError(f"resource_limits must not be NaN, got {limits}")
        if names is not None:
            names = tuple(str(n) for n in names)
            if len(names) != array.shape[0]:
                raise ProblemError(f"names must have one entry per variable ({array.shape[0]}), got {len(names)}")
        self.bounds = array
        self.bounds.setflags(write=False)
        self.function = evaluate
        self.resource_limits = limits
        self.names = names
        self.name = str(name)
        self.version = str(version)
        if not isinstance(deterministic, bool):
            raise ProblemError(f"deterministic must be True or False, got {deterministic!r}")
        self.deterministic = deterministic
        if engine is not None and (not isinstance(engine, str) or not engine.strip()):
            raise ProblemError(f"engine must be a non-empty string such as 'mujoco 4.0.1', or None; got {engine!r}")
        self.engine = engine

    @property
    def dim(self) -> int:
        """Number of variables."""
        return int(self.bounds.shape[0])

    @property
    def lower(self) -> np.ndarray:
        """Lower bound of each variable."""
        return self.bounds[:, 0]

    @property
    def upper(self) -> np.ndarray:
        """Upper bound of each variable."""
        return self.bounds[:, 1]

    @property
    def n_resources(self) -> int:
        """Number of constrained resources."""
        return len(self.resource_limits)

    def check_point(self, x: Any) -> np.ndarray:
        """Return ``x`` as a float vector of the right length, or raise :class:`ProblemError`."""
        try:
            point = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ProblemError(f"a point must be {self.dim} numbers, got {x!r}") from exc
        if point.shape != (self.dim,):
            raise ProblemError(f"expected a point of {self.dim} values, got shape {point.shape}")
        return point

    def feasible(self, evaluation: Evaluation) -> bool:
        """Whether an evaluation succeeded and respects every resource limit."""
        return not evaluation.failed and all(u <= L for u, L in zip(evaluation.resources, self.resource_limits))

    def evaluate(self, x: Any) -> Evaluation:
        """Evaluate one point; failures of the function become failed evaluations.

        Raises:
            ProblemError: If ``x`` has the wrong length.
            EvaluationShapeError: If the function returns a value of the wrong shape or type.
        """
        point = self.check_point(x)
        start = time.perf_counter()
        try:
            raw = self.function(point.copy())
        except Exception as exc:  # the function's failure is data, not a crash
            return Evaluation.failure(f"{type(exc).__name__}: {exc}", self.n_resources, time.perf_counter() - start)
        seconds = time.perf_counter() - start
        return self.coerce(raw, seconds)

    def coerce(self, raw: Any, seconds: float = 0.0) -> Evaluation:
        """Turn what an evaluation function returned into a validated :class:`Evaluation`."""
        if isinstance(raw, Evaluation):
            evaluation = raw
            if len(evaluation.resources) != self.n_resources:
                raise EvaluationShapeError(
                    f"expected {self.n_resources} resource value(s), got {len(evaluation.resources)}"
                )
            if evaluation.failed:
                return Evaluation.failure(evaluation.message or "failed", self.n_resources, seconds)
            objective, resources, info = evaluation.objective, evaluation.resources, evaluation.info
        else:
            info = {}
            if (
                isinstance(raw, tuple | list)
                and len(raw) == 2
                and (type(raw[1]) in (tuple, list) or isinstance(raw[1], np.ndarray) or not np.isscalar(raw[1]))
            ):
                objective, resources = raw
            elif self.n_resources == 0:
                objective, resources = raw, ()
            else:
                raise EvaluationShapeError(
                    f"expected (objective, resources) with {self.n_resources} resource value(s), got {raw!r}"
                )
            try:
                resources = _resource_values(resources)
            except (TypeError, ValueError) as exc:
                raise EvaluationShapeError(f"resources must be numbers, got {resources!r}") from exc
            if len(resources) != self.n_resources:
                raise EvaluationShapeError(
                    f"expected {self.n_resources} resource value(s), got {len(resources)}: {list(resources)}"
                )
        if not _is_number(objective) and not (
            isinstance(objective, np.ndarray) and objective.shape == () and objective.dtype.kind in "iuf"
        ):
            raise EvaluationShapeError(
                f"the objective must be a number, got {type(objective).__name__} {objective!r} (a bool or a string is not)"
            )
        objective = float(objective)
        if type(resources) is not tuple or not all(type(r) is float for r in resources):  # an Evaluation's own
            if not all(_is_number(r) for r in resources):
                raise EvaluationShapeError(f"resources must be numbers, got {list(resources)!r}")
            resources = tuple(float(r) for r in resources)
        if not math.isfinite(objective) or any(math.isnan(r) or r == -math.inf for r in resources):
            return Evaluation.failure(
                f"{'NaN' if math.isnan(objective) or any(map(math.isnan, resources)) else 'infinity'} in evaluation "
                f"(objective={objective}, resources={resources}): not a value any point can be ranked by",
                self.n_resources,
                seconds,
            )
        return Evaluation(objective, resources, OK, "", dict(info), seconds)

    def __repr__(self) -> str:
        return f"Problem(name={self.name!r}, dim={self.dim}, resource_limits={self.resource_limits})"
