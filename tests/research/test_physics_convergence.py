"""``research/physics_convergence.py``: its episodes are the task's under the settings it names, the model is put
back after each, and its tables and JSON count the agreement with the reference."""

import json
import sys
from pathlib import Path

import mujoco
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "research"))

import physics_convergence as pc

from alliance.walk import PARAMETER_BOUNDS, REFERENCE_GAIT, WalkTask, named_gait
from alliance.walk.robot import build_model


def test_today_s_setting_is_the_task_s_model():
    assert pc.Setting.of(build_model(0.002)) == pc.Setting()
    assert pc.Setting.of(build_model(0.001)) == pc.Setting()


def test_a_setting_parses_and_names_only_what_it_changes():
    setting = pc.Setting.parse("cone=elliptic, iterations=100,tolerance=1e-10")
    assert (setting.cone, setting.iterations, setting.tolerance) == ("elliptic", 100, 1e-10)
    assert setting.label == "cone=elliptic,iterations=100,tolerance=1e-10"
    assert pc.parse_plan("motor=physics@2,0.25", (1.0,)) == (pc.Setting(motor="physics"), (2.0, 0.25))
    assert pc.parse_plan("today", (1.0,)) == (pc.Setting(), (1.0,))
    for bad in ("cone=round", "iterations=many", "speed=2", "dmin=0.99,dmax=0.9", "timeconst=-1"):
        with pytest.raises(ValueError):
            pc.Setting.parse(bad)


def test_a_setting_is_applied_for_its_episode_and_the_model_put_back():
    task = WalkTask(duration=1.0)
    before = task.run(REFERENCE_GAIT)
    model = task.model
    solref = model.geom_solref.copy()
    with pc.Setting.parse("integrator=euler,cone=elliptic,timeconst=0.01,dmin=0.95").applied(model):
        assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
        assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        assert (model.geom_solref[:, 0] == 0.01).all() and (model.geom_solimp[:, 0] == 0.95).all()
        changed = task.run(REFERENCE_GAIT)
    assert changed.distance != before.distance
    assert pc.Setting.of(model) == pc.Setting() and (model.geom_solref == solref).all()
    assert task.run(REFERENCE_GAIT).distance == before.distance


def test_the_motor_loop_s_callback_recovers_the_gait_s_targets():
    """Held, the callback's position loop is today's episode bit for bit: it recovers q* from the controller's
    commands exactly; run every physics step, it changes the episode."""
    task = WalkTask(duration=1.0)
    today = task.run(REFERENCE_GAIT)
    for hold in (True, False):
        loop = pc.PhysicsRateLoop(hold=hold)
        mujoco.set_mjcb_control(loop)
        try:
            outcome = task.run(REFERENCE_GAIT, on_step=loop.tick)
        finally:
            mujoco.set_mjcb_control(None)
        assert (outcome.distance == today.distance) is hold
        assert (outcome.energy == today.energy) is hold


