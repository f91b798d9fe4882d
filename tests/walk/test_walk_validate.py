"""``alliance validate``: held-out perturbed episodes at 2 ms and 1 ms, their statistics, the command line."""

import dataclasses
import json
import math

import numpy as np
import pytest

from alliance.cli import main
from alliance.cli.executor import episode_map
from alliance.errors import ConfigError
from alliance.harness import make_executor
from alliance.walk import (
    PARAMETER_NAMES,
    REFERENCE_GAIT,
    Perturbation,
    SimulationDiverged,
    WalkTask,
    robust,
)
from alliance.walk.perturb import DEFAULT
from alliance.walk.presets import NamedGait, register_gait, unregister_gait
from alliance.walk.validate import (
    HELD_OUT_BASE,
    EpisodeResult,
    Estimate,
    TimestepSummary,
    held_out_seeds,
    validate,
)

TASK = WalkTask(duration=1.0)
SHORT = ["--duration", "1", "--workers", "0"]


def test_each_episode_is_the_perturbed_episode_of_its_held_out_seed():
    report = validate(REFERENCE_GAIT, episodes=3, seed=5, task=TASK)
    assert report.timesteps == (0.002, 0.001)
    assert report.seeds == held_out_seeds(5, 3)
    assert report.perturbation == dataclasses.replace(DEFAULT, timesteps=None)
    for summary in report.summaries:
        task = dataclasses.replace(TASK, timestep=summary.timestep)
        results = report.results_at(summary.timestep)
        assert [r.seed for r in results] == list(report.seeds)
        for r in results:
            outcome = task.episode(REFERENCE_GAIT, report.perturbation, r.seed)
            assert (r.distance, r.speed, r.energy, r.fell) == (
                outcome.distance,
                outcome.speed,
                outcome.energy,
                outcome.fell,
            )
            assert np.array_equal(r.trajectory, outcome.trajectory)
            assert r.walk_direction == outcome.walk_direction and r.to_dict()["walk_direction"] == r.walk_direction
        unperturbed = task.run(REFERENCE_GAIT)
        assert (summary.unperturbed.distance, summary.unperturbed.speed) == (unperturbed.distance, unperturbed.speed)
        assert summary.episodes == 3 and summary.falls == sum(r.fell for r in results)
        assert summary.speed.mean == pytest.approx(np.mean([r.speed for r in results]), abs=1e-12)
        assert summary.speed.worst == min(r.speed for r in results)
        assert summary.distance.worst == max(r.distance for r in results)
    # the 1 ms episodes are the same perturbed episodes (same start), simulated more finely
    fine, coarse = report.results_at(0.001), report.results_at(0.002)
    assert all(np.array_equal(a.trajectory[0], b.trajectory[0]) for a, b in zip(fine, coarse))
    assert any(a.distance != b.distance for a, b in zip(fine, coarse))


def test_falls_are_told_apart_by_the_direction_of_the_push():
    # under the push alone every fall of the reference gait follows the push (it walks unperturbed)
    report = validate(REFERENCE_GAIT, episodes=8, seed=0, perturbation=Perturbation(push=1.0), timesteps=(0.002,))
    s = report.summaries[0]
    assert s.falls >= 1 and s.falls_after_push == s.falls
    assert list(s.falls_by_push) == ["front", "left", "back", "right"]
    assert sum(n for _, n in s.falls_by_push.values()) == 8
    assert sum(f for f, _ in s.falls_by_push.values()) == s.falls
    task = dataclasses.replace(WalkTask(), timestep=0.002)
    for r in report.results[:3]:
        push = report.perturbation.sample(r.seed, duration=task.duration).push
        assert r.push_time == push.time
        assert r.push_direction == push.direction(float(r.trajectory[round(push.time / 0.02), 2]))
    data = s.to_dict()["falls_by_push"]
    assert {k: (v["falls"], v["episodes"]) for k, v in data.items()} == dict(s.falls_by_push)
    # without a push there is nothing to tell apart
    quiet = validate(REFERENCE_GAIT, episodes=2, task=TASK, perturbation="start", timesteps=(0.002,))
    assert quiet.summaries[0].falls_by_push == {} and quiet.results[0].push_direction is None


