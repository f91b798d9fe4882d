r"""The fixed higher-level controller and the joint position loop (not optimized).

**Walking commands** (every control step, 50 Hz). With the torso at (x, y) on the ground, heading θ (the
torso's forward axis projected on the ground, 0 along +x, counter-clockwise positive) and the target at
(x_B, y_B):

    β = wrap(atan2(y_B − y, x_B − x) − θ)                 bearing of the target in the robot's frame, (−π, π]
    d = hypot(x_B − x, y_B − y)                          distance to the target, m
    k = min(1, d / 0.5 m)                                slow down within 0.5 m of the target
    forward = k·cos β,  sideways = k·sin β,  turn = clip(β / 30°, −1, 1)

**Position loop** (the agent's own loop on the server's velocity motors, also at 50 Hz): with the joint
angles q read at the start of the control step and the gait's targets q*,

    ω_cmd = clip(K·(q* − q), −6.1395, 6.1395) rad/s,   K = 50 s⁻¹

held for the whole 20 ms step; the motor (:mod:`alliance.walk.robot`) reaches ω_cmd with at most 10 N·m.
:func:`velocity_commands` computes K·(q* − q); the clip is the motors' ``ctrlrange``.

**Reflexes** (beyond the paper; off unless the task turns them on): each control step, before the gait's
targets are computed, every reflex the task's gains turn on reads the state and adds its term to one of the
gait's inputs: the balance reflex −k·v to the torso bend, the sideways reflex −k_s·(u − ū) to both ankle rolls,
the stepping reflex k_p·(u − ū) to the swing leg's hip roll (their formulas are in their modules,
:mod:`alliance.walk.reflexes`). Terms on the same input add up. With no reflex on, the episode is the paper's, bit
for bit.

**The controller of an episode** (:class:`WalkController`) composes these, once per control step: the walking
commands towards the target, the reflexes' terms, the gait's joint targets and the position loop's motor
commands.

Example:
    >>> f, s, r = walking_commands(0.0, 0.0, 0.0, 10.0, 0.0)
    >>> (round(f, 3), round(s, 3), round(r, 3))
    (1.0, 0.0, 0.0)
"""

from __future__ import annotations

import math

import numpy as np

from alliance.walk.gait import CONTROL_PERIOD, Gait
from alliance.walk.reflexes import (
    OFFSETS,
    ReflexGains,
    get_reflex,
)
from alliance.walk.state import BipedState

__all__ = [
    "POSITION_GAIN",
    "SLOW_RADIUS",
    "TURN_SCALE",
    "WalkController",
    "velocity_commands",
    "walking_commands",
]

#: Bearing at which the turning command saturates, rad (30°).
TURN_SCALE = math.radians(30.0)
#: Distance to the target within which the commands shrink linearly to 0, m.
SLOW_RADIUS = 0.5
#: Gain of the position loop, rad/s of commanded speed per rad of angle error.
POSITION_GAIN = 50.0


def walking_commands(
    x: float, y: float, heading: float, target_x: float, target_y: float
) -> tuple[float, float, float]:
    """Forward, sideways and turning commands, each in [−1, 1], towards the target.

    Args:
        x: Torso position on the ground, m.
        y: Torso position on the ground, m.
        heading: Torso heading, rad (0 along +x, counter-clockwise positive).
        target_x: Target position, m.
        target_y: Target position, m.

    Returns:
        ``(forward, sideways, turn)``; sideways and turn are positive to the left.

    Example:
        >>> f, s, r = walking_commands(0.0, 0.0, 0.0, 0.0, 5.0)   # target on the left
        >>> (round(f, 6), s, r)
        (0.0, 1.0, 1.0)
    """
    dx = target_x - x
    dy = target_y - y
    bearing = math.atan2(dy, dx) - heading
    bearing = math.atan2(math.sin(bearing), math.cos(bearing))
    scale = min(1.0, math.hypot(dx, dy) / SLOW_RADIUS)
    turn = bearing / TURN_SCALE
    turn = 1.0 if turn > 1.0 else (-1.0 if turn < -1.0 else turn)
    return scale * math.cos(bearing), scale * math.sin(bearing), turn


def velocity_commands(targets: np.ndarray, angles: np.ndarray, out: np.ndarray) -> np.ndarray:
    """The position loop: commanded joint speeds ``K·(q* − q)``, rad/s, written into ``out``.

    The clip to ±6.1395 rad/s is left to the motors: their ``ctrlrange`` makes MuJoCo clamp the control
    before it computes the motor force, so clipping here as well would cost a NumPy call per control step
    and change nothing.

    Args:
        targets: Target angles q*, rad.
        angles: Measured angles q, rad.
        out: Array written with the result (in an episode, ``MjData.ctrl``).

    Returns:
        ``out``.

    Example:
        >>> out = np.zeros(2)
        >>> velocity_commands(np.array([0.1, 0.0]), np.array([0.0, 0.2]), out).tolist()
        [5.0, -10.0]
    """
    np.subtract(targets, angles, out=out)
    out *= POSITION_GAIN
    return out


class WalkController:
    """The walking controller of one episode (module docstring): called once per control step, it turns the
    torso's pose into the motors' speed commands.

    Each call computes the walking commands towards the target (:func:`walking_commands`), the terms of the
    reflexes that are on (:mod:`alliance.walk.reflexes`, summed per gait input), the gait's joint targets
    (:meth:`Gait.step <alliance.walk.gait.Gait.step>`) and the position loop's commands (:func:`velocity_commands`),
    which it writes into the state's ``motor_commands``.

    Args:
        gait: The episode's gait generator (its phase and filters advance with every call).
        target: The target ``(x, y)``, m.
        state: The named views of the biped's state: read by the reflexes and the position loop, and written.
        reflexes: The reflex gains; their laws are built here, fresh for the episode.

    Raises:
        ConfigError: If a reflex of ``reflexes`` is no longer registered.

    Example:
        >>> from alliance.walk.gait import REFERENCE_GAIT
        >>> from alliance.walk.task import WalkTask, _data_for
        >>> model, data = _data_for(0.002)
        >>> WalkTask().initial_state(model, data)
        >>> state = BipedState(model, data)
        >>> control = WalkController(Gait(REFERENCE_GAIT), (9.0, 6.0), state, ReflexGains({"balance": 0.2}))
        >>> control(*state.ground_pose()) is state.motor_commands
        True
    """

    def __init__(
        self, gait: Gait, target: tuple[float, float], state: BipedState, reflexes: ReflexGains | None = None
    ) -> None:
        self._gait = gait
        self._target_x, self._target_y = target
        self._state = state
        self._angles = state.joint_angles
        self._ctrl = state.motor_commands
        laws = []
        for key, gain in (reflexes or {}).items():
            reflex = get_reflex(key)
            laws.append((OFFSETS.index(reflex.acts_on), reflex.law(gain, CONTROL_PERIOD)))
        self._laws = tuple(laws)

    def __call__(self, x: float, y: float, heading: float) -> np.ndarray:
        """One control step from the torso's ground pose (m, m, rad) read at its start.

        Returns:
            The motor speed commands, rad/s (the state's ``motor_commands``, written).
        """
        f, s, r = walking_commands(x, y, heading, self._target_x, self._target_y)
        if self._laws:
            offsets = [0.0, 0.0, 0.0]  # in OFFSETS order: torso bend, ankle roll, swing hip roll
            for i, law in self._laws:
                offsets[i] += law(self._state, heading)
            targets = self._gait.step(f, s, r, *offsets)
        else:
            targets = self._gait.step(f, s, r)
        return velocity_commands(targets, self._angles, self._ctrl)
