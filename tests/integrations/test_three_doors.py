"""One small constrained problem through minimize, the Optuna sampler and the Nevergrad optimizer.

With the same seed and settings, the three evaluate the same points, in the same order. Where they cannot
agree, and why:

- **Seed.** Nevergrad seeds its optimizers from ``parametrization.random_state``; the AA's seed is drawn
  from it at the first ask (:func:`alliance.integrations.nevergrad.aa_seed`), and that is the seed given
  to the other two doors.
- **Several resources.** Optuna and Nevergrad give only ``c_i = r_i - L_i`` (feasible when ``<= 0``), so
  both doors rank infeasible points by ``sum_i max(0, c_i)``, while ``minimize`` normalizes each excess by
  ``|L_i|``. Feasibility, and so every AA decision about feasible points, agrees; the least infeasible point
  (the restart centre before any point is feasible, and the result of a run that finds none) can differ.
  Tested below: with two resources of different limits the Optuna and Nevergrad doors agree with each other
  and with ``minimize`` on the problem whose one resource is that sum, limit 0; ``minimize`` on the two
  resources as given evaluates other points only on a problem where no point is feasible.
"""

import numpy as np
import pytest

optuna = pytest.importorskip("optuna", reason="needs the optuna extra: pip install -e '.[optuna]'")
ng = pytest.importorskip("nevergrad", reason="needs the nevergrad extra: pip install -e '.[nevergrad]'")

from integration_problem import BOUNDS, DIM, LIMIT, Recorder  # noqa: E402

from alliance import Problem, minimize  # noqa: E402
from alliance.integrations.nevergrad import AllianceAlgorithm, aa_seed  # noqa: E402
from alliance.integrations.optuna import AllianceSampler  # noqa: E402

optuna.logging.set_verbosity(optuna.logging.WARNING)
NAMES = [f"x{i}" for i in range(DIM)]
BUDGET = 200
RANDOM_STATE = 21
OPTIONS = {"n_tribes": 8, "shrink": 0.1}


def through_optuna(seed, excess, n_jobs=1):
    """Points of a study whose objective is ``objective`` and constraints ``excess(x)`` (<= 0 feasible)."""
    from integration_problem import objective

    space = {n: optuna.distributions.FloatDistribution(lo, hi) for n, (lo, hi) in zip(NAMES, BOUNDS)}
    sampler = AllianceSampler(seed=seed, search_space=space, constraints_func=lambda t: t.user_attrs["c"], **OPTIONS)
    points = []

    def f(trial):
        x = np.array([trial.suggest_float(n, lo, hi) for n, (lo, hi) in zip(NAMES, BOUNDS)])
        points.append(x)
        trial.set_user_attr("c", list(excess(x)))
        return objective(x)

    optuna.create_study(sampler=sampler).optimize(f, n_trials=BUDGET, n_jobs=n_jobs)
    return np.array(points), sampler.optimizer.result


def through_nevergrad(excess):
    from integration_problem import objective

    param = ng.p.Array(shape=(DIM,), lower=BOUNDS[0][0], upper=BOUNDS[0][1])
    param.random_state.seed(RANDOM_STATE)
    opt = AllianceAlgorithm.__class__(**OPTIONS)(param, budget=BUDGET)
    points = []

    def f(x):
        points.append(np.array(x))
        return objective(x)

    best = opt.minimize(
        f, constraint_violation=[lambda x, i=i: excess(x)[i] for i in range(len(excess(np.zeros(DIM))))]
    )
    return np.array(points), opt.aa.result, best.value


def test_one_resource_three_doors_same_points():
    seed = aa_seed(np.random.RandomState(RANDOM_STATE))
    rec = Recorder()
    result = minimize(Problem(BOUNDS, rec, resource_limits=[LIMIT]), budget=BUDGET, seed=seed, **OPTIONS)
    expected = np.array(rec.points)

    def excess(x):
        return [float(x.sum()) - LIMIT]

    optuna_points, optuna_result = through_optuna(seed, excess)
    ng_points, ng_result, ng_best = through_nevergrad(excess)
    np.testing.assert_array_equal(optuna_points, expected)
    np.testing.assert_array_equal(ng_points, expected)
    for other in (optuna_result, ng_result):
        assert other.x.tolist() == result.x.tolist() and other.objective == result.objective
        assert other.history == result.history
    np.testing.assert_array_equal(ng_best, result.x)


@pytest.mark.parametrize("limits", [(-1.0, 30.0), (-4.0, 2.0)])
def test_several_resources_where_the_doors_differ(limits):
    """Two resources with limits of different size: Optuna and Nevergrad agree with each other and with
    minimize on the summed excess. minimize on the two resources as given ranks infeasible points by the
    normalized excess instead, which only matters for the least infeasible point: where a feasible point is
    found (x0 + x1 <= -1 and |x|^2 <= 30) it evaluates the same points; where none can be (x0 + x1 <= -4
    needs |x|^2 >= 8 > 2) the restart centres differ, then the points, and each result is the least
    infeasible point by its own measure."""
    seed = aa_seed(np.random.RandomState(RANDOM_STATE))

    def excess(x):
        return [float(x[0] + x[1]) - limits[0], float(x @ x) - limits[1]]

    def summed(x):
        from integration_problem import objective

        return objective(x), [sum(max(0.0, c) for c in excess(x))]

    given_points = []

    def as_given(x):
        from integration_problem import objective

        given_points.append(np.array(x))
        return objective(x), [float(x[0] + x[1]), float(x @ x)]

    rec = Recorder()
    rec_evaluate = lambda x: (rec.points.append(np.array(x)), summed(x))[1]  # noqa: E731
    result = minimize(Problem(BOUNDS, rec_evaluate, resource_limits=[0.0]), budget=BUDGET, seed=seed, **OPTIONS)
    optuna_points, optuna_result = through_optuna(seed, excess)
    ng_points, ng_result, _ = through_nevergrad(excess)
    np.testing.assert_array_equal(optuna_points, np.array(rec.points))
    np.testing.assert_array_equal(ng_points, np.array(rec.points))
    assert optuna_result.x.tolist() == ng_result.x.tolist() == result.x.tolist()

    normalized = minimize(Problem(BOUNDS, as_given, resource_limits=limits), budget=BUDGET, seed=seed, **OPTIONS)
    assert normalized.feasible == result.feasible == (limits == (-1.0, 30.0))
    if result.feasible:
        np.testing.assert_array_equal(np.array(given_points), np.array(rec.points))
        assert normalized.x.tolist() == result.x.tolist()
        return
    first = next(i for i, (a, b) in enumerate(zip(given_points, rec.points)) if not np.array_equal(a, b))
    assert first >= OPTIONS["n_tribes"], "the first iteration's tribes are drawn before any ranking"
    assert normalized.x.tolist() != result.x.tolist()

    def normalized_excess(x):
        return sum(max(0.0, c) / abs(limit) for c, limit in zip(excess(x), limits))

    assert min(summed(x)[1][0] for x in rec.points) == summed(result.x)[1][0]
    assert min(normalized_excess(x) for x in given_points) == normalized_excess(normalized.x)
    assert summed(normalized.x)[1][0] > summed(result.x)[1][0]  # the doors' measure prefers their own point
