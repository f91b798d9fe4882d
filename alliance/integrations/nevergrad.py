"""The Alliance Algorithm as a Nevergrad optimizer, registered in ``ng.optimizers.registry``.

Importing this module registers ``"AllianceAlgorithm"`` (the paper's AA, method ``"alliance"``) and, where
this checkout has them, ``"AdaptiveAllianceAlgorithm"`` (method ``"alliance-adaptive"``) and
``"CMAAllianceAlgorithm"`` (method ``"alliance-cma"``, the covariance-adapted AA); other settings come
from :class:`ParametrizedAlliance`, Nevergrad's way of configuring a family of optimizers.

**Parametrization.** Every leaf must be a float ``ng.p.Array`` or ``ng.p.Scalar`` with finite lower and
upper bounds (containers: ``Instrumentation``, ``Tuple``, ``Dict``; ``Constant`` leaves are kept as they
are). The AA searches the box of the leaves' *values*, element by element in the order of
``ng.p.helpers.flatten`` (an ``ng.p.Log`` leaf on the log of its range), and each point is set as the
values of a child of the parametrization, so the candidate's ``value`` is exactly the AA's point.

**Constraints.** The ``constraint_violation`` given to ``tell`` (or the functions given to ``minimize``;
Nevergrad's convention: ``> 0`` is violated) are the AA's hard limits: the AA's one resource is
``sum_i max(0, cv_i)``, with the limit 0. The AA takes the loss as it was told, not Nevergrad's penalized
loss. A loss that is NaN or infinite is a failed evaluation. A point of the AA that breaks a cheap
constraint registered on the parametrization (``register_cheap_constraint``) is a failed evaluation too,
known without evaluating it: it is never handed out, but counts against the AA's budget.

**Order and parallelism.** With ``num_workers=k`` the AA runs its streaming schedule with ``batch=k``
(``schedule="pipeline"``). It takes results in the order it handed its points out, whatever order they are
told in, so its run depends only on the results. ``minimize(f, executor)`` keeps up to ``k`` of the AA's
points evaluating and waits for the oldest one, so the run is the same with any executor and timing.
Through ``ask``, when the AA has no point ready (it waits for the result of an earlier one), the candidate
is drawn uniformly in the box from ``parametrization.random_state``; its result is not told to the AA (it
counts against the budget, and may still be the recommendation).

**Seeding.** The AA's seed is drawn from ``parametrization.random_state`` at the first ``ask``, so
``optimizer.parametrization.random_state.seed(s)`` (or seeding the parametrization before creating the
optimizer) makes the run deterministic, as for Nevergrad's own optimizers. With ``num_workers=1``, the
candidates are exactly the points :func:`alliance.minimize` evaluates with the seed
:func:`aa_seed` gives.

Example:
    >>> import nevergrad as ng
    >>> import alliance.integrations.nevergrad  # registers the optimizers
    >>> param = ng.p.Array(shape=(2,), lower=-5, upper=5)
    >>> param.random_state.seed(0)
    >>> opt = ng.optimizers.registry["AllianceAlgorithm"](param, budget=300)
    >>> best = opt.minimize(lambda x: float(((x - 1) ** 2).sum()), constraint_violation=[lambda x: x[0] - 0.5])
    >>> bool(best.value[0] <= 0.5), round(float(((best.value - 1) ** 2).sum()), 1)
    (True, 0.3)
"""

from __future__ import annotations

import math
import time
import typing as tp
from collections import deque

import nevergrad as ng
import numpy as np
from nevergrad.optimization import base

from alliance.errors import ConfigError
from alliance.optim.base import Optimizer as AAOptimizer
from alliance.optim.minimize import METHODS, make_optimizer
from alliance.optim.problem import Evaluation, Problem

__all__ = [
    "AdaptiveAllianceAlgorithm",
    "AllianceAlgorithm",
    "CMAAllianceAlgorithm",
    "ParametrizedAlliance",
    "aa_seed",
    "box_of",
]

UNBOUNDED = 2**62  # the AA's budget when Nevergrad's is None


def _never_called(x: np.ndarray) -> float:  # Nevergrad's caller evaluates, never the AA's problem
    raise RuntimeError("the AA's problem is evaluated by Nevergrad's caller")


