"""``research/validate_gaits.py``: the trade-off figure's legend names each search by its method and fall limit."""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "research"))

import validate_gaits

from alliance.walk import WalkTask


def test_each_fall_limit_is_its_own_legend_group():
    run = "alliance-adaptive-b700-s0-k16-default-falls{}-fromp1277b8bb-side0.1-restartlocal"
    assert (
        validate_gaits._group(run.format("0.05") + " (reselected #456)")
        == "robust adaptive AA, fall limit 0.05, reselected"
    )
    assert validate_gaits._group(run.format("0.1")) == "robust adaptive AA, fall limit 0.1"
    assert validate_gaits._group("cma-b2000-s0-k8-default-free") == "robust CMA-ES, unconstrained"
    assert validate_gaits._group("cma-b1000-s3-free.sqlite") == "deterministic search (CMA-ES, 1 episode)"
    assert validate_gaits._group("reference") == "reference (hand-tuned)"


def test_a_search_with_the_balance_reflex_is_its_own_legend_group_and_is_validated_with_its_gain(tmp_path):
    label = "alliance-adaptive-b400-s0-k16-default-falls0.1-fromp1277b8bb-side0.1-restartlocal-balance0.2"
    assert validate_gaits._group(label + " (reselected #12)") == (
        "robust adaptive AA, fall limit 0.1, balance reflex 0.2, reselected"
    )
    assert validate_gaits._group(label + "-sidebalance0.3") == (
        "robust adaptive AA, fall limit 0.1, balance reflex 0.2, sideways reflex 0.3"
    )
    assert validate_gaits._group(label + "-sidebalance0.4-step0.4") == (
        "robust adaptive AA, fall limit 0.1, balance reflex 0.2, sideways reflex 0.4, stepping reflex 0.4"
    )
    # a gait trained without a reflex and validated with both is named by the validation's controller
    trained = "alliance-adaptive-b1000-s0-k16-default-falls0.1-frompeaf15d6b-side0.2-restartlocal (reselected #478)"
    assert validate_gaits._group(trained, {"balance": 0.2, "side_balance": 0.2, "duration": 20.0}) == (
        "robust adaptive AA, fall limit 0.1, balance reflex 0.2, sideways reflex 0.2, reselected"
    )
    assert validate_gaits._group(label, {"balance": 0.2}) == "robust adaptive AA, fall limit 0.1, balance reflex 0.2"
    path = tmp_path / "gaits.json"
    path.write_text(
        '{"a": {"params": [0.47, 14, 13.5, 9, 17, 5, 17, 0, 0.09], "balance": 0.2},'
        ' "b": {"params": [0.47, 14, 13.5, 9, 17, 5, 17, 0, 0.09]}}'
    )
    assert [(label, gains) for label, _, gains in validate_gaits.gaits_file(path)] == [
        ("a", {"balance": 0.2}),
        ("b", {"balance": 0.0}),
    ]
    path.write_text('{"a": {"params": [0.47, 14, 13.5, 9, 17, 5, 17, 0, 0.09], "balance": "high"}}')
    try:
        validate_gaits.gaits_file(path)
    except SystemExit as exc:
        assert "'a' has a \"balance\" that is not a number" in str(exc)
    else:
        raise AssertionError("a balance that is not a number was accepted")


def test_the_gaits_validated_are_written_for_another_machine_and_validated_again_the_same(tmp_path):
    path = tmp_path / "gaits.json"
    path.write_text('{"a": {"params": [0.47, 14, 13.5, 9, 17, 5, 17, 0, 0.09], "balance": 0.2, "side_balance": 0.3}}')
    first, again = tmp_path / "first.json", tmp_path / "again.json"
    validate_gaits.main(
        [
            "--gaits",
            str(path),
            "--no-reference",
            "--episodes",
            "1",
            "--workers",
            "1",
            "--json",
            str(first),
            "--write-gaits",
            str(tmp_path / "written.json"),
        ]
    )
    written = json.loads((tmp_path / "written.json").read_text())
    assert written == {"a": {"params": [0.47, 14, 13.5, 9, 17, 5, 17, 0, 0.09], "balance": 0.2, "side_balance": 0.3}}
    validate_gaits.main(
        [
            "--gaits",
            str(tmp_path / "written.json"),
            "--no-reference",
            "--episodes",
            "1",
            "--workers",
            "1",
            "--json",
            str(again),
        ]
    )
    reports = [json.loads(p.read_text())["gaits"][0] for p in (first, again)]
    assert reports[0]["summaries"] == reports[1]["summaries"]
    assert (reports[0]["scenario"]["balance"], reports[0]["scenario"]["side_balance"]) == (0.2, 0.3)
    way = reports[0]["summaries"][0]["unperturbed"]["walk_direction"]
    assert way == WalkTask(balance=0.2, side_balance=0.3).run([0.47, 14, 13.5, 9, 17, 5, 17, 0, 0.09]).walk_direction
    row = validate_gaits.table([("a", reports[0])], []).splitlines()[2].split(" | ")
    assert row[2] == f"{way:+.0f}°" and abs(way) < 30  # the reference gait's parameters walk forwards


def test_the_falls_are_tabled_by_the_direction_of_the_push(tmp_path):
    def report(by_push):
        return {
            "summaries": [
                {
                    "timestep": h,
                    "falls": sum(f for f, _ in by_push.values()),
                    "falls_after_push": sum(f for f, _ in by_push.values()),
                    "falls_by_push": {k: {"falls": f, "episodes": n} for k, (f, n) in by_push.items()},
                }
                for h in (0.002, 0.001)
            ]
        }

    text = validate_gaits.push_table(
        [("g", report({"front": (0, 3), "left": (2, 4), "back": (0, 2), "right": (1, 1)}))]
    )
    assert "| g | 3 of 3 / 3 of 3 | 0/3 / 0/3 | 2/4 / 2/4 | 0/2 / 0/2 | 1/1 / 1/1 |" in text
    assert text.splitlines()[0].count("pushed") == 4
    assert validate_gaits.push_table([("quiet", {"summaries": [{"timestep": 0.002, "falls_by_push": {}}]})]) == ""
    # and a validation with pushes writes it under the main table
    path = tmp_path / "gaits.json"
    path.write_text('{"a": {"params": [0.47, 14, 13.5, 9, 17, 5, 17, 0, 0.09]}}')
    out = tmp_path / "out.md"
    validate_gaits.main(
        [
            "--gaits",
            str(path),
            "--no-reference",
            "--episodes",
            "2",
            "--workers",
            "1",
            "--perturb",
            '{"push": true}',
            "--out",
            str(out),
        ]
    )
    table = out.read_text().split("Falls by the push's direction")[1]
    row = next(line for line in table.splitlines() if line.startswith("| a |"))
    assert sum(int(cell.split(" / ")[0].split("/")[1]) for cell in row.split(" | ")[2:6]) == 2  # both episodes pushed
