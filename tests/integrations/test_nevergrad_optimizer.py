"""The AA in Nevergrad's registry: Nevergrad's conventions for an optimizer, constraints, executors, seeding."""

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

ng = pytest.importorskip("nevergrad", reason="needs the nevergrad extra: pip install -e '.[nevergrad]'")

from integration_problem import BOUNDS, DIM, LIMIT, evaluate, objective, recorded_minimize, resource  # noqa: E402

from alliance.integrations import nevergrad as ang  # noqa: E402
from alliance.optim.minimize import METHODS  # noqa: E402

#: Nevergrad's name of each AA method this checkout has.
NAMED = {"AllianceAlgorithm": "alliance", "AdaptiveAllianceAlgorithm": "alliance-adaptive"}
NAMED.update({"CMAAllianceAlgorithm": "alliance-cma"} if "alliance-cma" in METHODS else {})
NAMES = [name for name, method in NAMED.items() if method in METHODS]


def array(seed: int) -> "ng.p.Array":
    param = ng.p.Array(shape=(DIM,), lower=BOUNDS[0][0], upper=BOUNDS[0][1])
    param.random_state.seed(seed)
    return param


class Calls:
    def __init__(self) -> None:
        self.points = []

    def __call__(self, x):
        self.points.append(np.array(x, dtype=float))
        return objective(x)


def violation(x):
    return resource(x) - LIMIT  # Nevergrad's convention: > 0 is violated


@pytest.mark.parametrize("name", NAMES)
def test_registered_budget_respected_recommendation_in_bounds(name):
    """Nevergrad's own checks for an optimizer: the budget is the number of calls, the recommendation is
    inside the bounds, and on a simple function it gets close to the optimum."""
    opt = ng.optimizers.registry[name](array(0), budget=300)
    calls = Calls()
    recommendation = opt.minimize(calls)
    assert len(calls.points) == 300 == opt.num_ask == opt.num_tell
    assert np.all(recommendation.value >= -5) and np.all(recommendation.value <= 5)
    assert objective(recommendation.value) < 1.0


@pytest.mark.parametrize("name", NAMES)
def test_candidates_are_the_points_minimize_evaluates(name):
    method = NAMED[name]
    points, result = recorded_minimize(budget=150, seed=ang.aa_seed(np.random.RandomState(11)), method=method)
    opt = ng.optimizers.registry[name](array(11), budget=150)
    calls = Calls()
    recommendation = opt.minimize(calls, constraint_violation=[violation])
    np.testing.assert_array_equal(np.array(calls.points), points)
    np.testing.assert_array_equal(recommendation.value, result.x)
    assert resource(recommendation.value) <= LIMIT


def test_deterministic_under_the_parametrization_random_state():
    def run(seed):
        calls = Calls()
        ang.AllianceAlgorithm(array(seed), budget=80).minimize(calls)
        return np.array(calls.points)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))
    # seeding after creating the optimizer, before its first ask, works too
    opt = ang.AllianceAlgorithm(array(99), budget=80)
    opt.parametrization.random_state.seed(3)
    calls = Calls()
    opt.minimize(calls)
    np.testing.assert_array_equal(np.array(calls.points), run(3))


@pytest.mark.parametrize("workers", [2, 4])
def test_executor_streams_the_same_run(workers):
    seed = ang.aa_seed(np.random.RandomState(5))
    points, result = recorded_minimize(budget=120, seed=seed, batch=workers, schedule="pipeline")
    opt = ang.AllianceAlgorithm(array(5), budget=120, num_workers=workers)
    calls = Calls()
    with ThreadPoolExecutor(workers) as pool:
        recommendation = opt.minimize(calls, executor=pool, constraint_violation=[violation])
    assert opt.num_ask == 120
    np.testing.assert_array_equal(np.array(sorted(map(tuple, calls.points))), np.array(sorted(map(tuple, points))))
    np.testing.assert_array_equal(recommendation.value, result.x)


def test_ask_tell_with_constraint_violation_as_hard_limits():
    points, result = recorded_minimize(budget=100, seed=ang.aa_seed(np.random.RandomState(2)))
    opt = ang.AllianceAlgorithm(array(2), budget=100)
    for i in range(100):
        candidate = opt.ask()
        np.testing.assert_array_equal(candidate.value, points[i])
        value, (used,) = evaluate(candidate.value)
        opt.tell(candidate, value, constraint_violation=[used - LIMIT])
    assert opt.aa.result.objective == result.objective and opt.aa.result.feasible
    assert resource(opt.recommend().value) <= LIMIT


def test_failed_losses_and_more_asks_than_points():
    opt = ang.ParametrizedAlliance(n_tribes=3)(array(0), budget=20)
    asked = [opt.ask() for _ in range(5)]  # the AA has its 3 tribes; 2 uniform points fill in
    for i, candidate in enumerate(asked):
        opt.tell(candidate, float("nan") if i == 1 else objective(candidate.value))
    assert opt.aa.result.evaluations == 3 and opt.aa.result.failed == 1
    assert all(np.all(np.abs(c.value) <= 5) for c in asked)


def test_structured_parametrization_and_log_scalar():
    param = ng.p.Instrumentation(
        ng.p.Array(shape=(2,), lower=-1, upper=1),
        gain=ng.p.Log(lower=1e-3, upper=10.0),
        offset=ng.p.Scalar(lower=0, upper=3),
        tag="k",
    )
    param.random_state.seed(0)
    opt = ang.AllianceAlgorithm(param, budget=120)
    seen = []

    def f(a, gain, offset, tag):
        seen.append(gain)
        assert tag == "k" and a.shape == (2,) and 0 <= offset <= 3
        return float(a @ a + (np.log10(gain) + 2) ** 2 + offset)

    best = opt.minimize(f)
    assert all(1e-3 <= g <= 10.0 for g in seen)
    assert np.mean(np.array(seen) < 0.1) > 0.3  # searched on the log of its range: a third of it is below 0.1
    assert f(*best.args, **best.kwargs) < 2.0


def test_cheap_constraints_are_failed_evaluations_never_handed_out():
    param = array(0)
    param.register_cheap_constraint(_positive_first)
    opt = ang.AllianceAlgorithm(param, budget=60)
    calls = Calls()
    opt.minimize(calls)
    assert all(p[0] > 0 for p in calls.points)
    assert opt.aa.result.failed > 0 and opt.aa.result.x[0] > 0


def _positive_first(x):
    return x[0] > 0
