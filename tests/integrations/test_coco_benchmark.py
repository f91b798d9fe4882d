"""benchmarks/coco.py on a sliver of bbob-constrained: COCO's data folders, the run records, resume."""

import json
import sys
from pathlib import Path

import pytest

pytest.importorskip("cocoex", reason="needs the bench extra: pip install -e '.[bench]'")

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import coco


def test_runs_write_coco_data_and_resume(tmp_path, capsys):
    argv = [
        "--out",
        str(tmp_path),
        "--methods",
        "alliance,random",
        "--dimensions",
        "2",
        "--functions",
        "1,44",
        "--instances",
        "1",
        "--budget-multiplier",
        "5",
        "--workers",
        "1",
    ]
    assert coco.main(argv) == 0
    records = sorted((tmp_path / "done").rglob("*.json"))
    assert len(records) == 4
    record = json.loads((tmp_path / "done" / "alliance" / "bbob-constrained_f044_i01_d02.json").read_text())
    assert record["evaluations"] == record["budget"] == 10
    info = list((tmp_path / "exdata" / "alliance" / "bbob-constrained_f044_i01_d02").rglob("*.info"))
    assert len(info) == 1 and "algId = 'alliance'" in info[0].read_text()
    # an unfinished run (a folder and no record) is done again; finished ones are not
    before = {p: p.stat().st_mtime_ns for p in records}
    (tmp_path / "done" / "random" / "bbob-constrained_f001_i01_d02.json").unlink()
    capsys.readouterr()
    assert coco.main(argv) == 0
    assert "3 of 4 runs already done; 1 to run" in capsys.readouterr().err
    again = json.loads((tmp_path / "done" / "random" / "bbob-constrained_f001_i01_d02.json").read_text())
    assert again["seed"] == coco.run_seed(0, 1, 1, 2)
    assert all(p.stat().st_mtime_ns == t for p, t in before.items() if "alliance" in p.parts)


def test_the_same_seed_for_every_method_and_a_new_one_per_problem():
    assert coco.run_seed(0, 3, 2, 5) == coco.run_seed(0, 3, 2, 5)
    assert len({coco.run_seed(0, f, i, d) for f in (1, 2) for i in (1, 2) for d in (2, 3)}) == 8


def test_postprocess_refuses_a_method_whose_runs_have_different_configurations(tmp_path, capsys):
    argv = [
        "--out",
        str(tmp_path),
        "--methods",
        "alliance-adaptive",
        "--dimensions",
        "2",
        "--functions",
        "1,2",
        "--instances",
        "1",
        "--budget-multiplier",
        "5",
        "--workers",
        "1",
    ]
    assert coco.main(argv) == 0
    path = tmp_path / "done" / "alliance-adaptive" / "bbob-constrained_f002_i01_d02.json"
    record = json.loads(path.read_text())
    assert record["configuration"]["n_tribes"] == 7 and record["configuration"]["shape"] == "elite"
    original = dict(record["configuration"])
    record["configuration"] = {**record["configuration"], "shape": "fixed", "restart_below": None}  # older defaults
    path.write_text(json.dumps(record))
    capsys.readouterr()
    assert coco.main([*argv, "--postprocess", "--table-only"]) == 2
    err = capsys.readouterr().err
    assert "alliance-adaptive: its runs in 2-D were made with 2 configurations" in err
    assert "differing in restart_below, shape" in err and "ppinput" not in err
    record["configuration"] = {k: v for k, v in original.items() if k not in ("restart", "boundary")}
    path.write_text(json.dumps(record))  # recorded before these two settings existed: the same method
    assert coco.main([*argv, "--postprocess", "--table-only"]) == 0, "a setting added later is read at its old value"
    capsys.readouterr()
    del record["configuration"]  # a run recorded before configurations were kept is not checked
    path.write_text(json.dumps(record))
    assert coco.main([*argv, "--postprocess", "--table-only"]) == 0
    assert "1 runs were recorded before their configuration was kept" in capsys.readouterr().err


def test_postprocess_compares_configurations_within_a_dimension(tmp_path, capsys):
    """alliance-cma's number of tribes is 4 + 3 ln d: runs in 2-D and 3-D differ in it and are still one method."""
    argv = ["--out", str(tmp_path), "--methods", "alliance-cma", "--dimensions", "2,3", "--functions", "1"]
    argv += ["--instances", "1", "--budget-multiplier", "5", "--workers", "1"]
    assert coco.main(argv) == 0
    tribes = {
        d: json.loads((tmp_path / "done" / "alliance-cma" / f"bbob-constrained_f001_i01_d0{d}.json").read_text())[
            "configuration"
        ]["n_tribes"]
        for d in (2, 3)
    }
    assert tribes == {2: 6, 3: 7}
    capsys.readouterr()
    assert coco.main([*argv, "--postprocess", "--table-only"]) == 0, capsys.readouterr().err
