"""The named state accessors agree with the raw qpos/qvel slices they replace; the energies reach the records."""

import json
import math

import mujoco
import numpy as np
import pytest

from alliance.errors import ConfigError
from alliance.walk import JOINT_NAMES, REFERENCE_GAIT, BipedState, WalkTask, build_model
from alliance.walk.task import _data_for


def _raw(data):
    """What the episode read before the accessors: slices of qpos and the formulas written out."""
    x, y, z, qw, qx, qy, qz = data.qpos[:7].tolist()
    heading = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return x, y, z, heading, 1.0 - 2.0 * (qx * qx + qy * qy)


@pytest.fixture()
def walking():
    """A fresh MjData half a second into the reference gait, tilted and turned a little."""
    model = build_model()
    data = mujoco.MjData(model)
    task = WalkTask(heading=20.0)
    task.initial_state(model, data)
    rng = np.random.default_rng(1)
    for _ in range(25):
        data.ctrl[:] = rng.uniform(-3, 3, model.nu)
        mujoco.mj_step(model, data, nstep=10)
    return model, data


def test_accessors_agree_with_the_raw_slices(walking):
    model, data = walking
    state = BipedState(model, data)
    x, y, z, heading, up = _raw(data)
    assert state.ground_pose() == (x, y, heading)
    assert state.ground_position() == (x, y)
    assert state.heading() == heading
    assert state.torso_height() == z
    assert state.uprightness() == up
    # views, not copies: they share the MjData's memory and follow it
    for view, raw in [
        (state.torso_position, data.qpos[:3]),
        (state.torso_quaternion, data.qpos[3:7]),
        (state.torso_velocity, data.qvel[:6]),
        (state.joint_angles, data.qpos[7:]),
        (state.joint_speeds, data.qvel[6:]),
        (state.motor_torques, data.actuator_force),
        (state.motor_commands, data.ctrl),
    ]:
        assert np.shares_memory(view, raw) and np.array_equal(view, raw)
    data.qpos[7] += 0.1
    assert state.joint_angles[0] == data.qpos[7]
    np.testing.assert_array_equal(state.joint_ranges, model.jnt_range[1:])
    np.testing.assert_array_equal(state.torso_force, data.xfrc_applied[model.body("torso").id])


def test_heading_and_uprightness_are_the_torso_frame(walking):
    """The formulas against MuJoCo's own rotation matrix of the torso (after mj_forward on the same state)."""
    model, data = walking
    mujoco.mj_forward(model, data)
    state = BipedState(model, data)
    xmat = data.xmat[state.torso_id].reshape(3, 3)
    assert state.heading() == pytest.approx(math.atan2(xmat[1, 0], xmat[0, 0]), abs=1e-12)
    assert state.uprightness() == pytest.approx(xmat[2, 2], abs=1e-12)
    assert 0.0 < abs(state.heading() - math.radians(20.0)) < 0.5 and 0.5 < state.uprightness() < 1.0


@pytest.mark.parametrize("degrees", [0.0, 30.0, -90.0, 179.0, -179.0])
def test_a_placed_torso_is_where_mujoco_puts_it(degrees):
    """``place`` writes qpos; MuJoCo's own kinematics of that qpos put the torso there, upright, facing
    ``degrees``, and the accessors read the same pose back."""
    model = build_model()
    data = mujoco.MjData(model)
    state = BipedState(model, data)
    state.place(1.5, -2.0, 0.3, math.radians(degrees))
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.xpos[state.torso_id], (1.5, -2.0, 0.3), atol=1e-12)
    xmat = data.xmat[state.torso_id].reshape(3, 3)
    theta = math.radians(degrees)
    np.testing.assert_allclose(xmat[:, 0], (math.cos(theta), math.sin(theta), 0.0), atol=1e-12)  # forward axis
    np.testing.assert_allclose(xmat[:, 2], (0.0, 0.0, 1.0), atol=1e-12)  # up axis
    assert state.ground_position() == (1.5, -2.0) and state.torso_height() == 0.3
    assert math.degrees(state.heading()) == pytest.approx(degrees, abs=1e-9)
    assert state.uprightness() == 1.0


def test_the_episode_reads_what_the_slices_read():
    """Every trajectory row is the raw-slice reading of the state after that control step."""
    readings = []
    outcome = WalkTask(duration=1.0).run(REFERENCE_GAIT, on_step=lambda m, d: readings.append(_raw(d)))
    assert len(readings) == len(outcome.trajectory) - 1 == 50
    np.testing.assert_array_equal(outcome.trajectory[1:], [(x, y, h) for x, y, _, h, _ in readings])


def test_the_start_pose_through_the_accessors():
    task = WalkTask(start=(1.0, 2.0), heading=45.0)
    model, data = _data_for(task.timestep)
    task.initial_state(model, data)
    state = BipedState(model, data)
    x, y, heading = state.ground_pose()
    assert (x, y) == (1.0, 2.0) and heading == pytest.approx(math.radians(45.0), abs=1e-15)
    assert state.lowest_sole() == pytest.approx(0.005, abs=1e-9)
    assert state.torso_height() == pytest.approx(0.372, abs=0.002)  # 5 mm above standing height


def test_a_model_of_another_robot_is_refused():
    xml = "<mujoco><worldbody><body><joint/><geom size='1'/></body></worldbody></mujoco>"
    model = mujoco.MjModel.from_xml_string(xml)
    with pytest.raises(ConfigError, match="free joint named 'root'"):
        BipedState(model, mujoco.MjData(model))


def test_per_joint_energies_are_in_the_evaluation_info():
    task = WalkTask(duration=1.0)
    e = task.problem(energy_limit=100.0).evaluate(np.array(REFERENCE_GAIT))
    o = task.run(REFERENCE_GAIT)
    energies = e.info["joint_energy"]
    assert list(energies) == list(JOINT_NAMES)
    assert tuple(energies.values()) == o.joint_energy
    assert sum(energies.values()) == pytest.approx(e.info["energy"], rel=1e-12)
    assert json.loads(json.dumps(e.info)) == e.info  # what the records store
