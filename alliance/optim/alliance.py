r"""The Alliance Algorithm (Lattarulo & van Dijk, RoboCup 2011, section 3), made exact as in SPEC §2.

Strength is :math:`s = -f(\theta)` (higher is stronger); demand is the vector of resource consumptions
:math:`r(\theta)`; a point is feasible when :math:`r_i(\theta) \le L_i` for all resources.

One **iteration**:

1. Sample tribes :math:`t = 0..N-1` uniformly in the sampling box :math:`B_k`; evaluate them (one batch).
   With ``elitist=True`` and ``k > 0``, tribe 0 is the best point found so far with its known evaluation
   (no re-evaluation) and only tribes 1..N-1 are sampled.
2. Every tribe starts as a singleton alliance. An alliance :math:`A` (a set of tribes) has ID
   :math:`\min A`, point :math:`\theta_A = c(\{\theta_t : t \in A\})` (default: the mean), and strength
   and demand of that point, evaluated once per distinct member set (cached for the iteration).
3. A **step**: the token goes to an alliance :math:`a` chosen by the token policy (default uniform)
   among those with an *unasked* tribe outside; it picks such a tribe :math:`x` (tribe policy, default
   uniform); :math:`b` is :math:`x`'s alliance and :math:`J = a \cup \{x\}`. The join happens iff

   .. math:: s(J) > s(a) \;\wedge\; s(J) > s(b) \;\wedge\; r(J) \le L.

   If refused and :math:`|a| \ge 2`, *replacement* tries :math:`K = a \cup \{x\} \setminus \{y\}` for the
   weakest member :math:`y` of :math:`a` with :math:`s(\{y\}) < s(\{x\})` (``replace="weakest"``; ``"all"``
   tries every such :math:`y`, weakest first; ``"none"`` never replaces), accepted on the same test; then
   :math:`y` becomes a singleton. After a move, :math:`b \setminus \{x\}` lives on (evaluated if it still
   has 2+ members). Every alliance whose membership changed forgets which tribes it has asked; a refused
   request marks :math:`x` as asked by :math:`a`.
4. The iteration has converged when no alliance has an unasked tribe; it also ends after
   ``step_cap`` steps (default :math:`50 N^2`) or when the budget is spent.

**Restart.** Box :math:`B_{k+1}` has side :math:`(1-\sigma)^{k+1}(u-\ell)` (``shrink`` :math:`\sigma`,
default 0.05), is centred on the best feasible point so far (else the least infeasible) and is shifted, not
clipped, to lie inside the bounds :math:`[\ell, u]`.

**Batch mode** (``batch=k``): a step hands tokens to up to :math:`k` distinct alliances (token policy
applied :math:`k` times without replacement, each holder choosing its tribe right after). With
``speculate="eager"`` (default) it evaluates in one batch all their :math:`J` together with every follow-up
each might need, computed against the state before the step: the remainder of :math:`b` and the first
replacement :math:`K`. With ``speculate="lazy"`` it evaluates the :math:`J` first, then as a second batch
only the follow-up each will need given its :math:`J` (fewer evaluations spent on unused follow-ups, smaller
batches). Then it applies the decisions in order,
re-checking each against the state the earlier ones left; a proposal whose holder no longer exists, or
whose tribe has joined it, is dropped. With :math:`k = 1` no speculation happens and the algorithm is
exactly the sequential one (same random draws, same evaluated points).

**Pipeline schedule** (``schedule="pipeline"``, beyond SPEC §2): the same steps, but the :math:`k` tokens
are never collected into a batch that waits for its slowest member. At most :math:`k` requests are
outstanding; each is drawn (token policy over the eligible alliances, then the tribe policy among the
holder's tribes neither asked nor already requested) against the state when a token comes free, so that
an alliance may hold several requests, one per tribe, as it would after refusals in a row; its
:math:`J` (with ``speculate="eager"`` and :math:`k > 1`, also its follow-ups, as above) starts evaluating
at once. Requests are decided strictly in the order they were drawn, each re-checked against the state the
earlier ones left; when the oldest is decided, a new one is drawn. Evaluations are taken in one at a time,
in the order they were started (the optimizer *streams*, see :mod:`alliance.optim.base`), so the run
depends only on the results, never on which worker finished first: the same seed gives the same run with
any executor and any number of workers. An iteration ends when no alliance is eligible and nothing is
outstanding, so each iteration's tribes are again one batch. With :math:`k = 1` it is the sequential
algorithm.

The run's result is the best point ever evaluated, tribes and alliances alike (base class tracking).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from alliance.errors import ConfigError
from alliance.optim._rng import Seed
from alliance.optim.base import Optimizer
from alliance.optim.problem import Evaluation, Problem

__all__ = [
    "AllianceAlgorithm",
    "AllianceConfig",
    "AllianceState",
    "mean_combination",
    "uniform_token",
    "uniform_tribe",
    "restart_box",
]

REPLACE_MODES = ("weakest", "all", "none")
SCHEDULES = ("batch", "pipeline")
_WAIT = object()  # yielded by the pipeline schedule: nothing more to start until an evaluation comes back

Members = frozenset[int]


def mean_combination(points: np.ndarray) -> np.ndarray:
    """The paper's combination: the mean of the member tribes' points (rows of ``points``)."""
    return points.mean(axis=0)


def uniform_token(rng: np.random.Generator, options: Sequence[tuple[int, ...]], algorithm: Any) -> int:
    """Token policy: index of the alliance (among ``options``, sorted by ID) that gets the token."""
    return int(rng.integers(len(options)))


def uniform_tribe(rng: np.random.Generator, options: Sequence[int], algorithm: Any) -> int:
    """Tribe policy: index of the tribe (among ``options``, sorted by ID) that the token holder asks."""
    return int(rng.integers(len(options)))


@dataclass(frozen=True)
class AllianceConfig:
    """Settings of the Alliance Algorithm; defaults are the paper's.

    Attributes:
        n_tribes: Tribes per iteration, N (paper: 10).
        shrink: Fraction by which the sampling box's side shrinks each iteration (paper: 0.05).
        combine: Maps the ``(m, d)`` array of member points (sorted by tribe ID) to the alliance's point.
        token_policy: ``(rng, alliances, algorithm) -> index`` choosing the token holder.
        tribe_policy: ``(rng, tribes, algorithm) -> index`` choosing the tribe the holder asks.
        replace: ``"weakest"``, ``"all"`` or ``"none"`` (see the module docstring).
        elitist: Carry the best point so far into each new iteration as tribe 0.
        step_cap: Safety cap on steps per iteration; ``None`` means ``50 * n_tribes**2``.
        batch: Tokens handed out at once (k); 1 is the sequential algorithm.
        speculate: With ``batch > 1``: ``"eager"`` evaluates each join together with every follow-up it
            might need, in one batch; ``"lazy"`` evaluates the follow-ups it does need in a second batch
            (with ``schedule="pipeline"``: when its request is decided).
        schedule: ``"batch"``: tokens are handed out ``batch`` at a time and each batch is evaluated
            before the next is drawn; ``"pipeline"``: up to ``batch`` requests are outstanding at all
            times, a new one drawn as soon as the oldest is decided (see the module docstring).
    """

    n_tribes: int = 10
    shrink: float = 0.05
    combine: Callable[[np.ndarray], np.ndarray] = mean_combination
    token_policy: Callable[..., int] = uniform_token
    tribe_policy: Callable[..., int] = uniform_tribe
    replace: str = "weakest"
    elitist: bool = True
    step_cap: int | None = None
    batch: int = 1
    speculate: str = "eager"
    schedule: str = "batch"

    def __post_init__(self) -> None:
        if isinstance(self.n_tribes, bool) or not isinstance(self.n_tribes, int) or self.n_tribes < 2:
            raise ConfigError(f"n_tribes must be an integer >= 2, got {self.n_tribes!r}")
        if not isinstance(self.shrink, int | float) or not 0.0 <= self.shrink < 1.0:
            raise ConfigError(f"shrink must be a number in [0, 1), got {self.shrink!r}")
        for name in ("combine", "token_policy", "tribe_policy"):
            if not callable(getattr(self, name)):
                raise ConfigError(f"{name} must be callable, got {getattr(self, name)!r}")
        if self.replace not in REPLACE_MODES:
            raise ConfigError(f"replace must be one of {REPLACE_MODES}, got {self.replace!r}")
        if not isinstance(self.elitist, bool):
            raise ConfigError(f"elitist must be True or False, got {self.elitist!r}")
        if self.step_cap is not None and (not isinstance(self.step_cap, int) or self.step_cap < 1):
            raise ConfigError(f"step_cap must be a positive integer or None, got {self.step_cap!r}")
        if isinstance(self.batch, bool) or not isinstance(self.batch, int) or self.batch < 1:
            raise ConfigError(f"batch must be an integer >= 1, got {self.batch!r}")
        if self.speculate not in ("eager", "lazy"):
            raise ConfigError(f"speculate must be 'eager' or 'lazy', got {self.speculate!r}")
        if self.schedule not in SCHEDULES:
            raise ConfigError(f"schedule must be one of {SCHEDULES}, got {self.schedule!r}")

    @property
    def max_steps(self) -> int:
        """The effective per-iteration step cap."""
        return self.step_cap if self.step_cap is not None else 50 * self.n_tribes**2


@dataclass(frozen=True)
class _Value:
    strength: float
    demand: tuple[float, ...]
    feasible: bool


@dataclass(frozen=True)
class AllianceState:
    """A snapshot of the algorithm between steps, for inspection and tests.

    Attributes:
        iteration: Index of the current iteration (0-based).
        box: ``(low, high)`` of the current sampling box.
        tribe_points: ``(N, d)`` points of the current tribes.
        alliances: Member tuples of every alliance, sorted by alliance ID (the lowest member).
        strengths: Strength of each alliance in ``alliances``.
        demands: Demand of each alliance in ``alliances``.
        evaluated_sets: Member sets evaluated this iteration, in order (carried elite excluded).
        asked: For each alliance in ``alliances``, the tribes it asked since its membership last changed.
        accepted: For each alliance in ``alliances``, whether it was formed by an accepted join or
            replacement (and so passed the resource test); singletons and what remains of an alliance that
            a tribe left were not.
        steps: Steps taken this iteration.
    """

    iteration: int
    box: tuple[np.ndarray, np.ndarray]
    tribe_points: np.ndarray
    alliances: tuple[tuple[int, ...], ...]
    strengths: tuple[float, ...]
    demands: tuple[tuple[float, ...], ...]
    evaluated_sets: tuple[frozenset[int], ...]
    asked: tuple[frozenset[int], ...]
    accepted: tuple[bool, ...] = ()
    steps: int = 0
    limits: tuple[float, ...] = field(default=())


def restart_box(
    center: np.ndarray, side: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A box of the given side centred on ``center``, shifted (not clipped) to lie inside the bounds."""
    low = np.clip(center - side / 2.0, lower, upper - side)
    return low, low + side


