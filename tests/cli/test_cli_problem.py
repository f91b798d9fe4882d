"""``alliance optimize --problem``: the default problem with no option, the paper's one flag away, the settings
given over the problem's, the run names, the check printed at the end, and bad values (one line, exit 2,
nothing written).

Most runs here shorten the episodes' count and the check, since a candidate of the default problem is up to 16
episodes of 20 s; what they assert holds for the full settings, which :func:`test_no_option_is_the_default_problem`
checks as built.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from alliance.cli import build_parser, main
from alliance.cli.optimize import build_optimize, resolve_problem
from alliance.harness import SQLiteStorage
from alliance.walk import REFERENCE_GAIT
from alliance.walk.problems import problem_preset

#: A short run of the default problem: 3 candidates of 1 episode and 1 more, 1 episode for each finalist, a check
#: on 2 held-out episodes.
SHORT = ["--budget", "3", "--episodes", "1", "--verify-episodes", "1", "--finalist-episodes", "1", "--validate", "2"]
SHORT += ["--workers", "0"]


def built(*argv):
    """What ``alliance optimize`` builds of a command line, before anything runs."""
    return build_optimize(resolve_problem(build_parser().parse_args(["optimize", *argv])))


def run_main(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def test_no_option_is_the_default_problem(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = built()
    preset = problem_preset("default")
    assert run.name == "default-cma-b350-s0" and run.output.name == "best-default-cma-b350-s0.json"
    assert run.problem.version == preset.problem().version
    assert run.plan.settings["method"] == "cma" and run.plan.settings["budget"] == preset.budget
    options = run.plan.settings["options"]
    assert options["sigma0"] == 0.1 and options["x0"] == list(REFERENCE_GAIT)
    assert {key: gain for key, gain in run.gains.items() if gain} == dict(preset.gains)
    assert list(tmp_path.iterdir()) == []  # building touches nothing


def test_the_paper_problem_keeps_its_names_and_problem(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = built("--problem", "paper")
    assert run.name == "alliance-b2000-s0-free" and run.problem.version == "nao_v1/walk_v1/gait_v1"
    assert run.gains == {"balance": 0.0, "side_balance": 0.0, "side_step": 0.0}
    assert built("--problem", "paper", "--energy-limit", "700", "--max-walk-angle", "30").name == (
        "alliance-b2000-s0-e700-a30"
    )


@pytest.mark.parametrize(
    ("argv", "name"),
    [
        (["--budget", "50", "--seed", "2"], "default-cma-b50-s2"),
        (["--fresh-episodes", "no"], "default-cma-b350-s0-k4-fixed-step-mean-falls0-verify8"),
        (["--max-walk-angle", "none"], "default-cma-b350-s0-noangle"),
        (["--max-walk-angle", "30", "--energy-limit", "800"], "default-cma-b350-s0-e800-a30"),
        (["--side-step", "0"], "default-cma-b350-s0-step0"),
        (["--physics", "default"], "default-cma-b350-s0-nophysics"),
        (["--start-from", "none"], "default-cma-b350-s0-nostart"),
        (["--method", "ga"], "default-ga-b350-s0"),  # the GA takes no start: none is the problem's for it
        (["--option", "sigma0=0.2"], "default-cma-b350-s0-sigma00.2"),
    ],
)
def test_a_setting_given_over_the_problem_is_in_the_run_name(tmp_path, monkeypatch, argv, name):
    monkeypatch.chdir(tmp_path)
    assert built(*argv).name == name


def test_none_turns_off_what_the_problem_gives(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = built("--max-walk-angle", "none", "--fall-limit", "none", "--verify-episodes", "0", "--start-from", "none")
    function = run.problem.function
    assert function.max_walk_angle is None and function.fall_limit is None
    assert "x0" not in run.plan.settings["options"]
    assert run.problem.resource_limits == ()


def test_the_main_job_ends_with_the_check_of_its_gait_and_the_commands_that_reproduce_it(tmp_path, capsys):
    out, db = tmp_path / "best.json", tmp_path / "runs.sqlite"
    assert main(["optimize", *SHORT, "--db", str(db), "--output", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    lines = printed.splitlines()
    start = lines.index("validation on held-out perturbed episodes it never trained on (seed 0):")
    steps = lines[start + 1 : start + 4]
    assert [line.split(",")[0] for line in steps] == ["  2 ms", "  1 ms", "  0.5 ms"]
    assert all(" 2 episodes: fell in " in line and "; unperturbed: " in line for line in steps)
    assert lines[start + 4].startswith(("verdict: passes", "verdict: does not pass: "))
    best = json.loads(out.read_text())
    assert best["problem"] == "default" and best["physics"] == "converged" and best["fresh_episodes"] is True
    check = best["validation"]
    assert [s["timestep"] for s in check["steps"]] == [0.002, 0.001, 0.0005]
    assert check["passes"] == lines[start + 4].startswith("verdict: passes")
    first, finer = check["commands"]
    assert f"reproduce it:  {first}" in printed and f"               {finer}" in printed
    # the command printed gives the figures printed
    argv = [*first.split()[1:], "--json", "--workers", "0"]
    report = json.loads(
        subprocess.run(
            [sys.executable, "-m", "alliance.cli", *argv], capture_output=True, text=True, check=True, cwd=tmp_path
        ).stdout
    )
    summary = report["summaries"][0]
    assert summary["falls"] + summary["failures"] == check["steps"][0]["fell_or_failed"]
    assert summary["speed"]["mean"] == pytest.approx(check["steps"][0]["speed_mean"])
    # the same command again is served from the records, and checks the same gait the same way
    assert main(["optimize", *SHORT, "--db", str(db), "--output", str(out), "--quiet"]) == 0
    again = capsys.readouterr().out
    assert "(0 simulated now, 3 from the records)" in again
    assert json.loads(out.read_text())["validation"] == check


def test_the_default_problem_is_deterministic_serial_or_parallel(tmp_path):
    outputs = []
    for where in (["--workers", "0"], ["--workers", "2"]):
        out = tmp_path / f"best{len(outputs)}.json"
        argv = ["optimize", *SHORT, *where, "--validate", "0", "--db", str(tmp_path / f"r{len(outputs)}.sqlite")]
        assert main([*argv, "--output", str(out), "--quiet"]) == 0
        outputs.append(json.loads(out.read_text()))
    assert outputs[0] == outputs[1]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--validate", "-1"], "--validate must be a whole number of held-out episodes in [0, 1,000,000], got -1"),
        (["--validate", "x"], "argument --validate: invalid int value: 'x'"),
        (["--problem", "nope"], "argument --problem: invalid choice: 'nope'"),
        (["--fall-limit", "some"], "argument --fall-limit: expected a number or none, got 'some'"),
        (["--start-from", "nowhere"], "--start-from nowhere: expected a preset"),
        (["--method", "ga", "--start-from", "reference"], "--start-from needs a method that takes a starting point"),
        (["--finalists", "-1"], "--finalists must be a whole number in [0, 1000], got -1"),
        (["--finalist-episodes", "0"], "--finalist-episodes must be a whole number in [1, 1,000,000], got 0"),
        (["--problem", "paper", "--finalists", "3"], "--finalists 3 needs perturbed episodes"),
    ],
)
def test_bad_values_are_one_line_exit_2_and_nothing_written(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert run_main(["optimize", *argv, "--db", str(tmp_path / "runs.sqlite"), "--quiet"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("alliance optimize: error: ") and message in err
    assert list(tmp_path.iterdir()) == []


def test_an_interrupted_check_keeps_the_gait_and_says_how_to_validate_it(tmp_path, capsys, monkeypatch):
    import alliance.cli.optimize as optimize

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(optimize, "check_gait", interrupted)
    out = tmp_path / "best.json"
    argv = ["optimize", *SHORT, "--db", str(tmp_path / "r.sqlite"), "--output", str(out), "--quiet"]
    assert main(argv) == 130
    assert "params" in json.loads(out.read_text()) and "validation" not in json.loads(out.read_text())
    err = capsys.readouterr().err
    assert f"interrupted the validation; the best parameters are in {out}" in err
    with SQLiteStorage(tmp_path / "r.sqlite") as storage:
        assert len(storage.completed("default-cma-b3-s0-k1-fixed-step-mean-falls0-verify1-fresh")) == 3


def test_the_finalists_run_on_episodes_of_their_own_and_the_output_says_which_was_chosen(tmp_path, capsys):
    out = tmp_path / "best.json"
    argv = ["optimize", "--budget", "6", "--episodes", "1", "--verify-episodes", "1", "--validate", "0"]
    argv += ["--finalists", "3", "--finalist-episodes", "2", "--workers", "0", "--db", str(tmp_path / "r.sqlite")]
    assert main([*argv, "--output", str(out), "--quiet"]) == 0
    line = [x for x in capsys.readouterr().out.splitlines() if x.startswith("finalists: ")]
    best = json.loads(out.read_text())
    stage = best["finalists"]
    assert stage["seed"] == 1 and stage["episodes"] == 2 and 1 <= len(stage["finalists"]) <= 3
    chosen = next(f for f in stage["finalists"] if f["index"] == stage["chosen"])
    assert len(line) == 1 and f"#{stage['chosen']}" in line[0]
    ranked = sorted(stage["finalists"], key=lambda f: (not f["within"], f["falls"], -f["speed"]))
    assert chosen == ranked[0]  # the fewest falls within the limits, then the fastest
    with SQLiteStorage(tmp_path / "r.sqlite") as storage:  # the file's gait is the chosen record's
        record = next(r for r in storage.evaluations(best["run"]) if r.index == stage["chosen"])
    assert list(best["params"].values()) == list(record.point)
    objectives = [f["objective"] for f in stage["finalists"]]
    assert objectives == sorted(objectives)  # the search's best first
