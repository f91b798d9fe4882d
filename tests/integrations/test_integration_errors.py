"""Bad input to the integrations: a ConfigError that names what is wrong and what was expected."""

import subprocess
import sys

import pytest

optuna = pytest.importorskip("optuna", reason="needs the optuna extra: pip install -e '.[optuna]'")
ng = pytest.importorskip("nevergrad", reason="needs the nevergrad extra: pip install -e '.[nevergrad]'")

from alliance.errors import AllianceError, ConfigError  # noqa: E402
from alliance.integrations.nevergrad import AllianceAlgorithm, ParametrizedAlliance  # noqa: E402
from alliance.integrations.optuna import AllianceSampler  # noqa: E402

optuna.logging.set_verbosity(optuna.logging.WARNING)


def test_import_alliance_imports_neither_optuna_nor_nevergrad():
    code = (
        "import sys, alliance, alliance.integrations; "
        "print(sorted(m for m in ('optuna', 'nevergrad') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_search_space_with_no_float_parameter():
    study = optuna.create_study(sampler=AllianceSampler(seed=0))

    def ints_only(trial):
        return trial.suggest_int("n", 0, 5) + trial.suggest_categorical("c", [0, 1])

    study.optimize(ints_only, n_trials=1)  # the first trial reveals the space: nothing for the AA
    with pytest.raises(
        ConfigError, match="searches float parameters, and this study's search space has none: c=Categorical.*n=Int"
    ):
        study.optimize(ints_only, n_trials=1, catch=())


@pytest.mark.parametrize(
    "space, match",
    [
        (
            {"n": optuna.distributions.IntDistribution(0, 5)},
            "must hold float distributions without step \\(the AA searches boxes\\); got n=IntDistribution",
        ),
        ({"x": optuna.distributions.FloatDistribution(0, 1, step=0.1)}, "got x=FloatDistribution\\(.*step=0.1\\)"),
        ({}, "search_space is empty"),
        ([("x", 1)], "must be a dict of name -> FloatDistribution, got list"),
    ],
)
def test_search_space_the_aa_cannot_take(space, match):
    with pytest.raises(ConfigError, match=match):
        AllianceSampler(seed=0, search_space=space)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_tribez": 4}, "unknown Alliance Algorithm option.*n_tribez.*known options: n_tribes"),
        ({"n_tribes": 1}, "n_tribes must be an integer >= 2, got 1"),
        ({"method": "aliance"}, "unknown method 'aliance' \\(did you mean 'alliance'\\?\\)"),
        ({"seed": -1}, "seed must be a non-negative integer or None, got -1"),
        ({"budget": 0}, "budget must be a positive number of trials or None, got 0"),
        ({"constraints_func": 3}, "constraints_func must be callable"),
    ],
)
def test_sampler_options(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        AllianceSampler(**{"seed": 0, **kwargs})


def test_multi_objective_study():
    study = optuna.create_study(
        directions=["minimize", "minimize"],
        sampler=AllianceSampler(seed=0, search_space={"x": optuna.distributions.FloatDistribution(0, 1)}),
    )
    with pytest.raises(ConfigError, match="one objective; this study has 2 directions"):
        study.optimize(lambda t: (t.suggest_float("x", 0, 1), 0.0), n_trials=1, catch=())


@pytest.mark.parametrize(
    "param, match",
    [
        (ng.p.Array(shape=(2,)), "Array.*has no finite lower and upper bounds \\(give lower= and upper=\\)"),
        (ng.p.Array(shape=(2,), lower=0), "has no finite lower and upper bounds"),
        (3, "has no finite lower and upper bounds"),
        (ng.p.Instrumentation(ng.p.Choice(["a", "b"]), x=ng.p.Scalar(lower=0, upper=1)), "0 is a Choice"),
        (ng.p.Dict(n=ng.p.Scalar(lower=0, upper=9).set_integer_casting()), "n is cast to integers"),
    ],
)
def test_parametrization_the_aa_cannot_take(param, match):
    with pytest.raises(ConfigError, match="takes a parametrization of bounded floats|no float variable") as info:
        AllianceAlgorithm(param, budget=10)
    assert info.match(match)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_tribez": 4}, "unknown Alliance Algorithm option.*n_tribez"),
        ({"shrink": 1.5}, "shrink must be a number in \\[0, 1\\), got 1.5"),
        ({"method": "alliance-adaptiv"}, "unknown method 'alliance-adaptiv'"),
    ],
)
def test_nevergrad_options(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        ParametrizedAlliance(**kwargs)


@pytest.mark.parametrize(
    "build",
    [
        lambda: AllianceAlgorithm(ng.p.Array(shape=(2,)), budget=10),
        lambda: AllianceSampler(seed=0, search_space={}),
    ],
)
def test_errors_are_value_errors_too(build):
    """A caller who knows only the builtins catches the integrations' bad input as a ValueError, and one who
    knows the package catches it as its AllianceError."""
    with pytest.raises(ValueError) as info:
        build()
    assert type(info.value) is ConfigError and isinstance(info.value, AllianceError)