class AllianceAlgorithm(Optimizer):
    """The Alliance Algorithm with hard resource limits, driven by ask/tell.

    Args:
        problem: The problem to minimize.
        budget: Maximum number of evaluations.
        seed: Seed of the random stream (tribe sampling, token and tribe choices).
        config: An :class:`AllianceConfig`; or give its fields as keyword options.

    Example:
        >>> import numpy as np
        >>> from alliance import Problem
        >>> p = Problem([(-5, 5)] * 3, lambda x: float(x @ x))
        >>> aa = AllianceAlgorithm(p, budget=300, seed=1)
        >>> while not aa.stop():
        ...     points = aa.ask()
        ...     aa.tell(points, [p.evaluate(x) for x in points])
        >>> aa.result.evaluations
        300
    """

    method = "alliance"

    def __init__(
        self, problem: Problem, budget: int, seed: Seed = 0, config: AllianceConfig | None = None, **options: Any
    ) -> None:
        super().__init__(problem, budget, seed)
        if config is not None and options:
            raise ConfigError("give either config= or keyword options, not both")
        try:
            self.config = config if config is not None else AllianceConfig(**options)
        except TypeError as exc:
            known = ", ".join(AllianceConfig.__dataclass_fields__)
            raise ConfigError(f"unknown Alliance Algorithm option: {exc}; known options: {known}") from None
        self.iteration = -1
        self._evals_per_iteration: list[int] = []
        n, d = self.config.n_tribes, problem.dim
        self._side = problem.upper - problem.lower
        self._box = (problem.lower.copy(), problem.upper.copy())
        self._points = np.zeros((n, d))
        self._alliance_of: list[Members] = []
        self._asked_by: dict[Members, set[int]] = {}
        self._cache: dict[Members, _Value] = {}
        self._evaluated_sets: list[Members] = []
        self._accepted: set[Members] = set()
        self._steps = 0
        self._generated = 0  # evaluations started by the algorithm (asked, or about to be)
        self._finished = False
        # batch schedule: the member sets of the batch being evaluated and their points
        self._requested: list[Members] = []
        self._next: list[np.ndarray] | None = None
        # pipeline schedule: member sets started and not yet told, oldest first; points not yet asked
        self._issued: deque[Members] = deque()
        self._inflight: set[Members] = set()
        self._unsent: list[np.ndarray] = []
        self._started = False
        self._gen = self._run_pipeline() if self.streaming else self._run()

    # -- protocol glue --------------------------------------------------------------------------------
    @property
    def streaming(self) -> bool:  # type: ignore[override]
        """True with ``schedule="pipeline"``: points may be asked while earlier ones are outstanding."""
        return self.config.schedule == "pipeline"

    def _ask(self, limit: int) -> list[np.ndarray]:
        if self.streaming:
            if not self._started:
                self._started = True
                self._resume()
            batch, self._unsent = self._unsent, []
            return batch
        if self._next is None and not self._finished:
            self._advance(None)
        batch, self._next = self._next or [], None
        return batch

    def _tell(self, points: list[np.ndarray], evaluations: list[Evaluation]) -> None:
        if not self.streaming:
            self._advance(evaluations)
            return
        for evaluation in evaluations:  # one at a time: the run must not depend on how they were grouped
            members = self._issued.popleft()
            self._inflight.discard(members)
            self._store(members, evaluation)
            self._resume()

    def _advance(self, sent: list[Evaluation] | None) -> None:
        for members, evaluation in zip(self._requested, sent or ()):
            self._store(members, evaluation)
        try:
            self._requested = next(self._gen)
        except StopIteration:
            self._requested, self._next, self._finished = [], None, True
            self._stop_reasons.setdefault("budget", self.budget)
            return
        self._generated += len(self._requested)
        self._next = [self._point_of(s) for s in self._requested]

    def _resume(self) -> None:
        """Run the pipeline until it must wait for an evaluation; collect the member sets it starts."""
        while not self._finished:
            try:
                item = next(self._gen)
            except StopIteration:
                self._finished = True
                self._stop_reasons.setdefault("budget", self.budget)
                return
            if item is _WAIT:
                return
            self._generated += len(item)
            self._issued.extend(item)
            self._inflight.update(item)
            self._unsent.extend(self._point_of(s) for s in item)

    def _store(self, members: Members, evaluation: Evaluation) -> None:
        self._cache[members] = self._value_of(evaluation)
        self._evaluated_sets.append(members)
        self._evals_per_iteration[-1] += 1

    def _result_extra(self) -> dict[str, Any]:
        return {
            "iterations": len(self._evals_per_iteration),
            "evaluations_per_iteration": tuple(self._evals_per_iteration),
            "extra": {"config": {k: _describe(v) for k, v in vars(self.config).items()}},
        }

    # -- inspection -----------------------------------------------------------------------------------
    @property
    def alliances(self) -> list[Members]:
        """The current alliances, sorted by ID."""
        seen: dict[int, Members] = {}
        for members in self._alliance_of:
            seen.setdefault(min(members), members)
        return [seen[k] for k in sorted(seen)]

    def strength(self, members: Sequence[int] | Members) -> float:
        """Strength of an evaluated member set of the current iteration (``-objective``)."""
        return self._cache[frozenset(members)].strength

    @property
    def state(self) -> AllianceState:
        """A snapshot of the current iteration (see :class:`AllianceState`)."""
        alliances = self.alliances
        return AllianceState(
            iteration=self.iteration,
            box=(self._box[0].copy(), self._box[1].copy()),
            tribe_points=self._points.copy(),
            alliances=tuple(tuple(sorted(a)) for a in alliances),
            strengths=tuple(self._cache[a].strength if a in self._cache else math.nan for a in alliances),
            demands=tuple(self._cache[a].demand if a in self._cache else () for a in alliances),
            evaluated_sets=tuple(self._evaluated_sets),
            asked=tuple(frozenset(self._asked_by.get(a, ())) for a in alliances),
            accepted=tuple(a in self._accepted for a in alliances),
            steps=self._steps,
            limits=self.problem.resource_limits,
        )

    # -- the algorithm --------------------------------------------------------------------------------
    def _value_of(self, evaluation: Evaluation) -> _Value:
        return _Value(-evaluation.objective, evaluation.resources, self.problem.feasible(evaluation))

    def _point_of(self, members: Members) -> np.ndarray:
        if len(members) == 1:
            return self._points[next(iter(members))]
        point = np.asarray(self.config.combine(self._points[sorted(members)]), dtype=float)
        if point.shape != (self.problem.dim,):
            raise ConfigError(f"combine must return a point of {self.problem.dim} values, got shape {point.shape}")
        return np.clip(point, self.problem.lower, self.problem.upper)

    def _budget_left(self) -> int:
        return self.budget - self._generated

    def _need(self, sets: Sequence[Members]) -> Generator[list[Members], None, bool]:
        """Have the uncached member sets among ``sets`` evaluated (one batch); False when the budget ran out.

        Yields the sets; whoever drives the generator stores their evaluations before resuming it.
        """
        todo = list(dict.fromkeys(s for s in sets if s not in self._cache))
        if not todo:
            return True
        fits, room = [], self._budget_left()
        for members in todo:
            if members in self._inflight:  # pipeline: already started, costs nothing more
                fits.append(members)
            elif room > 0:
                fits.append(members)
                room -= 1
        if fits:
            yield fits
        return len(fits) == len(todo)

    def _start_iteration(self) -> Generator[list[Members], None, bool]:
        cfg, problem = self.config, self.problem
        n, d = cfg.n_tribes, problem.dim
        self.iteration += 1
        self._evals_per_iteration.append(0)
        best_x, best_eval = self.best
        if self.iteration > 0:
            self._side = self._side * (1.0 - cfg.shrink)
            self._box = restart_box(best_x, self._side, problem.lower, problem.upper)
        elite = cfg.elitist and self.iteration > 0 and best_x is not None
        first = 1 if elite else 0
        self._points = np.empty((n, d))
        self._points[first:] = self.rng.uniform(self._box[0], self._box[1], size=(n - first, d))
        self._cache, self._evaluated_sets, self._steps, self._accepted = {}, [], 0, set()
        if elite:
            self._points[0] = best_x
            self._cache[frozenset((0,))] = self._value_of(best_eval)
        self._alliance_of = [frozenset((t,)) for t in range(n)]
        self._asked_by = {a: set() for a in self._alliance_of}
        return (yield from self._need(self._alliance_of))

    def _asked_or_requested(self, holder: Members, requested: dict[Members, set[int]] | None) -> set[int]:
        """Tribes ``holder`` may not ask: those it asked, and (pipeline) those of its outstanding requests."""
        return self._asked_by[holder] | requested[holder] if requested and holder in requested else self._asked_by[holder]

    def _eligible(self, requested: dict[Members, set[int]] | None = None) -> list[Members]:
        """Alliances with a tribe outside that they have not asked (nor, in the pipeline, requested)."""
        n = self.config.n_tribes
        return [a for a in self.alliances if len(a) + len(self._asked_or_requested(a, requested)) < n]

    def _propose(
        self, eligible: list[Members], k: int, requested: dict[Members, set[int]] | None = None
    ) -> list[tuple[Members, int]]:
        cfg, n = self.config, self.config.n_tribes
        pool, proposals = list(eligible), []
        for _ in range(min(k, len(pool))):
            i = _checked(cfg.token_policy(self.rng, tuple(tuple(sorted(a)) for a in pool), self), len(pool), "token")
            holder = pool.pop(i)
            asked = self._asked_or_requested(holder, requested)
            options = [t for t in range(n) if t not in holder and t not in asked]
            j = _checked(cfg.tribe_policy(self.rng, tuple(options), self), len(options), "tribe")
            proposals.append((holder, options[j]))
        return proposals

    def _accepts(self, candidate: Members, holder: Members, other: Members) -> bool:
        v = self._cache[candidate]
        return v.feasible and v.strength > self._cache[holder].strength and v.strength > self._cache[other].strength

    def _replacements(self, holder: Members, x: int) -> list[int]:
        if self.config.replace == "none" or len(holder) < 2:
            return []
        sx = self._cache[frozenset((x,))].strength
        weaker = sorted((self._cache[frozenset((y,))].strength, y) for y in holder if self._cache[frozenset((y,))].strength < sx)
        ys = [y for _, y in weaker]
        return ys[:1] if self.config.replace == "weakest" else ys

    def _regroup(self, old: Sequence[Members], new: Sequence[Members]) -> None:
        for members in old:
            self._asked_by.pop(members, None)
        for members in new:
            for t in members:
                self._alliance_of[t] = members
            self._asked_by[members] = set()

    def _apply(self, holder: Members, x: int) -> Generator[list[Members], None, bool]:
        """Carry out one request against the current state; False when the budget ran out."""
        if self._alliance_of[min(holder)] != holder or x in holder:
            return True  # an earlier decision of this batch changed the holder: the proposal lapses
        other = self._alliance_of[x]
        joined = holder | {x}
        if not (yield from self._need([joined])):
            return False
        if self._accepts(joined, holder, other):
            moved = [joined]
        else:
            moved = []
            for y in self._replacements(holder, x):
                swapped = joined - {y}
                if not (yield from self._need([swapped])):
                    return False
                if self._accepts(swapped, holder, other):
                    moved = [swapped, frozenset((y,))]
                    break
        if not moved:
            self._asked_by[holder].add(x)
            return True
        rest = other - {x}
        self._accepted.add(moved[0])
        self._regroup([holder, other], moved + ([rest] if rest else []))
        return (yield from self._need([rest] if len(rest) >= 2 else []))

    def _speculate(self, proposals: list[tuple[Members, int]], eager: bool = False) -> list[Members]:
        """Follow-up member sets each proposal will need if applied to the current state.

        With ``eager``, every follow-up it might need, whatever its join's outcome: the remainder of the
        tribe's alliance and the first replacement (computable before any join is evaluated).
        """
        wanted = []
        for holder, x in proposals:
            other, joined = self._alliance_of[x], holder | {x}
            if eager:
                rest = other - {x}
                wanted.extend([rest] if len(rest) >= 2 else [])
                wanted.extend(joined - {y} for y in self._replacements(holder, x)[:1])
            elif self._accepts(joined, holder, other):
                rest = other - {x}
                if len(rest) >= 2:
                    wanted.append(rest)
            else:
                wanted.extend(joined - {y} for y in self._replacements(holder, x)[:1])
        return wanted

    def _run(self) -> Generator[list[Members], None, None]:
        """The batch schedule: yields each batch of member sets to evaluate."""
        cfg = self.config
        while True:
            if not (yield from self._start_iteration()):
                return
            while self._steps < cfg.max_steps:
                eligible = self._eligible()
                if not eligible:
                    break
                proposals = self._propose(eligible, min(cfg.batch, cfg.max_steps - self._steps))
                if len(proposals) > 1:
                    joins = [h | {x} for h, x in proposals]
                    if cfg.speculate == "eager":
                        if not (yield from self._need(joins + self._speculate(proposals, eager=True))):
                            return
                    else:
                        if not (yield from self._need(joins)):
                            return
                        if not (yield from self._need(self._speculate(proposals))):
                            return
                for holder, x in proposals:
                    self._steps += 1
                    if not (yield from self._apply(holder, x)):
                        return


    # -- the pipeline schedule ------------------------------------------------------------------------
    def _run_pipeline(self) -> Generator[Any, None, None]:
        """The pipeline schedule: yields member sets to start (without waiting) or ``_WAIT``."""
        cfg = self.config
        speculate = cfg.batch > 1 and cfg.speculate == "eager"
        while True:
            exhausted = not (yield from self._pipelined(self._start_iteration()))
            requests: deque[tuple[Members, int]] = deque()
            while not exhausted:
                while len(requests) < cfg.batch and self._steps + len(requests) < cfg.max_steps:
                    requested: dict[Members, set[int]] = {}
                    for holder, x in requests:
                        requested.setdefault(holder, set()).add(x)
                    eligible = self._eligible(requested)
                    if not eligible:
                        break
                    request = self._propose(eligible, 1, requested)
                    holder, x = request[0]
                    if not (yield from self._start([holder | {x}])):
                        exhausted = True
                        break
                    if speculate:
                        yield from self._start(self._speculate(request, eager=True))
                    requests.append((holder, x))
                if exhausted or not requests:
                    break
                holder, x = requests.popleft()
                self._steps += 1
                exhausted = not (yield from self._pipelined(self._apply(holder, x)))
            while self._issued:  # what is still running belongs to this iteration's member sets
                yield _WAIT
            if exhausted:
                return

    def _start(self, sets: Sequence[Members]) -> Generator[Any, None, bool]:
        """Start the member sets among ``sets`` not evaluated or running; False if the budget ran out."""
        todo = [s for s in dict.fromkeys(sets) if s not in self._cache and s not in self._inflight]
        fits = todo[: self._budget_left()]
        if fits:
            yield fits
        return len(fits) == len(todo)

    def _pipelined(self, steps: Generator[list[Members], None, bool]) -> Generator[Any, None, bool]:
        """Run a generator of the batch schedule (``_apply``, ``_start_iteration``) in the pipeline: start
        each batch it asks for and wait, taking in evaluations one by one, until the batch is complete."""
        try:
            sets = next(steps)
            while True:
                new = [s for s in sets if s not in self._cache and s not in self._inflight]
                if new:
                    yield new
                while any(s not in self._cache for s in sets):
                    yield _WAIT
                sets = steps.send(None)
        except StopIteration as end:
            return bool(end.value)


def _checked(index: Any, n: int, what: str) -> int:
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= index < n:
        raise ConfigError(f"the {what} policy must return an index in [0, {n}), got {index!r}")
    return int(index)


def _describe(value: Any) -> Any:
    if callable(value):
        return f"{getattr(value, '__module__', '')}.{getattr(value, '__qualname__', repr(value))}"
    return value
