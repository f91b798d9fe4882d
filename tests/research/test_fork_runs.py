"""``research/fork_runs.py`` runs a variant of a recorded run: the same records as a fresh run, fewer simulations."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "research"))

import fork_runs

from alliance import Problem
from alliance.harness.runner import run_recorded
from alliance.harness.storage import SQLiteStorage


def plateau(x: np.ndarray) -> float:
    return float(min(1.0, 50.0 * ((x - 3.9) ** 2).sum()))


PROBLEM = Problem([(-5, 5)] * 3, plateau, name="plateau3")
OPTIONS = {"restart_below": 0.05, "patience": 3, "contract": 0.5, "n_tribes": 5}


def test_a_fork_is_the_fresh_run_of_the_variant_and_simulates_only_what_differs(tmp_path):
    with (
        SQLiteStorage(tmp_path / "source.sqlite") as source,
        SQLiteStorage(tmp_path / "forks.sqlite") as target,
        SQLiteStorage(tmp_path / "fresh.sqlite") as fresh,
    ):
        run_recorded(PROBLEM, "alliance-adaptive", 1500, 2, OPTIONS, source, "src")
        outcome, reuse = fork_runs.fork(source, "src", PROBLEM, {"restart": "local"}, target, "fork")
        direct = run_recorded(PROBLEM, "alliance-adaptive", 1500, 2, {**OPTIONS, "restart": "local"}, fresh, "fresh")
        assert outcome.result == direct.result
        got = [(list(r.point), r.objective) for r in target.evaluations("fork")]
        assert got == [(list(r.point), r.objective) for r in fresh.evaluations("fresh")]
        assert reuse.reused > 100 and reuse.simulated > 100, "the variant shares its start with the source run"
        assert reuse.reused + reuse.simulated == 1500
        again, _reuse_again = fork_runs.fork(source, "src", PROBLEM, {"restart": "local"}, target, "fork")
        assert again.result == outcome.result and again.simulated == 0, "a finished fork is served from its records"
        _same, reuse_same = fork_runs.fork(source, "src", PROBLEM, {}, target, "same")
        assert reuse_same.simulated == 0, "without a change nothing is simulated"


def test_a_fork_refuses_another_problem_and_the_command_refuses_bad_input(tmp_path, capsys):
    other = Problem([(-5, 5)] * 3, plateau, name="plateau3", version="2")
    with SQLiteStorage(tmp_path / "source.sqlite") as source, SQLiteStorage(tmp_path / "forks.sqlite") as target:
        run_recorded(PROBLEM, "alliance", 50, 0, {}, source, "src")
        with pytest.raises(SystemExit, match="version '1', not on 'plateau3' version '2'"):
            fork_runs.fork(source, "src", other, {}, target, "x")
        with pytest.raises(SystemExit, match="no run named 'nope'"):
            fork_runs.fork(source, "nope", PROBLEM, {}, target, "x")
    base = ["--experiment", "paper-unconstrained", "--arm", "alliance", "--as", "v"]
    assert fork_runs.main(["--db", str(tmp_path / "missing.sqlite"), "--out", str(tmp_path / "f.sqlite"), *base]) == 2
    assert "no records file" in capsys.readouterr().err
    db = str(tmp_path / "source.sqlite")
    assert fork_runs.main(["--db", db, "--out", db, *base]) == 2
    assert "another file than --db" in capsys.readouterr().err
    assert fork_runs.main(["--db", db, "--out", str(tmp_path / "f.sqlite"), *base]) == 2
    assert "no experiment 'paper-unconstrained'" in capsys.readouterr().err


def test_the_command_forks_an_experiment_s_arm_and_compares_it_with_every_arm(tmp_path, capsys):
    from alliance.harness.experiments import PAPER_UNCONSTRAINED, run_experiment

    db, out = tmp_path / "exp.sqlite", tmp_path / "forks.sqlite"
    experiment = PAPER_UNCONSTRAINED.changed(budget=30, seeds=(0, 1), only=("alliance", "random"), duration=0.2)
    with SQLiteStorage(db) as storage:
        run_experiment(experiment, storage)
    argv = [
        "--db",
        str(db),
        "--out",
        str(out),
        "--experiment",
        "paper-unconstrained",
        "--arm",
        "alliance",
        "--option",
        "n_tribes=6",
        "--as",
        "aa6",
    ]
    assert fork_runs.main(argv) == 0
    text = capsys.readouterr().out
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert {"aa6", "alliance", "random"} <= set(rows) and rows["aa6"].split(" | ")[1] == "2"
    with SQLiteStorage(out) as forks:
        assert [r.name for r in forks.runs()] == ["paper-unconstrained/aa6/s0", "paper-unconstrained/aa6/s1"]
        assert forks.get_run("paper-unconstrained/aa6/s0").settings["options"] == {"n_tribes": 6}
    assert fork_runs.main(argv) == 0 and "30 served from the fork's own records" in capsys.readouterr().out
    assert fork_runs.main([*argv[:-4], "--arm", "cma", "--as", "x"]) == 2
    assert "has no arm 'cma'; arms: alliance, random" in capsys.readouterr().err
