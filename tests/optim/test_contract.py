"""The contract every method keeps, run over every method with no per-method skips."""

import itertools
import random

import numpy as np
import pytest

from alliance import Problem, make_optimizer, minimize

METHODS = [
    ("alliance", {}),
    ("alliance", {"batch": 4}),
    ("alliance", {"batch": 4, "schedule": "pipeline"}),
    ("alliance-adaptive", {}),
    ("alliance-adaptive", {"batch": 4, "schedule": "pipeline"}),
    ("alliance-cma", {}),
    ("alliance-cma", {"batch": 4, "schedule": "pipeline"}),
    ("ga", {}),
    ("cma", {}),
    ("optuna", {}),
    ("random", {}),
    ("nevergrad:PSO", {}),
    ("nevergrad:NGOpt", {}),
    ("nevergrad:DE", {"batch": 4}),
]
IDS = [m + ("-" + "-".join(f"{k}{v}" for k, v in o.items()) if o else "") for m, o in METHODS]
BUDGET = 250


class CountingEvaluator:
    def __init__(self, problem):
        self.problem, self.calls, self.points = problem, 0, []

    def __call__(self, points):
        self.calls += len(points)
        self.points += [p.copy() for p in points]
        return [self.problem.evaluate(p) for p in points]


@pytest.fixture(params=METHODS, ids=IDS)
def method(request):
    return request.param


def test_budget_is_never_exceeded_and_history_is_monotone(method, sphere9):
    name, options = method
    for budget in (1, 7, BUDGET):
        counter = CountingEvaluator(sphere9)
        result = minimize(sphere9, name, budget=budget, seed=0, evaluator=counter, **options)
        assert counter.calls == result.evaluations <= budget
        assert [n for n, _ in result.history] == list(range(1, result.evaluations + 1))
        best = [b for _, b in result.history]
        assert all(a >= b for a, b in itertools.pairwise(best)), "best-so-far must never get worse"
    assert result.evaluations == BUDGET
    assert result.history[-1][1] == result.objective


def test_improves_on_the_starting_sample_on_a_sphere(method, sphere9):
    name, options = method
    counter = CountingEvaluator(sphere9)
    result = minimize(sphere9, name, budget=BUDGET, seed=1, evaluator=counter, **options)
    start = min(sphere9.evaluate(p).objective for p in counter.points[:10])
    assert result.objective < 0.7 * start
    assert result.feasible and np.isclose(sphere9.evaluate(result.x).objective, result.objective)


def test_feasible_result_where_the_feasible_region_is_easy_to_hit(method, easy_constrained4):
    name, options = method
    result = minimize(easy_constrained4, name, budget=BUDGET, seed=2, **options)
    assert result.feasible
    assert result.resources[0] <= 4.0
    assert result.feasible_count > 0


def test_same_seed_same_result_and_no_global_seeding(method, easy_constrained4, sphere9):
    name, options = method
    for problem in (sphere9, easy_constrained4):
        py_state, np_state = random.getstate(), np.random.get_state()
        first = minimize(problem, name, budget=120, seed=11, **options)
        random.random(), np.random.random()  # the caller's global draws must not matter
        second = minimize(problem, name, budget=120, seed=11, **options)
        assert first == second
    random.setstate(py_state)
    np.random.set_state(np_state)
    before = (random.getstate(), np.random.get_state()[1].copy())
    minimize(sphere9, name, budget=60, seed=3, **options)
    assert random.getstate() == before[0] and np.array_equal(np.random.get_state()[1], before[1])


def test_a_run_without_a_seed_records_the_seed_that_repeats_it(method, sphere9):
    name, options = method
    first = minimize(sphere9, name, budget=40, seed=None, **options)
    assert isinstance(first.seed, int)
    assert minimize(sphere9, name, budget=40, seed=first.seed, **options) == first


def test_ask_tell_by_hand_matches_minimize(method, sphere9):
    name, options = method
    opt = make_optimizer(sphere9, name, budget=90, seed=4, **options)
    while not opt.stop():
        points = opt.ask()
        opt.tell(points, [sphere9.function(p) for p in points])  # plain floats are accepted too
    assert opt.result == minimize(sphere9, name, budget=90, seed=4, **options)
    assert opt.stop() == {"budget": 90}
    assert opt.ask() == []


def test_failed_evaluations_do_not_stop_a_run(method):
    def fragile(x):
        if x[0] > 0.5:
            raise FloatingPointError("diverged")
        return float(((x - 0.2) ** 2).sum())

    problem = Problem([(-1, 1)] * 3, fragile)
    result = minimize(problem, method[0], budget=80, seed=0, **method[1])
    assert result.evaluations == 80 and result.feasible and np.isfinite(result.objective)


def test_the_configuration_names_every_option_given_and_is_the_same_data_every_time(method, sphere9):
    import json

    name, options = method
    configuration = make_optimizer(sphere9, name, BUDGET, 0, **options).configuration()
    assert configuration, "every method shapes its run by settings worth storing"
    assert all(configuration[k] == v for k, v in options.items()), "a given option must appear as given"
    text = json.dumps(configuration, sort_keys=True)
    assert text == json.dumps(make_optimizer(sphere9, name, BUDGET, 5, **options).configuration(), sort_keys=True)


@pytest.mark.parametrize("method,options", METHODS, ids=IDS)
def test_a_run_writes_no_file_into_the_working_folder(method, options, tmp_path, monkeypatch):
    """pycma's constraint handler logs to ``outcmaes/`` in the working folder unless told not to, and makes
    that folder even then; no method may leave files or folders behind."""
    monkeypatch.chdir(tmp_path)
    problem = Problem([(-1, 1)] * 3, lambda x: (float(x @ x), (float(x[0]),)), resource_limits=(0.0,))
    minimize(problem, method, budget=60, seed=0, **options)
    assert [p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")] == []


def test_a_pycma_log_folder_of_the_users_own_is_left_as_it_was(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "outcmaes").mkdir()
    (tmp_path / "outcmaes" / "mine.dat").write_text("kept")
    empty = tmp_path / "empty"
    empty.mkdir()
    problem = Problem([(-1, 1)] * 3, lambda x: (float(x @ x), (float(x[0]),)), resource_limits=(0.0,))
    minimize(problem, "cma", budget=30, seed=0)
    assert (tmp_path / "outcmaes" / "mine.dat").read_text() == "kept"
    monkeypatch.chdir(empty)
    (empty / "outcmaes").mkdir()
    minimize(problem, "cma", budget=30, seed=0)
    assert (empty / "outcmaes").is_dir()  # there before the run: not the run's to remove
