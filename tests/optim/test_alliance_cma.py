"""The covariance-adapted Alliance Algorithm: CMA-ES's update number for number, the paper's rule for joins."""

import numpy as np
import pytest

from alliance import ConfigError, Problem, make_optimizer, minimize
from alliance.optim.alliance_cma import CovarianceModel, default_tribes


def _ellipsoid(x):
    return float(sum(10 ** (6 * i / (len(x) - 1)) * v * v for i, v in enumerate(x)))


ELLIPSOID5 = Problem([(-5, 5)] * 5, _ellipsoid)


def _model_as_pycmas(es, cma):
    """A model starting where pycma's ``es`` does, with its E|N(0, I)| (pycma perturbs its first C slightly)."""
    model = CovarianceModel(np.asarray(es.mean, dtype=float), es.sigma)
    model.C = es.sm.C.copy()
    model.decompose()
    model.chi = cma.utilities.math.Mh.chiN(len(es.mean))
    return model


def _generation(es, d):
    """One generation of pycma on a shifted ellipsoid: its population, and the order of their values."""
    population = np.array(es.ask())
    values = [float(sum(10 ** (3 * i / (d - 1)) * (v - 0.2) ** 2 for i, v in enumerate(x))) for x in population]
    es.tell(list(population), values)
    constants = {"cs": es.adapt_sigma.cs, "damps": es.adapt_sigma.damps, "cc": es.sp.cc, "c1": es.sp.c1}
    return population, np.argsort(values), {**constants, "cmu": es.sp.cmu}


def test_the_update_is_pycmas_number_for_number():
    """Given the same population, ranking and constants, 30 updates give pycma's mean, step size, covariance
    and paths to the last digits (pycma starts from a C perturbed in the 5th digit and approximates E|N(0, I)|
    its own way; both are handed over)."""
    cma = pytest.importorskip("cma")
    d, lam, mu = 6, 10, 5
    es = cma.CMAEvolutionStrategy(np.full(d, 0.5), 0.3, {"CMA_active": False, "popsize": lam, "seed": 3, "verbose": -9})
    model = _model_as_pycmas(es, cma)
    weights = model.weights(lam, mu)
    np.testing.assert_allclose(weights, np.asarray(es.sp.weights[:mu]), rtol=1e-14)
    for _ in range(30):
        population, order, constants = _generation(es, d)
        model.update(population[order[:mu]], weights, constants=constants)
    np.testing.assert_allclose(model.mean, es.mean, rtol=0, atol=1e-12)
    assert model.sigma == pytest.approx(es.sigma, rel=1e-12)
    np.testing.assert_allclose(model.C, es.sm.C, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.ps, es.adapt_sigma.ps, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.pc, es.pc, rtol=0, atol=1e-12)
    assert model.sigma < 0.1, "the search contracted: the comparison covered more than the first steps"


def test_the_active_update_is_pycmas_to_its_own_rounding():
    """pycma's default, active CMA-ES: the same negative weights, and after 30 updates the same state to 1e-8
    (pycma adds 1e-9 to each Mahalanobis length it divides by)."""
    cma = pytest.importorskip("cma")
    d, lam, mu = 6, 10, 5
    es = cma.CMAEvolutionStrategy(np.full(d, 0.5), 0.3, {"popsize": lam, "seed": 3, "verbose": -9})
    model = _model_as_pycmas(es, cma)
    weights, negative = model.weights(lam, mu), model.active_weights(lam, mu, es.sp.c1, es.sp.cmu)
    np.testing.assert_allclose(negative, np.asarray(es.sp.weights[mu:]), rtol=1e-12)
    for _ in range(30):
        population, order, constants = _generation(es, d)
        model.update(
            population[order[:mu]],
            weights,
            constants=constants,
            worst=population[order[mu:]],
            negative_weights=negative,
        )
    np.testing.assert_allclose(model.mean, es.mean, rtol=0, atol=1e-8)
    assert model.sigma == pytest.approx(es.sigma, rel=1e-8)
    np.testing.assert_allclose(model.C, es.sm.C, rtol=0, atol=1e-8 * np.abs(es.sm.C).max())
    np.testing.assert_allclose(model.ps, es.adapt_sigma.ps, rtol=0, atol=1e-8)


def test_the_default_learning_rates_are_the_tutorials_and_pycmas_where_they_agree():
    cma = pytest.importorskip("cma")
    es = cma.CMAEvolutionStrategy(np.full(9, 0.5), 0.3, {"CMA_active": False, "popsize": 10, "verbose": -9})
    constants = CovarianceModel(np.full(9, 0.5), 0.3).constants(es.sp.weights.mueff)
    assert constants["c1"] == pytest.approx(es.sp.c1, rel=1e-12)
    assert constants["cc"] == pytest.approx(es.sp.cc, rel=1e-12)
    assert default_tribes(9) == es.sp.popsize == 10


