"""``--max-walk-angle`` on the command line: ``alliance optimize`` under the limit (its run name, its records, its
output file, what it prints), ``alliance walk`` and ``alliance validate`` printing the walk angle, and bad values
(one line, exit 2, nothing written).

The commands run in this process through :func:`alliance.cli.main`, on short budgets.
"""

from __future__ import annotations

import json
import re

import pytest

from alliance.cli import main
from alliance.harness import SQLiteStorage

BAD = ["0", "-5", "200", "nan", "abc", "inf"]


def run_main(argv):
    """The exit status of the command line, whether it returns one or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def records(db, name):
    with SQLiteStorage(db) as storage:
        return storage.evaluations(name)


@pytest.mark.parametrize("value", BAD)
@pytest.mark.parametrize("command", ["optimize", "validate"])
def test_a_bad_limit_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, monkeypatch, command, value):
    monkeypatch.chdir(tmp_path)  # where the default output file would go
    argv = [command, "--max-walk-angle", value, "--workers", "0"]
    if command == "optimize":
        argv += ["--budget", "5", "--db", str(tmp_path / "runs.sqlite"), "--quiet"]
    else:
        argv += ["--preset", "reference", "--held-out", "2", "--plot", str(tmp_path / "v.png")]
    assert run_main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith(f"alliance {command}: error: "), err
    assert "--max-walk-angle" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no records file, no output file, no figure


def test_optimize_under_the_limit_names_records_and_reports_it_and_resumes(tmp_path, capsys):
    db, out = tmp_path / "runs.sqlite", tmp_path / "best.json"
    base = [
        "optimize",
        "--problem",
        "paper",
        "--method",
        "random",
        "--budget",
        "4",
        "--workers",
        "0",
        "--db",
        str(db),
        "--quiet",
    ]
    argv = [*base, "--max-walk-angle", "30", "--output", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    name = "random-b4-s0-free-a30"
    assert f"run {name!r}: 4 evaluations (4 simulated now, 0 from the records)" in printed
    assert f"validate them: alliance validate --params-file {out} --max-walk-angle 30" in printed
    for record in records(db, name):
        assert record.evaluation.resources == (record.evaluation.info["walk_angle"],)
    best = json.loads(out.read_text())
    assert best["max_walk_angle"] == 30.0
    chosen = next(r.evaluation for r in records(db, name) if r.evaluation.objective == best["distance"])
    assert best["walk_angle"] == chosen.resources[0] and best["feasible"] == (chosen.resources[0] <= 30.0)
    assert f"walk angle {best['walk_angle']:.1f}°" in printed
    assert main(argv) == 0
    assert "(0 simulated now, 4 from the records)" in capsys.readouterr().out
    # without the limit it is another run, and its output file has no walk angle
    plain = tmp_path / "plain.json"
    assert main([*base, "--output", str(plain)]) == 0
    printed = capsys.readouterr().out
    assert "run 'random-b4-s0-free'" in printed and "walk angle" not in printed and "--max-walk-angle" not in printed
    assert "max_walk_angle" not in json.loads(plain.read_text())
    assert all(r.evaluation.resources == () for r in records(db, "random-b4-s0-free"))


def test_the_walk_angle_comes_after_the_energy_and_an_infeasible_best_says_which_limit(tmp_path, capsys):
    db = tmp_path / "runs.sqlite"
    argv = [
        "optimize",
        "--problem",
        "paper",
        "--method",
        "random",
        "--budget",
        "3",
        "--energy-limit",
        "700",
        "--max-walk-angle",
        "0.01",
    ]
    argv += ["--workers", "0", "--db", str(db), "--output", str(tmp_path / "b.json"), "--quiet"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    name = "random-b3-s0-e700-a0.01"
    assert f"run {name!r}" in printed and "(infeasible: over the walk angle limit)" in printed
    for record in records(db, name):
        info = record.evaluation.info
        assert record.evaluation.resources == (info["energy"], info["walk_angle"])
    robust = [
        "optimize",
        "--problem",
        "paper",
        "--method",
        "random",
        "--budget",
        "2",
        "--episodes",
        "2",
        "--perturb",
        "start",
    ]
    robust += ["--fall-limit", "1", "--max-walk-angle", "0.01", "--workers", "0", "--db", str(db)]
    assert main([*robust, "--output", str(tmp_path / "r.json"), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "run 'random-b2-s0-free-a0.01-k2-start-mean-falls1'" in printed
    assert "(infeasible: over the walk angle limit)" in printed


def test_walk_prints_the_walk_angle(capsys):
    assert main(["walk", "--preset", "stepping", "--duration", "4"]) == 0
    printed = capsys.readouterr().out
    assert "walk angle:         8" in printed  # sideways: 83.5°
    assert main(["walk", "--preset", "reference", "--duration", "4", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert 0.0 <= data["walk_angle"] < 30.0 and abs(data["walk_direction"]) <= data["walk_angle"] + 5.0


def test_validate_prints_the_median_walk_angle_and_the_episodes_over_the_limit(capsys):
    argv = ["validate", "--preset", "reference", "--held-out", "2", "--duration", "2", "--timesteps", "0.002"]
    assert main([*argv, "--workers", "0"]) == 0
    printed = capsys.readouterr().out
    assert "walk angle (median)" in printed and "walk angle over" not in printed
    assert main([*argv, "--workers", "0", "--max-walk-angle", "30", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    summary = data["summaries"][0]
    angles = [r["walk_angle"] for r in data["results"]]
    assert data["max_walk_angle"] == 30.0 and summary["max_walk_angle"] == 30.0
    assert summary["over_walk_angle"] == sum(a > 30.0 for a in angles)
    assert summary["walk_angle_median"] == pytest.approx(sorted(angles)[0] / 2 + sorted(angles)[1] / 2)
    assert main([*argv, "--workers", "0", "--max-walk-angle", "30"]) == 0
    printed = capsys.readouterr().out
    assert "walk angle limit: 30° per episode" in printed
    assert re.search(rf"walk angle over 30° +{summary['over_walk_angle']}/2", printed)
