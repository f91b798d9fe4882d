"""The ``alliance walk`` command."""

import json

import pytest

from alliance.cli import main
from alliance.cli.gaits import load_params_file
from alliance.walk import PARAMETER_NAMES, REFERENCE_GAIT


def test_walk_prints_the_outcome(capsys):
    assert main(["walk", "--preset", "reference", "--duration", "1"]) == 0
    out = capsys.readouterr().out
    for word in ("distance to target", "speed", "energy", "fell:"):
        assert word in out


def test_walk_says_which_way_the_gait_walks_relative_to_where_it_faces(capsys):
    assert main(["walk", "--preset", "reference", "--duration", "4"]) == 0
    assert "(forwards)" in next(line for line in capsys.readouterr().out.splitlines() if line.startswith("walked:"))
    assert main(["walk", "--preset", "balanced", "--duration", "4", "--json"]) == 0
    assert 60.0 <= json.loads(capsys.readouterr().out)["walk_direction"] <= 120.0  # the fast family sidesteps


def test_walk_json_and_plot(tmp_path, capsys):
    png = tmp_path / "walk.png"
    params = [str(v) for v in REFERENCE_GAIT]
    assert (
        main(["walk", "--params", *params, "--target", "-4", "-6", "--duration", "1", "--json", "--plot", str(png)])
        == 0
    )
    out = capsys.readouterr().out
    data = json.loads(out[: out.rindex("}") + 1])
    assert set(data) >= {"distance", "speed", "energy", "joint_energy", "fell", "fall_time", "params", "version"}
    assert png.stat().st_size > 1000


@pytest.mark.parametrize(
    "content",
    [
        list(REFERENCE_GAIT),
        {"params": list(REFERENCE_GAIT)},
        {"params": dict(zip(PARAMETER_NAMES, REFERENCE_GAIT)), "objective": 12.0},
    ],
    ids=["list", "object-list", "object-mapping"],
)
def test_params_file_shapes(tmp_path, content):
    path = tmp_path / "p.json"
    path.write_text(json.dumps(content))
    assert load_params_file(str(path)) == list(REFERENCE_GAIT)


def test_bad_input_is_a_one_line_error(tmp_path, capsys):
    assert main(["walk", "--params", "2", "0", "0", "0", "0", "0", "0", "0", "0"]) == 2
    assert "period must be in [0, 1]" in capsys.readouterr().err
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"params": {"period": 0.5}}))
    assert main(["walk", "--params-file", str(path)]) == 2
    assert "missing" in capsys.readouterr().err
    assert main(["walk", "--params-file", str(tmp_path / "nope.json")]) == 2
    assert main(["walk", "--timestep", "0.003", "--duration", "1"]) == 2
    assert "whole multiple" in capsys.readouterr().err


@pytest.mark.parametrize(
    "command", [["walk"], ["validate", "--held-out", "1", "--timesteps", "0.002", "--workers", "0"]]
)
def test_a_parameters_file_is_read_once_for_its_gait_and_its_gains(command, tmp_path, monkeypatch, capsys):
    import alliance.cli.gaits as walk_cli

    path = tmp_path / "gait.json"
    path.write_text(json.dumps({"params": list(REFERENCE_GAIT), "balance": 0.2, "side_step": 0.3}))
    reads = []
    read = walk_cli._read_json
    monkeypatch.setattr(walk_cli, "_read_json", lambda p: reads.append(p) or read(p))
    assert main([*command, "--params-file", str(path), "--duration", "1", "--json"]) == 0
    assert reads == [str(path)]
    out = json.loads(capsys.readouterr().out)
    gains = out["scenario"] if command[0] == "validate" else out
    assert (gains["balance"], gains["side_balance"], gains["side_step"]) == (0.2, 0.0, 0.3)