def test_a_step_longer_than_a_draw_is_repaired_to_the_largest_length():
    model = CovarianceModel(np.zeros(4), 1.0)
    long = model.repaired(np.array([100.0, 0.0, 0.0, 0.0]))
    assert np.linalg.norm(long) == pytest.approx(np.sqrt(4) + 2 * 4 / 6)
    short = np.array([0.5, -0.5, 0.1, 0.0])
    assert np.array_equal(model.repaired(short), short)


def test_with_the_alliance_phase_off_an_iteration_is_one_generation_of_tribes():
    options = {"step_cap": 0, "learn": "tribes", "elitist": False, "tribe_growth": 1.0}
    result = minimize(ELLIPSOID5, "alliance-cma", 5000, 0, **options)
    n = default_tribes(5)
    assert set(result.evaluations_per_iteration[:-1]) == {n}, "no alliance was ever evaluated"
    assert result.objective < 1e-10


def test_it_learns_an_ill_conditioned_problem_the_adaptive_aa_does_not():
    """On a 5-D ellipsoid of condition 1e6, budget 1,000 d: CMA-ES's precision, where the adaptive AA's
    diagonal box stops short by orders of magnitude (docs/research/alliance-algorithm.md has the full table)."""
    cma = [minimize(ELLIPSOID5, "alliance-cma", 5000, seed).objective for seed in range(3)]
    adaptive = [minimize(ELLIPSOID5, "alliance-adaptive", 5000, seed).objective for seed in range(3)]
    assert max(cma) < 1e-12
    assert np.median(cma) < np.median(adaptive) / 1e3


def test_the_alliance_phase_is_capped_at_one_token_pass_per_tribe():
    result = minimize(ELLIPSOID5, "alliance-cma", 2000, 0)
    n = default_tribes(5)
    per_iteration = np.array(result.evaluations_per_iteration[:-1])
    assert per_iteration.max() <= 2 * n + n, "the tribes, then at most a join and a remainder per step"
    assert per_iteration.mean() > n, "alliances were evaluated"


TIGHT = Problem(
    [(-5, 5)] * 4,
    lambda x: (float(((x - 3) ** 2).sum()), [float(x.sum())]),
    resource_limits=(-12.0,),
)


def test_infeasible_tribes_travel_to_a_small_feasible_region_and_joins_keep_the_limit():
    """The feasible region, sum(x) <= -12 in [-5, 5]^4, is 1.6% of the box and away from the unconstrained
    optimum: every seed reaches it, and the best point is on the limit."""
    results = [minimize(TIGHT, "alliance-cma", 1500, seed) for seed in range(5)]
    assert all(r.feasible for r in results)
    assert all(-12.01 <= r.resources[0] <= -12.0 for r in results), [r.resources for r in results]


def test_an_allied_point_is_within_every_limit():
    """Every alliance of two or more tribes that the rule formed is within the limit (the paper's hard rule)."""
    aa = make_optimizer(TIGHT, "alliance-cma", 600, 4)
    formed = 0
    while not aa.stop():
        points = aa.ask()
        aa.tell(points, [TIGHT.evaluate(p) for p in points])
        it = aa._current
        for members in it.alliances:
            if len(members) >= 2:
                formed += 1
                assert it.values[members].feasible, members
    assert formed > 0


def test_a_search_that_stalls_restarts_with_more_tribes():
    rastrigin = Problem([(-5, 5)] * 3, lambda x: float(30 + (x * x - 10 * np.cos(2 * np.pi * x)).sum()))
    aa = make_optimizer(rastrigin, "alliance-cma", 6000, 1)
    while not aa.stop():
        points = aa.ask()
        aa.tell(points, [rastrigin.evaluate(p) for p in points])
    assert aa.restarts >= 2
    assert aa._n > default_tribes(3), "IPOP: each restart has more tribes"
    assert aa.result.objective < 1.0


@pytest.mark.parametrize(
    "options,message",
    [
        ({"sigma0": 0.0}, "sigma0 must be a fraction of the range in (0, 1], got 0.0"),
        ({"mean": "best"}, "mean must be one of ('recombination', 'winner'), got 'best'"),
        ({"active": "yes"}, "active must be True or False, got 'yes'"),
        ({"learn": "alliances"}, "learn must be one of ('all', 'tribes'), got 'alliances'"),
        ({"tribe_growth": 0.5}, "tribe_growth must be a number >= 1, got 0.5"),
        ({"step_cap": -1}, "step_cap must be a positive integer or None, got -1"),
        ({"n_tribes": 1}, "n_tribes"),
        ({"max_tribes": 3, "n_tribes": 6}, "max_tribes must be an integer >= n_tribes (6), got 3"),
        ({"popsize": 10}, "unknown covariance-adapted Alliance Algorithm option"),
        ({"x0": [0.0, 0.0]}, "x0"),
    ],
)
def test_bad_options_are_refused_by_name(options, message):
    with pytest.raises(ConfigError, match=None) as error:
        make_optimizer(ELLIPSOID5, "alliance-cma", 100, 0, **options)
    assert message in str(error.value)