def test_held_out_seeds_lie_apart_from_training_seeds():
    seeds = held_out_seeds(0, 100)
    assert all(HELD_OUT_BASE <= s < 2**63 for s in seeds)
    assert len(set(seeds)) == 100
    assert held_out_seeds(0, 10) == seeds[:10]  # more episodes extend a validation, never reshuffle it
    assert held_out_seeds(0, 100) == seeds
    assert not set(held_out_seeds(1, 100)) & set(seeds)
    # the last training seed a robust problem can use (seed 2**46 - 1, the most episodes) is below them
    assert robust.episode_seeds(2**46 - 1, robust.MAX_EPISODES)[-1] < HELD_OUT_BASE
    with pytest.raises(ConfigError, match="episodes must be a whole number in \\[1, 1,000,000\\]"):
        held_out_seeds(0, 0)


def test_the_report_does_not_depend_on_the_number_of_workers():
    serial = validate(REFERENCE_GAIT, episodes=3, seed=2, task=TASK)
    with make_executor(workers=2) as pool:
        pooled = validate(REFERENCE_GAIT, episodes=3, seed=2, task=TASK, map_episodes=episode_map(pool))
    assert serial.to_dict() == pooled.to_dict()
    assert all(np.array_equal(a.trajectory, b.trajectory) for a, b in zip(serial.results, pooled.results))


def test_a_simulator_failure_is_a_failed_episode_not_a_crash(monkeypatch):
    doomed = held_out_seeds(0, 3)[1]
    episode = WalkTask.episode

    def diverging(self, params, perturbation=None, seed=None, **kwargs):
        if seed == doomed:
            raise SimulationDiverged("NaN in the state at t = 0.500 s")
        return episode(self, params, perturbation, seed, **kwargs)

    monkeypatch.setattr(WalkTask, "episode", diverging)
    report = validate(REFERENCE_GAIT, episodes=3, seed=0, task=TASK)
    for summary in report.summaries:
        failed = [r for r in report.results_at(summary.timestep) if r.failed]
        assert [r.seed for r in failed] == [doomed]
        assert "SimulationDiverged: NaN in the state" in failed[0].error
        assert summary.failures == 1
        assert summary.fall_share == (summary.falls + 1) / 3
        assert summary.speed.n == 2
    json.dumps(report.to_dict())  # a failure stays JSON-compatible (no NaN)
    assert report.to_dict()["results"][1] == {
        "timestep": 0.002,
        "seed": doomed,
        "failed": True,
        "error": failed[0].error,
    }


def _results(falls: int, n: int, speeds=None) -> list[EpisodeResult]:
    speeds = speeds if speeds is not None else [0.5] * n
    return [
        EpisodeResult(
            0.002,
            i,
            distance=10.0,
            speed=s,
            energy=500.0,
            fell=i < falls,
            fall_time=float(1 + i) if i < falls else None,
        )
        for i, s in enumerate(speeds)
    ]


def test_fall_share_has_wilson_interval_and_means_a_t_interval():
    base = EpisodeResult(0.002, None, 10.0, 0.5, 500.0)
    summary = TimestepSummary.of(0.002, _results(3, 100), base)
    assert summary.fall_share == 0.03
    assert summary.fall_share_interval == pytest.approx((0.01025, 0.08452), abs=1e-5)  # Wilson, 3 of 100
    assert summary.fall_time_median == 2.0 and summary.fall_time_min == 1.0
    none_fell = TimestepSummary.of(0.002, _results(0, 100), base)
    assert none_fell.fall_share_interval[0] == 0.0 and none_fell.fall_share_interval[1] == pytest.approx(
        0.03699, abs=1e-5
    )
    assert none_fell.fall_time_median is None
    # mean 2.5, s = 1.2910, t(0.975, 3) = 3.1824: 2.5 ± 2.0543
    speed = TimestepSummary.of(0.002, _results(0, 4, [1.0, 2.0, 3.0, 4.0]), base).speed
    assert (speed.mean, speed.worst, speed.n) == (2.5, 1.0, 4)
    assert (speed.low, speed.high) == pytest.approx((2.5 - 2.0543, 2.5 + 2.0543), abs=1e-4)
    one = Estimate.of([1.0], worst=np.min)
    assert math.isnan(one.low) and one.to_dict()["low"] is None


