"""``research/balance_gain.py``: each gain's row is the robust problem of that gain on the development episodes."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "research"))

import balance_gain

from alliance.walk import BALANCED_GAIT, REFERENCE_GAIT, SIDESTEP_GAIT, WalkTask


def test_each_row_is_the_robust_problem_of_its_gain_on_the_development_episodes(capsys):
    assert balance_gain.main(["--gaits", "reference", "--gains", "0,0.2", "--episodes", "2", "--workers", "1"]) == 0
    rows = [line.split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith("| reference |")]
    assert [row[1] for row in rows] == ["0", "0.2"]
    for row, gain in zip(rows, (0.0, 0.2)):
        evaluation = WalkTask(balance=gain).problem(episodes=2, seed=100).evaluate(np.array(REFERENCE_GAIT))
        assert row[2].startswith(f"{round(evaluation.info['fall_share'] * 2)}/2 ")
        assert float(row[3]) == pytest.approx(evaluation.info["speed"], abs=5e-4)
        assert float(row[4]) == pytest.approx(WalkTask(balance=gain).run(REFERENCE_GAIT).speed, abs=5e-4)
    assert rows[0][5].startswith("–") and rows[1][5].strip(" |") == "1"


@pytest.mark.parametrize(
    "gait,params,flags,reflex,gains,title",
    [
        (
            "balanced",
            BALANCED_GAIT,
            ["--balance", "0.2"],
            "side_balance",
            (0.0, 0.3),
            "Sideways reflex gains k_s (with the balance reflex at 0.2)",
        ),
        (
            "sidestep",
            SIDESTEP_GAIT,
            ["--balance", "0.2", "--side-balance", "0.4"],
            "side_step",
            (0.0, 0.4),
            "Stepping reflex gains k_p (with the balance reflex at 0.2 and the sideways reflex at 0.4)",
        ),
    ],
    ids=["sideways", "stepping"],
)
def test_a_reflex_is_swept_with_the_others_held(capsys, gait, params, flags, reflex, gains, title):
    argv = [
        "--gaits",
        gait,
        "--reflex",
        reflex,
        *flags,
        "--gains",
        ",".join(f"{g:g}" for g in gains),
        "--episodes",
        "2",
        "--workers",
        "1",
    ]
    assert balance_gain.main(argv) == 0
    out = capsys.readouterr().out
    assert title in out
    rows = [line.split(" | ") for line in out.splitlines() if line.startswith(f"| {gait} |")]
    assert [row[1] for row in rows] == [f"{g:g}" for g in gains]
    held = {flags[i].lstrip("-").replace("-", "_"): float(flags[i + 1]) for i in range(0, len(flags), 2)}
    for row, gain in zip(rows, gains):
        task = WalkTask(**held, **{reflex: gain})
        assert float(row[4]) == pytest.approx(task.run(params).speed, abs=5e-4)
    assert rows[0][4] != rows[1][4]


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--seed", "1"], "--seed must be at least 4"),
        (["--gains", "0,0,0.2"], "the gains must differ"),
        (["--gains", "0,2.5"], "balance must be a gain in [0, 2]"),
        (["--reflex", "side_balance", "--gains", "0,1.5"], "side_balance must be a gain in [0, 1]"),
        (["--balance", "0.2"], "--balance holds the balance reflex fixed"),
        (["--reflex", "side_step", "--side-step", "0.2"], "--side-step holds the stepping reflex fixed"),
        (["--reflex", "side_step", "--gains", "0,-0.2"], "side_step must be a gain in [0, 1]"),
        (["--gaits", "nowhere.json"], "expected a preset"),
        (["--episodes", "0"], "--episodes must be at least 1"),
    ],
)
def test_bad_settings_are_refused_before_any_episode(argv, message, capsys):
    with pytest.raises(SystemExit) as stopped:
        balance_gain.main(argv)
    assert stopped.value.code == 2
    assert message in capsys.readouterr().err
