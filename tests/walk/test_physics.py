"""The physics setting of the walking task (:mod:`alliance.walk.physics`): the default is the model of every
recorded run, byte for byte; the ``converged`` preset is the model research/physics_convergence.py measured,
its figures reproduced, and it is part of the problem's version; bad values are refused."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pickle
from pathlib import Path

import mujoco
import pytest
from record_unperturbed import outcome_record

from alliance.errors import ConfigError
from alliance.walk import (
    CONVERGED,
    DEFAULT_PHYSICS,
    PHYSICS_PRESETS,
    PROBLEM_VERSION,
    REFERENCE_GAIT,
    Physics,
    WalkTask,
    physics_preset,
)
from alliance.walk.perturb import DEFAULT
from alliance.walk.robot import build_model, build_xml
from alliance.walk.validate import validate

ROOT = Path(__file__).resolve().parents[2]
#: The MJCF of the default model, as it was before the physics was a setting (commit 46a2bb3).
DEFAULT_XML_SHA256 = "05f86121f65dc0af6f32f02bd86830f84a87a967b7ba95c7679344fad43f533e"
MEASURED = json.loads((ROOT / "docs/research/data/physics-convergence.json").read_text())
#: The converged preset's label in research/physics_convergence.py, and the finest physics it measured.
CONVERGED_SETTING = "integrator=euler,cone=elliptic,iterations=100,tolerance=1e-10"
FINEST = ("cone=elliptic,iterations=100,tolerance=1e-10", 0.25)


def _measured(gait: str, setting: str, step_ms: float) -> dict:
    return next(r for r in MEASURED["runs"] if (r["gait"], r["setting"], r["step_ms"]) == (gait, setting, step_ms))


def _gait(label: str) -> dict:
    return next(g for g in MEASURED["gait_list"] if g["label"] == label)


def test_the_default_physics_is_today_s_model_byte_for_byte():
    assert Physics("implicitfast", "pyramidal", 20, 1e-8) == DEFAULT_PHYSICS and DEFAULT_PHYSICS.version_tag == ""
    for xml in (build_xml(), build_xml(0.002, DEFAULT_PHYSICS)):
        assert hashlib.sha256(xml.encode()).hexdigest() == DEFAULT_XML_SHA256
    assert build_model() is build_model(0.002, DEFAULT_PHYSICS) is WalkTask().model
    opt = build_model().opt
    assert (opt.integrator, opt.cone, opt.iterations) == (mujoco.mjtIntegrator.mjINT_IMPLICITFAST, 0, 20)
    assert opt.tolerance == 1e-8


def test_the_default_physics_leaves_versions_and_episodes_as_they_were():
    assert WalkTask(physics="default") == WalkTask() == WalkTask(physics=DEFAULT_PHYSICS)
    assert WalkTask(physics="default").problem().version == PROBLEM_VERSION
    assert WalkTask(duration=3.0, physics="default").problem().version == WalkTask(duration=3.0).problem().version
    recorded = json.loads((Path(__file__).with_name("data") / "unperturbed_episodes.json").read_text())
    case = next(c for c in recorded["cases"] if c["name"] == "random-0-3s")
    task = WalkTask(**case["task"], physics=DEFAULT_PHYSICS)
    assert outcome_record(task.run(case["params"])) == case["outcome"]


def test_the_converged_preset_is_the_model_s_options_and_the_version():
    model = WalkTask(physics="converged").model
    assert model is build_model(0.002, CONVERGED) and model is not build_model()
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert (model.opt.iterations, model.opt.tolerance, model.opt.ls_iterations) == (100, 1e-10, 8)
    assert CONVERGED.check(model) and not DEFAULT_PHYSICS.check(model)
    xml = build_xml(0.002, CONVERGED)
    assert 'integrator="Euler" cone="elliptic" iterations="100" tolerance="1e-10"' in xml
    assert xml.replace(' tolerance="1e-10"', "").replace('"Euler" cone="elliptic" iterations="100"', "") == (
        build_xml().replace('"implicitfast" cone="pyramidal" iterations="20"', "")
    )
    version = WalkTask(physics=CONVERGED).problem(energy_limit=700.0).version
    assert version == (
        f"{PROBLEM_VERSION}/start=-9,-6;heading=0;target=9,6;duration=20;dt=0.002;physics=euler/elliptic/100/1e-10"
    )
    robust = WalkTask(physics=CONVERGED, balance=0.2).problem(episodes=2).version
    assert ";balance=0.2;physics=euler/elliptic/100/1e-10/robust:episodes=2;" in robust  # the scenario's, then
    assert robust.replace(";physics=euler/elliptic/100/1e-10", "") == WalkTask(balance=0.2).problem(episodes=2).version


@pytest.mark.parametrize("integrator", ["implicitfast", "euler", "rk4", "implicit"])
def test_every_integrator_and_cone_compiles_to_its_options(integrator):
    for cone in ("pyramidal", "elliptic"):
        physics = Physics(integrator, cone, 7, 1e-9)
        assert physics.check(build_model(0.004, physics))
        assert physics.version_tag == f";physics={integrator}/{cone}/7/1e-09"


def test_the_reference_gait_under_the_converged_preset_is_the_measured_episode():
    measured = _measured("reference", CONVERGED_SETTING, 2.0)
    outcome = WalkTask(physics="converged").run(REFERENCE_GAIT)
    assert outcome.fell is measured["fell"] is False
    assert outcome.speed == pytest.approx(measured["speed"], abs=1e-9)
    assert outcome.distance == pytest.approx(measured["distance"], abs=1e-9)
    assert outcome.energy == pytest.approx(measured["energy"], abs=1e-6)
    assert outcome.walk_direction == pytest.approx(measured["walk_direction"], abs=0.01)


def test_a_main_job_best_that_walks_only_under_today_s_physics_falls_under_the_converged_one():
    """alliance-b2000-s4-free, a best of the 10 main-job runs: it walks 20 s at 2 ms under today's physics, and
    falls at 2.28 s under the finest physics measured, at 2.24 s under the converged preset (its outcome is
    determinate: its jittered copies agree at the finest)."""
    label = "alliance-b2000-s4-free"
    gait = _gait(label)
    assert MEASURED["determinate"][label] is True
    assert _measured(label, "today", 2.0)["fell"] is False and _measured(label, *FINEST)["fell"] is True
    measured = _measured(label, CONVERGED_SETTING, 2.0)
    assert measured["fell"] is True and measured["fall_time"] == 2.24
    today = WalkTask(duration=4.0, reflexes=gait["gains"]).run(gait["params"])
    converged = WalkTask(duration=4.0, reflexes=gait["gains"], physics="converged").run(gait["params"])
    assert not today.fell
    assert converged.fell and converged.fall_time == measured["fall_time"]


def test_perturbed_episodes_and_validation_run_under_the_task_s_physics():
    task = WalkTask(duration=1.0, physics="converged")
    # every kind: friction, masses and motors rewritten on a working copy of the model, the step drawn
    for seed in (1, 2):
        a = task.episode(REFERENCE_GAIT, DEFAULT, seed=seed)
        assert a.distance == task.episode(REFERENCE_GAIT, DEFAULT, seed=seed).distance
        assert a.distance != WalkTask(duration=1.0).episode(REFERENCE_GAIT, DEFAULT, seed=seed).distance
    # the cached models are left as they were
    assert CONVERGED.check(task.model) and DEFAULT_PHYSICS.check(WalkTask().model)
    assert task.run(REFERENCE_GAIT).distance == WalkTask(duration=1.0, physics=CONVERGED).run(REFERENCE_GAIT).distance
    assert f";dt=0.002;physics={CONVERGED.label}/robust:episodes=2;" in task.problem(episodes=2).version
    report = validate(REFERENCE_GAIT, episodes=1, task=task, timesteps=(0.002, 0.001))
    assert report.summary(0.002).unperturbed.distance == task.run(REFERENCE_GAIT).distance
    one_ms = dataclasses.replace(task, timestep=0.001)
    assert (
        one_ms.physics is CONVERGED
        and report.summary(0.001).unperturbed.distance == one_ms.run(REFERENCE_GAIT).distance
    )


def test_a_task_with_a_physics_pickles_for_process_pools():
    task = WalkTask(duration=1.0, physics="converged")
    again = pickle.loads(pickle.dumps(task))
    assert again == task and again.physics == CONVERGED and again != WalkTask(duration=1.0)
    evaluator = pickle.loads(pickle.dumps(task.problem().function))
    assert evaluator(REFERENCE_GAIT).objective == task.run(REFERENCE_GAIT).distance
    robust = pickle.loads(pickle.dumps(task.problem(episodes=2).function))
    assert robust.task.physics == CONVERGED


def test_presets_by_name_and_an_unknown_name_names_the_known_ones():
    assert list(PHYSICS_PRESETS) == ["default", "converged"]
    assert physics_preset("converged") is CONVERGED and physics_preset(CONVERGED) is CONVERGED
    assert CONVERGED.name == "converged" and Physics(iterations=3).name is None
    with pytest.raises(ConfigError, match="unknown physics 'finest'; known: default, converged"):
        physics_preset("finest")
    with pytest.raises(ConfigError, match="known: default, converged"):
        WalkTask(physics="finest")


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"integrator": "Euler"}, "integrator must be one of implicitfast, euler, rk4, implicit"),
        ({"integrator": None}, "integrator must be one of"),
        ({"cone": "round"}, "cone must be one of pyramidal, elliptic"),
        ({"iterations": 0}, "iterations must be a whole number >= 1"),
        ({"iterations": 2.5}, "iterations must be a whole number >= 1"),
        ({"iterations": True}, "iterations must be a whole number >= 1"),
        ({"tolerance": 0.0}, "tolerance must be a positive number"),
        ({"tolerance": -1e-9}, "tolerance must be a positive number"),
        ({"tolerance": float("nan")}, "tolerance must be a positive number"),
        ({"tolerance": float("inf")}, "tolerance must be a positive number"),
        ({"tolerance": "1e-10"}, "tolerance must be a positive number"),
    ],
)
def test_bad_values_are_refused(changes, message):
    with pytest.raises(ConfigError, match=message):
        Physics(**changes)


def test_a_physics_must_be_a_physics():
    with pytest.raises(ConfigError, match="physics must be an alliance.walk.Physics"):
        build_model(0.002, ("euler", "elliptic"))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="unknown physics"):
        WalkTask(physics=("euler",))  # type: ignore[arg-type]
    with pytest.raises(dataclasses.FrozenInstanceError):
        CONVERGED.iterations = 5  # type: ignore[misc]


def test_the_model_a_task_runs_on_stays_its_model_however_many_are_compiled():
    """The episodes' per-thread data are made for the cached model: compiling more steps and physics than any
    cache size must not make ``task.model`` another object than the one ``task.run`` steps."""
    task = WalkTask(duration=1.0)
    model = task.model
    task.run(REFERENCE_GAIT)
    for iterations in range(1, 12):
        build_model(0.005, Physics(iterations=iterations))
    assert task.model is model