def test_bad_arguments_are_refused_before_any_episode():
    with pytest.raises(ConfigError, match="episodes must be a whole number in \\[1, 1,000,000\\]"):
        validate(REFERENCE_GAIT, episodes=0, task=TASK)
    with pytest.raises(ConfigError, match="seed must be an integer >= 0"):
        validate(REFERENCE_GAIT, episodes=1, seed=-1, task=TASK)
    with pytest.raises(ConfigError, match="unknown perturbation 'wobbly'"):
        validate(REFERENCE_GAIT, episodes=1, perturbation="wobbly", task=TASK)
    with pytest.raises(ConfigError, match="at least one physics step"):
        validate(REFERENCE_GAIT, episodes=1, timesteps=(), task=TASK)
    with pytest.raises(ConfigError, match="map_episodes must be a function"):
        validate(REFERENCE_GAIT, episodes=1, task=TASK, map_episodes=2)
    with pytest.raises(ConfigError, match="energy_limit must be a positive"):
        validate(REFERENCE_GAIT, episodes=1, task=TASK, energy_limit=-1.0)


def test_validate_command_prints_each_physics_step(capsys):
    assert main(["validate", "--preset", "reference", "--held-out", "2", *SHORT]) == 0
    out = capsys.readouterr().out
    assert "2 held-out perturbed episodes per physics step (seed 0)" in out
    header = next(line for line in out.splitlines() if "2 ms" in line)
    assert "1 ms" in header
    for label in (
        "unperturbed speed",
        "fell or failed (95%)",
        "speed m/s",
        "energy (mean)",
        "time of falls",
        "falls after the push",
    ):
        assert label in out
    by_push = next(line for line in out.splitlines() if line.startswith("by push direction"))
    assert all(word in by_push for word in ("front", "left", "back", "right"))
    way = next(line for line in out.splitlines() if line.startswith("walks (vs heading)"))
    assert way.count("(forwards)") == 2  # the reference gait walks where it faces, at either step


def test_validate_says_that_the_balanced_gait_sidesteps_so_pushes_to_its_left_are_along_its_way(capsys):
    assert (
        main(
            [
                "validate",
                "--preset",
                "balanced",
                "--held-out",
                "1",
                "--timesteps",
                "0.002",
                "--duration",
                "5",
                "--workers",
                "0",
            ]
        )
        == 0
    )
    way = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("walks (vs heading)"))
    degrees = float(way.split()[3].rstrip("°"))
    assert 60.0 <= degrees <= 120.0 and "(sideways to its left)" in way