def test_the_tool_measures_the_gaits_and_counts_their_agreement(tmp_path, capsys):
    out, md = tmp_path / "convergence.json", tmp_path / "convergence.md"
    argv = ["--gaits", "reference", "stepping", "--duration", "1", "--steps", "2,1", "--json", str(out)]
    argv += ["--reference", "cone=elliptic@0.5", "--settings", "motor=physics@2", "--write", str(md), "--jitter", "1"]
    assert pc.main(argv) == 0
    printed = capsys.readouterr().out
    assert printed == md.read_text()
    saved = json.loads(out.read_text())
    assert saved["machine"].endswith(f"MuJoCo {mujoco.__version__}") and saved["reference"] == "cone=elliptic@0.5"
    assert [g["label"] for g in saved["gait_list"]] == ["reference", "stepping"]
    assert saved["gait_list"][1]["gains"] == dict(named_gait("stepping").gains)
    runs = {(r["gait"], r["setting"], r["step_ms"]): r for r in saved["runs"]}
    assert len(runs) == 2 * (1 + 2 + 1) + 2  # the reference, today at 2 steps, the setting; a jittered copy each
    copy = runs[("stepping ~1", "cone=elliptic", 0.5)]
    assert copy["distance"] != runs[("stepping", "cone=elliptic", 0.5)]["distance"]
    ref = {g: runs[(g, "cone=elliptic", 0.5)] for g in ("reference", "stepping")}
    fixed = {g: pc.agrees(runs[(f"{g} ~1", "cone=elliptic", 0.5)], ref[g], 0.05) for g in ref}
    assert saved["determinate"] == fixed
    stepping = named_gait("stepping")
    direct = WalkTask(duration=1.0, timestep=0.001, reflexes=stepping.gains).run(stepping.params)
    row = runs[("stepping", "today", 1.0)]
    assert row["distance"] == round(direct.distance, 9) and row["energy"] == round(direct.energy, 6)
    assert row["fell"] == direct.fell and row["walk_direction"] == round(direct.walk_direction, 2)
    summary = {(s["setting"], s["step_ms"]): s for s in saved["summary"]}
    assert list(summary) == [("today", 2.0), ("today", 1.0), ("motor=physics", 2.0), ("cone=elliptic", 0.5)]
    assert summary[("cone=elliptic", 0.5)]["agree"] == 2
    for (setting, step), s in summary.items():
        agree = sum(
            runs[(g, setting, step)]["fell"] == runs[(g, "cone=elliptic", 0.5)]["fell"]
            and abs(runs[(g, setting, step)]["speed"] - runs[(g, "cone=elliptic", 0.5)]["speed"]) <= 0.05
            for g in ("reference", "stepping")
        )
        assert s["agree"] == agree and s["gaits"] == 2 and s["determinate"] == sum(fixed.values())
    assert summary[("today", 2.0)]["cpu_ratio"] == pytest.approx(1.0)
    assert summary[("today", 2.0)]["own_finest_ms"] == 1.0 and summary[("today", 1.0)]["own_finest_ms"] is None
    assert "| reference | " in printed and "| motor=physics | 2 ms | " in printed

    assert pc.load_gaits([str(out)]) == pc.load_gaits(["reference", "stepping"])  # its JSON gives its gaits again

    # resumed, it runs nothing again: the episodes, CPU times included, are those saved
    assert pc.main([*argv, "--resume"]) == 0
    assert json.loads(out.read_text())["runs"] == saved["runs"]


def test_a_jittered_copy_is_within_its_scale_and_the_bounds():
    gait = pc.load_gaits(["reference"])[0]
    copies = [pc.jittered(gait, j, 1e-6) for j in (1, 2)]
    assert copies[0] == pc.jittered(gait, 1, 1e-6) and copies[0].params != copies[1].params
    for copy in copies:
        assert copy.gains == gait.gains and copy.label.startswith("reference ~")
        assert all(abs(a - b) <= 1e-6 * abs(b) for a, b in zip(copy.params, gait.params))
    edge = pc.GaitEntry("edge", "test", tuple(high for _, high in PARAMETER_BOUNDS), {})
    assert all(v <= high for v, (_, high) in zip(pc.jittered(edge, 1, 0.1).params, PARAMETER_BOUNDS))


def test_gait_files_of_both_kinds_are_read_with_their_gains(tmp_path):
    one = tmp_path / "best.json"
    names = ("period", "amp_up", "amp_forward", "amp_side", "amp_turn", "amp_lean")
    names += ("bend_velocity", "bend_acceleration", "ema")
    one.write_text(json.dumps({"run": "run-s3", "params": dict(zip(names, REFERENCE_GAIT)), "balance": 0.2}))
    many = tmp_path / "gaits.json"
    many.write_text(
        json.dumps({"a": {"params": list(REFERENCE_GAIT), "balance": 0.0}, "b": {"params": list(REFERENCE_GAIT)}})
    )
    gaits = pc.load_gaits([str(one), str(many), "stand"])
    assert [(g.label, g.gains) for g in gaits] == [("run-s3", {"balance": 0.2}), ("a", {}), ("b", {}), ("stand", {})]
    assert all(g.params == tuple(REFERENCE_GAIT) for g in gaits[:3])
    stand = WalkTask(duration=1.0).run(gaits[3].params)
    assert not stand.fell and abs(stand.speed) < 1e-3  # the reference gait with ema 0 stands


@pytest.mark.parametrize(
    "argv",
    [["--settings", "cone=round"], ["--steps", "2,x"], ["--reference", "today@1,2"], ["--gaits", "no-such-gait"]],
)
def test_bad_values_are_one_line_and_exit_2(argv, tmp_path, capsys):
    out = tmp_path / "x.json"
    assert pc.main([*argv, "--duration", "1", "--json", str(out)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1 and not out.exists()