def aa_seed(random_state: np.random.RandomState) -> int:
    """The AA's seed drawn from a parametrization's random state (what the optimizer draws at its first ask)."""
    return int(random_state.randint(2**31 - 1))


class _Leaf(tp.NamedTuple):
    name: str
    shape: tuple[int, ...]
    lower: np.ndarray
    upper: np.ndarray
    log: bool


def box_of(parametrization: ng.p.Parameter) -> tuple[np.ndarray, list[_Leaf]]:
    """The AA's ``(d, 2)`` bounds for a parametrization, and its float leaves in order.

    Raises:
        ConfigError: If a leaf is not a float array or scalar with finite bounds (a choice, an integer,
            an unbounded array).
    """
    leaves: list[_Leaf] = []
    problems: list[str] = []
    skip: list[str] = []
    for name, param in ng.p.helpers.flatten(parametrization):
        label = name or type(param).__name__
        if any(name.startswith(s + ".") for s in skip):
            continue
        if isinstance(param, ng.p.Constant) or type(param) in (ng.p.Tuple, ng.p.Dict, ng.p.Instrumentation):
            continue
        if not isinstance(param, ng.p.Data):
            problems.append(f"{label} is a {type(param).__name__}")
            skip.append(name)
            continue
        if param.integer:
            problems.append(f"{label} is cast to integers")
            continue
        low, high = param.bounds
        value = np.asarray(param.value, dtype=float)
        if low is None or high is None or not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            problems.append(f"{label} ({param!r}) has no finite lower and upper bounds (give lower= and upper=)")
            continue
        if value.ndim == 0:  # a Scalar: bounds of shape (1,)
            low, high = np.asarray(low, dtype=float).reshape(()), np.asarray(high, dtype=float).reshape(())
        low, high = np.broadcast_to(low, value.shape).astype(float), np.broadcast_to(high, value.shape).astype(float)
        log = isinstance(param, ng.p.Log)
        leaves.append(_Leaf(name, value.shape, low, high, log))
    if problems:
        raise ConfigError(
            "the Alliance Algorithm takes a parametrization of bounded floats (ng.p.Array or ng.p.Scalar with "
            "lower= and upper=, in Instrumentation, Tuple or Dict); " + "; ".join(problems)
        )
    if not leaves:
        raise ConfigError("the parametrization has no float variable for the Alliance Algorithm to search")
    rows: list[tuple[float, float]] = []  # each coordinate's (lower, upper), in log units for a Log leaf
    for leaf in leaves:
        lo, hi = leaf.lower.ravel(), leaf.upper.ravel()
        if leaf.log:
            if np.any(lo <= 0):
                raise ConfigError(f"{leaf.name or 'the Log scalar'} needs a positive lower bound, got {lo.tolist()}")
            lo, hi = np.log(lo), np.log(hi)
        rows.extend(zip(lo, hi))
    return np.array(rows, dtype=float), leaves


