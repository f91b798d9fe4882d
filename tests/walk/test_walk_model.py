"""The compiled robot model against the facts it was built from."""

import math

import mujoco
import numpy as np
import pytest

from alliance.errors import ConfigError
from alliance.walk import JOINT_NAMES, WalkTask, build_model
from alliance.walk.facts import joint_facts, load_facts
from alliance.walk.robot import ARMATURE, MOTOR_MAX_SPEED, MOTOR_MAX_TORQUE, build_xml

FACTS = load_facts()


@pytest.fixture(scope="module")
def model():
    return build_model()


def test_total_mass_matches_the_facts(model):
    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    assert model.body_subtreemass[torso] == pytest.approx(FACTS["total_mass"], abs=1e-3)
    assert sum(b["mass"] * (2 if b.get("side") else 1) for b in FACTS["bodies"]) == pytest.approx(4.607, abs=1e-3)


def test_every_body_has_its_mass(model):
    for body in FACTS["bodies"]:
        names = [f"{s}_{body['name']}" for s in ("left", "right")] if body.get("side") else [body["name"]]
        for name in names:
            bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            assert bid >= 0, name
            assert model.body_mass[bid] == pytest.approx(body["mass"], rel=1e-6), name


def test_22_hinges_with_the_facts_ranges_and_axes(model):
    assert model.nu == 22 and len(JOINT_NAMES) == 22
    for joint in joint_facts():
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint["name"])
        assert model.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_allclose(np.degrees(model.jnt_range[jid]), joint["range"], atol=1e-9, err_msg=joint["name"])
        axis = np.array(joint["axis"]) / np.linalg.norm(joint["axis"])
        np.testing.assert_allclose(model.jnt_axis[jid], axis, atol=1e-6, err_msg=joint["name"])
    # the hip yaw-pitch joints are at 45 degrees between sideways and vertical
    for side in ("left", "right"):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_hip_yawpitch")
        assert abs(model.jnt_axis[jid][2]) == pytest.approx(math.sqrt(0.5), abs=1e-4)


def test_motor_limits(model):
    assert MOTOR_MAX_TORQUE == FACTS["motor"]["max_torque"] == 10.0
    assert pytest.approx(6.1395) == MOTOR_MAX_SPEED
    for a in range(model.nu):
        np.testing.assert_allclose(model.actuator_forcerange[a], (-10.0, 10.0))
        np.testing.assert_allclose(model.actuator_ctrlrange[a], (-MOTOR_MAX_SPEED, MOTOR_MAX_SPEED))
        assert model.actuator_forcelimited[a] and model.actuator_ctrllimited[a]
        # actuator a drives joint a, in JOINT_NAMES order
        joint = model.actuator_trnid[a][0]
        assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, joint) == JOINT_NAMES[a]
    assert np.all(model.dof_armature[6:] == ARMATURE)


def test_parts_collide_only_with_the_ground(model):
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    robot = [g for g in range(model.ngeom) if g != floor]
    for a in robot:
        for b in robot:
            assert not (model.geom_contype[a] & model.geom_conaffinity[b]), (a, b)
        assert model.geom_contype[a] & model.geom_conaffinity[floor]


def test_control_period_is_a_whole_multiple_of_the_step(model):
    assert model.opt.timestep <= 0.005
    n = 0.02 / model.opt.timestep
    assert n == pytest.approx(round(n))
    with pytest.raises(ConfigError, match="whole multiple"):
        build_xml(0.003)
    with pytest.raises(ConfigError, match="0.005"):
        WalkTask(timestep=0.01)


def test_the_robot_stands_still_at_the_nominal_pose():
    outcome = WalkTask(duration=5.0).run([0.5] + [0.0] * 8)
    assert not outcome.fell
    drift = np.hypot(*(outcome.trajectory[-1, :2] - outcome.trajectory[0, :2]))
    assert drift < 0.01
    assert outcome.energy < 1.0
