r"""The agent: the paper's gait generator and fixed controller driving a league robot through PD commands.

Every control step (20 ms, one server cycle) the agent reads a perception (torso position and orientation, every
joint's angle and speed) and answers with one effector command per joint. With the torso at (x, y), heading θ and
the joints at q, ω:

1. the walking commands towards the target (:func:`alliance.walk.controller.walking_commands`);
2. the gait generator's 12 leg angles (:class:`alliance.walk.gait.Gait`, on the robot's own nominal pose and with
   no yaw-pitch coupling: these robots have a hip yaw about the vertical), mapped onto the robot's leg joints with
   their signs; every other joint is held at its pose (:mod:`.robots`); targets clipped to the joint ranges;
3. the command ``(effector q* 0 kp kd 0)`` for every joint whose target changed (degrees, 4 decimals; the server
   keeps a joint's last command, and its actuators apply τ = clip(kp·(q* − q) − kd·ω, ±τ_max)).

**Energy** is the paper's Σ|τ·ω|·Δt with the torque of that PD law, evaluated at the perceived states and clipped
as the server clips it. Over the cycle from perception k to k + 1, the targets in force are those answering
perception k − 1 (in the server's sync mode an answer is applied one cycle after the perception it answers), and the
power is taken as the mean of its two ends (the trapezoid rule):

    P_j(q*, p) = |clip(kp_j·(q*_j − q_j) − kd_j·ω_j, ±τ_max,j) · ω_j|
    E = Σ_k Σ_j ½·(P_j(q*_{k−1}, p_k) + P_j(q*_{k−1}, p_{k+1}))·Δ,   Δ = 0.02 s

The server integrates 4 steps of 5 ms per cycle, and τ changes within a cycle; the in-process path
(:mod:`.episode`) measures MuJoCo's exact actuator power as well, and docs/league.md publishes the difference.

**Heading and uprightness** from the torso's quaternion (w, x, y, z): θ = atan2(2(wz + xy), 1 − 2(y² + z²)) and
u = 1 − 2(x² + y²) (the cosine of the tilt).

Example:
    >>> msg = b"(time (now 1.5))(pos (n torso_pos) (p -9.0 -6.0 0.52))(quat (n torso_quat) (q 1.0 0.0 0.0 0.0))"
    >>> msg += b"(HJ (n q_a)(ax 10.0)(vx -2.0))(HJ (n q_b)(ax 0.0)(vx 0.0))"
    >>> p = parse_perception(msg, ("q_a", "q_b"))
    >>> p.time, p.position, round(float(p.angles[0]), 4)
    (1.5, (-9.0, -6.0, 0.52), 0.1745)
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from alliance.errors import LeagueError
from alliance.walk.controller import walking_commands
from alliance.walk.gait import _LEG_SLICE, CONTROL_PERIOD, Gait
from alliance.walk.league.robots import Robot

__all__ = ["LeagueController", "Perception", "effector_message", "parse_perception"]

_NUMBER = rb"(-?[0-9.]+(?:[eE][-+]?[0-9]+)?)"
_TIME = re.compile(rb"\(time \(now " + _NUMBER + rb"\)\)")
_POS = re.compile(rb"\(pos \(n torso_pos\) \(p " + rb" ".join([_NUMBER] * 3) + rb"\)\)")
_QUAT = re.compile(rb"\(quat \(n torso_quat\) \(q " + rb" ".join([_NUMBER] * 4) + rb"\)\)")
_JOINT = re.compile(rb"\(HJ \(n ([A-Za-z0-9_]+)\)\(ax " + _NUMBER + rb"\)\(vx " + _NUMBER + rb"\)\)")
_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Perception:
    """What the agent reads each cycle.

    Attributes:
        time: The server's time, s.
        position: Torso (x, y, z), m.
        quaternion: Torso orientation (w, x, y, z).
        angles: Joint angles, rad, in the robot's joint order.
        speeds: Joint speeds, rad/s, in the same order.
    """

    time: float
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    angles: np.ndarray
    speeds: np.ndarray

    @property
    def heading(self) -> float:
        """The torso's heading on the ground, rad (module docstring)."""
        w, x, y, z = self.quaternion
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    @property
    def uprightness(self) -> float:
        """The cosine of the torso's tilt from upright (module docstring)."""
        _, x, y, _ = self.quaternion
        return 1.0 - 2.0 * (x * x + y * y)


