"""The named problems of ``alliance optimize`` (:mod:`alliance.walk.problems`): what each solves, their checks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from alliance.errors import ConfigError
from alliance.walk import CONVERGED, WalkTask
from alliance.walk.perturb import FIXED_STEP, PRESETS
from alliance.walk.problems import PROBLEMS, ProblemPreset, problem_preset

DATA = Path(__file__).parent / "data"


def test_the_paper_problem_is_the_problem_optimize_solved_before():
    paper = problem_preset("paper")
    assert (paper.method, paper.budget, paper.start_from, paper.held_out) == ("alliance", 2000, None, 0)
    assert paper.problem().version == WalkTask().problem().version == "nao_v1/walk_v1/gait_v1"
    assert paper.problem().resource_limits == ()


def test_the_default_problem_is_robust_forward_and_under_the_converged_physics():
    preset = problem_preset("default")
    problem = preset.problem()
    version = problem.version
    assert CONVERGED.version_tag in version and version.endswith(f";max_walk_angle={preset.max_walk_angle:g}")
    assert f"robust:episodes={preset.episodes};" in version and f"verify={preset.verify_episodes}" in version
    function = problem.function
    assert function.fall_limit == 0.0 and len(function.seeds) == preset.episodes + preset.verify_episodes
    assert problem.resource_limits == (0.0, preset.max_walk_angle)  # no fall, and the walk angle
    assert PRESETS[preset.perturbation] == FIXED_STEP and FIXED_STEP.timesteps is None
    assert dict(preset.gains) == {"balance": 0.2, "side_step": 0.8}
    assert function.fresh and version.endswith(f";fresh;max_walk_angle={preset.max_walk_angle:g}")
    assert preset.start_from == "reference" and preset.method_options("cma") == {"sigma0": 0.1}
    assert preset.method_options("ga") == {}
    assert preset.held_out >= 100 and preset.finer_timesteps == (0.001, 0.0005)
    assert preset.budget * (preset.episodes + preset.verify_episodes) <= 4200  # a bound on its cost: minutes


def test_a_gait_that_walks_only_at_2_ms_is_rejected_by_the_default_problem():
    """The paper's AA's best gait of the main job before the default problem (seed 0, 2,000 episodes): it walks
    the paper's problem, unperturbed at 2 ms, and falls at 1 ms (docs/research/physics-convergence.md)."""
    gait = json.loads((DATA / "walks-only-at-2ms.json").read_text())["params"]
    x = list(gait.values())
    paper = problem_preset("paper").problem()
    assert paper.feasible(paper.evaluate(x)) and not WalkTask().run(x).fell
    assert WalkTask(timestep=0.001).run(x).fell
    default = problem_preset("default").problem()
    evaluation = default.evaluate(x)
    assert not default.feasible(evaluation)
    assert evaluation.info["fall_share"] > 0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"name": "two words"}, "must be a word"),
        ({"summary": "a\nb"}, "one line"),
        ({"physics": "fine"}, "physics must be one of"),
        ({"start_from": "nowhere"}, "start_from must be a named gait"),
        ({"budget": 0}, "budget must be a whole number >= 1"),
        ({"held_out": -1}, "held_out must be a whole number >= 0"),
        ({"finer_timesteps": (0.0,)}, "finer_timesteps must be positive"),
        ({"pass_fall_share": 1.5}, "pass_fall_share must be in [0, 1]"),
        ({"max_walk_angle": 0.0}, "max_walk_angle"),
        ({"gains": {"balance": -1.0}}, "balance"),
        ({"fall_limit": 2.0}, "fall"),
    ],
)
def test_a_bad_preset_is_refused_with_what_is_wrong(change, message):
    fields = {"name": "mine", "summary": "a test", "method": "cma", "budget": 10, **change}
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        ProblemPreset(**fields)


def test_an_unknown_problem_names_the_known_ones():
    with pytest.raises(ConfigError, match="unknown problem 'nope': expected one of default, paper"):
        problem_preset("nope")
    assert list(PROBLEMS) == ["default", "paper"]
