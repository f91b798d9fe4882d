"""Robust walking problems: K perturbed episodes per candidate, robust objectives, the fall share as a limit."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from alliance import minimize
from alliance.cli import main
from alliance.cli.gaits import load_params_file
from alliance.errors import ConfigError
from alliance.harness import InMemoryStorage
from alliance.harness.runner import run_recorded
from alliance.walk import PROBLEM_VERSION, REFERENCE_GAIT, ROBUST_GAIT, Perturbation, WalkTask
from alliance.walk.perturb import DEFAULT, START
from alliance.walk.presets import GAITS
from alliance.walk.robust import RobustWalkEvaluator, candidate_seeds, episode_seeds
from alliance.walk.validate import held_out_seeds

TASK = WalkTask(duration=2.0)
PUSHED = Perturbation(push=2.0)  # the reference gait falls in 2 of the first 8 episodes of 2 s


def test_the_unperturbed_problem_keeps_its_version_and_function():
    problem = WalkTask().problem()
    assert problem.version == PROBLEM_VERSION
    assert not isinstance(problem.function, RobustWalkEvaluator)
    assert WalkTask().problem(energy_limit=900.0).version == PROBLEM_VERSION


def test_a_robust_problem_is_deterministic_and_its_seed_chooses_the_episodes():
    problem = TASK.problem(episodes=3, perturbation=START)
    a, b = problem.evaluate(REFERENCE_GAIT), problem.evaluate(REFERENCE_GAIT)
    assert a.objective == b.objective and a.info == b.info
    other = TASK.problem(episodes=3, perturbation=START, seed=1).evaluate(REFERENCE_GAIT)
    assert other.objective != a.objective
    assert [e["seed"] for e in a.info["episodes"]] == list(episode_seeds(0, 3))


def test_each_candidate_meets_the_same_episodes():
    problem = TASK.problem(episodes=2, perturbation=START)
    gait = np.array(REFERENCE_GAIT)
    gait[0] *= 0.9
    for params in (REFERENCE_GAIT, gait):
        episodes = problem.evaluate(params).info["episodes"]
        assert [e["seed"] for e in episodes] == [0, 1]
        assert [e["distance"] for e in episodes] == [TASK.episode(params, START, seed=s).distance for s in (0, 1)]


def test_with_fresh_episodes_each_candidate_meets_its_own_and_the_same_again():
    problem = TASK.problem(episodes=2, perturbation=START, fresh=True)
    gait = np.array(REFERENCE_GAIT)
    gait[0] *= 0.9
    seeds = {}
    for params in (REFERENCE_GAIT, gait):
        evaluation = problem.evaluate(params)
        seeds[tuple(params)] = [e["seed"] for e in evaluation.info["episodes"]]
        assert seeds[tuple(params)] == list(candidate_seeds(0, params, 2))
        assert [e["distance"] for e in evaluation.info["episodes"]] == [
            TASK.episode(params, START, seed=s).distance for s in seeds[tuple(params)]
        ]
        assert problem.evaluate(np.array(params)) == evaluation  # a function of x: resumes exactly
    first, second = seeds.values()
    assert not set(first) & set(second) and all(0 <= s < 2**62 for s in first + second)  # below the held-out seeds
    assert problem.version.endswith(";fresh") and TASK.problem(episodes=2, perturbation=START).version + ";fresh" == (
        problem.version
    )
    function = problem.function
    pieces = [function.piece(np.array(gait), j) for j in range(2)]
    assert function.join(gait, pieces) == function(np.array(gait))
    assert candidate_seeds(1, gait, 2) != candidate_seeds(0, gait, 2)  # the problem's seed still chooses


def test_the_objectives_are_the_mean_the_cvar_and_the_worst_of_the_distances():
    values = {}
    for objective, level in (("mean", 0.25), ("worst", 0.25), ("cvar", 0.25), ("cvar", 1.0), ("cvar", 0.1)):
        problem = TASK.problem(episodes=8, perturbation=PUSHED, objective=objective, cvar_level=level)
        values[objective, level] = problem.evaluate(REFERENCE_GAIT)
    distances = np.array([e["distance"] for e in values["mean", 0.25].info["episodes"]])
    assert values["mean", 0.25].objective == pytest.approx(distances.mean())
    assert values["worst", 0.25].objective == distances.max()
    assert values["cvar", 0.25].objective == pytest.approx(np.sort(distances)[-2:].mean())  # worst ⌈0.25·8⌉ = 2
    assert values["cvar", 1.0].objective == pytest.approx(distances.mean())
    assert values["cvar", 0.1].objective == distances.max()  # ⌈0.8⌉ = 1
    assert distances.mean() < values["cvar", 0.25].objective < distances.max()


def test_the_fall_limit_resource_is_the_share_of_episodes_that_fall():
    problem = TASK.problem(episodes=8, perturbation=PUSHED, fall_limit=0.1, energy_limit=2000.0)
    assert problem.resource_limits == (2000.0, 0.1)
    evaluation = problem.evaluate(REFERENCE_GAIT)
    falls = [e["fell"] for e in evaluation.info["episodes"]]
    energy, share = evaluation.resources
    assert share == sum(falls) / 8 == evaluation.info["fall_share"]
    assert 0 < share < 1  # some fall, some do not: the share is not trivially 0 or 1
    assert energy == pytest.approx(np.mean([e["energy"] for e in evaluation.info["episodes"]]))
    assert not problem.feasible(evaluation)  # 2 of 8 is over 0.1
    assert evaluation.info["fell"] and evaluation.info["fall_time"] == min(
        e["fall_time"] for e in evaluation.info["episodes"] if e["fell"]
    )


def test_the_pieces_joined_are_the_evaluation():
    function = TASK.problem(episodes=3, perturbation=START).function
    pieces = [function.piece(np.array(REFERENCE_GAIT), j) for j in reversed(range(3))][::-1]
    assert function.join(REFERENCE_GAIT, pieces) == function(np.array(REFERENCE_GAIT))
    assert function.n_pieces == 3


def test_the_version_names_every_setting_that_changes_an_evaluation():
    base = dict(episodes=4, perturbation=START)
    versions = {
        TASK.problem(**base).version,
        TASK.problem(**{**base, "episodes": 5}).version,
        TASK.problem(**{**base, "seed": 1}).version,
        TASK.problem(**{**base, "perturbation": PUSHED}).version,
        TASK.problem(**{**base, "objective": "worst"}).version,
        TASK.problem(**{**base, "objective": "cvar"}).version,
        TASK.problem(**{**base, "objective": "cvar", "cvar_level": 0.5}).version,
    }
    assert len(versions) == 7
    # the robust problem with the default perturbation, and with K = 1 and a perturbation, are robust
    assert "robust" in WalkTask().problem(episodes=8).version
    assert "robust" in WalkTask().problem(perturbation="start").version


def test_a_candidate_within_the_limits_is_verified_on_more_episodes_and_judged_on_all_of_them():
    verified = TASK.problem(episodes=4, perturbation=PUSHED, fall_limit=1.0, verify_episodes=4)
    evaluation = verified.evaluate(REFERENCE_GAIT)
    assert evaluation.info["verified"]
    assert [e["seed"] for e in evaluation.info["episodes"]] == list(episode_seeds(0, 8))
    # judged on all 8: the evaluation of the problem of 8 episodes (the same seeds), which falls in some
    eight = TASK.problem(episodes=8, perturbation=PUSHED, fall_limit=1.0).evaluate(REFERENCE_GAIT)
    assert (evaluation.objective, evaluation.resources) == (eight.objective, eight.resources)
    assert 0 < evaluation.resources[0] < 1


def test_a_candidate_over_a_limit_on_its_training_episodes_is_not_verified():
    over = TASK.problem(episodes=4, perturbation=PUSHED, energy_limit=1.0, fall_limit=1.0, verify_episodes=4)
    evaluation = over.evaluate(REFERENCE_GAIT)
    four = TASK.problem(episodes=4, perturbation=PUSHED, energy_limit=1.0, fall_limit=1.0).evaluate(REFERENCE_GAIT)
    assert not evaluation.info["verified"] and len(evaluation.info["episodes"]) == 4
    assert (evaluation.objective, evaluation.resources) == (four.objective, four.resources)
    assert not over.feasible(evaluation)


def test_verification_is_a_second_stage_of_pieces_and_changes_the_version_only_when_asked():
    function = TASK.problem(episodes=2, perturbation=START, fall_limit=1.0, verify_episodes=3).function
    gait = np.array(REFERENCE_GAIT)
    first = [function.piece(gait, j) for j in range(2)]
    assert function.more_pieces(gait, first) == 3
    pieces = first + [function.piece(gait, j) for j in range(2, 5)]
    assert function.more_pieces(gait, pieces) == 0
    assert function.join(gait, pieces) == function(gait)
    with pytest.raises(ConfigError, match="expected the results of 2 \\(or 5 when within the limits\\) episodes"):
        function.join(gait, pieces[:4])
    plain = TASK.problem(episodes=2, perturbation=START, fall_limit=1.0)
    assert (
        plain.version + ";verify=3"
        == TASK.problem(episodes=2, perturbation=START, fall_limit=1.0, verify_episodes=3).version
    )
    assert "verify" not in plain.version and "verified" not in plain.evaluate(gait).info


class _Stop(Exception):
    pass


def _history(storage):
    """What run 'r' depends on, record by record, the episodes of each included (not timings or worker ids)."""
    return [
        (r.index, r.point, r.objective, r.resources, r.status, r.message, dict(r.info))
        for r in storage.evaluations("r")
    ]


def test_a_robust_search_resumes_exactly():
    """Stopped after 11 evaluations and run again, a robust search serves the 11 as recorded, simulates the
    rest, and leaves the records (each candidate's episodes included) and the result of the uninterrupted run."""
    problem = WalkTask(duration=1.0).problem(episodes=2, perturbation=START, fall_limit=0.5)
    whole_storage = InMemoryStorage()
    whole = run_recorded(problem, "alliance", 30, 3, {}, whole_storage, "r")
    storage, seen = InMemoryStorage(), []

    def stop_after_11(index, point, evaluation):
        seen.append(index)
        if len(seen) == 11:
            raise _Stop

    with pytest.raises(_Stop):
        run_recorded(problem, "alliance", 30, 3, {}, storage, "r", on_result=stop_after_11)
    kept = storage.evaluations("r")
    resumed = run_recorded(problem, "alliance", 30, 3, {}, storage, "r")
    assert resumed.result == whole.result
    assert (resumed.simulated, resumed.replayed) == (30 - 11, 11)
    assert _history(storage) == _history(whole_storage)
    assert all(len(r.info["episodes"]) == 2 for r in storage.evaluations("r") if not r.evaluation.failed)
    final = storage.completed("r")
    assert len(kept) == 11 and all(final[r.index] == r for r in kept), "the kept records are served as they were"
    assert whole.result == minimize(problem, "alliance", budget=30, seed=3)
    assert len(whole.result.info["episodes"]) == 2


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"episodes": 0}, "episodes must be a whole number"),
        ({"episodes": 2.5}, "episodes must be a whole number"),
        ({"episodes": True}, "episodes must be a whole number"),
        ({"fall_limit": 1.5}, "fall_limit must be a number in \\[0, 1\\]"),
        ({"fall_limit": -0.1}, "fall_limit must be a number in \\[0, 1\\]"),
        ({"fall_limit": math.nan}, "fall_limit must be a number in \\[0, 1\\]"),
        ({"objective": "median"}, "objective must be one of mean, cvar, worst"),
        ({"objective": "cvar", "cvar_level": 0.0}, "cvar_level must be in \\(0, 1\\]"),
        ({"perturbation": "shaky"}, "unknown perturbation 'shaky'"),
        ({"perturbation": {"mass": -0.05}}, "mass must be a scale >= 0"),
        ({"episodes": 2, "seed": -1}, "seed must be a whole number"),
        ({"fall_limit": 0.1, "verify_episodes": -1}, "verify_episodes must be a whole number in \\[0, 65535\\]"),
        ({"fall_limit": 0.1, "verify_episodes": 2.5}, "verify_episodes must be a whole number"),
        (
            {"episodes": 16, "fall_limit": 0.1, "verify_episodes": 2**16},
            "verify_episodes must be a whole number in \\[0, 65520\\]",
        ),
        ({"episodes": 4, "verify_episodes": 4}, "verify_episodes=4 needs a fall_limit or an energy_limit"),
    ],
)
def test_bad_robust_settings_get_a_clear_error(settings, message):
    with pytest.raises(ConfigError, match=message):
        TASK.problem(**settings)


