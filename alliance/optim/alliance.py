r"""The Alliance Algorithm (Lattarulo & van Dijk, RoboCup 2011, section 3), made exact as in docs/specification.md §2.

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
   has 2+ members). A refused request marks :math:`x` as asked by :math:`a`. With ``memory="reset"``
   (default, docs/specification.md §2) every alliance whose membership changed forgets which tribes it has asked; with
   ``memory="keep"`` the memory travels with the alliance (:math:`J` or :math:`K` keeps :math:`a`'s,
   :math:`b \setminus \{x\}` keeps :math:`b`'s, the evicted :math:`y` starts afresh), so an alliance
   never asks the same tribe twice within an iteration.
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

**Pipeline schedule** (``schedule="pipeline"``, beyond docs/specification.md §2): the same steps, but the :math:`k` tokens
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

**Structure.** The decision rule lives in :class:`Iteration`, the state of one iteration (tribes,
alliances, the value of every evaluated member set, who asked whom) with plain methods: ``eligible``,
``propose``, ``accepts``, ``replacements``, ``regroup``, ``follow_ups`` and ``decide``, which carries out
one request as far as the evaluated member sets allow and otherwise says which set it needs. It is the same
rule as the readable :func:`alliance.optim.reference_aa.reference_alliance`, which the tests check it
against point for point. Two drivers, :class:`BatchSchedule` and :class:`PipelineSchedule`, turn it into
ask/tell; the budget is the base class's one counter of points asked.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from alliance.errors import ConfigError
from alliance.optim._checks import check_batch, check_integer
from alliance.optim._rng import Seed
from alliance.optim.base import Optimizer
from alliance.optim.problem import Evaluation, Problem, rank_key

__all__ = [
    "AllianceAlgorithm",
    "AllianceConfig",
    "AllianceState",
    "BatchSchedule",
    "Decision",
    "Iteration",
    "PipelineSchedule",
    "excess_value",
    "mean_combination",
    "restart_box",
    "uniform_token",
    "uniform_tribe",
]

REPLACE_MODES = ("weakest", "all", "none")
SCHEDULES = ("batch", "pipeline")
MEMORY_MODES = ("reset", "keep")

Members = frozenset[int]


def mean_combination(points: np.ndarray) -> np.ndarray:
    """The paper's combination: the mean of the member tribes' points (rows of ``points``)."""
    return np.add.reduce(points, axis=0) / len(points)  # what ndarray.mean computes, without its overhead


def uniform_token(rng: np.random.Generator, options: Sequence[tuple[int, ...]], algorithm: Any) -> int:
    """Token policy: index of the alliance (among ``options``, sorted by ID) that gets the token."""
    return int(rng.integers(len(options)))


def uniform_tribe(rng: np.random.Generator, options: Sequence[int], algorithm: Any) -> int:
    """Tribe policy: index of the tribe (among ``options``, sorted by ID) that the token holder asks."""
    return int(rng.integers(len(options)))


#: The most tribes an iteration may have: an iteration may take up to ``50 * n_tribes**2`` steps, and what an
#: alliance remembers grows with the tribes it asked, so beyond this the bookkeeping, not the evaluations,
#: would fill the run.
MAX_TRIBES = 10_000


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
        memory: ``"reset"``: an alliance forgets the tribes it asked when its membership changes (docs/specification.md §2);
            ``"keep"``: its memory travels with it, so it never asks a tribe twice within an iteration.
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
    memory: str = "reset"
    step_cap: int | None = None
    batch: int = 1
    speculate: str = "eager"
    schedule: str = "batch"

    def __post_init__(self) -> None:
        check_integer(self.n_tribes, "n_tribes", 2)
        if isinstance(self.shrink, bool) or not isinstance(self.shrink, int | float) or not 0.0 <= self.shrink < 1.0:
            raise ConfigError(f"shrink must be a number in [0, 1), got {self.shrink!r}")
        for name in ("combine", "token_policy", "tribe_policy"):
            if not callable(getattr(self, name)):
                raise ConfigError(f"{name} must be callable, got {getattr(self, name)!r}")
        if self.replace not in REPLACE_MODES:
            raise ConfigError(f"replace must be one of {REPLACE_MODES}, got {self.replace!r}")
        if not isinstance(self.elitist, bool):
            raise ConfigError(f"elitist must be True or False, got {self.elitist!r}")
        if self.memory not in MEMORY_MODES:
            raise ConfigError(f"memory must be one of {MEMORY_MODES}, got {self.memory!r}")
        if self.step_cap is not None and (
            isinstance(self.step_cap, bool) or not isinstance(self.step_cap, int) or self.step_cap < 1
        ):
            raise ConfigError(f"step_cap must be a positive integer or None, got {self.step_cap!r}")
        check_batch(self.batch)
        if self.speculate not in ("eager", "lazy"):
            raise ConfigError(f"speculate must be 'eager' or 'lazy', got {self.speculate!r}")
        if self.schedule not in SCHEDULES:
            raise ConfigError(f"schedule must be one of {SCHEDULES}, got {self.schedule!r}")

    @property
    def max_steps(self) -> int:
        """The effective per-iteration step cap."""
        return self.step_cap if self.step_cap is not None else 50 * self.n_tribes**2


@dataclass(frozen=True)
class Value:
    """What the algorithm knows of an evaluated member set: strength (``-objective``), demand, feasibility."""

    strength: float
    demand: tuple[float, ...]
    feasible: bool


def excess_value(evaluation: Evaluation, limits: Sequence[float]) -> Value:
    """The value of an evaluation while no feasible point is known (the variants' ``infeasible="violation"``):
    strength is minus its total relative excess over the limits (0 within them), and every join is allowed by
    the limits, so that alliances form towards the feasible region."""
    key = rank_key(evaluation, limits)
    return Value(-key[1] if key[0] == 1 else 0.0, evaluation.resources, True)


@dataclass(frozen=True)
class Decision:
    """The outcome of :meth:`Iteration.decide` for one request.

    Attributes:
        outcome: ``"need"`` (evaluate ``evaluate`` first, then decide again), ``"lapsed"`` (an earlier
            decision changed the holder), ``"refused"``, ``"joined"`` or ``"replaced"``.
        evaluate: With ``"need"``: the member set the decision waits for. After a move: what remains of
            the tribe's old alliance, when it keeps two or more members and must be evaluated next.
    """

    outcome: str
    evaluate: tuple[Members, ...] = ()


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
        evaluated_sets: Member sets evaluated this iteration, in order (carried values excluded).
        asked: For each alliance in ``alliances``, the tribes it asked since its membership last changed
            (with ``memory="keep"``: within the iteration).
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


class Iteration:
    """The state of one iteration and the decision rule, as plain methods (docs/specification.md §2; the module docstring).

    Every method reads or changes only this state; none evaluates anything. :meth:`decide` carries out a
    request as far as the values it knows allow and otherwise names the member set it needs, so a
    schedule can evaluate that set (now, or in a batch, or in a pipeline) and call it again. The readable
    twin of this rule is :func:`alliance.optim.reference_aa.reference_alliance`.

    Args:
        config: The algorithm's settings.
        problem: The problem (bounds for clipping combinations).
        index: The iteration's index (0-based).
        box: ``(low, high)`` of the sampling box the tribes came from.
        points: ``(N, d)`` tribe points (N is normally ``config.n_tribes``; a variant may change it).

    Attributes:
        n: Number of tribes.
        alliance_of: For each tribe, the member set of its alliance.
        asked_by: For each alliance, the tribes it has asked (see ``memory``).
        values: The :class:`Value` of every member set evaluated (or carried in) this iteration.
        evaluated: Member sets evaluated this iteration, in order.
        accepted: Member sets formed by an accepted join or replacement.
        steps: Steps (decided requests) so far.
    """

    def __init__(
        self,
        config: AllianceConfig,
        problem: Problem,
        index: int,
        box: tuple[np.ndarray, np.ndarray],
        points: np.ndarray,
    ) -> None:
        self.config, self.problem, self.index, self.box, self.points = config, problem, index, box, points
        self.n = n = len(points)
        self.alliance_of: list[Members] = [frozenset((t,)) for t in range(n)]
        self.asked_by: dict[Members, set[int]] = {a: set() for a in self.alliance_of}
        self.values: dict[Members, Value] = {}
        self.evaluated: list[Members] = []
        self.accepted: set[Members] = set()
        self.steps = 0

    # -- what the state says ---------------------------------------------------------------------------
    @property
    def max_steps(self) -> int:
        """The iteration's step cap: ``step_cap``, or ``50 N^2``."""
        return self.config.step_cap if self.config.step_cap is not None else 50 * self.n**2

    @property
    def alliances(self) -> list[Members]:
        """The current alliances, sorted by ID (their lowest member)."""
        seen: dict[int, Members] = {}
        for members in self.alliance_of:
            seen.setdefault(min(members), members)
        return [seen[k] for k in sorted(seen)]

    def point_of(self, members: Members) -> np.ndarray:
        """The point of a member set: its tribe's for a singleton, else the combination, clipped to the bounds."""
        if len(members) == 1:
            return self.points[next(iter(members))]
        point = np.asarray(self.combine(sorted(members)), dtype=float)
        if point.shape != (self.problem.dim,):
            raise ConfigError(f"combine must return a point of {self.problem.dim} values, got shape {point.shape}")
        return np.clip(point, self.problem.lower, self.problem.upper)

    def combine(self, members: list[int]) -> np.ndarray:
        """The combination of the tribes ``members`` (sorted by ID); the config's ``combine`` of their points."""
        return self.config.combine(self.points[members])

    def store(self, members: Members, value: Value) -> None:
        """Record the value of an evaluated member set."""
        self.values[members] = value
        self.evaluated.append(members)

    def asked_or_requested(self, holder: Members, requested: dict[Members, set[int]] | None = None) -> set[int]:
        """Tribes ``holder`` may not ask: those it asked, and (pipeline) those of its outstanding requests."""
        asked = self.asked_by[holder]
        return asked | requested[holder] if requested and holder in requested else asked

    # -- the decision rule -----------------------------------------------------------------------------
    def eligible(self, requested: dict[Members, set[int]] | None = None) -> list[Members]:
        """Alliances with a tribe outside that they have not asked (nor, in the pipeline, requested)."""
        n = self.n
        return [a for a in self.alliances if len(a) + len(self.asked_or_requested(a, requested)) < n]

    def propose(
        self,
        rng: np.random.Generator,
        eligible: list[Members],
        k: int,
        algorithm: Any,
        requested: dict[Members, set[int]] | None = None,
    ) -> list[tuple[Members, int]]:
        """Up to ``k`` requests ``(holder, tribe)`` from distinct holders: token policy, then tribe policy."""
        cfg, n = self.config, self.n
        pool, proposals = list(eligible), []
        for _ in range(min(k, len(pool))):
            i = _checked(cfg.token_policy(rng, tuple(tuple(sorted(a)) for a in pool), algorithm), len(pool), "token")
            holder = pool.pop(i)
            asked = self.asked_or_requested(holder, requested)
            options = [t for t in range(n) if t not in holder and t not in asked]
            j = _checked(cfg.tribe_policy(rng, tuple(options), algorithm), len(options), "tribe")
            proposals.append((holder, options[j]))
        return proposals

    def accepts(self, candidate: Members, holder: Members, other: Members) -> bool:
        """Convenient for both sides: stronger than either, and within every limit."""
        v = self.values[candidate]
        return v.feasible and v.strength > self.values[holder].strength and v.strength > self.values[other].strength

    def replacements(self, holder: Members, x: int) -> list[int]:
        """Members ``y`` of ``holder`` that ``x`` may replace, weakest first (``replace`` mode)."""
        if self.config.replace == "none" or len(holder) < 2:
            return []
        values = self.values
        sx = values[frozenset((x,))].strength
        weaker = sorted((values[frozenset((y,))].strength, y) for y in holder if values[frozenset((y,))].strength < sx)
        ys = [y for _, y in weaker]
        return ys[:1] if self.config.replace == "weakest" else ys

    def regroup(self, holder: Members, other: Members, new: Sequence[Members]) -> None:
        """Replace alliances ``holder`` and ``other`` by ``new`` (the moved alliance first, then an evicted
        singleton, then what remains of ``other``), with the memory of ``memory``."""
        keep = self.config.memory == "keep"
        inherited = {new[0]: self.asked_by.get(holder, set())}
        if keep and new[-1] <= other:
            inherited[new[-1]] = self.asked_by.get(other, set())
        self.asked_by.pop(holder, None)
        self.asked_by.pop(other, None)
        for members in new:
            for t in members:
                self.alliance_of[t] = members
            self.asked_by[members] = set(inherited.get(members, ())) if keep else set()

    def follow_ups(self, proposals: Sequence[tuple[Members, int]], eager: bool = False) -> list[Members]:
        """Member sets each proposal will need after its join is evaluated, against the current state.

        With ``eager``, every one it might need, whatever the join's outcome: the remainder of the tribe's
        alliance and the first replacement (computable before any join is evaluated).
        """
        wanted = []
        for holder, x in proposals:
            other, joined = self.alliance_of[x], holder | {x}
            rest = other - {x}
            if eager:
                wanted.extend([rest] if len(rest) >= 2 else [])
                wanted.extend(joined - {y} for y in self.replacements(holder, x)[:1])
            elif self.accepts(joined, holder, other):
                wanted.extend([rest] if len(rest) >= 2 else [])
            else:
                wanted.extend(joined - {y} for y in self.replacements(holder, x)[:1])
        return wanted

    def decide(self, holder: Members, x: int) -> Decision:
        """Carry out the request of ``holder`` to tribe ``x`` against the current state.

        Returns ``Decision("need", (s,))`` while a member set ``s`` it must compare is not evaluated; then
        nothing has changed, and the same call, after ``s`` is stored, goes further. Otherwise the request
        is settled (the state changed accordingly) and the decision says how.
        """
        if self.alliance_of[min(holder)] != holder or x in holder:
            return Decision("lapsed")  # an earlier decision changed the holder: the request lapses
        other, joined = self.alliance_of[x], holder | {x}
        if joined not in self.values:
            return Decision("need", (joined,))
        moved: tuple[Members, ...] = ()
        if self.accepts(joined, holder, other):
            moved = (joined,)
        else:
            for y in self.replacements(holder, x):
                swapped = joined - {y}
                if swapped not in self.values:
                    return Decision("need", (swapped,))
                if self.accepts(swapped, holder, other):
                    moved = (swapped, frozenset((y,)))
                    break
        if not moved:
            self.asked_by[holder].add(x)
            return Decision("refused")
        rest = other - {x}
        self.accepted.add(moved[0])
        self.regroup(holder, other, moved + ((rest,) if rest else ()))
        return Decision("joined" if len(moved) == 1 else "replaced", (rest,) if len(rest) >= 2 else ())


class BatchSchedule:
    """docs/specification.md §2's schedule: tokens to up to ``batch`` holders at once, their candidates evaluated together.

    Each call of :meth:`advance` goes on from where the last stopped, until it has started evaluations
    (all of which are told before the next call) or the run is over.
    """

    def __init__(self, algorithm: AllianceAlgorithm) -> None:
        self.aa = algorithm
        self.queue: deque[tuple[Members, int]] = deque()  # this step's requests, to be decided in order
        self.lazy_follow_ups = False
        self.new_iteration = True
        self.finished = False

    def advance(self) -> None:
        """Start the next batch of evaluations (through the algorithm's ``_launch``), or finish."""
        aa, cfg = self.aa, self.aa.config
        while not self.finished and not aa._launched:
            if self.new_iteration:
                self.new_iteration = False
                it = aa._new_iteration()
                self._launch(it.alliance_of)
                continue
            it = aa._current
            if self.lazy_follow_ups:
                self.lazy_follow_ups = False
                self._launch(it.follow_ups(self.queue))
                continue
            if self.queue:
                decision = it.decide(*self.queue[0])
                if decision.outcome == "need":
                    self._launch(decision.evaluate)
                    continue
                self.queue.popleft()
                it.steps += 1
                self._launch(decision.evaluate)
                continue
            eligible = it.eligible() if it.steps < it.max_steps else []
            if not eligible:
                self.new_iteration = True
                continue
            proposals = it.propose(aa.rng, eligible, min(cfg.batch, it.max_steps - it.steps), aa)
            self.queue.extend(proposals)
            if len(proposals) > 1:
                joins = [holder | {x} for holder, x in proposals]
                if cfg.speculate == "eager":
                    self._launch(joins + it.follow_ups(proposals, eager=True))
                else:
                    self.lazy_follow_ups = True
                    self._launch(joins)

    def _launch(self, sets: Sequence[Members]) -> None:
        if not self.aa._launch(sets):
            self.finished = True


class PipelineSchedule:
    """Up to ``batch`` requests outstanding, decided strictly in the order drawn (module docstring).

    :meth:`advance` goes as far as the evaluations told so far allow: it decides what can be decided,
    draws new requests whenever fewer than ``batch`` are outstanding, and starts their evaluations at once.
    It takes in nothing but the stored values, so the run does not depend on how results were grouped.
    """

    def __init__(self, algorithm: AllianceAlgorithm) -> None:
        self.aa = algorithm
        self.requests: deque[tuple[Members, int]] = deque()  # drawn, not yet being decided, oldest first
        self.current: tuple[Members, int] | None = None  # the request being decided
        self.waiting: tuple[Members, ...] = ()  # member sets that must be evaluated before going on
        self.phase = "new"  # "new": start an iteration; "steps"; "drain": wait for what is running
        self.exhausted = False  # the budget ran out: finish the iteration's running evaluations and stop
        self.finished = False

    def advance(self) -> None:
        """Decide, draw and start whatever the stored values allow (through the algorithm's ``_launch``)."""
        aa, cfg = self.aa, self.aa.config
        while not self.finished:
            if self.waiting:  # only ever sets of an iteration already started
                if any(s not in aa._current.values for s in self.waiting):
                    return
                self.waiting = ()
            if self.phase == "new":
                it = aa._new_iteration()
                self.phase = "steps"
                self._launch(it.alliance_of, wait=True)
            elif self.phase == "steps":
                self._step(aa._current, cfg)
            elif aa._inflight:  # drain: what is still running belongs to this iteration's member sets
                return
            elif self.exhausted:
                self.finished = True
            else:
                self.phase = "new"

    def _step(self, it: Iteration, cfg: AllianceConfig) -> None:
        if self.current is None:
            self._fill(it, cfg)
            if self.exhausted or not self.requests:
                self.phase = "drain"
                return
            self.current = self.requests.popleft()
            it.steps += 1
        decision = it.decide(*self.current)
        if decision.outcome != "need":
            self.current = None
        self._launch(decision.evaluate, wait=True)

    def _fill(self, it: Iteration, cfg: AllianceConfig) -> None:
        speculate = cfg.batch > 1 and cfg.speculate == "eager"
        while len(self.requests) < cfg.batch and it.steps + len(self.requests) < it.max_steps:
            requested: dict[Members, set[int]] = {}
            for holder, x in self.requests:
                requested.setdefault(holder, set()).add(x)
            eligible = it.eligible(requested)
            if not eligible:
                return
            request = it.propose(self.aa.rng, eligible, 1, self.aa, requested)
            holder, x = request[0]
            if not self.aa._launch([holder | {x}]):
                self.exhausted = True
                return
            if speculate:
                self.aa._launch(it.follow_ups(request, eager=True))
            self.requests.append((holder, x))

    def _launch(self, sets: Sequence[Members], wait: bool) -> None:
        if not self.aa._launch(sets):
            self.exhausted, self.current, self.phase = True, None, "drain"
        elif wait:
            self.waiting = tuple(sets)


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
    label = "Alliance Algorithm"
    config_class: type[AllianceConfig] = AllianceConfig

    def __init__(
        self, problem: Problem, budget: int, seed: Seed = 0, config: AllianceConfig | None = None, **options: Any
    ) -> None:
        super().__init__(problem, budget, seed)
        if config is not None and options:
            raise ConfigError("give either config= or keyword options, not both")
        cls = self.config_class
        if config is not None and not isinstance(config, cls):
            raise ConfigError(f"config must be an {cls.__name__}, got {type(config).__name__}")
        try:
            self.config = config if config is not None else cls(**options)
        except TypeError as exc:
            known = ", ".join(cls.__dataclass_fields__)
            raise ConfigError(f"unknown {self.label} option: {exc}; known options: {known}") from None
        self._check_size(self.config.n_tribes, "n_tribes", cls.n_tribes, most=MAX_TRIBES)
        self._check_size(self.config.batch, "batch")
        self.iteration = -1
        self._evals_per_iteration: list[int] = []
        self._side = problem.upper - problem.lower
        self._box = (problem.lower.copy(), problem.upper.copy())
        self._it: Iteration | None = None
        self._issued: deque[Members] = deque()  # member sets asked and not yet told, oldest first
        self._inflight: set[Members] = set()
        self._launched: list[Members] = []  # member sets started by the current ask()
        self._room = 0  # evaluations the current ask() may still start
        self._schedule = PipelineSchedule(self) if self.streaming else BatchSchedule(self)

    # -- protocol glue --------------------------------------------------------------------------------
    @property
    def streaming(self) -> bool:
        """True with ``schedule="pipeline"``: points may be asked while earlier ones are outstanding."""
        return self.config.schedule == "pipeline"

    def _ask(self, limit: int) -> list[np.ndarray]:
        self._room, self._launched = limit, []
        self._schedule.advance()
        if self._schedule.finished:
            self._stop_reasons.setdefault("budget", self.budget)
        launched, self._launched = self._launched, []
        self._issued.extend(launched)
        return [self._current.point_of(s) for s in launched]

    def _tell(self, points: list[np.ndarray], evaluations: list[Evaluation]) -> None:
        for point, evaluation in zip(points, evaluations):
            members = self._issued.popleft()
            self._inflight.discard(members)
            self._current.store(members, self._value_of(evaluation))
            self._evals_per_iteration[-1] += 1
            self._stored(members, point, evaluation)

    def _launch(self, sets: Sequence[Members]) -> bool:
        """Start evaluating the sets among ``sets`` neither evaluated nor running, in order, as far as the
        budget allows; False when it could not start them all (the run is then at its end)."""
        values = self._current.values
        todo = [s for s in dict.fromkeys(sets) if s not in values and s not in self._inflight]
        fits = todo[: self._room]
        self._room -= len(fits)
        self._launched.extend(fits)
        self._inflight.update(fits)
        return len(fits) == len(todo)

    def configuration(self) -> dict[str, Any]:
        return {k: _describe(v) for k, v in sorted(vars(self.config).items())}

    def _result_extra(self) -> dict[str, Any]:
        return {
            "iterations": len(self._evals_per_iteration),
            "evaluations_per_iteration": tuple(self._evals_per_iteration),
            "extra": {"config": {k: _describe(v) for k, v in vars(self.config).items()}},
        }

    @property
    def _current(self) -> Iteration:
        """The iteration under way, from the first ``ask()`` on.

        Raises:
            RuntimeError: Before the first iteration has started.
        """
        if self._it is None:
            raise RuntimeError(f"the {self.label} has no iteration yet: ask() starts the first")
        return self._it

    # -- for variants (alliance.optim.adaptive) ---------------------------------------------------------
    def _value_of(self, evaluation: Evaluation) -> Value:
        return Value(-evaluation.objective, evaluation.resources, self.problem.feasible(evaluation))

    def _stored(self, members: Members, point: np.ndarray, evaluation: Evaluation) -> None:
        """Called after the evaluation of ``members`` (at ``point``) is stored in the current iteration."""

    def _new_iteration(self) -> Iteration:
        """Start the next iteration: the restart box, the tribes, the carried elite (docs/specification.md §2's restart)."""
        cfg, problem = self.config, self.problem
        n, d = cfg.n_tribes, problem.dim
        self.iteration += 1
        self._evals_per_iteration.append(0)
        elite: tuple[np.ndarray, Evaluation] | None = None  # the best so far, kept as tribe 0 (elitism)
        if self.iteration > 0:
            best_x, best_eval = self.best
            if best_x is None or best_eval is None:  # cannot be: the first iteration evaluated its tribes
                raise RuntimeError(f"the {self.label} has no best point to restart around")
            self._side = self._side * (1.0 - cfg.shrink)
            self._box = restart_box(best_x, self._side, problem.lower, problem.upper)
            if cfg.elitist:
                elite = (best_x, best_eval)
        first = 1 if elite is not None else 0
        points = np.empty((n, d))
        points[first:] = self.rng.uniform(self._box[0], self._box[1], size=(n - first, d))
        if elite is not None:
            points[0] = elite[0]
        it = self._it = Iteration(cfg, problem, self.iteration, self._box, points)
        if elite is not None:
            it.values[frozenset((0,))] = self._value_of(elite[1])
        return it

    # -- inspection -----------------------------------------------------------------------------------
    @property
    def alliances(self) -> list[Members]:
        """The current alliances, sorted by ID."""
        return self._it.alliances if self._it is not None else []

    @property
    def box_side(self) -> np.ndarray:
        """The side of the current restart box per dimension, in the problem's units (a copy)."""
        return np.array(self._side, dtype=float)

    @property
    def restarts(self) -> int:
        """How many global restarts the run has made (the paper's AA makes none: 0)."""
        return 0

    def strength(self, members: Sequence[int] | Members) -> float:
        """Strength of an evaluated member set of the current iteration (``-objective``)."""
        return self._current.values[frozenset(members)].strength

    @property
    def state(self) -> AllianceState:
        """A snapshot of the current iteration (see :class:`AllianceState`)."""
        it = self._it
        if it is None:
            n, d = self.config.n_tribes, self.problem.dim
            return AllianceState(
                -1,
                (self._box[0].copy(), self._box[1].copy()),
                np.zeros((n, d)),
                (),
                (),
                (),
                (),
                (),
                limits=self.problem.resource_limits,
            )
        alliances = it.alliances
        values = it.values
        return AllianceState(
            iteration=it.index,
            box=(it.box[0].copy(), it.box[1].copy()),
            tribe_points=it.points.copy(),
            alliances=tuple(tuple(sorted(a)) for a in alliances),
            strengths=tuple(values[a].strength if a in values else math.nan for a in alliances),
            demands=tuple(values[a].demand if a in values else () for a in alliances),
            evaluated_sets=tuple(it.evaluated),
            asked=tuple(frozenset(it.asked_by.get(a, ())) for a in alliances),
            accepted=tuple(a in it.accepted for a in alliances),
            steps=it.steps,
            limits=self.problem.resource_limits,
        )


def _checked(index: Any, n: int, what: str) -> int:
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= index < n:
        raise ConfigError(f"the {what} policy must return an index in [0, {n}), got {index!r}")
    return int(index)


def _describe(value: Any) -> Any:
    """A setting as JSON-compatible data: a function by its dotted name (its type's, if it has none)."""
    if callable(value):
        named = value if hasattr(value, "__qualname__") else type(value)
        return f"{getattr(named, '__module__', '')}.{named.__qualname__}"
    return value
