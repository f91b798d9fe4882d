"""The balance reflex (``WalkTask(balance=k)``): off it is the paper's controller bit for bit; on it keeps a pushed
robot walking; its gain is a task setting everywhere a task is named (problem version, CLIs, gait files)."""

import json
import math

import mujoco
import numpy as np
import pytest

from alliance.cli import main
from alliance.errors import ConfigError
from alliance.walk import BALANCED_GAIN, BALANCED_GAIT, JOINT_NAMES, PARAMETER_NAMES, REFERENCE_GAIT, WalkTask
from alliance.walk.gait import Gait
from alliance.walk.perturb import Perturbation
from alliance.walk.reflexes import balance_bend
from alliance.walk.robot import build_model
from alliance.walk.state import BipedState

PUSH = Perturbation.of("push")
# development seeds (not held out) whose push alone fells the reference gait, early in the episode
FELLED = (7_000_008, 7_000_011, 7_000_058)


def test_the_bend_offset_moves_both_hip_pitches_by_exactly_that_much():
    plain, offset = Gait(REFERENCE_GAIT), Gait(REFERENCE_GAIT)
    for _ in range(7):
        a = plain.step(0.8, 0.1, 0.2).copy()
        b = offset.step(0.8, 0.1, 0.2, -0.05).copy()
    hips = [i for i, name in enumerate(JOINT_NAMES) if name.endswith("hip_pitch")]
    assert len(hips) == 2
    assert np.allclose(b[hips] - a[hips], -0.05, atol=1e-15)
    others = [i for i in range(len(a)) if i not in hips]
    assert np.array_equal(a[others], b[others])
    assert balance_bend(0.2, 0.5) == pytest.approx(-0.1) and balance_bend(0.0, 0.7) == 0.0


def test_forward_speed_is_the_torso_velocity_along_its_heading():
    model = build_model()
    data = mujoco.MjData(model)
    state = BipedState(model, data)
    state.place(0.0, 0.0, 0.35, math.radians(90.0))
    state.torso_velocity[:3] = (0.1, 0.6, 0.0)  # mostly along +y, where it faces
    assert state.forward_speed(math.radians(90.0)) == pytest.approx(0.6)
    assert state.forward_speed(math.radians(-90.0)) == pytest.approx(-0.6)
    assert state.forward_speed(0.0) == pytest.approx(0.1)


def test_off_it_is_the_papers_task_and_on_it_is_another_problem():
    assert WalkTask(balance=0.0) == WalkTask() and WalkTask(balance=0) == WalkTask()
    assert WalkTask(balance=0.0).problem().version == WalkTask().problem().version
    on = WalkTask(balance=0.2).problem(episodes=2, fall_limit=0.5)
    assert ";balance=0.2" in on.version and on.version != WalkTask().problem(episodes=2, fall_limit=0.5).version
    a, b = WalkTask(duration=2.0).run(REFERENCE_GAIT), WalkTask(duration=2.0, balance=0.2).run(REFERENCE_GAIT)
    assert a.distance != b.distance
    again = WalkTask(duration=2.0, balance=0.2).run(REFERENCE_GAIT)
    assert (again.distance, again.energy) == (b.distance, b.energy)


@pytest.mark.parametrize("seed", FELLED)
def test_the_reflex_keeps_walking_where_a_push_fells_the_open_loop_gait(seed):
    task = WalkTask()
    assert task.episode(REFERENCE_GAIT, PUSH, seed=seed).fell
    kept = WalkTask(balance=0.2).episode(REFERENCE_GAIT, PUSH, seed=seed)
    assert not kept.fell and kept.speed > 0.35


@pytest.mark.parametrize("value", [-0.1, 2.5, math.nan, math.inf, True, "0.2"])
def test_a_bad_gain_is_refused_with_the_range(value):
    with pytest.raises(ConfigError, match=r"balance must be|balance must be a number"):
        WalkTask(balance=value)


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
    assert record["balance"] == 0.2 and record["run"].endswith("-balance0.2")
    capsys.readouterr()
    params = [record["params"][n] for n in PARAMETER_NAMES]
    assert main(["walk", "--params-file", str(out), "--json"]) == 0
    walked = json.loads(capsys.readouterr().out)
    assert walked["balance"] == 0.2
    assert walked["distance"] == pytest.approx(record["distance"], abs=1e-12)
    assert walked["distance"] == WalkTask(balance=0.2).run(params).distance
    assert main(["walk", "--params-file", str(out), "--balance", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["distance"] == WalkTask().run(params).distance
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
    assert json.loads(capsys.readouterr().out)["scenario"]["balance"] == 0.2


@pytest.mark.parametrize(
    "command", [["walk"], ["validate", "--held-out", "1"], ["optimize", "--problem", "paper", "--budget", "1"]]
)
def test_a_bad_gain_on_the_command_line_is_a_one_line_error_and_status_2(command, tmp_path, capsys):
    argv = [*command, "--balance", "-1"] + (["--db", str(tmp_path / "r.sqlite")] if command[0] == "optimize" else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "balance must be a gain in [0, 2] rad per m/s" in err and err.count("\n") == 1
    assert not (tmp_path / "r.sqlite").exists()
    path = tmp_path / "gait.json"
    path.write_text(json.dumps({"params": list(REFERENCE_GAIT), "balance": "strong"}))
    assert main(["walk", "--params-file", str(path)]) == 2
    assert '"balance" must be a number' in capsys.readouterr().err


def test_the_balanced_preset_walks_with_its_gain_unless_told_otherwise(capsys):
    assert main(["walk", "--preset", "balanced", "--duration", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["balance"] == BALANCED_GAIN == 0.2
    assert data["distance"] == WalkTask(duration=2.0, balance=BALANCED_GAIN).run(BALANCED_GAIT).distance
    assert main(["walk", "--preset", "balanced", "--duration", "2", "--balance", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["distance"] == WalkTask(duration=2.0).run(BALANCED_GAIT).distance
    assert main(["walk", "--preset", "robust", "--duration", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["balance"] == 0.0
