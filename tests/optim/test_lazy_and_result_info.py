"""The package imports the GA (and DEAP) only when it is used, and every result carries its best point's info."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from alliance import Evaluation, Problem, minimize


def test_the_walking_task_and_the_harness_do_not_import_the_ga():
    code = (
        "import sys, alliance, alliance.optim, alliance.walk, alliance.harness\n"
        "print('deap' in sys.modules, 'alliance.optim.ga' in sys.modules)\n"
        "from alliance.optim import GAConfig, GeneticAlgorithm\n"
        "print('deap' in sys.modules, GeneticAlgorithm.__module__, GAConfig.__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True).stdout
    assert out.splitlines() == ["False False", "True alliance.optim.ga GAConfig"]


def _with_info(x):
    return Evaluation(
        float(x @ x), (float(abs(x[0])),), info={"where": [float(v) for v in x], "norm1": float(np.abs(x).sum())}
    )


@pytest.mark.parametrize("method", ["alliance", "ga", "random", "cma"])
def test_the_result_carries_the_info_of_the_best_evaluation(method):
    problem = Problem([(-1, 1)] * 2, _with_info, (0.5,))
    result = minimize(problem, method, 60, 1)
    assert result.info == _with_info(result.x).info  # the best point's own info, not another point's
    assert result.info["where"] == [float(v) for v in result.x]


def test_a_result_with_nothing_evaluated_has_empty_info():
    from alliance.optim import RandomSearch

    assert RandomSearch(Problem([(0, 1)], lambda x: float(x[0])), 5, 0).result.info == {}
