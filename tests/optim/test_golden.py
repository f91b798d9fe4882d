"""Golden fixed-seed results: a change that alters what any method finds must be deliberate.

The recorded values live in ``golden_results.json`` beside this file. After an intended change of an
algorithm, regenerate them with::

    ALLIANCE_REGENERATE_GOLDEN=1 python -m pytest tests/optim/test_golden.py

and say in the commit why the results moved.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from alliance import Problem, minimize

GOLDEN = Path(__file__).with_name("golden_results.json")
REGENERATE = os.environ.get("ALLIANCE_REGENERATE_GOLDEN") == "1"
# Our own algorithms only: their results depend on NumPy's and DEAP's random streams alone, whereas the
# peers' change with every release of their libraries (their determinism is checked in test_contract.py).
CASES = ["alliance", "alliance-batch3", "ga", "random"]


def _rastrigin(x):
    z = x - 1.2345
    return float(10 * len(z) + (z**2 - 10 * np.cos(2 * np.pi * z)).sum())


def _constrained(x):
    return float(((x - 2.0) ** 2).sum()), [float(x.sum()), float(x[0] - x[1])]


PROBLEMS = {
    "rastrigin5": Problem([(-5.12, 5.12)] * 5, _rastrigin),
    "constrained4": Problem([(-5, 5)] * 4, _constrained, resource_limits=(4.0, 0.5)),
}


def _run(case, problem):
    method, _, batch = case.partition("-batch")
    options = {"batch": int(batch)} if batch else {}
    result = minimize(problem, method, budget=300, seed=2024, **options)
    return {"objective": result.objective, "x": result.x.tolist(), "feasible": result.feasible}


@pytest.fixture(scope="module")
def golden():
    if REGENERATE:
        data = {f"{c}/{p}": _run(c, prob) for c in CASES for p, prob in PROBLEMS.items()}
        GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    return json.loads(GOLDEN.read_text())


@pytest.mark.parametrize("problem_name", sorted(PROBLEMS))
@pytest.mark.parametrize("case", CASES)
def test_fixed_seed_results_match_the_recorded_ones(golden, case, problem_name):
    expected = golden[f"{case}/{problem_name}"]
    got = _run(case, PROBLEMS[problem_name])
    hint = "if this change is intended, regenerate: ALLIANCE_REGENERATE_GOLDEN=1 pytest tests/optim/test_golden.py"
    assert got["feasible"] == expected["feasible"], hint
    np.testing.assert_allclose(got["objective"], expected["objective"], rtol=1e-9, err_msg=hint)
    np.testing.assert_allclose(got["x"], expected["x"], rtol=1e-9, atol=1e-12, err_msg=hint)
