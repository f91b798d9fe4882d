"""``research/reselect_gaits.py``: a selection in stages scores its finalists on every stage's fresh episodes."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "research"))

import reselect_gaits
import robust_search

from alliance.walk import WalkTask

RUN = "alliance-adaptive-b4-s0-k1-start-falls0.5-fromrobust-side0.1"


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    """A recorded robust search of four candidates, on one episode each, and its gaits file."""
    folder = tmp_path_factory.mktemp("records")
    argv = [
        "--methods",
        "alliance-adaptive",
        "--fall-limits",
        "0.5",
        "--budget",
        "4",
        "--episodes",
        "1",
        "--perturb",
        "start",
        "--records",
        str(folder),
        "--jobs",
        "1",
        "--start-from",
        "robust",
        "--start-side",
        "0.1",
        "--gaits",
        str(folder / "gaits.json"),
    ]
    assert robust_search.main(argv) == 0
    return folder


def test_finalists_are_scored_on_every_stage_and_the_rest_on_the_first(records, tmp_path, capsys):
    out = tmp_path / "picked.json"
    argv = [
        "--gaits",
        str(records / "gaits.json"),
        "--records",
        str(records),
        "--top",
        "3",
        "--episodes",
        "1,2",
        "--keep",
        "2",
        "--workers",
        "1",
        "--write",
        str(out),
    ]
    assert reselect_gaits.main(argv) == 0
    text = capsys.readouterr().out
    assert "Stages: 1 episodes (seed 1), then 2 episodes (seed 2); the best 2 go on" in text
    finalists = [
        line for line in text.splitlines() if line.startswith(f"| {RUN} |") and "/1, " in line and line.count("|") == 6
    ]
    assert len(finalists) == 2, text
    ((label, picked),) = json.loads(out.read_text()).items()
    assert picked["sel_episodes"] == 3 and len(picked["sel_stage_falls"]) == 2
    # The second stage is its own set of episodes: the robust problem of seed 2, not seed 1's again.
    second = WalkTask().problem(episodes=2, perturbation="start", seed=2).evaluate(np.array(picked["params"]))
    first = WalkTask().problem(episodes=1, perturbation="start", seed=1).evaluate(np.array(picked["params"]))
    assert picked["sel_distance"] == pytest.approx((first.objective + 2 * second.objective) / 3, rel=1e-12)
    assert label == f"{RUN} (reselected #{picked['idx']})"


def test_one_stage_picks_as_before_the_stages_existed(records, tmp_path):
    out = tmp_path / "picked.json"
    argv = [
        "--gaits",
        str(records / "gaits.json"),
        "--records",
        str(records),
        "--top",
        "4",
        "--episodes",
        "1",
        "--workers",
        "1",
        "--write",
        str(out),
    ]
    assert reselect_gaits.main(argv) == 0
    (picked,) = json.loads(out.read_text()).values()
    rows = reselect_gaits.candidates(records / f"{RUN}.sqlite", RUN, 4)
    problem = WalkTask().problem(episodes=1, perturbation="start", seed=1)
    scored = [(problem.evaluate(np.array(c["params"])), c["idx"]) for c in rows]
    expected = min(scored, key=lambda s: (s[0].info["fall_share"], s[0].objective, s[1]))
    assert picked["idx"] == expected[1] and picked["sel_episodes"] == 1


def test_a_fall_limit_picks_the_fastest_within_it_not_the_fewest_falls():
    slow_upright = {"run": "a", "idx": 1, "sel_fall_share": 0.0, "sel_distance": 12.0}
    fast_one_fall = {"run": "a", "idx": 2, "sel_fall_share": 0.01, "sel_distance": 9.0}
    fast_many_falls = {"run": "b", "idx": 3, "sel_fall_share": 0.2, "sel_distance": 5.0}
    rows = [slow_upright, fast_one_fall, fast_many_falls]
    assert sorted(rows, key=reselect_gaits.rank(None)) == [slow_upright, fast_one_fall, fast_many_falls]
    assert sorted(rows, key=reselect_gaits.rank(0.02)) == [fast_one_fall, slow_upright, fast_many_falls]
    assert sorted(rows, key=reselect_gaits.rank(0.0))[0] is slow_upright


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--episodes", "32,x"], "expected episodes per stage"),
        (["--episodes", "32,0"], "expected episodes per stage"),
        (["--max-falls", "2"], "--max-falls is a share of episodes in [0, 1]"),
        (["--keep", "0"], "--top and --keep must be at least 1"),
        (["--perturb", '{"push": -1}'], "--perturb: push must be a scale >= 0"),
        (["--side-balance", "-0.1"], "--side-balance: side_balance must be a gain in [0, 1]"),
        (["--side-step", "2"], "--side-step: side_step must be a gain in [0, 1]"),
    ],
)
def test_bad_selection_settings_are_refused_with_what_was_expected(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as stopped:
        reselect_gaits.main(["--gaits", str(tmp_path / "none.json"), *argv])
    assert stopped.value.code == 2
    assert message in capsys.readouterr().err


def test_a_pooled_race_gives_one_pick_for_all_runs(records, tmp_path, capsys):
    out = tmp_path / "picked.json"
    argv = [
        "--gaits",
        str(records / "gaits.json"),
        "--records",
        str(records),
        "--top",
        "2",
        "--episodes",
        "1",
        "--pool",
        "--workers",
        "1",
        "--write",
        str(out),
    ]
    assert reselect_gaits.main(argv) == 0
    assert "| all runs | 2 |" in capsys.readouterr().out
    (label,) = json.loads(out.read_text())
    assert label.startswith(RUN)


def test_a_pooled_race_refuses_runs_of_different_perturbations(records, tmp_path, capsys):
    other = json.loads((records / "gaits.json").read_text())
    other = {f"{label}-other": {**row, "perturbation": "default"} for label, row in other.items()}
    (tmp_path / "other.json").write_text(json.dumps(other))
    with pytest.raises(SystemExit) as stopped:
        reselect_gaits.main(["--gaits", str(records / "gaits.json"), str(tmp_path / "other.json"), "--pool"])
    assert stopped.value.code == 2
    assert "--pool races runs of one perturbation" in capsys.readouterr().err


def test_a_verified_candidate_shows_its_training_falls_over_all_its_episodes(tmp_path, capsys):
    argv = [
        "--methods",
        "random",
        "--fall-limits",
        "1",
        "--budget",
        "2",
        "--episodes",
        "1",
        "--perturb",
        "start",
        "--verify-episodes",
        "2",
        "--records",
        str(tmp_path),
        "--jobs",
        "1",
        "--gaits",
        str(tmp_path / "g.json"),
    ]
    assert robust_search.main(argv) == 0
    assert (
        reselect_gaits.main(
            [
                "--gaits",
                str(tmp_path / "g.json"),
                "--records",
                str(tmp_path),
                "--top",
                "2",
                "--episodes",
                "1,1",
                "--keep",
                "2",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    finalists = [
        line
        for line in capsys.readouterr().out.splitlines()
        if line.startswith("| random-b2-s0-k1-start-falls1-verify2 |") and line.count("|") == 6
    ]
    assert len(finalists) == 2 and all("/3, " in line for line in finalists)  # 1 training episode + 2 verifying


def test_the_selection_perturbation_can_be_another_than_the_training_one(records, tmp_path, capsys):
    """Runs trained on one perturbation (here ``start``) are selected on the one given (``none``: every
    selection episode the unperturbed one, so each candidate's selection speed is its unperturbed speed)."""
    out = tmp_path / "picked.json"
    argv = [
        "--gaits",
        str(records / "gaits.json"),
        "--records",
        str(records),
        "--top",
        "2",
        "--episodes",
        "2",
        "--perturb",
        "none",
        "--workers",
        "1",
        "--write",
        str(out),
    ]
    assert reselect_gaits.main(argv) == 0
    assert "perturbation `none`" in capsys.readouterr().out
    (pick,) = json.loads(out.read_text()).values()
    assert pick["sel_speed"] == pytest.approx(WalkTask().run(pick["params"]).speed, abs=1e-12)


def test_a_run_with_the_balance_reflex_is_selected_with_its_gain_and_not_pooled_with_one_without(
    records, tmp_path, capsys
):
    runs = json.loads((records / "gaits.json").read_text())
    (tmp_path / "reflex.json").write_text(json.dumps({label: {**row, "balance": 0.2} for label, row in runs.items()}))
    out = tmp_path / "picked.json"
    argv = [
        "--gaits",
        str(tmp_path / "reflex.json"),
        "--records",
        str(records),
        "--top",
        "2",
        "--episodes",
        "1",
        "--perturb",
        "none",
        "--workers",
        "1",
        "--write",
        str(out),
    ]
    assert reselect_gaits.main(argv) == 0
    (pick,) = json.loads(out.read_text()).values()
    assert pick["balance"] == 0.2
    assert pick["sel_speed"] == pytest.approx(WalkTask(balance=0.2).run(pick["params"]).speed, abs=1e-12)
    assert pick["sel_speed"] != pytest.approx(WalkTask().run(pick["params"]).speed, abs=1e-6)
    capsys.readouterr()
    (tmp_path / "other.json").write_text(
        json.dumps({f"{label}-balance0.2": {**row, "balance": 0.2} for label, row in runs.items()})
    )
    with pytest.raises(SystemExit) as stopped:
        reselect_gaits.main(["--gaits", str(records / "gaits.json"), str(tmp_path / "other.json"), "--pool"])
    assert stopped.value.code == 2
    assert (
        "--pool races runs of one set of reflex gains (balance, side_balance, side_step); these have 0/0/0, 0.2/0/0"
        in capsys.readouterr().err
    )


@pytest.mark.parametrize("flag,key", [("--side-balance", "side_balance"), ("--side-step", "side_step")])
def test_runs_trained_without_a_sideways_reflex_can_be_selected_with_it(records, tmp_path, flag, key):
    out = tmp_path / "picked.json"
    argv = [
        "--gaits",
        str(records / "gaits.json"),
        "--records",
        str(records),
        "--top",
        "2",
        "--episodes",
        "1",
        "--perturb",
        "none",
        flag,
        "0.3",
        "--workers",
        "1",
        "--write",
        str(out),
    ]
    assert reselect_gaits.main(argv) == 0
    (pick,) = json.loads(out.read_text()).values()
    assert (pick["balance"], pick[key]) == (0.0, 0.3)
    assert pick["sel_speed"] == pytest.approx(WalkTask(**{key: 0.3}).run(pick["params"]).speed, abs=1e-12)
    assert pick["sel_speed"] != pytest.approx(WalkTask().run(pick["params"]).speed, abs=1e-6)