class _AllianceOptimizer(base.Optimizer):
    """The AA behind Nevergrad's optimizer API; create it through :class:`ParametrizedAlliance`."""

    def __init__(
        self,
        parametrization: tp.Any,
        budget: int | None = None,
        num_workers: int = 1,
        config: ParametrizedAlliance | None = None,
    ) -> None:
        super().__init__(parametrization, budget=budget, num_workers=num_workers)
        self._config = config if config is not None else ParametrizedAlliance()
        self._box, self._leaves = box_of(self.parametrization)
        self._options = {"batch": num_workers, "schedule": "pipeline", **self._config.options}
        self._aa: AAOptimizer | None = None
        self._free: deque[tuple[int, np.ndarray]] = deque()  # asked from the AA, not yet in a candidate
        self._index: dict[str, int] = {}  # candidate uid -> index of its AA point, until told
        self._points: dict[int, np.ndarray] = {}  # outstanding AA points by index
        self._results: dict[int, Evaluation] = {}  # results not yet told to the AA
        self._raw: dict[str, tuple[float, float]] = {}  # uid -> (loss, violation) as the caller told them
        self._handed = 0
        self._told = 0

    # -- points and candidates -------------------------------------------------------------------------
    def _candidate(self, point: np.ndarray) -> ng.p.Parameter:
        child = self.parametrization.spawn_child()
        leaves = dict(ng.p.helpers.flatten(child))
        start = 0
        for leaf in self._leaves:
            size = int(np.prod(leaf.shape)) if leaf.shape else 1
            values = point[start : start + size]
            start += size
            if leaf.log:
                values = np.exp(values)
            values = np.clip(values.reshape(leaf.shape), leaf.lower, leaf.upper)  # exp(log(u)) may round past u
            target = leaves[leaf.name]
            target.value = float(values) if isinstance(target, ng.p.Scalar) else values
        return child

    def _ensure_aa(self) -> AAOptimizer:
        if self._aa is None:
            problem = Problem(self._box, _never_called, resource_limits=[0.0], name="nevergrad")
            budget = self.budget if self.budget is not None else UNBOUNDED
            seed = aa_seed(self._rng)
            self._aa = make_optimizer(problem, self._config.method, budget, seed, **self._options)
        return self._aa

    def _next_point(self) -> tuple[int, np.ndarray] | None:
        aa = self._ensure_aa()
        if not self._free and (aa.streaming or not aa.outstanding):
            for point in aa.ask():
                self._points[self._handed] = point
                self._free.append((self._handed, point))
                self._handed += 1
        return self._free.popleft() if self._free else None

    def _internal_ask_candidate(self) -> ng.p.Parameter:
        while True:
            taken = self._next_point()
            if taken is None:  # the AA waits for an earlier result: an independent uniform point
                point = self._rng.uniform(self._box[:, 0], self._box[:, 1])
                return self._candidate(point)
            index, point = taken
            candidate = self._candidate(point)
            if candidate.satisfies_constraints(self.parametrization):
                self._index[candidate.uid] = index
                return candidate
            # a cheap constraint of the parametrization is a hard limit known before evaluating
            self._results[index] = Evaluation.failure("breaks a cheap constraint of the parametrization", 1)
            self._tell_ready()

    # -- results ---------------------------------------------------------------------------------------
    def tell(
        self,
        candidate: ng.p.Parameter,
        loss: tp.Any,
        constraint_violation: tp.Any = None,
        penalty_style: tp.Any = None,
    ) -> None:
        """Nevergrad's ``tell``; the AA takes ``loss`` and ``constraint_violation`` as given (see the module)."""
        violation = 0.0
        if constraint_violation is not None:
            cv = np.asarray(constraint_violation, dtype=float).ravel()
            violation = float(np.sum(np.maximum(cv, 0.0))) if not np.any(np.isnan(cv)) else math.nan
        try:
            raw = float(loss)
        except (TypeError, ValueError):
            raw = math.nan  # a multi-objective loss: super().tell decides what to do with it
        if isinstance(candidate, ng.p.Parameter):
            self._raw[candidate.uid] = (raw, violation)
        super().tell(candidate, loss, constraint_violation=constraint_violation, penalty_style=penalty_style)

    def _internal_tell_candidate(self, candidate: ng.p.Parameter, loss: float) -> None:
        raw, violation = self._raw.pop(candidate.uid, (loss, 0.0))
        index = self._index.pop(candidate.uid, None)
        if index is None:  # an independent point: the AA did not ask for it
            return
        if not math.isfinite(raw) or math.isnan(violation):
            self._results[index] = Evaluation.failure(f"loss {raw}, violation {violation}", 1)
        else:
            self._results[index] = Evaluation(raw, (violation,))
        self._tell_ready()

    def _internal_tell_not_asked(self, candidate: ng.p.Parameter, loss: float) -> None:
        self._raw.pop(candidate.uid, None)  # a point the AA did not propose is not part of its run

    def _tell_ready(self) -> None:
        aa = self._ensure_aa()
        ready = 0
        while self._told + ready in self._results:
            ready += 1
        if not ready or (not aa.streaming and ready < aa.outstanding):
            return
        indices = range(self._told, self._told + ready)
        aa.tell([self._points.pop(i) for i in indices], [self._results.pop(i) for i in indices])
        self._told += ready

    def recommend(self) -> ng.p.Parameter:
        """The AA's best point (feasible first, then the lowest loss), as a candidate."""
        if self._aa is not None and self._aa.best[0] is not None:
            return self._candidate(self._aa.best[0])
        return super().recommend()

    @property
    def aa(self) -> AAOptimizer | None:
        """The package's AA optimizer behind this one (``None`` before the first ask), for its ``result``."""
        return self._aa

    # -- minimize with an executor ---------------------------------------------------------------------
    def minimize(
        self,
        objective_function: tp.Callable[..., tp.Any],
        executor: tp.Any = None,
        batch_mode: bool = False,
        verbosity: int = 0,
        constraint_violation: tp.Any = None,
        max_time: float | None = None,
    ) -> ng.p.Parameter:
        """Nevergrad's ``minimize``. With an executor and ``num_workers > 1``, up to ``num_workers`` of the
        AA's points are evaluated at once and the oldest is always waited for, so that the run does not
        depend on timing; ``batch_mode`` is then not used (the AA decides when a batch ends)."""
        if executor is None or self.num_workers == 1:
            return super().minimize(objective_function, executor, batch_mode, verbosity, constraint_violation, max_time)
        if self.budget is None:
            raise ConfigError("minimize() needs a budget: create the optimizer with budget=...")
        start = time.time()
        running: deque[tuple[ng.p.Parameter, tp.Any]] = deque()
        while max_time is None or time.time() < start + max_time:
            while len(running) < self.num_workers and self.num_ask < self.budget:
                taken = self._next_point()
                if taken is None:
                    break
                self._free.appendleft(taken)  # ask() takes it again, through Nevergrad's bookkeeping
                candidate = self.ask()
                running.append((candidate, executor.submit(objective_function, *candidate.args, **candidate.kwargs)))
            if not running:
                break
            candidate, job = running.popleft()
            loss = job.result()
            cv = None if constraint_violation is None else [f(candidate.value) for f in constraint_violation]
            self.tell(candidate, loss, cv)
            if verbosity:
                print(f"told {loss} ({self.num_tell} of {self.budget})")
        return self.provide_recommendation()