def parse_perception(message: bytes, names: Sequence[str]) -> Perception:
    """The perception in a server's message, the joints in the order of ``names`` (perception names).

    Raises:
        LeagueError: If the message lacks the time, the torso's pose or a joint (a garbled message).
    """
    t, pos, quat = _TIME.search(message), _POS.search(message), _QUAT.search(message)
    if t is None or pos is None or quat is None:
        shown = message[:120].decode("ascii", "replace")
        raise LeagueError(
            f"garbled perception from the league server (no time, torso position or orientation): {shown!r}"
        )
    found = {name: (a, v) for name, a, v in _JOINT.findall(message)}
    try:
        rows = [found[name.encode()] for name in names]
    except KeyError as exc:
        raise LeagueError(f"garbled perception from the league server: no joint {exc.args[0]}") from None
    values = np.array(rows, dtype=float) * _DEG
    return Perception(
        float(t.group(1)),
        tuple(float(v) for v in pos.groups()),  # type: ignore[arg-type]
        tuple(float(v) for v in quat.groups()),  # type: ignore[arg-type]
        values[:, 0],
        values[:, 1],
    )


def effector_message(robot: Robot, targets: np.ndarray, sent: np.ndarray | None = None) -> bytes:
    """``(effector q* 0 kp kd 0)`` for each joint, angles in degrees to 4 decimals; with ``sent`` (the degrees
    sent last, updated here) only for the joints whose target changed."""
    degrees = np.round(np.degrees(targets), 4)
    changed: Sequence[int]
    if sent is None:
        changed = range(len(degrees))
    else:
        changed = np.flatnonzero(degrees != sent).tolist()
        sent[:] = degrees
    names, kp, kd = robot.effector_names, robot.kp, robot.kd
    return "".join(f"({names[i]} {degrees[i]:.4f} 0 {kp[i]:g} {kd[i]:g} 0)" for i in changed).encode()


class LeagueController:
    """The agent's controller for one episode (module docstring).

    Args:
        robot: The robot.
        params: The 9 gait parameters.
        target: The target (x, y), m.

    Example:
        >>> import numpy as np
        >>> from alliance.walk.gait import REFERENCE_GAIT
        >>> from alliance.walk.league import league_install, robot_spec
        >>> robot = robot_spec("K1").resolve(league_install())  # doctest: +SKIP
        >>> control = LeagueController(robot, REFERENCE_GAIT, (9.0, 6.0))  # doctest: +SKIP
    """

    def __init__(self, robot: Robot, params: Sequence[float] | np.ndarray, target: tuple[float, float]) -> None:
        self.robot = robot
        self._gait = Gait(params, leg_nominal=robot.leg_nominal, yaw_pitch=0.0)
        self._target = target
        self._targets = robot.hold.copy()
        self._lo = -robot.torque_limits
        self._hi = robot.torque_limits
        #: The energy of the PD law at the perceived states so far, per joint, J.
        self.joint_energy = np.zeros(len(robot.joints))
        self._in_force = self._targets.copy()
        self._start_power: np.ndarray | None = None

    def standing(self) -> np.ndarray:
        """The targets of the standing pose (before the episode starts; the gait does not advance)."""
        return self.robot.hold

    def _power(self, targets: np.ndarray, p: Perception) -> np.ndarray:
        torque = self.robot.kp * (targets - p.angles) - self.robot.kd * p.speeds
        np.clip(torque, self._lo, self._hi, out=torque)
        return np.abs(torque * p.speeds)

    def observe(self, p: Perception) -> None:
        """Count the energy of the cycle that ended at ``p`` (module docstring: the trapezoid of the power at its
        two ends, under the targets in force through it); the episode's first perception only starts the count."""
        if self._start_power is not None:
            end = self._power(self._in_force, p)
            self.joint_energy += 0.5 * (self._start_power + end) * CONTROL_PERIOD
        self._in_force = self._targets.copy()  # the answer to the previous perception: in force from p on
        self._start_power = self._power(self._in_force, p)

    def __call__(self, p: Perception) -> np.ndarray:
        """One control step from the perception read at its start (after :meth:`observe`): the joint targets, rad
        (an internal buffer)."""
        x, y, _ = p.position
        f, s, r = walking_commands(x, y, p.heading, *self._target)
        legs = self._gait.step(f, s, r)[_LEG_SLICE]
        return self.robot.leg_targets(legs, self._targets)
