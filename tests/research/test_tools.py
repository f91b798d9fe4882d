"""The research tools of ``research/``: each says in its --help where its output goes, and the three without a
test file of their own (the ablation, the speed search and, among the slow checks, the physics-step check) run
end to end on tiny budgets."""

import importlib
import json
import sys
from pathlib import Path

import pytest

RESEARCH = Path(__file__).resolve().parents[2] / "research"
sys.path.insert(0, str(RESEARCH))

TOOLS = sorted(path.stem for path in RESEARCH.glob("*.py"))


def test_the_research_folder_holds_the_tools():
    assert {
        "aa_ablation",
        "balance_gain",
        "fork_runs",
        "physics_convergence",
        "reselect_gaits",
        "robust_search",
        "validate_gaits",
        "walk_methods",
        "walk_search",
        "walk_timestep",
    } <= set(TOOLS)


@pytest.mark.parametrize("name", TOOLS)
def test_the_help_says_where_the_output_goes(name, capsys):
    tool = importlib.import_module(name)
    with pytest.raises(SystemExit) as stop:
        tool.main(["--help"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert "Output:" in out and "docs/research/" in out, f"{name} --help should say where its output goes"
    assert "docs/data/" not in out and "docs/data/" not in tool.__doc__, "the research data is in docs/research/data/"


def test_the_ablation_s_table_is_its_runs_and_renders_again_from_them(tmp_path, capsys):
    aa_ablation = importlib.import_module("aa_ablation")
    raw = tmp_path / "runs.json"
    chosen = [
        "--problems",
        "sphere9",
        "--budget",
        "120",
        "--seeds",
        "2",
        "--workers",
        "1",
        "--only",
        "defaults",
        "--only",
        "carry: elitism only",
    ]
    assert aa_ablation.main([*chosen, "--raw", str(raw)]) == 0
    table = capsys.readouterr().out.split("\n\n", 1)[1]
    assert table.splitlines()[0] == "| problem | defaults | carry: elitism only |"
    assert table.splitlines()[2].startswith("| sphere9 | ")
    runs = json.loads(raw.read_text())["runs"]
    assert sorted((r["method"], r["seed"]) for r in runs) == [
        ("carry: elitism only", 0),
        ("carry: elitism only", 1),
        ("defaults", 0),
        ("defaults", 1),
    ]
    assert all(r["evaluations"] == 120 and not r["error"] for r in runs)
    assert aa_ablation.main(["--render", str(raw), "--only", "defaults", "--only", "carry: elitism only"]) == 0
    assert capsys.readouterr().out.split("\n\n", 1)[1] == table


def test_the_covariance_adapted_ablation_marks_by_holms_adjustment(tmp_path, capsys):
    aa_ablation = importlib.import_module("aa_ablation")
    assert aa_ablation.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    raw = tmp_path / "runs.json"
    chosen = ["--method", "alliance-cma", "--problems", "sphere9,g06", "--budget", "150", "--seeds", "3"]
    chosen += ["--workers", "1", "--only", "defaults", "--only", "alliance phase off (an ES)"]
    assert aa_ablation.main([*chosen, "--raw", str(raw)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("Covariance-adapted AA defaults: n_tribes=4 + 3 ln d, step_cap=N, ")
    table = out.split("\n\n", 1)[1]
    assert table.splitlines()[0] == "| problem | defaults | alliance phase off (an ES) |"
    rows = [line for line in table.splitlines() if line.startswith(("| sphere9 ", "| g06 "))]
    assert len(rows) == 2 and all(row.count(", Holm ") == 1 for row in rows)
    assert "Holm's adjustment of p over the table's 2 comparisons" in table
    assert aa_ablation.main(["--render", str(raw)]) == 0, "the saved runs say which AA they ablate"
    assert capsys.readouterr().out.split("\n\n", 1)[1] == table


def _search(tmp_path: Path) -> Path:
    out = tmp_path / "walk_search.json"
    importlib.import_module("walk_search").main(
        ["--budget", "4", "--popsize", "4", "--workers", "1", "--out", str(out)]
    )
    return out


def test_the_speed_search_writes_its_evaluations_ranked(tmp_path):
    saved = json.loads(_search(tmp_path).read_text())
    distances = [r["distance"] for r in saved["evaluations"]]
    assert len(distances) == 4
    assert [r["distance"] for r in saved["top10"]] == sorted(distances)
    assert len(saved["top10_at_1ms"]) == 4 and saved["best"]["distance"] == min(distances)


@pytest.mark.slow  # about 28 episodes at steps down to 1 ms, the wall-time loop included
def test_the_step_check_reads_the_speed_search_s_file(tmp_path, capsys):
    search = _search(tmp_path)
    capsys.readouterr()
    importlib.import_module("walk_timestep").main([str(search), "--top", "1"])
    printed = capsys.readouterr().out
    assert "standing still 20 s" in printed
    assert "  reference   " in printed and "  search #1   " in printed and "search #2" not in printed