# ------------------------------------------------------------------ the shipped robust gait


@pytest.mark.parametrize("timestep", [0.002, 0.001])
def test_the_robust_gait_walks_the_scenario_at_both_physics_steps_faster_than_the_reference(timestep):
    task = WalkTask(timestep=timestep)
    robust, reference = task.run(ROBUST_GAIT), task.run(REFERENCE_GAIT)
    assert not robust.fell
    assert robust.speed > 0.5 > 1.2 * reference.speed


def test_the_robust_gait_keeps_walking_in_held_out_episodes_that_fell_the_reference():
    # held-out episodes 6, 13 and 14 of validation seed 0 (docs/research/robustness.md): the reference gait falls in each
    seeds = [held_out_seeds(0, 15)[i] for i in (6, 13, 14)]
    task, at_2ms = WalkTask(), dataclasses.replace(DEFAULT, timesteps=None)  # validation's 2 ms episodes
    assert all(task.episode(REFERENCE_GAIT, at_2ms, seed).fell for seed in seeds)
    assert not any(task.episode(ROBUST_GAIT, at_2ms, seed).fell for seed in seeds)


def test_the_robust_gait_is_a_preset_of_walk_and_validate(capsys):
    assert GAITS["robust"].params == ROBUST_GAIT
    assert main(["walk", "--preset", "robust", "--duration", "1"]) == 0
    assert "gait (preset robust): period=0.22692" in capsys.readouterr().out
    short = ["--held-out", "1", "--timesteps", "0.002", "--duration", "1", "--workers", "0"]
    assert main(["validate", "--preset", "robust", *short]) == 0
    assert "gait (preset robust): period=0.22692" in capsys.readouterr().out


# the gaits that docs/research/robustness.md publishes as files, with their unperturbed speeds at 2 ms and 1 ms there
DOCUMENTED_GAITS = {"robust-gait-727.json": (0.498, 0.524), "robust-gait-81.json": (0.666, 0.679)}


@pytest.mark.parametrize("name", sorted(DOCUMENTED_GAITS))
def test_a_gait_the_docs_publish_walks_as_they_say_at_both_physics_steps(name):
    params = load_params_file(str(Path(__file__).resolve().parents[2] / "docs" / "research" / "data" / name))
    for timestep, documented in zip((0.002, 0.001), DOCUMENTED_GAITS[name]):
        episode = WalkTask(timestep=timestep).run(params)
        assert not episode.fell
        assert episode.speed == pytest.approx(documented, abs=0.0015)
