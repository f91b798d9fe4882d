r"""The paper's genetic algorithm baseline (docs/specification.md §3), built on DEAP's operators.

Real-valued genes within the bounds. Generation 0: ``population`` points uniform in the bounds. Each next
generation: tournament selection (``tools.selTournament``, size 5) of a full population; consecutive
pairs are recombined with probability ``crossover`` (``tools.cxTwoPoint``); every gene mutates with
probability ``mutation`` (``tools.mutGaussian``, :math:`\sigma_i = 0.1 (u_i - \ell_i)`), then is clipped to
the bounds; generational replacement; the best ever is tracked.

Fitness with resource limits (the paper's penalty, made exact): with excess
:math:`e = \sum_i \max(0, r_i - L_i)`, individuals are ranked by the key

.. math:: (\mathbb{1}[e > 0],\; f + e),

lower first. The paper's penalty :math:`f + e` relied on energies being orders of magnitude larger than
distances so that selection is "semi-lexicographic"; ranking feasibility first makes every feasible point
beat every infeasible one at any scale, and keeps the paper's gradient :math:`f + e` among infeasible ones.
Failed evaluations rank last.

Our choice: only individuals changed by crossover or mutation are evaluated (DEAP's ``eaSimple``
convention; the task is deterministic, so re-simulating a copy returns the same value). With
``reevaluate=True`` every individual of every generation is evaluated, the paper's accounting of 60
evaluations per generation. DEAP draws from the global :mod:`random`; the GA keeps a private copy of that
state (:class:`alliance.optim._rng.IsolatedGlobalRNG`), so it neither seeds nor disturbs the caller's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from deap import tools

from alliance.errors import ConfigError
from alliance.optim._rng import IsolatedGlobalRNG, Seed, seed_int
from alliance.optim.base import Optimizer
from alliance.optim.problem import Evaluation, Problem, excess

__all__ = ["GAConfig", "GeneticAlgorithm", "penalized_key"]


@dataclass(frozen=True)
class GAConfig:
    """Settings of the GA; defaults are the paper's (population 60, tournament 5, rates 0.1).

    Attributes:
        population: Individuals per generation.
        tournament: Tournament size of the selection.
        crossover: Probability that a consecutive pair is recombined (two-point crossover).
        mutation: Probability that each gene mutates (Gaussian).
        sigma: Mutation standard deviation as a fraction of each variable's range.
        reevaluate: Evaluate unchanged individuals again each generation (the paper's accounting).
    """

    population: int = 60
    tournament: int = 5
    crossover: float = 0.1
    mutation: float = 0.1
    sigma: float = 0.1
    reevaluate: bool = False

    def __post_init__(self) -> None:
        for name in ("population", "tournament"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 2 - (name == "tournament"):
                raise ConfigError(f"{name} must be an integer >= {2 - (name == 'tournament')}, got {value!r}")
        for name in ("crossover", "mutation"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= 1.0:
                raise ConfigError(f"{name} must be a probability in [0, 1], got {value!r}")
        if isinstance(self.sigma, bool) or not isinstance(self.sigma, int | float) or not self.sigma > 0:
            raise ConfigError(f"sigma must be a positive fraction of the range, got {self.sigma!r}")
        if not isinstance(self.reevaluate, bool):
            raise ConfigError(f"reevaluate must be True or False, got {self.reevaluate!r}")


def penalized_key(evaluation: Evaluation, limits: tuple[float, ...]) -> tuple[int, float]:
    """The GA's ranking key, lower is better: ``(infeasible, objective + total excess)``."""
    if evaluation.failed:
        return (2, math.inf)
    total = sum(max(0.0, excess(r, L)) for r, L in zip(evaluation.resources, limits))
    return (int(total > 0), evaluation.objective + total)


class _Individual(list):
    """A list of genes with the attribute DEAP's selection reads (higher is better)."""

    fitness: tuple[int, float]


class GeneticAlgorithm(Optimizer):
    """The paper's GA with its penalty for exceeded limits.

    Example:
        >>> from alliance import Problem
        >>> p = Problem([(-5, 5)] * 3, lambda x: float(x @ x))
        >>> ga = GeneticAlgorithm(p, budget=200, seed=0)
        >>> while not ga.stop():
        ...     pts = ga.ask()
        ...     ga.tell(pts, [p.evaluate(x) for x in pts])
        >>> ga.result.evaluations
        200
    """

    method = "ga"

    def __init__(self, problem: Problem, budget: int, seed: Seed = 0, config: GAConfig | None = None, **options: Any):
        super().__init__(problem, budget, seed)
        try:
            self.config = config if config is not None else GAConfig(**options)
        except TypeError as exc:
            raise ConfigError(
                f"unknown GA option: {exc}; known options: {', '.join(GAConfig.__dataclass_fields__)}"
            ) from None
        self._check_size(self.config.population, "population", GAConfig.population)
        self._random = IsolatedGlobalRNG(seed_int(self.rng))
        self._sigma = list(self.config.sigma * (problem.upper - problem.lower))
        self.generation = -1
        self._population: list[_Individual] = []
        self._children: list[_Individual] = []
        self._to_evaluate: list[int] = []

    def _ask(self, limit: int) -> list[np.ndarray]:
        cfg, problem = self.config, self.problem
        self.generation += 1
        if self.generation == 0:
            genes = self.rng.uniform(problem.lower, problem.upper, size=(cfg.population, problem.dim))
            self._children = [_Individual(g.tolist()) for g in genes]
            self._to_evaluate = list(range(cfg.population))
        else:
            self._children, self._to_evaluate = self._breed()
        self._to_evaluate = self._to_evaluate[:limit]
        return [np.array(self._children[i]) for i in self._to_evaluate]

    def _breed(self) -> tuple[list[_Individual], list[int]]:
        cfg, lower, upper = self.config, self.problem.lower, self.problem.upper
        with self._random:
            chosen = tools.selTournament(self._population, cfg.population, tournsize=cfg.tournament)
            children = [_Individual(ind) for ind in chosen]
            for child, parent in zip(children, chosen):
                child.fitness = parent.fitness
            changed = [cfg.reevaluate] * len(children)
            for i in range(1, len(children), 2):
                if self.problem.dim >= 2 and self.rng.random() < cfg.crossover:
                    tools.cxTwoPoint(children[i - 1], children[i])
                    changed[i - 1] = changed[i] = True
            for i, child in enumerate(children):
                before = list(child)
                tools.mutGaussian(child, mu=0.0, sigma=self._sigma, indpb=cfg.mutation)
                child[:] = np.clip(child, lower, upper).tolist()
                changed[i] = changed[i] or child != before
        return children, [i for i, c in enumerate(changed) if c]

    def _tell(self, points: list[np.ndarray], evaluations: list[Evaluation]) -> None:
        limits = self.problem.resource_limits
        for i, evaluation in zip(self._to_evaluate, evaluations):
            infeasible, value = penalized_key(evaluation, limits)
            self._children[i].fitness = (-infeasible, -value)
        complete = len(evaluations) == len(self._to_evaluate) and all(hasattr(c, "fitness") for c in self._children)
        if complete:
            self._population = self._children
        if self.generation == 0 and not complete:
            self._stop_reasons.setdefault("budget", self.budget)

    def configuration(self) -> dict[str, Any]:
        return dict(sorted(vars(self.config).items()))

    def _result_extra(self) -> dict[str, Any]:
        return {"iterations": self.generation + 1, "extra": {"config": vars(self.config)}}
