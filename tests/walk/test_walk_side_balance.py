"""The sideways reflex (``WalkTask(side_balance=k_s)``): both ankle rolls get −k_s·(u − ū); off it changes nothing
bit for bit; its gain is a task setting everywhere a task is named (problem version, CLIs, gait files)."""

import json
import math

import mujoco
import numpy as np
import pytest

from alliance.cli import main
from alliance.errors import ConfigError
from alliance.walk import (
    BALANCED_GAIT,
    JOINT_NAMES,
    PARAMETER_NAMES,
    REFERENCE_GAIT,
    SIDESTEP_BALANCE,
    SIDESTEP_GAIT,
    SIDESTEP_SIDE_BALANCE,
    WalkTask,
)
from alliance.walk.gait import Gait
from alliance.walk.perturb import Perturbation
from alliance.walk.reflexes.sideways import SIDE_TIME_CONSTANT, SidewaysLaw
from alliance.walk.robot import build_model
from alliance.walk.state import BipedState

PUSH = Perturbation.of("push")
# development seeds (not held out) whose push alone fells the sidestep gait with the balance reflex only
FELLED = (7_000_014, 7_000_052, 7_000_082)


def test_the_roll_offset_moves_both_ankle_rolls_by_exactly_that_much():
    plain, offset = Gait(REFERENCE_GAIT), Gait(REFERENCE_GAIT)
    for _ in range(7):
        a = plain.step(0.8, 0.3, 0.2, 0.01).copy()
        b = offset.step(0.8, 0.3, 0.2, 0.01, -0.04).copy()
    ankles = [i for i, name in enumerate(JOINT_NAMES) if name.endswith("ankle_roll")]
    assert len(ankles) == 2
    assert np.allclose(b[ankles] - a[ankles], -0.04, atol=1e-15)
    others = [i for i in range(len(a)) if i not in ankles]
    assert np.array_equal(a[others], b[others])


class _Sideways:
    """A biped state reduced to the one reading the sideways law takes: u, m/s, whatever the heading."""

    def __init__(self, speed: float) -> None:
        self.speed = speed

    def sideways_speed(self, heading: float) -> float:
        return self.speed


def test_the_reflex_answers_a_change_in_sideways_speed_not_the_speed_itself():
    law = SidewaysLaw(0.5, 0.02)
    assert law(_Sideways(0.7), 0.0) == 0.0  # the first speed is the average
    rolls = [law(_Sideways(0.7), 0.0) for _ in range(500)]
    assert max(abs(r) for r in rolls) == 0.0  # a steady sidestep, however fast, rolls nothing
    first = law(_Sideways(0.9), 0.0)  # 0.2 m/s faster to the left: the ankles roll to the right (negative)
    rate = 0.02 / SIDE_TIME_CONSTANT
    assert first == pytest.approx(-0.5 * (1 - rate) * 0.2)
    later = [law(_Sideways(0.9), 0.0) for _ in range(200)]
    assert all(a < b < 0 for a, b in zip([first, *later], later))  # and less as the average catches up
    assert later[-1] == pytest.approx(0.0, abs=1e-4)
    assert SidewaysLaw(0.5, 0.02)(_Sideways(0.3), 0.0) == 0.0 and SidewaysLaw(0.0, 0.02)(_Sideways(0.3), 0.0) == 0.0


def test_sideways_speed_is_the_torso_velocity_to_the_left_of_its_heading():
    model = build_model()
    state = BipedState(model, mujoco.MjData(model))
    state.place(0.0, 0.0, 0.35, math.radians(90.0))
    state.torso_velocity[:3] = (-0.6, 0.1, 0.0)  # facing +y, moving to -x: to its left
    assert state.sideways_speed(math.radians(90.0)) == pytest.approx(0.6)
    assert state.sideways_speed(0.0) == pytest.approx(0.1)
    assert state.sideways_speed(math.radians(-90.0)) == pytest.approx(-0.6)


def test_off_it_changes_nothing_and_on_it_is_another_problem():
    assert WalkTask(side_balance=0.0) == WalkTask() and WalkTask(side_balance=0) == WalkTask()
    assert WalkTask(balance=0.2, side_balance=0.0).problem().version == WalkTask(balance=0.2).problem().version
    on = WalkTask(balance=0.2, side_balance=0.3).problem(episodes=2, fall_limit=0.5)
    assert ";balance=0.2;side_balance=0.3/" in on.version
    assert on.version != WalkTask(balance=0.2).problem(episodes=2, fall_limit=0.5).version
    a = WalkTask(duration=2.0, balance=0.2).run(BALANCED_GAIT)
    b = WalkTask(duration=2.0, balance=0.2, side_balance=0.3).run(BALANCED_GAIT)
    assert a.distance != b.distance
    again = WalkTask(duration=2.0, balance=0.2, side_balance=0.3).run(BALANCED_GAIT)
    assert (again.distance, again.energy) == (b.distance, b.energy)
    alone = WalkTask(duration=2.0, side_balance=0.3).run(BALANCED_GAIT)  # without the forward reflex too
    assert alone.distance not in (a.distance, b.distance, WalkTask(duration=2.0).run(BALANCED_GAIT).distance)


