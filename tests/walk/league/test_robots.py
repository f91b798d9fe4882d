"""The league's robots as data: each description fits the model files the server ships, and its joint map makes the
gait generator's angles move each robot's feet the way they move nao_v1's."""

from __future__ import annotations

import dataclasses
import shutil

import mujoco
import numpy as np
import pytest

from alliance.errors import ConfigError, LeagueError
from alliance.walk.league import ROBOTS, robot_spec
from alliance.walk.league.install import model_digest
from alliance.walk.league.robots import LEG_ANGLES
from alliance.walk.robot import build_model

NAO_LEGS = [f"{side}_{j}" for side in ("left", "right") for j in LEG_ANGLES]
NAO_NAMES = dict(zip(LEG_ANGLES, ("hip_yawpitch", "hip_roll", "hip_pitch", "knee_pitch", "ankle_pitch", "ankle_roll")))


def foot_motion(model, torso, foot, joint, angle):
    """How the foot moves in the torso's frame when ``joint`` turns by ``angle``: (dx, dy, d-yaw, d-pitch, d-roll)."""
    data = mujoco.MjData(model)

    def pose():
        mujoco.mj_kinematics(model, data)
        t, f = model.body(torso).id, model.body(foot).id
        rotation = data.xmat[t].reshape(3, 3)
        position = rotation.T @ (data.xpos[f] - data.xpos[t])
        r = rotation.T @ data.xmat[f].reshape(3, 3)
        return np.array(
            [position[0], position[1], np.arctan2(r[1, 0], r[0, 0]), np.arcsin(-r[2, 0]), np.arctan2(r[2, 1], r[2, 2])]
        )

    before = pose()
    data.qpos[model.jnt_qposadr[model.joint(joint).id]] = angle
    return pose() - before


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_every_description_fits_the_models_the_server_ships(league, name):
    robot = robot_spec(name).resolve(league)
    assert len(set(robot.leg_index.tolist())) == 12
    assert len(robot.joints) == len(robot.perception_names) == len(robot.effector_names) >= 22
    assert all(e.endswith(("1", "2", "3", "4", "5", "6")) for e in robot.effector_names)
    assert (robot.torque_limits > 0).all()
    assert ((robot.hold >= robot.ranges[:, 0]) & (robot.hold <= robot.ranges[:, 1])).all()
    assert len(robot.digest) == 64 and robot.version.startswith(f"rcsssmj {league.version} {name} sha256:")
    assert len(robot_spec(name).reference_gait) == 9


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_the_joint_map_moves_the_feet_as_it_moves_nao_v1s(league, name):
    robot = robot_spec(name).resolve(league)
    spec = mujoco.MjSpec.from_file(str(robot.folder / "robot.xml"))
    model = spec.compile()
    feet = [b.name for b in spec.bodies if "foot" in b.name.lower() and b.name.lower().endswith("link")]
    assert len(feet) == 2
    nao = build_model()
    for k, angle in enumerate(LEG_ANGLES * 2):
        side = "left" if k < 6 else "right"
        foot = next(f for f in feet if side in f.lower())
        joint, sign = robot.spec.legs[k]
        theirs = foot_motion(model, "torso", foot, joint, 0.2 * sign)
        ours = foot_motion(nao, "torso", f"{side}_foot", f"{side}_{NAO_NAMES[angle]}", 0.2)
        # compare what each angle is for: the foot's yaw for the hip yaw, else where it goes and how it tilts
        axes = [2] if angle == "hip_yaw" else [0, 1, 3, 4]
        for axis in axes:
            if abs(ours[axis]) > 0.01:
                assert np.sign(theirs[axis]) == np.sign(ours[axis]), (name, joint, angle, axis, theirs, ours)


def test_the_digest_follows_every_byte_of_the_model(tmp_path, league):
    folder = tmp_path / "K1"
    shutil.copytree(league.robot_folder("K1"), folder)
    before = model_digest(folder, league.world_file)
    assert model_digest.__wrapped__(folder, league.world_file) == before
    xml = folder / "robot.xml"
    xml.write_bytes(xml.read_bytes().replace(b'mass="6.5"', b'mass="6.6"'))
    assert model_digest.__wrapped__(folder, league.world_file) != before


def test_a_description_that_does_not_fit_the_model_is_refused_naming_the_joint(league):
    spec = dataclasses.replace(robot_spec("K1"), legs=(("Left_Tail", 1), *robot_spec("K1").legs[1:]))
    with pytest.raises(LeagueError, match="Left_Tail"):
        spec.resolve(league)


def test_an_unknown_robot_is_refused_with_the_known_ones():
    with pytest.raises(ConfigError, match="expected one of K1, T1"):
        robot_spec("nao2")


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_every_joints_damping_is_stable_at_the_servers_step(league, name):
    # kd·h/I < 2 or the explicit 5 ms step makes the joint chatter and spend phantom energy: T1's ankles at kd = 8
    # (kd·h/I up to 3.7) doubled its walking energy; K1's arms at kd = 0.5 spent 19 kJ standing for 20 s
    robot = robot_spec(name).resolve(league)
    model = mujoco.MjSpec.from_file(str(robot.folder / "robot.xml")).compile()
    data = mujoco.MjData(model)
    for joint, angle in zip(robot.joints, robot.hold):
        data.qpos[model.jnt_qposadr[model.joint(joint).id]] = angle
    mujoco.mj_forward(model, data)
    inertia = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, inertia)
    dofs = [model.jnt_dofadr[model.joint(j).id] for j in robot.joints]
    ratio = robot.kd * 0.005 / inertia[dofs, dofs]
    assert ratio.max() < 1.5, dict(zip(robot.joints, ratio.round(2)))


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_a_robot_standing_still_spends_next_to_no_energy(league, name):
    from alliance.walk.league import LeagueTask

    episode = LeagueTask(name, duration=5.0, league="inprocess").episode([0.5] + [0.0] * 8)
    assert not episode.outcome.fell
    assert sum(episode.exact_energy) < 20.0  # 4 W: the arms rest against the body (K1: 9 J)
