"""``research/robust_search.py``: a warm-started robust search starts at its gait, under its own name."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "research"))

import robust_search

from alliance.harness.storage import SQLiteStorage
from alliance.walk import ROBUST_GAIT


def test_a_warm_started_search_evaluates_its_gait_first_and_names_the_start(tmp_path, capsys):
    argv = [
        "--methods",
        "alliance-adaptive",
        "--fall-limits",
        "0.5",
        "--budget",
        "2",
        "--episodes",
        "1",
        "--perturb",
        "start",
        "--records",
        str(tmp_path),
        "--jobs",
        "1",
        "--start-from",
        "robust",
        "--start-side",
        "0.1",
        "--gaits",
        str(tmp_path / "gaits.json"),
    ]
    assert robust_search.main(argv) == 0
    name = "alliance-adaptive-b2-s0-k1-start-falls0.5-fromrobust-side0.1"
    with SQLiteStorage(tmp_path / f"{name}.sqlite") as storage:
        first = storage.evaluations(name)[0]
        assert list(first.point) == list(ROBUST_GAIT)
        assert storage.get_run(name).settings["options"]["side0"] == 0.1
    assert name in json.loads((tmp_path / "gaits.json").read_text())
    assert (
        "Warm start: every run starts at the gait `robust`, with a first search scale of 0.1" in capsys.readouterr().out
    )


def test_a_verified_search_judges_a_candidate_within_the_limit_on_all_its_episodes(tmp_path, capsys):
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
    ]
    assert robust_search.main(argv) == 0
    name = "random-b2-s0-k1-start-falls1-verify2"
    with SQLiteStorage(tmp_path / f"{name}.sqlite") as storage:
        assert [len(r.evaluation.info["episodes"]) for r in storage.evaluations(name)] == [3, 3]
    out = capsys.readouterr().out
    assert "| random | 1 | 0 |" in out and "/3 | yes |" in out
    assert "is scored on 2 more (seeds 1..2)" in out
    assert "| random | 1 | 0 | 2 | 2 |" in out  # both within a limit of 1 on their first episode, and on all three


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--methods", "cma", "--fall-limits", "none", "--verify-episodes", "4"], "needs a fall limit on every run"),
        (["--methods", "alliance", "--start-from", "robust"], "alliance has no warm start"),
        (["--methods", "cma", "--start-from", "robust", "--start-side", "0"], "--start-side must be a fraction"),
        (
            ["--methods", "cma", "--start-from", "nowhere.json"],
            "expected a preset (balanced, reference, robust, sidestep, stepping)",
        ),
    ],
)
def test_a_bad_warm_start_is_refused_before_anything_runs(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as stopped:
        robust_search.main([*argv, "--records", str(tmp_path / "r")])
    assert stopped.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_a_fork_with_an_option_is_named_by_it_and_repeats_the_recorded_run_where_the_option_does_not_matter(tmp_path):
    base = [
        "--methods",
        "alliance-adaptive",
        "--fall-limits",
        "0.5",
        "--budget",
        "3",
        "--episodes",
        "1",
        "--perturb",
        "start",
        "--records",
        str(tmp_path),
        "--jobs",
        "1",
        "--start-from",
        "robust",
        "--start-side",
        "0.1",
    ]
    assert robust_search.main(base) == 0
    source = tmp_path / "alliance-adaptive-b3-s0-k1-start-falls0.5-fromrobust-side0.1.sqlite"
    assert robust_search.main([*base, "--option", "restart=local", "--fork-from", str(source)]) == 0
    name = "alliance-adaptive-b3-s0-k1-start-falls0.5-fromrobust-side0.1-restartlocal"
    with SQLiteStorage(source) as a, SQLiteStorage(tmp_path / f"{name}.sqlite") as b:
        (recorded,), forked = a.runs(), b.get_run(name)
        assert forked.settings["options"]["restart"] == "local"
        assert [(list(r.point), r.objective) for r in b.evaluations(name)] == [
            (list(r.point), r.objective) for r in a.evaluations(recorded.name)
        ], "three candidates: no restart, the same run, every evaluation served from the source"


def test_a_fork_of_several_runs_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as stopped:
        robust_search.main(
            [
                "--methods",
                "cma,alliance-adaptive",
                "--fork-from",
                str(tmp_path / "x.sqlite"),
                "--records",
                str(tmp_path / "r"),
            ]
        )
    assert stopped.value.code == 2
    assert "--fork-from forks one run" in capsys.readouterr().err


def test_a_fork_with_a_smaller_budget_is_the_shorter_run_served_from_the_longer_ones_records(tmp_path):
    """Of search seed 1 (``--first-seed``): a seed other than 0 can be forked on its own."""
    base = [
        "--methods",
        "alliance-adaptive",
        "--fall-limits",
        "0.5",
        "--episodes",
        "1",
        "--perturb",
        "start",
        "--jobs",
        "1",
        "--first-seed",
        "1",
    ]
    assert robust_search.main([*base, "--budget", "4", "--records", str(tmp_path / "long")]) == 0
    assert robust_search.main([*base, "--budget", "3", "--records", str(tmp_path / "fresh")]) == 0
    source = tmp_path / "long" / "alliance-adaptive-b4-s1-k1-start-falls0.5.sqlite"
    assert (
        robust_search.main([*base, "--budget", "3", "--records", str(tmp_path / "fork"), "--fork-from", str(source)])
        == 0
    )
    name = "alliance-adaptive-b3-s1-k1-start-falls0.5"
    with (
        SQLiteStorage(tmp_path / "fresh" / f"{name}.sqlite") as a,
        SQLiteStorage(tmp_path / "fork" / f"{name}.sqlite") as b,
    ):
        assert [(list(r.point), r.objective) for r in b.evaluations(name)] == [
            (list(r.point), r.objective) for r in a.evaluations(name)
        ], "the fork is the fresh 3-candidate run"
        assert (b.get_run(name).settings["budget"], b.get_run(name).settings["seed"]) == (3, 1)


def test_a_json_perturbation_is_named_by_its_digest_and_a_bad_one_is_refused(capsys):
    spec = '{"push": 1.5}'
    name = robust_search.run_name("alliance-adaptive", 400, 0, 16, spec, 0.05)
    assert name == "alliance-adaptive-b400-s0-k16-p5e12d2f2-falls0.05"
    assert robust_search.run_name("cma", 10, 1, 8, "default", None) == "cma-b10-s1-k8-default-free"
    with pytest.raises(SystemExit) as stopped:
        robust_search.main(["--perturb", '{"push": 1.5, "gravity": 2}', "--budget", "1"])
    assert stopped.value.code == 2
    assert "--perturb: " in capsys.readouterr().err


@pytest.mark.parametrize(
    "flags,word,gains,version,report,bad,refusal",
    [
        (
            ["--balance", "0.2"],
            "-balance0.2",
            {"balance": 0.2},
            ";balance=0.2",
            "Balance reflex: on, gain 0.2",
            ["--balance", "-0.1"],
            "--balance: balance must be a gain in [0, 2]",
        ),
        (
            ["--balance", "0.2", "--side-balance", "0.3"],
            "-balance0.2-sidebalance0.3",
            {"balance": 0.2, "side_balance": 0.3},
            ";balance=0.2;side_balance=0.3",
            "Sideways reflex: on, gain 0.3",
            ["--side-balance", "3"],
            "--side-balance: side_balance must be a gain in [0, 1]",
        ),
        (
            ["--side-balance", "0.4", "--side-step", "0.4"],
            "-sidebalance0.4-step0.4",
            {"side_balance": 0.4, "side_step": 0.4},
            ";side_balance=0.4;side_step=0.4",
            "Stepping reflex: on, gain 0.4 rad of the swing leg's hip roll",
            ["--side-step", "1.5"],
            "--side-step: side_step must be a gain in [0, 1]",
        ),
    ],
    ids=["balance", "sideways", "stepping"],
)
def test_a_search_with_a_reflex_is_named_by_it_and_records_its_gain(
    tmp_path, capsys, flags, word, gains, version, report, bad, refusal
):
    argv = [
        "--methods",
        "random",
        "--fall-limits",
        "1",
        "--budget",
        "1",
        "--episodes",
        "1",
        "--perturb",
        "start",
        *flags,
        "--records",
        str(tmp_path),
        "--jobs",
        "1",
        "--gaits",
        str(tmp_path / "g.json"),
    ]
    assert robust_search.main(argv) == 0
    name = "random-b1-s0-k1-start-falls1" + word
    (row,) = json.loads((tmp_path / "g.json").read_text()).values()
    assert row["label"] == name and {key: row[key] for key in gains} == gains
    with SQLiteStorage(tmp_path / f"{name}.sqlite") as storage:
        assert version in storage.get_run(name).settings["problem"]["version"]
    assert report in capsys.readouterr().out
    with pytest.raises(SystemExit) as stopped:
        robust_search.main([*bad, "--records", str(tmp_path / "r")])
    assert stopped.value.code == 2
    assert refusal in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
