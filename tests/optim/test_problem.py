"""Bad input to problems gets the package's own errors, with messages naming what was expected."""

import math

import numpy as np
import pytest

from alliance import ConfigError, Evaluation, EvaluationShapeError, Problem, ProblemError, minimize


@pytest.mark.parametrize(
    ("bounds", "fragment"),
    [
        ([(1.0, 0.0)], "low < high"),
        ([(0.0, 0.0)], "low < high"),
        ([(0.0, float("nan"))], "finite"),
        ([0.0, 1.0], "shape (d, 2)"),
        ([], "shape (d, 2)"),
        ([(0, 1, 2)], "shape (d, 2)"),
        ("abc", "(d, 2)"),
    ],
)
def test_invalid_bounds_are_refused(bounds, fragment):
    with pytest.raises(ProblemError, match=None) as info:
        Problem(bounds, lambda x: 0.0)
    assert fragment in str(info.value)
    assert isinstance(info.value, ValueError)


def test_point_of_wrong_length_is_refused():
    p = Problem([(0, 1)] * 3, lambda x: 0.0)
    with pytest.raises(ProblemError, match="expected a point of 3 values"):
        p.evaluate([0.5, 0.5])


def test_wrong_number_of_resources_is_refused():
    p = Problem([(0, 1)], lambda x: (1.0, [1.0, 2.0]), resource_limits=(1.0,))
    with pytest.raises(EvaluationShapeError, match="expected 1 resource value"):
        p.evaluate([0.5])
    q = Problem([(0, 1)], lambda x: 1.0, resource_limits=(1.0,))
    with pytest.raises(EvaluationShapeError, match="expected \\(objective, resources\\)"):
        q.evaluate([0.5])
    r = Problem([(0, 1)], lambda x: "fast")
    with pytest.raises(EvaluationShapeError, match="objective must be a number"):
        r.evaluate([0.5])


def test_raising_and_nan_evaluations_are_failed_not_fatal():
    def flaky(x):
        if x[0] < 0.3:
            raise RuntimeError("simulator diverged")
        if x[0] < 0.6:
            return math.nan
        return float(x[0])

    p = Problem([(0, 1)], flaky)
    assert p.evaluate([0.1]).failed and "simulator diverged" in p.evaluate([0.1]).message
    assert p.evaluate([0.4]).failed and "NaN" in p.evaluate([0.4]).message
    result = minimize(p, "random", budget=50, seed=0)
    assert result.evaluations == 50
    assert 0 < result.failed < 50
    assert result.feasible and result.objective >= 0.6


def test_evaluation_records_and_pairs_are_accepted():
    p = Problem([(0, 1)], lambda x: Evaluation(2.0, (3.0,), info={"speed": 1}), resource_limits=(5.0,))
    e = p.evaluate([0.2])
    assert (e.objective, e.resources, dict(e.info)) == (2.0, (3.0,), {"speed": 1})
    assert p.feasible(e)
    q = Problem([(0, 1)], lambda x: (2.0, np.array([6.0])), resource_limits=(5.0,))
    assert not q.feasible(q.evaluate([0.2]))


def test_bad_method_budget_and_options_are_refused():
    p = Problem([(0, 1)], lambda x: 0.0)
    with pytest.raises(ConfigError, match="unknown method 'aliance'.*did you mean 'alliance'"):
        minimize(p, "aliance")
    for budget in (0, -5, 2.5, True):
        with pytest.raises(ConfigError, match="budget must be a positive whole number"):
            minimize(p, "random", budget=budget)
    with pytest.raises(ConfigError, match="unknown Alliance Algorithm option"):
        minimize(p, "alliance", tribes=3)
    with pytest.raises(ConfigError, match="replace must be one of"):
        minimize(p, "alliance", replace="strongest")
    with pytest.raises(ConfigError, match="unknown Nevergrad optimizer 'PSOO'.*PSO"):
        minimize(p, "nevergrad:PSOO")
    with pytest.raises(ConfigError, match="seed must be"):
        minimize(p, "random", seed=-1)


@pytest.mark.parametrize(
    "resources",
    [
        (3.0, 4.0),
        [3.0, 4.0],
        (np.float64(3.0), 4.0),
        np.array([3.0, 4.0]),
        np.array([3, 4]),
        np.array([3.0, 4.0], dtype=np.float32),
        (3, 4),
        [[3.0], [4.0]],
        (np.int64(3), np.float32(4.0)),
    ],
)
def test_every_real_valued_form_of_resources_gives_the_same_plain_float_evaluation(resources):
    p = Problem([(0, 1)], lambda x: (np.float64(1.5), resources), resource_limits=(5.0, 5.0))
    e = p.evaluate([0.2])
    assert e == Evaluation(1.5, (3.0, 4.0))
    assert type(e.objective) is float and all(type(r) is float for r in e.resources)


@pytest.mark.parametrize(
    "resources",
    [(3.0, True), [3.0, None], (3.0, "4"), np.array([True, False]), [3.0, [4.0, 5.0]], "34"],
)
def test_resources_that_are_not_all_real_numbers_are_refused(resources):
    p = Problem([(0, 1)], lambda x: (1.0, resources), resource_limits=(5.0, 5.0))
    with pytest.raises(
        EvaluationShapeError,
        match="resources must be numbers|expected 2 resource value|expected \\(objective, resources\\)",
    ):
        p.evaluate([0.2])


def test_a_nan_resource_is_a_failed_evaluation_in_every_form():
    for resources in ((1.0, math.nan), np.array([1.0, np.nan]), [np.float64("nan"), 1.0]):
        p = Problem([(0, 1)], lambda x, r=resources: (1.0, r), resource_limits=(5.0, 5.0))
        assert p.evaluate([0.2]).failed


@pytest.mark.parametrize("engine", ["", "  ", 4.0])
def test_an_engine_must_be_a_name_with_its_version(engine):
    with pytest.raises(ProblemError, match="engine must be a non-empty string such as 'mujoco 4.0.1', or None"):
        Problem([(0, 1)], lambda x: 0.0, engine=engine)
