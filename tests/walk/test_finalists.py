"""The finalists stage: every finalist on the same fresh episodes, and the rule that picks the one handed out."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

import alliance.walk.finalists as finalists
from alliance.errors import ConfigError
from alliance.walk import REFERENCE_GAIT, WalkTask
from alliance.walk.finalists import FINALIST_SEED, choose_finalist
from alliance.walk.validate import held_out_seeds

TASK = WalkTask(duration=1.0)


def faked(outcomes, calls):
    """A stand-in for validate(): finalist i falls, walks and spends as ``outcomes[i]`` says."""

    def validate(params, *, episodes, seed, **kwargs):
        falls, speed, angle, energy = outcomes[int(params[0] * 10)]
        calls.append((episodes, seed, kwargs["timesteps"]))
        summary = SimpleNamespace(
            falls=falls,
            failures=0,
            speed=SimpleNamespace(n=episodes, mean=speed),
            walk_angle_median=angle,
            energy=SimpleNamespace(n=episodes, mean=energy),
        )
        return SimpleNamespace(summary=lambda step: summary)

    return validate


@pytest.mark.parametrize(
    "outcomes, limits, chosen",
    [
        ([(2, 0.7, 5, 800), (0, 0.5, 5, 800), (0, 0.6, 5, 800)], {}, 2),  # fewest falls, then the fastest
        ([(1, 0.7, 5, 800), (1, 0.7, 5, 800)], {}, 0),  # a tie: the search's better
        ([(0, 0.7, 30, 800), (3, 0.5, 10, 800)], {"max_walk_angle": 20.0}, 1),  # within the limits first
        ([(0, 0.7, 5, 900), (1, 0.6, 5, 700)], {"energy_limit": 800.0}, 1),
    ],
)
def test_the_one_handed_out_is_within_the_limits_then_of_the_fewest_falls_then_the_fastest(
    monkeypatch, outcomes, limits, chosen
):
    calls = []
    monkeypatch.setattr(finalists, "validate", faked(outcomes, calls))
    candidates = [(10 + i, [i / 10] + [0.0] * 8, 5.0 + i) for i in range(len(outcomes))]
    choice = choose_finalist(candidates, 16, task=TASK, **limits)
    assert choice.chosen.index == 10 + chosen and choice.first.index == 10
    assert calls == [(16, FINALIST_SEED, (TASK.timestep,))] * len(outcomes)  # the same episodes for every one


def test_the_finalists_episodes_are_none_of_the_checks():
    assert FINALIST_SEED != 0  # alliance optimize checks on validation seed 0
    assert not set(held_out_seeds(FINALIST_SEED, 100)) & set(held_out_seeds(0, 100))


def test_the_choice_is_the_same_every_time():
    candidates = [(0, REFERENCE_GAIT, 12.0), (1, [0.5, *REFERENCE_GAIT[1:]], 12.5)]
    one = choose_finalist(candidates, 2, task=TASK)
    assert one == choose_finalist(candidates, 2, task=TASK)
    assert one.to_dict()["finalists"][0]["index"] == 0


@pytest.mark.parametrize(
    "candidates, episodes", [([], 4), ([(0, REFERENCE_GAIT, 1.0)], 0), ([(0, REFERENCE_GAIT, 1.0)], True)]
)
def test_bad_arguments_are_refused(candidates, episodes):
    with pytest.raises(ConfigError):
        choose_finalist(candidates, episodes, task=TASK)
