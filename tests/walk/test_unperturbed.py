"""The unperturbed episode is unchanged bit for bit: recorded runs resume only while it is.

The values in ``data/unperturbed_episodes.json`` were recorded from the code of commit bad45c9 (before the
state accessors and perturbations). The tolerance is zero. Regenerate them only together with a new robot,
task or gait version (``python tests/walk/record_unperturbed.py``), never to make this test pass.
"""

import json
from pathlib import Path

import pytest
from record_unperturbed import outcome_record

from alliance.walk import PROBLEM_VERSION, WalkTask
from alliance.walk.perturb import NONE

RECORDED = json.loads((Path(__file__).with_name("data") / "unperturbed_episodes.json").read_text())
CASES = {case["name"]: case for case in RECORDED["cases"]}


def _task(case) -> WalkTask:
    return WalkTask(**{k: tuple(v) if isinstance(v, list) else v for k, v in case["task"].items()})


def test_the_recorded_problem_version_is_the_current_one():
    assert RECORDED["problem_version"] == PROBLEM_VERSION == "nao_v1/walk_v1/gait_v1"


@pytest.mark.parametrize("name", list(CASES))
def test_unperturbed_episode_is_unchanged_bit_for_bit(name):
    case = CASES[name]
    assert outcome_record(_task(case).run(case["params"])) == case["outcome"]


@pytest.mark.parametrize("name", ["reference-left-3s", "random-0-3s"])
def test_the_empty_perturbation_is_the_unperturbed_episode(name):
    case = CASES[name]
    task = _task(case)
    for perturbation in (None, NONE):
        o = task.episode(case["params"], perturbation, seed=3)
        assert outcome_record(o) == case["outcome"]
