"""``research/league_reference.py`` and ``research/league_measure.py`` end to end on tiny budgets (the league's
server installed; skipped without one)."""

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "research"))

import league_measure
import league_reference


def test_the_reference_search_writes_both_stages(tmp_path, league_on_path, capsys):
    out = tmp_path / "reference.json"
    league_reference.main(["K1", "--budgets", "2", "2", "--workers", "1", "--write", str(out)])
    stages = json.loads(out.read_text())["K1"]
    assert stages["stage1"]["budget"] == 2 and stages["stage2"]["starts"] == [
        list(s) for s in league_reference.TRAINING
    ]
    assert set(stages["stage2"]["params"]) == set(stages["stage1"]["params"])
    assert len(capsys.readouterr().out.splitlines()) == 2


def test_the_measurements_cover_every_gait(tmp_path, league_on_path, capsys):
    out = tmp_path / "measure.json"
    league_measure.main(["K1", "--gaits", "1", "--out", str(out)])
    data = json.loads(out.read_text())["K1"]
    assert data["summary"]["gaits"] == 2 and len(data["rows"]) == 2  # the reference gait and one more
    row = data["rows"][0]
    assert {"first", "again", "fresh", "inprocess", "exact_energy"} <= set(row)
