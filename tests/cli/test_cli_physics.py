"""``--physics`` on the command line: ``alliance walk``, ``validate`` and ``optimize`` under the ``converged``
preset (the run's name, records and output file, what each prints), the default leaving every output as it was,
and bad names (one line, exit 2, nothing written).

The commands run in this process through :func:`alliance.cli.main`, on short budgets.
"""

from __future__ import annotations

import json

import pytest

from alliance.cli import main
from alliance.harness import SQLiteStorage
from alliance.walk import CONVERGED, PROBLEM_VERSION, REFERENCE_GAIT, WalkTask

TAG = ";physics=euler/elliptic/100/1e-10"


def run_main(argv):
    """The exit status of the command line, whether it returns one or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("command", ["walk", "validate", "optimize"])
def test_a_bad_physics_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, monkeypatch, command):
    monkeypatch.chdir(tmp_path)  # where the default output file would go
    argv = [command, "--physics", "finest"]
    if command == "optimize":
        argv += ["--budget", "3", "--workers", "0", "--db", str(tmp_path / "runs.sqlite"), "--quiet"]
    else:
        argv += ["--preset", "reference", "--plot", str(tmp_path / "p.png")]
    assert run_main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith(f"alliance {command}: error: "), err
    assert "--physics" in err and "'default', 'converged'" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_the_help_names_each_preset(capsys):
    assert run_main(["walk", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "converged: euler, elliptic cone, 100 iterations, tolerance 1e-10" in text
    assert "default: today's: implicitfast, pyramidal cone, 20 iterations, tolerance 1e-8" in text


def test_walk_under_the_converged_physics_says_so(capsys):
    argv = ["walk", "--preset", "reference", "--duration", "1"]
    assert main([*argv, "--physics", "converged", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["physics"] == "converged"
    assert data["distance"] == WalkTask(duration=1.0, physics=CONVERGED).run(REFERENCE_GAIT).distance
    assert main([*argv, "--json"]) == 0 and main([*argv, "--physics", "default", "--json"]) == 0
    first, second = capsys.readouterr().out.split("\n}\n")[:2]
    assert first == second and "physics" not in first
    assert main([*argv, "--physics", "converged"]) == 0
    assert "; physics converged (euler/elliptic/100/1e-10)" in capsys.readouterr().out


def test_validate_under_the_converged_physics_says_so(capsys):
    argv = ["validate", "--preset", "reference", "--held-out", "1", "--duration", "1", "--timesteps", "0.002"]
    assert main([*argv, "--workers", "0", "--physics", "converged", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    unperturbed = WalkTask(duration=1.0, physics=CONVERGED).run(REFERENCE_GAIT)
    assert data["physics"] == "converged" and data["summaries"][0]["unperturbed"]["distance"] == unperturbed.distance
    assert main([*argv, "--workers", "0", "--json"]) == 0
    assert "physics" not in json.loads(capsys.readouterr().out)
    assert main([*argv, "--workers", "0", "--physics", "converged"]) == 0
    assert "physics: converged (euler/elliptic/100/1e-10)" in capsys.readouterr().out


def test_optimize_under_the_converged_physics_names_records_and_writes_it(tmp_path, capsys):
    db, out = tmp_path / "runs.sqlite", tmp_path / "best.json"
    base = [
        "optimize",
        "--problem",
        "paper",
        "--method",
        "random",
        "--budget",
        "3",
        "--workers",
        "0",
        "--db",
        str(db),
        "--quiet",
    ]
    assert main([*base, "--physics", "converged", "--output", str(out)]) == 0
    printed = capsys.readouterr().out
    name = "random-b3-s0-free-physics-converged"
    assert f"run {name!r}: 3 evaluations (3 simulated now" in printed
    assert f"replay them:   alliance walk --params-file {out} --physics converged" in printed
    assert f"validate them: alliance validate --params-file {out} --physics converged" in printed
    best = json.loads(out.read_text())
    assert best["physics"] == "converged" and best["run"] == name
    with SQLiteStorage(db) as storage:
        version = storage.get_run(name).settings["problem"]["version"]
    assert version == f"{PROBLEM_VERSION}/start=-9,-6;heading=0;target=9,6;duration=20;dt=0.002{TAG}"
    assert main([*base, "--physics", "converged", "--output", str(out)]) == 0
    assert "(0 simulated now, 3 from the records)" in capsys.readouterr().out
    # the default physics: the run it always was, its file without a physics
    plain = tmp_path / "plain.json"
    assert main([*base, "--physics", "default", "--output", str(plain)]) == 0
    printed = capsys.readouterr().out
    assert "run 'random-b3-s0-free'" in printed and "--physics" not in printed
    assert "physics" not in json.loads(plain.read_text())
    with SQLiteStorage(db) as storage:
        assert storage.get_run("random-b3-s0-free").settings["problem"]["version"] == PROBLEM_VERSION


def test_a_gait_file_carries_its_physics_to_walk_and_validate(tmp_path, capsys):
    found = tmp_path / "best.json"
    found.write_text(json.dumps({"params": list(REFERENCE_GAIT), "physics": "converged"}), encoding="utf-8")
    argv = ["walk", "--params-file", str(found), "--duration", "1", "--json"]
    assert main(argv) == 0  # replayed under the physics it was found under, without --physics
    data = json.loads(capsys.readouterr().out)
    assert data["physics"] == "converged"
    assert data["distance"] == WalkTask(duration=1.0, physics=CONVERGED).run(REFERENCE_GAIT).distance
    assert main([*argv, "--physics", "default"]) == 0  # the command line wins
    assert "physics" not in json.loads(capsys.readouterr().out)
    validate = ["validate", "--params-file", str(found), "--duration", "1", "--held-out", "1", "--workers", "0"]
    assert main([*validate, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["physics"] == "converged"


def test_a_gait_file_with_an_unknown_physics_is_one_line_exit_2(tmp_path, capsys):
    found = tmp_path / "best.json"
    found.write_text(json.dumps({"params": list(REFERENCE_GAIT), "physics": "finest"}), encoding="utf-8")
    assert run_main(["walk", "--params-file", str(found), "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and '"physics" must be one of default, converged' in err and "finest" in err
