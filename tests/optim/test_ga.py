"""The GA is the paper's: its settings, DEAP's operators, and a penalty that ranks feasibility first."""

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from alliance import Evaluation, Problem
from alliance.optim.ga import GAConfig, GeneticAlgorithm, penalized_key


def test_defaults_are_the_papers():
    cfg = GAConfig()
    assert (cfg.population, cfg.tournament, cfg.crossover, cfg.mutation) == (60, 5, 0.1, 0.1)
    assert cfg.sigma == 0.1


def test_generations_are_populations_of_60_within_bounds():
    p = Problem([(-1, 2)] * 9, lambda x: float((x**2).sum()))
    ga = GeneticAlgorithm(p, budget=600, seed=0, reevaluate=True)
    sizes = []
    while not ga.stop():
        pts = ga.ask()
        sizes.append(len(pts))
        assert all(np.all(x >= -1) and np.all(x <= 2) for x in pts)
        ga.tell(pts, [p.evaluate(x) for x in pts])
    assert sizes == [60] * 10
    # Without re-evaluation only changed children cost an evaluation: about 1 - 0.9 * 0.9**9 of them.
    ga = GeneticAlgorithm(p, budget=2000, seed=0)
    ga.ask()
    ga.tell(*(lambda pts: (pts, [p.evaluate(x) for x in pts]))(ga._pending))
    changed = len(ga.ask())
    assert 25 <= changed <= 55


evaluations = st.builds(
    lambda obj, res: Evaluation(obj, (res,)),
    st.floats(-1e6, 1e6, allow_nan=False),
    st.floats(0, 1e6, allow_nan=False),
)


@given(st.lists(evaluations, min_size=2, max_size=30), st.floats(0, 1e6))
def test_every_feasible_point_beats_every_infeasible_one(evals, limit):
    limits = (limit,)
    keys = sorted(evals, key=lambda e: penalized_key(e, limits))
    seen_infeasible = False
    for e in keys:
        feasible = e.resources[0] <= limit
        assert not (feasible and seen_infeasible), "a feasible point ranked after an infeasible one"
        seen_infeasible |= not feasible
    # Among infeasible points the paper's penalty objective + excess decides.
    bad = [e for e in keys if e.resources[0] > limit]
    values = [e.objective + e.resources[0] - limit for e in bad]
    assert values == sorted(values)
    assert penalized_key(Evaluation.failure("x", 1), limits) > max(penalized_key(e, limits) for e in evals)


def test_penalty_steers_the_ga_to_feasible_points():
    p = Problem([(-5, 5)] * 4, lambda x: (float(((x - 3) ** 2).sum()), [float(x.sum())]), resource_limits=(0.0,))
    ga = GeneticAlgorithm(p, budget=1200, seed=3)
    while not ga.stop():
        pts = ga.ask()
        ga.tell(pts, [p.evaluate(x) for x in pts])
    r = ga.result
    assert r.feasible and r.resources[0] <= 0.0
    assert math.isfinite(r.objective) and r.objective < 60
