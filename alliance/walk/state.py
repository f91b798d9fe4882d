r"""Named views of the biped's state: where it stands and faces, how high and upright its torso is, its joints.

In the manner of dm_control's ``Physics`` accessors (``torso_height()``, ``torso_upright()``), and unlike index
slices into ``qpos`` scattered through the code: :class:`BipedState` finds the addresses of the torso's free
joint, the 22 hinge joints and their motors in the model once, keeps NumPy views into one ``MjData`` (no copy:
they follow the simulation), and names what is read from them.

The torso's free joint holds its position p = (x, y, z) and the unit quaternion q = (q_w, q_x, q_y, q_z) of
its orientation. With R(q) the rotation matrix::

    heading      θ = atan2(2(q_w·q_z + q_x·q_y), 1 − 2(q_y² + q_z²))     = atan2(R₁₀, R₀₀)
    uprightness  u = 1 − 2(q_x² + q_y²)                                 = R₂₂ = cos(tilt)

θ is the direction of the torso's forward axis (its x axis) projected on the ground, 0 along +x,
counter-clockwise positive; u is the vertical component of the torso's up axis (1 upright, 0 lying, −1 upside
down). An upright torso at heading θ has q = (cos θ/2, 0, 0, sin θ/2).

Everything is read from ``qpos``/``qvel``, the state after the last physics step. (``MjData.xpos`` and
``xmat``, which dm_control reads, are computed by ``mj_step`` *before* it integrates, so after a step they
describe the previous state.)

Example:
    >>> import mujoco
    >>> from alliance.walk.robot import build_model
    >>> model = build_model()
    >>> state = BipedState(model, mujoco.MjData(model))
    >>> state.place(1.0, 2.0, 0.35, math.pi / 2)
    >>> x, y, heading = state.ground_pose()
    >>> (x, y, round(math.degrees(heading), 6), state.torso_height(), state.uprightness())
    (1.0, 2.0, 90.0, 0.35, 1.0)
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from alliance.errors import ConfigError
from alliance.walk.robot import JOINT_NAMES

__all__ = ["BipedState", "heading_of", "upright_quaternion", "uprightness_of"]

_atan2 = math.atan2


def heading_of(qw: float, qx: float, qy: float, qz: float) -> float:
    """Heading of a body with orientation quaternion (qw, qx, qy, qz): its forward axis on the ground, rad.

    Example:
        >>> round(math.degrees(heading_of(*upright_quaternion(math.radians(30.0)))), 9)
        30.0
    """
    return _atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def uprightness_of(qx: float, qy: float) -> float:
    """Vertical component of a body's up axis (cosine of its tilt) from its quaternion's x and y parts."""
    return 1.0 - 2.0 * (qx * qx + qy * qy)


def upright_quaternion(heading: float) -> tuple[float, float, float, float]:
    """The quaternion (w, x, y, z) of an upright body turned by ``heading`` (rad) about the vertical."""
    half = heading / 2
    return (math.cos(half), 0.0, 0.0, math.sin(half))


class BipedState:
    """Named views of the robot's state in one ``MjData`` (built once; reading them allocates little).

    Args:
        model: A compiled model ``nao_v1`` (:func:`alliance.walk.robot.build_model`, or a copy of it).
        data: An ``MjData`` of that model (or of a model of the same structure).

    Raises:
        ConfigError: If the model has not the free joint ``root``, the 22 hinge joints in
            :data:`~alliance.walk.robot.JOINT_NAMES` order with one motor each in the same order.

    Attributes:
        model: The model the addresses were found in.
        data: The ``MjData`` the views look into.
        torso_position: View of the torso's position (x, y, z), m, world frame (``qpos`` of the free joint).
        torso_quaternion: View of the torso's orientation quaternion (w, x, y, z).
        torso_velocity: View of the torso's velocity: linear (world frame), m/s, then angular (torso
            frame), rad/s (``qvel`` of the free joint).
        joint_angles: View of the 22 joint angles, rad, :data:`~alliance.walk.robot.JOINT_NAMES` order.
        joint_speeds: View of the 22 joint speeds, rad/s, same order.
        motor_torques: View of the 22 motor torques applied in the last step, N·m, same order.
        motor_commands: View of the 22 motor controls (commanded joint speeds), rad/s, same order.
        torso_force: View of the external force and torque applied at the torso's centre of mass,
            (fx, fy, fz, tx, ty, tz), N and N·m, world frame (``MjData.xfrc_applied``; zero unless pushed).
        torso_id: Id of the torso body in the model.
        joint_ranges: Range of each joint, rad, shape (22, 2) (a copy, read once).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "root")
        if root < 0 or model.jnt_type[root] != mujoco.mjtJoint.mjJNT_FREE:
            raise ConfigError("expected the robot model nao_v1, whose torso has a free joint named 'root'")
        joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in JOINT_NAMES]
        qpos = [int(model.jnt_qposadr[j]) for j in joints]
        dofs = [int(model.jnt_dofadr[j]) for j in joints]
        # one contiguous block each, so that the views are slices (views), never fancy-indexed copies
        if (
            min(joints) < 0
            or qpos != list(range(qpos[0], qpos[0] + len(joints)))
            or dofs != list(range(dofs[0], dofs[0] + len(joints)))
        ):
            raise ConfigError(f"expected the 22 hinge joints {JOINT_NAMES[0]}..{JOINT_NAMES[-1]} in one block")
        if model.nu != len(joints) or list(model.actuator_trnid[:, 0]) != joints:
            raise ConfigError("expected one motor per joint, in the joints' order")
        r, d = int(model.jnt_qposadr[root]), int(model.jnt_dofadr[root])
        self.model = model
        self.data = data
        self._root = data.qpos[r : r + 7]
        self.torso_position = data.qpos[r : r + 3]
        self.torso_quaternion = data.qpos[r + 3 : r + 7]
        self.torso_velocity = data.qvel[d : d + 6]
        self.joint_angles = data.qpos[qpos[0] : qpos[0] + len(joints)]
        self.joint_speeds = data.qvel[dofs[0] : dofs[0] + len(joints)]
        self.motor_torques = data.actuator_force
        self.motor_commands = data.ctrl
        self.torso_id = int(model.jnt_bodyid[root])
        self.torso_force = data.xfrc_applied[self.torso_id]
        self._feet = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) for name in ("left_foot", "right_foot")]
        self.joint_ranges = np.array(model.jnt_range[joints])

    def ground_position(self) -> tuple[float, float]:
        """The torso's position projected on the ground (x, y), m."""
        x, y, _ = self.torso_position.tolist()
        return x, y

    def heading(self) -> float:
        """The torso's heading, rad (see :func:`heading_of`)."""
        return heading_of(*self.torso_quaternion.tolist())

    def ground_pose(self) -> tuple[float, float, float]:
        """The torso's position on the ground and heading ``(x, y, θ)``, m and rad (one read of ``qpos``)."""
        x, y, _, qw, qx, qy, qz = self._root.tolist()
        return x, y, heading_of(qw, qx, qy, qz)

    def forward_speed(self, heading: float) -> float:
        """The torso's horizontal speed along ``heading`` (rad; the torso's own, from :meth:`ground_pose`), m/s:
        v = ẋ·cos θ + ẏ·sin θ, positive when it moves the way it faces."""
        vx, vy = self.torso_velocity.item(0), self.torso_velocity.item(1)
        return vx * math.cos(heading) + vy * math.sin(heading)

    def sideways_speed(self, heading: float) -> float:
        """The torso's horizontal speed across ``heading`` (rad), m/s: u = −ẋ·sin θ + ẏ·cos θ, positive when it
        moves to its left."""
        vx, vy = self.torso_velocity.item(0), self.torso_velocity.item(1)
        return vy * math.cos(heading) - vx * math.sin(heading)

    def torso_height(self) -> float:
        """Height of the torso's centre above the ground, m (0.372 m at the start, about 0.36 m standing)."""
        return self._root.item(2)

    def uprightness(self) -> float:
        """Cosine of the torso's tilt from upright: 1 upright, 0 lying (see :func:`uprightness_of`)."""
        return uprightness_of(self._root.item(4), self._root.item(5))

    def place(self, x: float, y: float, z: float, heading: float) -> None:
        """Put the torso upright at ``(x, y, z)``, m, facing ``heading``, rad (writes ``qpos`` only)."""
        self.torso_position[:] = (x, y, z)
        self.torso_quaternion[:] = upright_quaternion(heading)

    def lowest_sole(self) -> float:
        """Height of the lowest corner of either foot's sole, m (reads the kinematics: after
        ``mj_kinematics`` or ``mj_forward``).

        A foot is a box with half-sizes (a, b, c) and rotation R; its lowest corner lies
        ``|R₂₀|·a + |R₂₁|·b + |R₂₂|·c`` below its centre. That sum is computed in Python floats, left to
        right, and not by NumPy's ``@``: ``@`` hands it to the BLAS, whose kernel is chosen at run time
        for the CPU and rounds the sum differently from one CPU to the next (OpenBLAS's AVX-512 kernel
        against its AVX2 one), and the start height this gives decides how some perturbed episodes end.
        """
        model, data = self.model, self.data
        heights = []
        for gid in self._feet:
            a, b, c = model.geom_size[gid].tolist()
            _, _, z = data.geom_xpos[gid].tolist()
            r20, r21, r22 = data.geom_xmat[gid][6:9].tolist()
            heights.append(z - (abs(r20) * a + abs(r21) * b + abs(r22) * c))
        return min(heights)
