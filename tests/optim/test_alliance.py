"""The Alliance Algorithm: invariants after every step, the reference, the paper's figures, batch mode."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from alliance import AllianceAlgorithm, ConfigError, Problem
from alliance.optim.reference_aa import reference_alliance


def _random_problem(data, constrained):
    dim = data.draw(st.integers(1, 5), label="dim")
    low = np.array(data.draw(st.lists(st.floats(-10, 5), min_size=dim, max_size=dim), label="low"))
    width = np.array(data.draw(st.lists(st.floats(0.5, 10), min_size=dim, max_size=dim), label="width"))
    centre = low + width * np.array(data.draw(st.lists(st.floats(0, 1), min_size=dim, max_size=dim)))
    weight = np.array(data.draw(st.lists(st.floats(0.1, 5), min_size=dim, max_size=dim)))
    bounds = np.column_stack([low, low + width])
    if not constrained:
        return Problem(bounds, lambda x: float((weight * (x - centre) ** 2).sum()))
    n_res = data.draw(st.integers(1, 2), label="resources")
    limits = tuple(data.draw(st.lists(st.floats(-2, 5), min_size=n_res, max_size=n_res), label="limits"))

    def f(x):
        z = (x - low) / width
        return float((weight * (x - centre) ** 2).sum()), [float(z.sum() * (i + 1)) for i in range(n_res)]

    return Problem(bounds, f, resource_limits=limits)


def _check_state(aa, problem, previous_iteration_box):
    s = aa.state
    n = aa.config.n_tribes
    members = [t for a in s.alliances for t in a]
    assert sorted(members) == list(range(n)), "alliances must partition the tribes"
    ids = [a[0] for a in s.alliances]
    assert all(a[0] == min(a) for a in s.alliances) and ids == sorted(set(ids)), "an alliance's ID is its lowest member"
    for a, demand, accepted in zip(s.alliances, s.demands, s.accepted):
        if accepted:
            assert all(r <= L for r, L in zip(demand, s.limits)), f"accepted alliance {a} exceeds a limit"
    assert len(set(s.evaluated_sets)) == len(s.evaluated_sets), "a member set was evaluated twice"
    low, high = s.box
    assert np.all(low >= problem.lower - 1e-12) and np.all(high <= problem.upper + 1e-12), "box outside bounds"
    side = (problem.upper - problem.lower) * (1 - aa.config.shrink) ** s.iteration
    np.testing.assert_allclose(high - low, side, rtol=1e-9, err_msg="box must shrink by `shrink` per iteration")
    assert np.all(s.tribe_points >= low - 1e-9) and np.all(s.tribe_points <= high + 1e-9)
    return s


def _run_checked(problem, budget, seed, grouping=None, **options):
    """Run AA checking the state after every tell. A streaming AA is told a random number (from the
    generator ``grouping``) of its oldest outstanding points at a time."""
    aa = AllianceAlgorithm(problem, budget=budget, seed=seed, **options)
    evaluated, iteration, best_before = [], -1, None
    outstanding = []
    while not aa.stop():
        outstanding += aa.ask()
        if not outstanding:
            break
        take = (
            len(outstanding)
            if grouping is None or not aa.streaming
            else int(grouping.integers(1, len(outstanding) + 1))
        )
        points, outstanding = outstanding[:take], outstanding[take:]
        if aa.state.iteration != iteration:  # a new iteration: its box is centred on the best so far
            iteration = aa.state.iteration
            if iteration > 0:
                low, high = aa.state.box
                centre = (low + high) / 2
                shifted = np.isclose(low, problem.lower) | np.isclose(high, problem.upper)
                np.testing.assert_allclose(centre[~shifted], best_before[~shifted], atol=1e-9)
        evaluations = [problem.evaluate(p) for p in points]
        evaluated += list(zip(points, evaluations))
        aa.tell(points, evaluations)
        _check_state(aa, problem, None)
        best_before = aa.best[0]
    result = aa.result
    assert result.evaluations == len(evaluated) <= budget
    any_feasible = any(problem.feasible(e) for _, e in evaluated)
    assert result.feasible == any_feasible, "the winner must be feasible whenever any evaluated point was"
    if any_feasible:
        assert result.objective == min(e.objective for _, e in evaluated if problem.feasible(e))
    return aa, evaluated


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_invariants_hold_after_every_step_on_random_problems(data):
    constrained = data.draw(st.booleans(), label="constrained")
    problem = _random_problem(data, constrained)
    options = {
        "n_tribes": data.draw(st.integers(2, 8), label="n_tribes"),
        "replace": data.draw(st.sampled_from(["weakest", "all", "none"]), label="replace"),
        "elitist": data.draw(st.booleans(), label="elitist"),
        "batch": data.draw(st.sampled_from([1, 1, 2, 4]), label="batch"),
        "schedule": data.draw(st.sampled_from(["batch", "pipeline"]), label="schedule"),
    }
    budget = data.draw(st.integers(1, 250), label="budget")
    grouping = np.random.default_rng(data.draw(st.integers(0, 2**16), label="grouping"))
    aa, _evaluated = _run_checked(problem, budget, data.draw(st.integers(0, 2**16)), grouping=grouping, **options)
    assert aa.outstanding == 0


def test_alliance_points_are_the_mean_of_their_members():
    problem = Problem([(-3, 3)] * 4, lambda x: float(((x - 1) ** 2).sum()))
    aa = AllianceAlgorithm(problem, budget=400, seed=5)
    checked = 0
    while not aa.stop():
        points = aa.ask()
        before = aa.state
        aa.tell(points, [problem.evaluate(p) for p in points])
        after = aa.state
        if after.iteration != before.iteration:
            continue  # a new iteration has replaced the tribes
        new_sets = after.evaluated_sets[len(before.evaluated_sets) :]
        assert len(new_sets) == len(points)
        for members, point in zip(new_sets, points):
            np.testing.assert_allclose(point, after.tribe_points[sorted(members)].mean(axis=0))
            checked += len(members) > 1
    assert checked > 100


def _reference_problem(constrained):
    """The 5-D problems on which the fast AA is compared with the reference, point for point."""
    if constrained:
        return Problem(
            [(-4, 4)] * 5,
            lambda x: (float(((x - 1) ** 2).sum()), [float(np.abs(x).sum())]),
            resource_limits=(6.0,),
        )
    return Problem([(-4, 4)] * 5, lambda x: float(((x - 1) ** 2).sum() + np.sin(3 * x).sum()))


@pytest.mark.parametrize("replace", ["weakest", "all", "none"])
@pytest.mark.parametrize("elitist", [True, False])
@pytest.mark.parametrize("constrained", [False, True])
def test_same_evaluated_points_as_the_reference(replace, elitist, constrained):
    problem = _reference_problem(constrained)
    for seed in (0, 7):
        reference = reference_alliance(problem, budget=600, seed=seed, replace=replace, elitist=elitist)
        _aa, evaluated = _run_checked(problem, 600, seed, replace=replace, elitist=elitist)
        assert len(reference) == len(evaluated) == 600
        for i, (ref, (point, _)) in enumerate(zip(reference, evaluated)):
            assert np.array_equal(ref, point), f"evaluation {i} differs from the reference"


def test_evaluations_per_iteration_are_about_the_papers(capsys):
    problem = Problem([(-5, 5)] * 9, lambda x: float(((x - 1.3) ** 2).sum() + 0.1 * np.sin(x).sum()))
    per_iteration = []
    for seed in range(5):
        aa = AllianceAlgorithm(problem, budget=3000, seed=seed)
        while not aa.stop():
            points = aa.ask()
            aa.tell(points, [problem.evaluate(p) for p in points])
        per_iteration += list(aa.result.evaluations_per_iteration[:-1])  # the last one is cut by the budget
    mean = float(np.mean(per_iteration))
    with capsys.disabled():
        print(f"\nAA, N=10, 9-d smooth problem: {mean:.1f} evaluations per iteration (paper: about 60)")
    assert 35 <= mean <= 110


def _points(problem, budget, seed, **options):
    aa = AllianceAlgorithm(problem, budget=budget, seed=seed, **options)
    out = []
    while not aa.stop():
        points = aa.ask()
        out += points
        aa.tell(points, [problem.evaluate(p) for p in points])
    return out, aa.result


@pytest.mark.parametrize("speculate", ["eager", "lazy"])
def test_batch_of_one_is_the_sequential_algorithm(sphere9, easy_constrained4, speculate):
    """``batch=1`` asks the readable sequential algorithm's points in its order, and speculates on none: only
    an iteration's tribes are asked together, every step's point alone."""
    for problem in (sphere9, easy_constrained4):
        reference = reference_alliance(problem, budget=800, seed=3)
        aa = AllianceAlgorithm(problem, budget=800, seed=3, batch=1, speculate=speculate)
        asked, iteration = [], -1
        while not aa.stop():
            points = aa.ask()
            if aa.state.iteration != iteration:  # a new iteration: its tribes (after the first, the elite is kept)
                iteration = aa.state.iteration
                assert len(points) == (aa.config.n_tribes if iteration == 0 else aa.config.n_tribes - 1)
            else:
                assert len(points) == 1, f"a step of iteration {iteration} asked {len(points)} points at once"
            asked += points
            aa.tell(points, [problem.evaluate(p) for p in points])
        assert len(asked) == len(reference) == 800
        for i, (ref, point) in enumerate(zip(reference, asked)):
            assert np.array_equal(ref, point), f"evaluation {i} differs from the sequential algorithm's"
        evaluations = [problem.evaluate(p) for p in reference]
        best = min(e.objective for e in evaluations if problem.feasible(e))
        assert aa.result.feasible and aa.result.objective == best


@pytest.mark.parametrize("batch", [2, 4, 8])
def test_batches_keep_the_budget_and_hand_out_several_points(sphere9, easy_constrained4, batch):
    for problem in (sphere9, easy_constrained4):
        aa = AllianceAlgorithm(problem, budget=777, seed=1, batch=batch)
        sizes = []
        while not aa.stop():
            points = aa.ask()
            if not points:
                break
            sizes.append(len(points))
            aa.tell(points, [problem.evaluate(p) for p in points])
            _check_state(aa, problem, None)
        assert sum(sizes) == aa.result.evaluations == 777
        assert max(sizes[1:]) >= 2, "batch mode should evaluate several candidates at once"
        assert aa.result.objective < 10.0


def _streamed(problem, budget, seed, grouping_seed=None, **options):
    """Every point a streaming AA asks, telling it 1..all of its oldest outstanding points at a time."""
    aa = AllianceAlgorithm(problem, budget=budget, seed=seed, schedule="pipeline", **options)
    rng = np.random.default_rng(grouping_seed)
    asked, outstanding, most = [], [], 0
    while not aa.stop():
        new = aa.ask()
        asked += new
        outstanding += new
        most = max(most, len(outstanding))
        take = len(outstanding) if grouping_seed is None else int(rng.integers(1, len(outstanding) + 1))
        done, outstanding = outstanding[:take], outstanding[take:]
        aa.tell(done, [problem.evaluate(p) for p in done])
    return asked, aa.result, most


def test_pipeline_of_one_is_the_sequential_algorithm(sphere9, easy_constrained4):
    for problem in (sphere9, easy_constrained4):
        sequential, r1 = _points(problem, 600, 4)
        piped, r2, _most = _streamed(problem, 600, 4, batch=1)
        assert len(piped) == len(sequential) == 600
        assert all(np.array_equal(a, b) for a, b in zip(sequential, piped))
        assert r1 == r2


@pytest.mark.parametrize("batch", [2, 4])
def test_pipeline_does_not_depend_on_how_results_arrive(easy_constrained4, batch):
    """Whatever the number of results per tell (that is, the timing of the workers), the same run."""
    reference, result, _ = _streamed(easy_constrained4, 500, 2, batch=batch)
    for grouping in range(4):
        asked, other, _ = _streamed(easy_constrained4, 500, 2, grouping_seed=grouping, batch=batch)
        assert len(asked) == len(reference) == 500
        assert all(np.array_equal(a, b) for a, b in zip(asked, reference)), f"grouping {grouping}"
        assert other == result


@pytest.mark.parametrize("batch", [2, 4])
def test_pipeline_keeps_requests_outstanding_and_spends_the_budget(sphere9, batch):
    aa = AllianceAlgorithm(sphere9, budget=900, seed=5, batch=batch, schedule="pipeline")
    outstanding, during_steps = [], []
    while not aa.stop():
        outstanding += aa.ask()
        if aa.state.steps > 0:
            during_steps.append(len(outstanding))
        # tell only the oldest: the algorithm must already have started the points after it
        aa.tell(outstanding[:1], [sphere9.evaluate(outstanding[0])])
        outstanding = outstanding[1:]
        _check_state(aa, sphere9, None)
    assert aa.result.evaluations == 900 and aa.outstanding == 0
    assert max(during_steps) >= batch, "the pipeline should keep several evaluations running during steps"
    assert aa.result.objective < 10.0


def test_a_streaming_optimizer_must_be_told_its_oldest_points_in_order(sphere9):
    aa = AllianceAlgorithm(sphere9, budget=50, seed=0, batch=2, schedule="pipeline")
    points = aa.ask()
    assert aa.streaming and aa.outstanding == len(points) == 10
    with pytest.raises(ConfigError, match="oldest outstanding"):
        aa.tell(points[1:2], [sphere9.evaluate(points[1])])
    with pytest.raises(ConfigError, match="1 to 10 of the oldest"):
        aa.tell([], [])
    aa.tell(points[:3], [sphere9.evaluate(p) for p in points[:3]])
    assert aa.outstanding == 7 and aa.ask() == []  # the tribes are one batch: nothing more until all are in
    assert not aa.stop()


def test_policies_and_combination_are_pluggable(sphere9):
    calls = {"token": 0, "tribe": 0}

    def first_token(rng, options, algorithm):
        calls["token"] += 1
        return 0

    def last_tribe(rng, options, algorithm):
        calls["tribe"] += 1
        return len(options) - 1

    def median(points):
        return np.median(points, axis=0)

    _, result = _points(sphere9, 300, 0, token_policy=first_token, tribe_policy=last_tribe, combine=median)
    assert calls["token"] > 0 and calls["tribe"] > 0
    assert result.evaluations == 300
    with pytest.raises(ConfigError, match="token policy must return an index"):
        _points(sphere9, 300, 0, token_policy=lambda rng, options, algorithm: 99)


def test_unconstrained_and_several_resources_are_normal():
    p = Problem(
        [(-2, 2)] * 3,
        lambda x: (float((x**2).sum()), [float(x[0]), float(x[1]), float(-x[2])]),
        resource_limits=(0.5, 1.0, 0.2),
    )
    _, evaluated = _run_checked(p, 500, 2)
    assert any(p.feasible(e) for _, e in evaluated)


def test_bad_configuration_is_refused(sphere9):
    for options, fragment in [
        ({"n_tribes": 1}, "n_tribes must be an integer >= 2"),
        ({"shrink": 1.0}, "shrink must be a number in \\[0, 1\\)"),
        ({"batch": 0}, "batch must be an integer >= 1"),
        ({"schedule": "async"}, "schedule must be one of"),
        ({"combine": 3}, "combine must be callable"),
        ({"step_cap": 0}, "step_cap must be a positive integer"),
    ]:
        with pytest.raises(ConfigError, match=fragment):
            AllianceAlgorithm(sphere9, budget=10, **options)


@pytest.mark.parametrize("replace", ["weakest", "none"])
@pytest.mark.parametrize("constrained", [False, True])
def test_kept_memory_gives_the_same_points_as_the_reference(replace, constrained):
    problem = _reference_problem(constrained)
    reference = reference_alliance(problem, budget=600, seed=3, replace=replace, memory="keep")
    _, kept = _run_checked(problem, 600, 3, replace=replace, memory="keep")
    reset = reference_alliance(problem, budget=600, seed=3, replace=replace)
    assert len(reference) == len(kept) == 600
    assert all(np.array_equal(ref, point) for ref, (point, _) in zip(reference, kept))
    assert any(not np.array_equal(a, b) for a, b in zip(reference, reset)), "keep should change the run"


def test_kept_memory_costs_fewer_evaluations_per_iteration(sphere9):
    def per_iteration(memory):
        counts = []
        for seed in range(3):
            _, result = _points(sphere9, 2000, seed, memory=memory)
            counts += list(result.evaluations_per_iteration[:-1])
        return np.mean(counts)

    assert per_iteration("keep") < per_iteration("reset")


def test_a_budget_that_ends_with_an_iteration_reports_no_empty_iteration(sphere9):
    _, full = _points(sphere9, 500, 1)
    first = full.evaluations_per_iteration[0]
    _, exact = _points(sphere9, first, 1)
    assert exact.iterations == 1 and exact.evaluations_per_iteration == (first,)
    two = sum(full.evaluations_per_iteration[:2])
    _, piped, _ = _streamed(sphere9, two, 1, batch=3)
    assert piped.iterations == 2 and 0 not in piped.evaluations_per_iteration


def test_the_decision_rule_reads_without_a_schedule():
    """Iteration.decide on a hand-made state: names the set it needs, then joins or refuses."""
    from alliance.optim.alliance import AllianceConfig, Iteration, Value

    problem = Problem([(0, 1)] * 2, lambda x: float(x.sum()), resource_limits=())
    it = Iteration(AllianceConfig(n_tribes=3), problem, 0, (problem.lower, problem.upper), np.eye(3)[:, :2])
    for t, s in enumerate([-1.0, -2.0, -3.0]):
        it.store(frozenset((t,)), Value(s, (), True))
    a, b = frozenset((0,)), frozenset((1,))
    assert it.decide(a, 1).outcome == "need" and it.decide(a, 1).evaluate == (a | b,)
    it.store(a | b, Value(-0.5, (), True))  # stronger than both: convenient for both sides
    assert it.decide(a, 1).outcome == "joined"
    assert it.alliances == [a | b, frozenset((2,))] and it.accepted == {a | b}
    it.store(frozenset((0, 1, 2)), Value(-0.7, (), True))  # weaker than {0, 1}: refused
    it.store(frozenset((0, 2)), Value(-0.8, (), True))  # the replacement of 1 by 2 is tried: weaker too
    assert it.decide(a | b, 2).outcome == "refused"
    assert it.asked_by[a | b] == {2} and it.eligible() == [frozenset((2,))]
