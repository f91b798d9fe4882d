r"""An adaptive Alliance Algorithm: the paper's tribes, alliances and hard limits, with a restart that learns.

:class:`AdaptiveAllianceAlgorithm` (``method="alliance-adaptive"``) is the paper's algorithm
(:mod:`alliance.optim.alliance`: the same iteration, the same decision rule, the same schedules) with
components that change only what happens between iterations and how an alliance's point is formed. Each
is an option of :class:`AdaptiveConfig`; with every one switched off (:data:`PAPER`) the run is the
paper's, point for point. Notation: iteration :math:`k` samples its tribes in a box of side vector
:math:`w_k` centred on the best point so far :math:`x^*` (shifted inside the bounds :math:`[\ell, u]`);
:math:`K^*_k` is the rank key of :math:`x^*` when iteration :math:`k` starts (feasible first, then the
objective; among infeasible points the total relative excess).

**Success-adapted box** (``box="success"``). Let :math:`q_k` be the share of iteration :math:`k`'s
evaluations whose key beats :math:`K^*_k`. Then

.. math:: w_{k+1} = \min\bigl(u - \ell,\; w_k \cdot (\gamma_+ \text{ if } q_k \ge q_0 \text{ else } \gamma_-)\bigr)

with ``grow`` :math:`\gamma_+ = 1.2`, ``contract`` :math:`\gamma_- = 0.8`, ``success`` :math:`q_0 = 0.05`
(a 1/20th success rule in the manner of the (1+1)-ES's 1/5th rule). With ``success_base="feasible"``,
:math:`q_k` is the share among the iteration's evaluations that are within every limit (among all of them
while no feasible point is known), as constrained (1+1)-ES variants judge steps by their feasible
offspring; the default ``"all"`` counts every evaluation. ``box="shrink"`` is the paper's
:math:`w_{k+1} = (1 - \sigma) w_k`.

**The best alliance carried across restarts** (``carry=True``). If :math:`x^*` was the point of a member
set :math:`A^*` of :math:`m \ge 2` tribes, the next iteration starts with those :math:`m` tribes as tribes
:math:`0..m-1`, already allied as one alliance whose value is :math:`x^*`'s (nothing is re-evaluated), and
samples :math:`N - m` new ones. A tribe joining it moves the mean by :math:`1/(m+1)` of its distance, a
finer step than any fresh pair. When :math:`m > N - 2` (fewer than two new tribes would be left), only
:math:`x^*` is carried, as tribe 0 (the elitism of the paper's AA).

**Rank-weighted combination** (``weights="rank"``). Members sorted by strength, strongest first,
:math:`i = 1..m`, get weights :math:`w_i \propto \ln(m + \tfrac12) - \ln i` (CMA-ES's recombination
weights), so the alliance's point leans towards its strongest tribes; ``"mean"`` is the paper's mean.

**Restarts** (``restart_below``, ``patience``). When every side of the box has fallen below
``restart_below`` times the range and the last ``patience`` iterations improved nothing at all (the search
has stalled on a plateau or in a local optimum, rather than converging, which keeps improving now and
then), the box returns to the whole range and the number of tribes is multiplied
by ``tribe_growth`` (capped at ``max_tribes``), as IPOP-CMA-ES does with its population, so the method
stays global: a new search starts, as iteration 0 does, and the box then follows the best point found
since the restart (the run's result is still its best point overall). With ``restart="local"`` the box's
scale returns to 1 and its shape to the range's, as at iteration 0, but the search goes on: the box keeps
following the run's best point :math:`x^*`, whose alliance is carried as before, the number of tribes is
kept, and an evaluation counts as a success only if it beats :math:`x^*`. The search sweeps again from
wide to narrow onto what it has, the way the paper's AA keeps shrinking towards its best, instead of
starting over.

**Reaching a small feasible region** (``infeasible="violation"``). While no feasible point is known,
no join can pass the resource test, and with one linear resource an alliance (a mean) of infeasible
tribes is never feasible. In an iteration that starts without any feasible point known, strength is
:math:`-v(\theta)`, minus the total relative excess over the limits, and a join needs only to lower it
on both sides: the alliances then travel towards the feasible region while the box, centred on the least
infeasible point, follows them. The first iteration that starts with a feasible point known applies the
hard rule again, and from then on every accepted alliance is within every limit.

**Box shape** (``shape="elite"``, with ``box="success"``). The side vector is
:math:`w_k = \min(u - \ell,\; s_k\, e^{h_k} \odot (u - \ell))` with the success-adapted scale :math:`s_k`
and a log shape :math:`h_k` of mean 0 learnt from the iteration's better half :math:`E_k` of evaluated
points (by rank key): :math:`h_{k+1} = (1 - c) h_k + c\,(g - \bar g)` with
:math:`g_j = \ln(\operatorname{std}_j(E_k) / (u_j - \ell_j))` and ``shape_rate`` :math:`c = 0.2`, clipped to
:math:`\pm \ln 10^3`. Along a coordinate on which the good points spread widely the box stays wide; along
one on which they agree it narrows: a diagonal shape, as separable CMA-ES learns, for ill-conditioned
problems. ``"fixed"`` keeps the sides proportional to the ranges.

**Tribes on the bounds** (``boundary="clip"``). The paper's box is shifted inside the bounds, so it is
never centred on a best point near a bound, and an alliance, a mean of tribes drawn inside the box, can
only reach a bound when all its members lie on it. With ``"clip"`` the box stays centred on
:math:`x^*`, :math:`[x^* - w_k/2,\; x^* + w_k/2]`, and each tribe drawn is clipped,
:math:`t \leftarrow \min(u, \max(\ell, t))`: along a coordinate whose best value lies within
:math:`w_k/2` of a bound, a share of the tribes sits exactly on it, as for a problem whose optimum has
variables at their bounds (CEC 2006 G01). ``"shift"`` is the paper's box.

**A warm start** (``x0``, ``side0``). Given a point :math:`x_0` (such as a known gait), iteration 0 samples
its tribes in the box of side :math:`w_0 = s_0 (u - \ell)` (``side0`` :math:`s_0`, default 1) around
:math:`x_0` (shifted or clipped as ``boundary`` says), with :math:`x_0` itself as tribe 0, and the box's
scale starts at :math:`s_0`; from then on the run goes as any other. A restart returns the box to that
first scale :math:`s_0`, not to the whole range: a global one starts a new search around :math:`x_0`
(with more tribes, as IPOP-CMA-ES restarts from its starting mean, and as :class:`~alliance.optim.cmaes.CMAES`
does with ``x0``), a local one goes on around the run's best point. Without ``x0``, :math:`s_0 = 1` and the
first box is the whole range, as in the paper.

The defaults are the best combination measured (docs/research/alliance-algorithm.md, "The adaptive Alliance
Algorithm", with the ablation table): ``box="success"``, ``carry=True``, ``shape="elite"``,
``weights="mean"``, ``replace="none"``, ``n_tribes=7``, ``infeasible="violation"``, restarts when the box
is below 2% of the range and 8 iterations in a row improved nothing, with 1.5 times the tribes
(``restart_below=0.02``, ``patience=8``, ``tribe_growth=1.5``: on the walking task a run can otherwise settle
on a gait that barely moves).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from alliance.errors import ConfigError
from alliance.optim._checks import check_integer, check_setting, check_start
from alliance.optim._rng import Seed
from alliance.optim.alliance import (
    MAX_TRIBES,
    AllianceAlgorithm,
    AllianceConfig,
    Iteration,
    Members,
    Value,
    excess_value,
    restart_box,
)
from alliance.optim.problem import Evaluation, Problem, rank_key

__all__ = ["PAPER", "AdaptiveAllianceAlgorithm", "AdaptiveConfig"]

BOX_MODES = ("success", "shrink")
WEIGHT_MODES = ("mean", "rank")
SHAPE_MODES = ("fixed", "elite")
INFEASIBLE_MODES = ("hard", "violation")
BOUNDARY_MODES = ("shift", "clip")
RESTART_MODES = ("global", "local")
SUCCESS_BASES = ("all", "feasible")


@dataclass(frozen=True)
class AdaptiveConfig(AllianceConfig):
    """Settings of the adaptive Alliance Algorithm: the paper's (:class:`AllianceConfig`) and its components.

    Attributes:
        box: ``"success"`` (the side grows by ``grow`` after an iteration in which at least ``success`` of
            the evaluations beat the best point it started from, else shrinks by ``contract``) or
            ``"shrink"`` (the paper's ``shrink`` per iteration).
        grow: Factor on the box's side after a successful iteration (> 1).
        contract: Factor on the box's side after an unsuccessful one (in (0, 1)).
        success: Share of an iteration's evaluations that must improve for it to count as successful.
        success_base: ``"all"``: the share is of all the iteration's evaluations; ``"feasible"``: of those
            within every limit (once a feasible point is known), so that a box half across a limit, around an
            optimum on it, is not contracted for the infeasible half.
        carry: Carry the member tribes of the best point's alliance into the next iteration, allied.
        weights: ``"mean"`` (the paper's combination) or ``"rank"`` (log weights by member strength).
        shape: ``"fixed"``: the box's sides stay proportional to the bounds' ranges; ``"elite"``: with
            ``box="success"``, each side follows the spread of the iteration's better half of evaluated
            points along its coordinate (a diagonal shape, as separable CMA-ES learns).
        shape_rate: Learning rate of the shape, in (0, 1].
        restart_below: Restart with the whole range when every side of the box is below this fraction of
            the range; ``None`` never restarts.
        patience: Iterations in a row without any improvement that, with a collapsed box, trigger a restart.
        tribe_growth: Factor on the number of tribes at each restart (>= 1); with ``restart="global"`` only.
        restart: ``"global"``: a restart starts a new search over the whole range, with more tribes;
            ``"local"``: the box regains the whole range's size around the run's best point, which it keeps
            following, with the same number of tribes.
        max_tribes: Most tribes an iteration may have after restarts; ``None``: six times ``n_tribes``.
        infeasible: ``"violation"``: while no feasible point is known, joins compare total excess over the
            limits; ``"hard"``: the paper's rule throughout.
        boundary: ``"shift"``: a box that would cross a bound is shifted inside the bounds (the paper's
            restart); ``"clip"``: the box stays centred on the best point and the tribes sampled beyond a
            bound are moved onto it, so that tribes, and the alliances they form, can lie on the bound.
        x0: Optional point to start from, in the problem's units: tribe 0 of iteration 0, the centre of its
            box. ``None``: the paper's start, tribes drawn over the whole range.
        side0: With ``x0``: the side of iteration 0's box, and of the box after a restart, as a fraction of
            each variable's range, in (0, 1] (for example 0.2 to search near a known good point; 1 draws the
            other tribes from the whole range).
    """

    n_tribes: int = 7
    replace: str = "none"
    box: str = "success"
    grow: float = 1.2
    contract: float = 0.8
    success: float = 0.05
    success_base: str = "all"
    carry: bool = True
    weights: str = "mean"
    shape: str = "elite"
    shape_rate: float = 0.2
    restart_below: float | None = 0.02
    patience: int = 8
    tribe_growth: float = 1.5
    restart: str = "global"
    max_tribes: int | None = None
    infeasible: str = "violation"
    boundary: str = "shift"
    x0: tuple[float, ...] | None = None
    side0: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.box not in BOX_MODES:
            raise ConfigError(f"box must be one of {BOX_MODES}, got {self.box!r}")
        check_setting("grow", self.grow, lambda v: v > 1.0, "a number > 1")
        check_setting("contract", self.contract, lambda v: 0.0 < v < 1.0, "a number in (0, 1)")
        check_setting("success", self.success, lambda v: 0.0 < v <= 1.0, "a share in (0, 1]")
        if self.success_base not in SUCCESS_BASES:
            raise ConfigError(f"success_base must be one of {SUCCESS_BASES}, got {self.success_base!r}")
        if not isinstance(self.carry, bool):
            raise ConfigError(f"carry must be True or False, got {self.carry!r}")
        if self.weights not in WEIGHT_MODES:
            raise ConfigError(f"weights must be one of {WEIGHT_MODES}, got {self.weights!r}")
        if self.shape not in SHAPE_MODES:
            raise ConfigError(f"shape must be one of {SHAPE_MODES}, got {self.shape!r}")
        check_setting("shape_rate", self.shape_rate, lambda v: 0.0 < v <= 1.0, "a number in (0, 1]")
        if self.restart_below is not None:
            check_setting("restart_below", self.restart_below, lambda v: 0.0 < v < 1.0, "a fraction in (0, 1) or None")
        check_integer(self.patience, "patience", 1)
        check_setting("tribe_growth", self.tribe_growth, lambda v: v >= 1.0, "a number >= 1")
        if self.restart not in RESTART_MODES:
            raise ConfigError(f"restart must be one of {RESTART_MODES}, got {self.restart!r}")
        if self.max_tribes is not None and (
            isinstance(self.max_tribes, bool) or not isinstance(self.max_tribes, int) or self.max_tribes < self.n_tribes
        ):
            raise ConfigError(f"max_tribes must be an integer >= n_tribes ({self.n_tribes}), got {self.max_tribes!r}")
        if self.infeasible not in INFEASIBLE_MODES:
            raise ConfigError(f"infeasible must be one of {INFEASIBLE_MODES}, got {self.infeasible!r}")
        if self.boundary not in BOUNDARY_MODES:
            raise ConfigError(f"boundary must be one of {BOUNDARY_MODES}, got {self.boundary!r}")
        if self.x0 is not None:  # the numbers now; their count and bounds when the problem is known
            object.__setattr__(self, "x0", tuple(check_start(self.x0).tolist()))
        check_setting("side0", self.side0, lambda v: 0.0 < v <= 1.0, "a fraction of the range in (0, 1]")
        if self.restart_below is not None and self.side0 <= self.restart_below:
            raise ConfigError(
                f"side0 ({self.side0!r}) must exceed restart_below ({self.restart_below!r}): a box that "
                "starts collapsed would restart at once"
            )
        if self.x0 is None and self.side0 != 1.0:
            raise ConfigError(f"side0={self.side0!r} sizes the box around x0; give x0 too, or leave side0 at 1")


#: Every component off, and the paper's N = 10 and replacement: the paper's Alliance Algorithm, point for point.
PAPER = dict(
    n_tribes=10,
    replace="weakest",
    box="shrink",
    carry=False,
    shape="fixed",
    weights="mean",
    restart_below=None,
    infeasible="hard",
    boundary="shift",
)


_LOG_1E3 = math.log(1e3)


def _exp(v: np.ndarray) -> np.ndarray:
    """``exp`` of each element through the C library, as ``math.exp``, whatever vector units the CPU has:
    ``np.exp`` takes its own AVX-512 code on CPUs that have it, which rounds otherwise and so moves a search."""
    return np.array([math.exp(t) for t in v.tolist()])


def _log(v: np.ndarray) -> np.ndarray:
    """``log`` of each element through the C library (see :func:`_exp`)."""
    return np.array([math.log(t) for t in v.tolist()])


class _RankIteration(Iteration):
    """An iteration whose alliances' points are rank-weighted means of their members."""

    def combine(self, members: list[int]) -> np.ndarray:
        order = sorted(members, key=lambda t: (-self.values[frozenset((t,))].strength, t))
        m = len(order)
        weights = np.array([math.log(m + 0.5) - math.log(i) for i in range(1, m + 1)])
        # an elementwise product summed down the columns, not ``weights @ points``: ``@`` goes to the BLAS,
        # whose kernel (chosen at run time for the CPU) rounds differently from one CPU to the next
        return ((weights / weights.sum())[:, None] * self.points[order]).sum(axis=0)


class AdaptiveAllianceAlgorithm(AllianceAlgorithm):
    """The adaptive Alliance Algorithm (module docstring), driven by ask/tell like the paper's.

    Args:
        problem: The problem to minimize.
        budget: Maximum number of evaluations.
        seed: Seed of the random stream.
        config: An :class:`AdaptiveConfig`; or give its fields as keyword options.

    Example:
        >>> import numpy as np
        >>> from alliance import Problem, minimize
        >>> sphere = Problem([(-5, 5)] * 9, lambda x: float(((x - 1.2) ** 2).sum()))
        >>> adaptive = minimize(sphere, "alliance-adaptive", budget=2000, seed=0)
        >>> paper = minimize(sphere, "alliance", budget=2000, seed=0)
        >>> bool(adaptive.objective < paper.objective / 10)
        True
    """

    method = "alliance-adaptive"
    label = "adaptive Alliance Algorithm"
    config_class = AdaptiveConfig
    config: AdaptiveConfig  # the base class builds it from config_class
    added_settings: ClassVar[dict[str, Any]] = {"boundary": "shift", "restart": "global", "x0": None, "side0": 1.0}

    def __init__(
        self, problem: Problem, budget: int, seed: Seed = 0, config: AdaptiveConfig | None = None, **options: Any
    ) -> None:
        super().__init__(problem, budget, seed, config, **options)
        cfg = self.config
        most = cfg.max_tribes if cfg.max_tribes is not None else 6 * cfg.n_tribes
        self._check_size(
            most, "max_tribes" if cfg.max_tribes is not None else "max_tribes (6 x n_tribes)", most=MAX_TRIBES
        )
        self._n = self.config.n_tribes
        self._start_key: tuple = (3, math.inf, math.inf)
        self._improved = 0
        self._evaluated = 0
        self._phase_one = False
        self._best_members: tuple[np.ndarray, list[Evaluation]] | None = None
        self._member_evals: dict[Members, Evaluation] = {}
        self._restarts = 0
        self._stalled = 0  # iterations in a row that improved nothing
        self._sides: list[float] = []
        self._scale = 1.0  # box="success": the box's side as a fraction of the range (times the shape)
        self._log_shape = np.zeros(problem.dim)  # shape="elite": log of each side's factor, mean 0
        self._scored: list[tuple[tuple, np.ndarray]] = []  # this iteration's (rank key, point)
        # the best point since the last restart, which the box follows (the run's best is the base class's)
        self._search_key: tuple = (3, math.inf, math.inf)
        self._search_x: np.ndarray | None = None
        self._search_eval: Evaluation | None = None
        self._x0 = None if cfg.x0 is None else check_start(cfg.x0, problem.lower, problem.upper)
        if self._x0 is not None:  # a warm start: iteration 0's box around x0
            full = problem.upper - problem.lower
            self._scale = cfg.side0
            self._side = cfg.side0 * full
            if cfg.boundary == "clip":
                self._box = (self._x0 - self._side / 2.0, self._x0 + self._side / 2.0)
            else:
                self._box = restart_box(self._x0, self._side, problem.lower, problem.upper)

    # -- hooks of the paper's algorithm ---------------------------------------------------------------
    def _value_of(self, evaluation: Evaluation) -> Value:
        if not self._phase_one or evaluation.failed:
            return super()._value_of(evaluation)
        return excess_value(evaluation, self.problem.resource_limits)

    def _stored(self, members: Members, point: np.ndarray, evaluation: Evaluation) -> None:
        key = rank_key(evaluation, self.problem.resource_limits)
        if self.config.success_base == "all" or self._start_key[0] != 0 or key[0] == 0:
            self._evaluated += 1
        if key < self._start_key:
            self._improved += 1
        if self.config.shape == "elite":
            self._scored.append((key, point))
        if len(members) == 1:
            self._member_evals[members] = evaluation
        if key < self._search_key:
            self._search_key, self._search_x, self._search_eval = key, point.copy(), evaluation
            order = sorted(members)
            member_points = self._current.points[order].copy()
            self._best_members = (member_points, [self._member_evals[frozenset((t,))] for t in order])

    def _new_iteration(self) -> Iteration:
        cfg, problem = self.config, self.problem
        d, full = problem.dim, problem.upper - problem.lower
        self.iteration += 1
        self._evals_per_iteration.append(0)
        if self.iteration > 0:
            self._side = self._next_side(full)  # after a global restart, a new search: no best point to follow
        best = None  # the best point since the last restart and its evaluation, if there is one
        if self._search_x is not None and self._search_eval is not None:
            best = (self._search_x, self._search_eval)
        if self.iteration > 0:
            center = best[0] if best is not None else self._x0  # a new search starts where the run did
            if center is None:
                self._box = (problem.lower.copy(), problem.upper.copy())
            elif cfg.boundary == "clip":
                self._box = (center - self._side / 2.0, center + self._side / 2.0)
            else:
                self._box = restart_box(center, self._side, problem.lower, problem.upper)
        self._sides.append(float(np.max(self._side / full)))
        self._start_key = self._search_key  # what this iteration's evaluations must beat to count as successes
        self._improved = self._evaluated = 0
        self._phase_one = cfg.infeasible == "violation" and self._start_key[0] == 1
        carried_points, carried_evals = self._carried(best)
        n, m = self._n, len(carried_points)
        points = np.empty((n, d))
        points[m:] = self.rng.uniform(self._box[0], self._box[1], size=(n - m, d))
        if cfg.boundary == "clip":
            np.clip(points[m:], problem.lower, problem.upper, out=points[m:])
        points[:m] = carried_points
        if self.iteration == 0 and self._x0 is not None:
            points[0] = self._x0
        cls = _RankIteration if cfg.weights == "rank" else Iteration
        it = self._it = cls(cfg, problem, self.iteration, self._box, points)
        self._member_evals = {}
        for t, evaluation in enumerate(carried_evals):
            it.values[frozenset((t,))] = self._value_of(evaluation)
            self._member_evals[frozenset((t,))] = evaluation
        if best is not None and m >= 2:  # the best alliance, already formed, with its known value
            allied = frozenset(range(m))
            it.values[allied] = self._value_of(best[1])
            for t in range(m):
                it.alliance_of[t] = allied
                del it.asked_by[frozenset((t,))]
            it.asked_by[allied] = set()
        return it

    @property
    def restarts(self) -> int:
        """How many global restarts the run has made (a new search when it stalls)."""
        return self._restarts

    def _next_side(self, full: np.ndarray) -> np.ndarray:
        cfg = self.config
        if cfg.box == "shrink":
            side = self._side * (1.0 - cfg.shrink)
        else:
            successful = self._evaluated > 0 and self._improved >= cfg.success * self._evaluated
            self._stalled = 0 if self._improved else self._stalled + 1
            self._scale = min(1.0, self._scale * (cfg.grow if successful else cfg.contract))
            if cfg.shape == "elite":
                self._learn_shape(full)
            side = np.minimum(full, self._scale * _exp(self._log_shape) * full)
        self._scored = []
        stalled = cfg.box == "shrink" or self._stalled >= cfg.patience
        if cfg.restart_below is not None and stalled and np.all(side < cfg.restart_below * full):
            self._restarts += 1
            self._stalled = 0
            if cfg.restart == "global":  # a new search: nothing to follow, more tribes
                self._search_key, self._search_x, self._search_eval = (3, math.inf, math.inf), None, None
                self._best_members = None
                most = cfg.max_tribes if cfg.max_tribes is not None else 6 * cfg.n_tribes
                self._n = min(most, max(self._n + 1, int(round(self._n * cfg.tribe_growth))))
            self._scale, self._log_shape = cfg.side0, np.zeros_like(self._log_shape)  # the first box's scale
            side = cfg.side0 * full
        return side

    def _learn_shape(self, full: np.ndarray) -> None:
        """Move the log shape towards the log spread of the better half of this iteration's points."""
        scored = sorted(self._scored, key=lambda item: item[0])
        best = np.array([point for _, point in scored[: max(2, len(scored) // 2)]])
        if len(best) < 2:
            return
        spread = _log(np.maximum(best.std(axis=0) / full, 1e-12))
        target = spread - spread.mean()
        rate = self.config.shape_rate
        self._log_shape = np.clip((1 - rate) * self._log_shape + rate * target, -_LOG_1E3, _LOG_1E3)
        self._log_shape -= self._log_shape.mean()

    def _carried(self, best: tuple[np.ndarray, Evaluation] | None) -> tuple[np.ndarray, list[Evaluation]]:
        """The tribes the next iteration starts with: the best alliance's members, or the best point alone."""
        if self.iteration == 0 or best is None:
            return np.empty((0, self.problem.dim)), []
        members = self._best_members
        if self.config.carry and members is not None and 2 <= len(members[1]) <= self._n - 2:
            return members[0], members[1]
        if self.config.elitist:
            best_x, best_eval = best
            return best_x[None, :], [best_eval]
        return np.empty((0, self.problem.dim)), []

    def _result_extra(self) -> dict[str, Any]:
        extra = super()._result_extra()
        extra["extra"] = {**extra["extra"], "restarts": self._restarts, "box_side": tuple(self._sides)}
        return extra
