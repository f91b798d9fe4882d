"""AllianceSampler: the AA's points as Optuna trials, constraints, failures, n_jobs and resume from storage."""

import numpy as np
import pytest

optuna = pytest.importorskip("optuna", reason="needs the optuna extra: pip install -e '.[optuna]'")

from integration_problem import BOUNDS, DIM, LIMIT, evaluate, recorded_minimize  # noqa: E402

from alliance.integrations.optuna import INDEX_KEY, POINT_KEY, AllianceSampler  # noqa: E402
from alliance.optim.minimize import METHODS  # noqa: E402

optuna.logging.set_verbosity(optuna.logging.WARNING)
NAMES = [f"x{i}" for i in range(DIM)]
SPACE = {n: optuna.distributions.FloatDistribution(lo, hi) for n, (lo, hi) in zip(NAMES, BOUNDS)}


def constraints(trial):
    return trial.user_attrs["c"]


def study_objective(trial):
    x = np.array([trial.suggest_float(n, lo, hi) for n, (lo, hi) in zip(NAMES, BOUNDS)])
    value, (used,) = evaluate(x)
    trial.set_user_attr("c", [used - LIMIT])  # Optuna's convention: feasible when <= 0
    return value


def params(trials):
    return np.array([[t.params[n] for n in NAMES] for t in trials])


def aa_points(study):
    """The AA's points of a study, in the order the AA handed them out."""
    trials = sorted((t for t in study.trials if INDEX_KEY in t.system_attrs), key=lambda t: t.system_attrs[INDEX_KEY])
    return np.array([t.system_attrs[POINT_KEY] for t in trials])


def test_trials_are_the_points_minimize_evaluates():
    points, result = recorded_minimize(budget=150, seed=4)
    sampler = AllianceSampler(seed=4, search_space=SPACE, constraints_func=constraints)
    study = optuna.create_study(sampler=sampler)
    study.optimize(study_objective, n_trials=150)
    np.testing.assert_array_equal(params(study.trials), points)
    assert sampler.optimizer.result.objective == result.objective
    assert sampler.optimizer.result.feasible and result.feasible
    assert study.trials[0].system_attrs["constraints"] == (float(points[0].sum() - LIMIT),)


def test_without_search_space_the_first_trial_reveals_it():
    points, _ = recorded_minimize(budget=60, seed=4)
    study = optuna.create_study(sampler=AllianceSampler(seed=4, constraints_func=constraints))
    study.optimize(study_objective, n_trials=61)
    assert INDEX_KEY not in study.trials[0].system_attrs  # sampled independently
    np.testing.assert_array_equal(params(study.trials[1:]), points)


@pytest.mark.parametrize("n_jobs", [2, 4])
def test_n_jobs_streams_the_same_run(n_jobs):
    points, _ = recorded_minimize(budget=120, seed=2, batch=n_jobs, schedule="pipeline")
    sampler = AllianceSampler(seed=2, search_space=SPACE, constraints_func=constraints, batch=n_jobs)
    study = optuna.create_study(sampler=sampler)
    study.optimize(study_objective, n_trials=120, n_jobs=n_jobs)
    got = aa_points(study)
    assert len(study.trials) == 120 and len(got) == 120
    np.testing.assert_array_equal(got, points)  # whatever order the threads finished in


def test_failed_and_pruned_trials_are_failed_evaluations():
    def flaky(trial):
        value = study_objective(trial)
        if trial.number % 7 == 3:
            raise RuntimeError("simulator diverged")
        if trial.number % 7 == 5:
            raise optuna.TrialPruned()
        return value

    def failing(x):
        value, used = evaluate(x)
        failing.calls += 1
        if failing.calls % 7 == 4:
            raise RuntimeError("simulator diverged")
        if failing.calls % 7 == 6:
            return float("nan"), used  # a failed evaluation, as a pruned trial is
        return value, used

    failing.calls = 0
    from alliance import Problem, minimize

    expected = minimize(Problem(BOUNDS, failing, resource_limits=[LIMIT]), budget=70, seed=5)
    sampler = AllianceSampler(seed=5, search_space=SPACE, constraints_func=constraints)
    study = optuna.create_study(sampler=sampler)
    study.optimize(flaky, n_trials=70, catch=(RuntimeError,))
    states = [t.state for t in study.trials]
    assert states.count(optuna.trial.TrialState.FAIL) == 10 and states.count(optuna.trial.TrialState.PRUNED) == 10
    assert sampler.optimizer.result.failed == expected.failed == 20
    assert sampler.optimizer.result.x.tolist() == expected.x.tolist()


def test_other_parameters_fall_back_with_a_warning():
    points, _ = recorded_minimize(budget=30, seed=1)

    def mixed(trial):
        value = study_objective(trial)
        return value + trial.suggest_int("n", 0, 3) * 0.0 + (trial.suggest_categorical("c", ["a", "b"]) == "a") * 0.0

    study = optuna.create_study(sampler=AllianceSampler(seed=1, search_space=SPACE, constraints_func=constraints))
    with pytest.warns(UserWarning, match="parameter 'n' is sampled by RandomSampler"):
        study.optimize(mixed, n_trials=30)
    np.testing.assert_array_equal(params(study.trials), points)