def test_validate_command_json_plot_and_the_gait_sources(tmp_path, capsys):
    record = {"run": "x", "params": dict(zip(PARAMETER_NAMES, REFERENCE_GAIT)), "distance": 13.7}  # as optimize writes
    path = tmp_path / "best.json"
    path.write_text(json.dumps(record))
    png = tmp_path / "validate.png"
    argv = [
        "validate",
        "--params-file",
        str(path),
        "--held-out",
        "2",
        "--seed",
        "3",
        "--perturb",
        "start",
        "--timesteps",
        "0.002",
        "--json",
        "--plot",
        str(png),
        *SHORT,
    ]
    assert main(argv) == 0
    data = json.loads(capsys.readouterr().out)
    assert (
        data["source"] == str(path)
        and data["seed"] == 3
        and data["perturbation"] == Perturbation.of("start_position", "start_heading").to_dict()
    )
    assert [s["timestep"] for s in data["summaries"]] == [0.002] and len(data["results"]) == 2
    assert png.stat().st_size > 1000
    comma = ",".join(str(v) for v in REFERENCE_GAIT)
    assert (
        main(
            [
                "validate",
                "--params",
                comma,
                "--held-out",
                "2",
                "--seed",
                "3",
                "--perturb",
                "start",
                "--timesteps",
                "0.002",
                "--json",
                *SHORT,
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["summaries"] == data["summaries"]


def test_a_gait_registered_is_a_preset_of_walk_and_validate_with_its_gains(capsys):
    register_gait(NamedGait("slow", (0.5, 10.0, 10.0, 5.0, 10.0, 5.0, 10.0, 0.0, 0.1), {"balance": 0.1}, "a test's"))
    try:
        assert main(["validate", "--preset", "slow", "--held-out", "1", "--timesteps", "0.002", *SHORT]) == 0
        out = capsys.readouterr().out
        assert "gait (preset slow): period=0.5 amp_up=10" in out
        assert "controller: balance reflex on, gain 0.1" in out  # its gains come with it
        assert main(["walk", "--preset", "slow", "--duration", "1"]) == 0
        assert "gait (preset slow): period=0.5 amp_up=10" in capsys.readouterr().out
    finally:
        unregister_gait("slow")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--episodes", "-5"], "--episodes must be a whole number in [1, 1,000,000], got -5"),
        (["--episodes", "0"], "--episodes must be a whole number in"),
        (["--held-out", "1000001"], "--held-out must be a whole number in [1, 1,000,000], got 1000001"),
        (["--held-out", "0"], "--held-out must be a whole number in [1, 1,000,000], got 0"),
        (["--seed", "-1"], "--seed must be an integer >= 0"),
        (["--perturb", "wobbly"], "unknown perturbation 'wobbly'"),
        (["--perturb", '{"mass": -1}'], "mass must be a scale >= 0"),
        (["--params-file", "/nonexistent/best.json"], "cannot read the parameters file"),
        (["--params", "1,2,3"], "expected 9 values"),
        (["--workers", "-2"], "--workers must be an integer >= 0"),
        (["--timesteps", "0.003"], "whole multiple"),
        (["--params", "[true, 1, 1, 1, 1, 1, 1, 1, 1]"], "must be numbers"),
        (["--plot", "/nonexistent/v.png"], "folder /nonexistent does not exist"),
        (["--plot", "v.txt"], "cannot write .txt"),
        (["--episodes", "many"], "invalid int value: 'many'"),
    ],
    ids=[
        "negative-episodes",
        "no-episodes",
        "no-held-out",
        "too-many-held-out",
        "negative-seed",
        "unknown-perturbation",
        "bad-scale",
        "unreadable-file",
        "short-params",
        "bad-workers",
        "bad-timestep",
        "boolean-params",
        "plot-folder",
        "plot-type",
        "episodes-not-a-number",
    ],
)
def test_bad_input_is_a_one_line_error_and_status_2(argv, message, capsys):
    try:
        status = main(["validate", *argv, "--duration", "1"])
    except SystemExit as exc:  # argparse's own errors exit from parse_args
        status = exc.code
    assert status == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.startswith("alliance validate: error:") and err.count("\n") == 1


def test_an_energy_limit_counts_the_episodes_over_it_and_those_outside_the_budget():
    free = validate(REFERENCE_GAIT, episodes=4, seed=0, task=TASK, timesteps=(0.002,))
    energies = [r.energy for r in free.results]
    limit = float(np.median(energies))
    report = validate(REFERENCE_GAIT, episodes=4, seed=0, task=TASK, timesteps=(0.002,), energy_limit=limit)
    s = report.summaries[0]
    over = [r for r in report.results if r.energy > limit]
    assert s.energy_limit == report.energy_limit == limit and s.over_energy_limit == len(over) == 2
    assert s.energy_median == float(np.median(energies))
    assert s.outside_budget == s.falls + s.failures + sum(not r.fell for r in over)
    assert s.outside_budget_share == s.outside_budget / 4 and s.outside_budget_interval[0] <= s.outside_budget_share
    # the limit changes nothing else, and without one the report's data are as before
    assert [r.to_dict() for r in report.results] == [r.to_dict() for r in free.results]
    assert (s.falls, s.fall_share, s.energy) == (
        free.summaries[0].falls,
        free.summaries[0].fall_share,
        free.summaries[0].energy,
    )
    data = report.to_dict()
    assert data["energy_limit"] == limit and "energy_limit" not in free.to_dict()
    summary = data["summaries"][0]
    assert (summary["over_energy_limit"], summary["outside_budget"]) == (2, s.outside_budget)
    assert "over_energy_limit" not in free.to_dict()["summaries"][0]
    json.dumps(data)


def test_validate_command_reports_the_energy_budget(capsys):
    argv = ["validate", "--preset", "reference", "--held-out", "2", "--timesteps", "0.002", *SHORT]
    assert main([*argv, "--energy-limit", "1"]) == 0  # every episode spends more than 1 J
    out = capsys.readouterr().out
    assert "energy limit: 1 J per episode" in out
    assert next(line for line in out.splitlines() if line.startswith("over 1 J")).split()[-1] == "2/2"
    assert "2/2 = 100%" in next(line for line in out.splitlines() if line.startswith("fell, failed or over (95%)"))
    assert main([*argv, "--energy-limit", "1e6", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["energy_limit"] == 1e6 and data["summaries"][0]["over_energy_limit"] == 0
    assert main([*argv, "--energy-limit", "-inf"]) == 2
    assert "--energy-limit must be a positive number of joules" in capsys.readouterr().err


def test_episodes_is_a_deprecated_name_of_held_out(capsys):
    argv = ["validate", "--preset", "reference", "--timesteps", "0.002", "--json", *SHORT]
    assert main([*argv, "--episodes", "2"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["episodes"] == 2
    assert err == "alliance validate: --episodes is deprecated; use --held-out\n"
    assert main([*argv, "--held-out", "2"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["episodes"] == 2 and err == ""