@pytest.mark.parametrize("value", [-0.1, 1.5, math.nan, math.inf, True, "0.3"])
def test_a_bad_gain_is_refused_with_the_range(value):
    with pytest.raises(ConfigError, match=r"side_balance must be"):
        WalkTask(side_balance=value)


def test_optimize_writes_the_gain_and_walk_and_validate_use_it(tmp_path, capsys):
    out = tmp_path / "best.json"
    db = tmp_path / "runs.sqlite"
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
                "--db",
                str(db),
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
    assert record["balance"] == 0.2 and record["side_balance"] == 0.3
    assert record["run"].endswith("-balance0.2-sidebalance0.3")
    capsys.readouterr()
    params = [record["params"][n] for n in PARAMETER_NAMES]
    assert main(["walk", "--params-file", str(out), "--json"]) == 0
    walked = json.loads(capsys.readouterr().out)
    assert (walked["balance"], walked["side_balance"]) == (0.2, 0.3)
    assert walked["distance"] == pytest.approx(record["distance"], abs=1e-12)
    assert walked["distance"] == WalkTask(balance=0.2, side_balance=0.3).run(params).distance
    assert main(["walk", "--params-file", str(out), "--side-balance", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["distance"] == WalkTask(balance=0.2).run(params).distance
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
    assert "sideways reflex on, gain 0.3" in capsys.readouterr().out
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
    assert json.loads(capsys.readouterr().out)["scenario"]["side_balance"] == 0.3


@pytest.mark.parametrize(
    "command", [["walk"], ["validate", "--held-out", "1"], ["optimize", "--problem", "paper", "--budget", "1"]]
)
def test_a_bad_gain_on_the_command_line_is_a_one_line_error_and_status_2(command, tmp_path, capsys):
    argv = [*command, "--side-balance", "2"] + (
        ["--db", str(tmp_path / "r.sqlite")] if command[0] == "optimize" else []
    )
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "side_balance must be a gain in [0, 1] rad per m/s" in err and err.count("\n") == 1
    assert not (tmp_path / "r.sqlite").exists()
    path = tmp_path / "gait.json"
    path.write_text(json.dumps({"params": list(REFERENCE_GAIT), "side_balance": [0.3]}))
    assert main(["walk", "--params-file", str(path)]) == 2
    assert '"side_balance" must be a number' in capsys.readouterr().err


def test_the_sidestep_preset_walks_with_both_gains_unless_told_otherwise(capsys):
    assert main(["walk", "--preset", "sidestep", "--duration", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert (data["balance"], data["side_balance"]) == (SIDESTEP_BALANCE, SIDESTEP_SIDE_BALANCE) == (0.2, 0.2)
    both = WalkTask(duration=2.0, balance=0.2, side_balance=0.2)
    assert data["distance"] == both.run(SIDESTEP_GAIT).distance
    assert main(["walk", "--preset", "sidestep", "--duration", "2", "--side-balance", "0", "--json"]) == 0
    assert (
        json.loads(capsys.readouterr().out)["distance"]
        == WalkTask(duration=2.0, balance=0.2).run(SIDESTEP_GAIT).distance
    )
    assert main(["walk", "--preset", "balanced", "--duration", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["side_balance"] == 0.0


def test_the_sidestep_gait_walks_the_scenario_at_the_target_speed_and_sidesteps():
    outcome = WalkTask(balance=SIDESTEP_BALANCE, side_balance=SIDESTEP_SIDE_BALANCE).run(SIDESTEP_GAIT)
    assert not outcome.fell and outcome.speed > 0.70
    assert 60.0 <= outcome.walk_direction <= 120.0


@pytest.mark.parametrize("seed", FELLED)
def test_the_sideways_reflex_keeps_walking_where_a_push_fells_the_gait_with_the_balance_reflex_alone(seed):
    assert WalkTask(balance=0.2).episode(SIDESTEP_GAIT, PUSH, seed=seed).fell
    kept = WalkTask(balance=0.2, side_balance=0.2).episode(SIDESTEP_GAIT, PUSH, seed=seed)
    assert not kept.fell and kept.speed > 0.65