class ParametrizedAlliance(base.ConfiguredOptimizer):
    """The Alliance Algorithm for Nevergrad, configured.

    Args:
        method: The package's AA method: ``"alliance"`` (the paper's), ``"alliance-adaptive"`` or ``"alliance-cma"``.
        **options: Options of the AA (``n_tribes``, ``shrink``, ``replace``, ...); ``batch`` defaults to the
            optimizer's ``num_workers`` and ``schedule`` to ``"pipeline"``.

    Raises:
        ConfigError: On an unknown method or option.

    Example:
        >>> import nevergrad as ng
        >>> opt = ParametrizedAlliance(n_tribes=6)(ng.p.Array(shape=(3,), lower=0, upper=1), budget=50)
        >>> opt.minimize(lambda x: float(x.sum())).value.shape
        (3,)
    """

    # Nevergrad's qualifiers: the AA is designed for ask/tell and runs in parallel through its schedules
    recast = False
    one_shot = False
    no_parallelization = False

    def __init__(self, method: str = "alliance", **options: tp.Any) -> None:
        make_optimizer(Problem([(0.0, 1.0)], _never_called), method, 1, 0, **options)  # fail now on a bad option
        self.method = method
        self.options = dict(options)
        super().__init__(_AllianceOptimizer, {"method": method, "options": dict(options)}, as_config=True)


def _register(name: str, optimizer: ParametrizedAlliance) -> ParametrizedAlliance:
    if name in ng.optimizers.registry:  # a module imported twice (reload) registers once
        return ng.optimizers.registry[name]
    return optimizer.set_name(name, register=True)


AllianceAlgorithm = _register("AllianceAlgorithm", ParametrizedAlliance())
#: The adaptive AA (``None`` in a checkout whose :func:`alliance.minimize` has no ``"alliance-adaptive"``).
AdaptiveAllianceAlgorithm = (
    _register("AdaptiveAllianceAlgorithm", ParametrizedAlliance("alliance-adaptive"))
    if "alliance-adaptive" in METHODS
    else None
)
#: The covariance-adapted AA (``None`` in a checkout whose :func:`alliance.minimize` has no ``"alliance-cma"``).
CMAAllianceAlgorithm = (
    _register("CMAAllianceAlgorithm", ParametrizedAlliance("alliance-cma")) if "alliance-cma" in METHODS else None
)
