"""The stepping reflex (``WalkTask(side_step=k_p)``): the swing leg's hip roll gets k_p·(u − ū)·max(0, sin ψ); off
it changes nothing bit for bit; its gain is a task setting everywhere a task is named (problem version, CLIs, gait
files)."""

import json
import math

import numpy as np
import pytest

from alliance.cli import main
from alliance.errors import ConfigError
from alliance.walk import (
    JOINT_NAMES,
    PARAMETER_NAMES,
    REFERENCE_GAIT,
    SIDESTEP_GAIT,
    STEPPING_BALANCE,
    STEPPING_SIDE_BALANCE,
    STEPPING_SIDE_STEP,
    WalkTask,
)
from alliance.walk.gait import Gait
from alliance.walk.perturb import Perturbation
from alliance.walk.reflexes.sideways import SIDE_TIME_CONSTANT, SidewaysLaw
from alliance.walk.reflexes.stepping import SteppingLaw

PUSH = Perturbation.of("push")
# development seeds (not held out) whose push alone fells the sidestep gait with the balance and sideways reflexes
FELLED = (7_100_086, 7_100_180, 7_100_205)
HIPS = [JOINT_NAMES.index("left_hip_roll"), JOINT_NAMES.index("right_hip_roll")]


def test_the_step_offset_moves_only_the_swing_legs_hip_roll_by_its_sine():
    plain, offset = Gait(REFERENCE_GAIT), Gait(REFERENCE_GAIT)
    swung = set()
    for _ in range(60):  # more than a cycle of the reference gait
        a = plain.step(0.8, 0.3, 0.2, 0.01, -0.02).copy()
        b = offset.step(0.8, 0.3, 0.2, 0.01, -0.02, 0.05).copy()
        sin_left = math.sin(offset.phase)
        swing = 0 if sin_left > 0 else 1
        assert b[HIPS[swing]] - a[HIPS[swing]] == pytest.approx(0.05 * abs(sin_left), abs=1e-15)
        others = [i for i in range(len(a)) if i != HIPS[swing]]
        assert np.array_equal(a[others], b[others])  # the stance leg and every other joint: untouched
        swung.add(swing)
    assert swung == {0, 1}


class _Sideways:
    """A biped state reduced to the one reading the sideways laws take: u, m/s, whatever the heading."""

    def __init__(self, speed: float) -> None:
        self.speed = speed

    def sideways_speed(self, heading: float) -> float:
        return self.speed


def test_the_reflex_steps_towards_a_change_in_sideways_speed_not_with_the_speed_itself():
    law = SteppingLaw(0.4, 0.02)
    assert law(_Sideways(0.7), 0.0) == 0.0
    for _ in range(500):
        assert law(_Sideways(0.7), 0.0) == 0.0  # a steady sidestep, however fast, moves no foot
    step = law(_Sideways(0.9), 0.0)  # 0.2 m/s faster to the left: the swing foot goes out to the left (positive)
    assert step == pytest.approx(0.4 * (1 - 0.02 / SIDE_TIME_CONSTANT) * 0.2)
    assert law(_Sideways(0.5), 0.0) < 0.0  # slower than lately: the foot goes to the right
    stepping, sideways = SteppingLaw(0.4, 0.02), SidewaysLaw(0.3, 0.02)
    for speed in (0.7, 0.9):
        step, roll = stepping(_Sideways(speed), 0.0), sideways(_Sideways(speed), 0.0)
    assert roll == pytest.approx(-0.3 / 0.4 * step)  # one average ū of the same speeds, two gains


def test_off_it_changes_nothing_and_on_it_is_another_problem():
    assert WalkTask(side_step=0.0) == WalkTask() and WalkTask(side_step=0) == WalkTask()
    base = WalkTask(balance=0.2, side_balance=0.2)
    assert WalkTask(balance=0.2, side_balance=0.2, side_step=0.0).problem().version == base.problem().version
    on = WalkTask(balance=0.2, side_balance=0.2, side_step=0.4).problem(episodes=2, fall_limit=0.5)
    assert ";balance=0.2;side_balance=0.2;side_step=0.4/" in on.version
    a = WalkTask(duration=2.0, balance=0.2, side_balance=0.2).run(SIDESTEP_GAIT)
    b = WalkTask(duration=2.0, balance=0.2, side_balance=0.2, side_step=0.4).run(SIDESTEP_GAIT)
    assert a.distance != b.distance
    again = WalkTask(duration=2.0, balance=0.2, side_balance=0.2, side_step=0.4).run(SIDESTEP_GAIT)
    assert (again.distance, again.energy) == (b.distance, b.energy)
    alone = WalkTask(duration=2.0, side_step=0.4).run(SIDESTEP_GAIT)  # without the ankle reflex's roll
    assert alone.distance not in (a.distance, b.distance, WalkTask(duration=2.0).run(SIDESTEP_GAIT).distance)