def test_maximize_is_minimizing_the_negated_value():
    points, _ = recorded_minimize(budget=40, seed=3)
    study = optuna.create_study(
        direction="maximize", sampler=AllianceSampler(seed=3, search_space=SPACE, constraints_func=constraints)
    )
    study.optimize(lambda t: -study_objective(t), n_trials=40)
    np.testing.assert_array_equal(params(study.trials), points)


def test_after_the_run_trials_are_independent():
    sampler = AllianceSampler(seed=0, search_space=SPACE, budget=12)
    study = optuna.create_study(sampler=sampler)
    with pytest.warns(UserWarning, match="the AA run has ended"):
        study.optimize(study_objective, n_trials=15)
    assert sum(INDEX_KEY in t.system_attrs for t in study.trials) == 12


def test_ask_and_tell_with_pending_trials_does_not_hang():
    study = optuna.create_study(sampler=AllianceSampler(seed=0, search_space=SPACE, n_tribes=2))
    first = [study.ask() for _ in range(2)]
    for t in first:
        study_objective(t)  # the two tribes
    third = study.ask()
    with pytest.warns(UserWarning, match="sampled independently"):
        study_objective(third)  # the AA waits for the tribes' results, told by this same thread later
    for t in [*first, third]:
        study.tell(t, study_objective(t))
    assert INDEX_KEY not in study._storage.get_trial(third._trial_id).system_attrs
    fourth = study.ask()
    study_objective(fourth)  # now the AA has a point again
    assert INDEX_KEY in study._storage.get_trial(fourth._trial_id).system_attrs


def test_resume_from_sqlite_is_the_uninterrupted_run(tmp_path):
    points, _ = recorded_minimize(budget=45, seed=6)
    url = f"sqlite:///{tmp_path / 'study.db'}"
    study = optuna.create_study(
        study_name="s", storage=url, sampler=AllianceSampler(seed=6, search_space=SPACE, constraints_func=constraints)
    )
    study.optimize(study_objective, n_trials=20)
    # a trial left running by a process that stopped: its point is handed to a new trial after the resume
    stale = study.ask()
    study_objective(stale)
    del study

    sampler = AllianceSampler(seed=6, search_space=SPACE, constraints_func=constraints)
    resumed = optuna.load_study(study_name="s", storage=url, sampler=sampler)
    resumed.optimize(study_objective, n_trials=45 - 20)
    trials = resumed.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    np.testing.assert_array_equal(params(trials), points)  # the stale trial's point, the 21st, evaluated again
    assert params([resumed.trials[20]]).tolist() == [points[20].tolist()]
    assert resumed.trials[20].state == optuna.trial.TrialState.RUNNING
    assert sampler.optimizer.result.evaluations == 45  # 20 replayed from storage, 25 new


def test_resume_with_another_seed_starts_a_new_run(tmp_path):
    url = f"sqlite:///{tmp_path / 'study.db'}"
    study = optuna.create_study(study_name="s", storage=url, sampler=AllianceSampler(seed=6, search_space=SPACE))
    study.optimize(study_objective, n_trials=10)
    sampler = AllianceSampler(seed=7, search_space=SPACE)
    optuna.load_study(study_name="s", storage=url, sampler=sampler).optimize(study_objective, n_trials=5)
    assert sampler.optimizer.result.evaluations == 5


def test_n_jobs_resume_replays_out_of_order_results(tmp_path):
    """Trials finished out of order before the stop are all reused; only unfinished points are asked again."""
    url = f"sqlite:///{tmp_path / 'study.db'}"
    kwargs = dict(seed=8, search_space=SPACE, constraints_func=constraints, batch=3)
    study = optuna.create_study(study_name="s", storage=url, sampler=AllianceSampler(**kwargs))
    study.optimize(study_objective, n_trials=25, n_jobs=3)
    sampler = AllianceSampler(**kwargs)
    resumed = optuna.load_study(study_name="s", storage=url, sampler=sampler)
    resumed.optimize(study_objective, n_trials=15, n_jobs=3)
    whole = optuna.create_study(sampler=AllianceSampler(**kwargs))
    whole.optimize(study_objective, n_trials=40, n_jobs=3)
    np.testing.assert_array_equal(aa_points(resumed), aa_points(whole))


AA_METHODS = [m for m in ("alliance", "alliance-adaptive", "alliance-cma") if m in METHODS]


@pytest.mark.parametrize("method", AA_METHODS)
@pytest.mark.parametrize("n_jobs", [1, 3])
def test_every_aa_method_is_the_run_minimize_makes(method, n_jobs):
    points, result = recorded_minimize(budget=100, seed=9, method=method, batch=n_jobs, schedule="pipeline")
    sampler = AllianceSampler(seed=9, method=method, search_space=SPACE, constraints_func=constraints, batch=n_jobs)
    study = optuna.create_study(sampler=sampler)
    study.optimize(study_objective, n_trials=100, n_jobs=n_jobs)
    np.testing.assert_array_equal(aa_points(study), points)
    assert sampler.optimizer.result.x.tolist() == result.x.tolist()
