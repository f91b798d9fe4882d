"""``research/walk_methods.py`` on a tiny budget: its tables agree with the records it wrote, and a second
invocation reads the runs back instead of simulating them again."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "research"))

import walk_methods

from alliance.harness import SQLiteStorage


def test_the_upright_table_counts_the_recorded_episodes_that_did_not_fall(tmp_path, capsys):
    args = ["--methods", "cma", "--seeds", "3", "--budget", "6", "--jobs", "1", "--records", str(tmp_path)]
    assert walk_methods.main(args) == 0
    first = capsys.readouterr()
    assert "6 episodes simulated" in first.err
    expected = []
    for seed in range(3):
        name = walk_methods.run_name("cma", 6, seed, None)
        with SQLiteStorage(str(tmp_path / f"{name}.sqlite")) as storage:
            up = [r.index for r in storage.evaluations(name) if r.evaluation.info.get("fell") is False]
        expected.append(f"{up[0] + 1 if up else '–'} / {len(up)}")
    row = next(line for line in first.out.splitlines() if line.startswith("| cma |") and " / " in line)
    assert any(not e.startswith("–") for e in expected)  # seed 2 of CMA-ES stands up in its 2nd episode
    assert row == "| cma | " + " | ".join(expected) + " |"
    assert walk_methods.main(args) == 0
    second = capsys.readouterr()
    assert "0 episodes simulated" in second.err and row in second.out


def test_with_the_fall_as_a_hard_limit_a_run_is_feasible_exactly_when_one_of_its_gaits_stayed_up(tmp_path, capsys):
    args = [
        "--methods",
        "cma",
        "--seeds",
        "3",
        "--budget",
        "6",
        "--jobs",
        "1",
        "--records",
        str(tmp_path),
        "--fall-limit",
        "0",
    ]
    assert walk_methods.main(args) == 0
    out = capsys.readouterr().out
    assert "the fall as a hard limit" in out
    upright = []
    for seed in range(3):
        name = walk_methods.run_name("cma", 6, seed, None, 0.0)
        assert name.endswith("-falls0")
        with SQLiteStorage(str(tmp_path / f"{name}.sqlite")) as storage:
            records = storage.evaluations(name)
        assert all(r.evaluation.resources == ((1.0,) if r.evaluation.info["fell"] else (0.0,)) for r in records)
        upright.append(any(not r.evaluation.info["fell"] for r in records))
    row = next(line for line in out.splitlines() if line.startswith("| cma | ") and "/3 |" in line)
    assert f"| {sum(upright)}/3 |" in row and 0 < sum(upright) < 3, "the seeds should show both cases"
    for seed in range(3):  # each run read back from its records: its result is feasible iff a gait stayed up
        run = walk_methods.run_one("cma", *walk_methods.METHODS["cma"], seed, 6, None, str(tmp_path), 0.0)
        assert run["simulated"] == 0 and run["feasible"] == upright[seed], f"seed {seed}"