@pytest.mark.parametrize("value", [-0.1, 1.5, math.nan, math.inf, True, "0.3"])
def test_a_bad_gain_is_refused_with_the_range(value):
    with pytest.raises(ConfigError, match=r"side_step must be"):
        WalkTask(side_step=value)


def test_optimize_writes_the_gain_and_walk_and_validate_use_it(tmp_path, capsys):
    out = tmp_path / "best.json"
    assert (
        main(
            [
                "optimize",
                "--problem",
                "paper",
                "--method",
                "random",
                "--budget",
                "2",
                "--balance",
                "0.2",
                "--side-balance",
                "0.3",
                "--side-step",
                "0.4",
                "--db",
                str(tmp_path / "runs.sqlite"),
                "--output",
                str(out),
                "--workers",
                "0",
                "--quiet",
            ]
        )
        == 0
    )
    record = json.loads(out.read_text())
    assert (record["balance"], record["side_balance"], record["side_step"]) == (0.2, 0.3, 0.4)
    assert record["run"].endswith("-balance0.2-sidebalance0.3-step0.4")
    capsys.readouterr()
    params = [record["params"][n] for n in PARAMETER_NAMES]
    assert main(["walk", "--params-file", str(out), "--json"]) == 0
    walked = json.loads(capsys.readouterr().out)
    assert walked["side_step"] == 0.4
    assert walked["distance"] == WalkTask(balance=0.2, side_balance=0.3, side_step=0.4).run(params).distance
    assert main(["walk", "--params-file", str(out), "--side-step", "0", "--json"]) == 0
    assert (
        json.loads(capsys.readouterr().out)["distance"] == WalkTask(balance=0.2, side_balance=0.3).run(params).distance
    )
    assert (
        main(
            [
                "validate",
                "--params-file",
                str(out),
                "--held-out",
                "1",
                "--timesteps",
                "0.002",
                "--duration",
                "1",
                "--workers",
                "0",
            ]
        )
        == 0
    )
    assert "stepping reflex on, gain 0.4 rad of the swing leg's hip roll" in capsys.readouterr().out
    assert (
        main(
            [
                "validate",
                "--params-file",
                str(out),
                "--held-out",
                "1",
                "--timesteps",
                "0.002",
                "--duration",
                "1",
                "--workers",
                "0",
                "--json",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["scenario"]["side_step"] == 0.4


@pytest.mark.parametrize(
    "command", [["walk"], ["validate", "--held-out", "1"], ["optimize", "--problem", "paper", "--budget", "1"]]
)
def test_a_bad_gain_on_the_command_line_is_a_one_line_error_and_status_2(command, tmp_path, capsys):
    argv = [*command, "--side-step", "-0.5"] + (
        ["--db", str(tmp_path / "r.sqlite")] if command[0] == "optimize" else []
    )
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "side_step must be a gain in [0, 1] rad per m/s" in err and err.count("\n") == 1
    assert not (tmp_path / "r.sqlite").exists()
    path = tmp_path / "gait.json"
    path.write_text(json.dumps({"params": list(REFERENCE_GAIT), "side_step": "0.4"}))
    assert main(["walk", "--params-file", str(path)]) == 2
    assert '"side_step" must be a number' in capsys.readouterr().err


def test_the_stepping_preset_is_the_sidestep_gait_with_all_three_gains_unless_told_otherwise(capsys):
    assert main(["walk", "--preset", "stepping", "--duration", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    gains = (STEPPING_BALANCE, STEPPING_SIDE_BALANCE, STEPPING_SIDE_STEP)
    assert (data["balance"], data["side_balance"], data["side_step"]) == gains == (0.2, 0.4, 0.4)
    assert [data["params"][n] for n in PARAMETER_NAMES] == list(SIDESTEP_GAIT)
    task = WalkTask(duration=2.0, balance=0.2, side_balance=0.4, side_step=0.4)
    assert data["distance"] == task.run(SIDESTEP_GAIT).distance
    assert main(["walk", "--preset", "stepping", "--duration", "2", "--side-step", "0", "--json"]) == 0
    without = WalkTask(duration=2.0, balance=0.2, side_balance=0.4).run(SIDESTEP_GAIT)
    assert json.loads(capsys.readouterr().out)["distance"] == without.distance
    assert main(["walk", "--preset", "sidestep", "--duration", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["side_step"] == 0.0


@pytest.mark.parametrize("seed", FELLED)
def test_the_stepping_reflex_keeps_walking_where_a_push_fells_the_gait_with_the_other_two_alone(seed):
    assert WalkTask(balance=0.2, side_balance=0.4).episode(SIDESTEP_GAIT, PUSH, seed=seed).fell
    kept = WalkTask(balance=0.2, side_balance=0.4, side_step=0.4).episode(SIDESTEP_GAIT, PUSH, seed=seed)
    assert not kept.fell and kept.speed > 0.69
