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

**Balance reflex** (beyond the paper; off unless the task's ``balance`` gain k > 0, rad per m/s). Every control
step, with v the torso's horizontal speed along its heading (m/s, :meth:`BipedState.forward_speed
<alliance.walk.state.BipedState.forward_speed>`, read with the angles), the gait's torso bend gets

    b^fb = −k·v                                          rad, added to both hip pitches (:mod:`alliance.walk.gait`)

so the torso leans back the faster it moves forward: a push forwards is met by a lean backwards at once,
where the open-loop gait answers only through the walking commands, which follow the position. The steady
part of −k·v (a constant lean at the gait's own speed) is one the search can offset with ``bend_velocity``.
:func:`balance_bend` computes it; with k = 0 the episode is the paper's, bit for bit.

**Sideways reflex** (beyond the paper; off unless the task's ``side_balance`` gain k_s > 0, rad per m/s). Every
control step, with u the torso's horizontal speed to the left of its heading (m/s, :meth:`BipedState.sideways_speed
<alliance.walk.state.BipedState.sideways_speed>`) and ū its moving average,

    ū_0 = u_0,   ū_k = ū_{k−1} + a·(u_k − ū_{k−1}),   a = Δ / τ = 0.02 s / :data:`SIDE_TIME_CONSTANT`
    r^fb_k = −k_s·(u_k − ū_k)                            rad, added to both ankle rolls

so that when the robot moves to its left faster than it has lately, both ankles roll to tilt the legs and torso
to the right over the feet: the feet press on their left edges, the centre of pressure moves left and the
ground pushes the body back, as the ankles of a standing person do. Only the change counts: the fast gaits
sidestep (they walk at about 90° to their heading, docs/robustness.md), so u itself is their walking speed, and
a reflex on it would roll the ankles for good. :class:`SideReflex` holds ū; with k_s = 0 nothing changes.

**Stepping reflex** (beyond the paper; off unless the task's ``side_step`` gain k_p > 0, rad per m/s). With the
same u and ū, and ψ the phase of each leg (:mod:`alliance.walk.gait`: ψ ∈ (0, π) is its swing),

    p^fb_k = k_p·(u_k − ū_k)                             rad, added to the swing leg's hip roll times max(0, sin ψ)

so that when the robot moves to its left faster than it has lately, the foot in the air is put down further to
the left, under where the body is going: the stepping strategy by which walkers, people and robots, take a
push that the ankles cannot hold (the lateral foot placement of Raibert's hopping and of capture-point
control). The fast gaits step sideways, so a push along their way is met by a longer step, and one against it
by a shorter one. Only the swing leg moves, and most at mid-swing, so that the stance foot keeps its grip.
With k_p = 0 nothing changes; :class:`SideReflex` computes both terms from one ū.

Example:
    >>> f, s, r = walking_commands(0.0, 0.0, 0.0, 10.0, 0.0)
    >>> (round(f, 3), round(s, 3), round(r, 3))
    (1.0, 0.0, 0.0)
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "TURN_SCALE",
    "SLOW_RADIUS",
    "POSITION_GAIN",
    "SIDE_TIME_CONSTANT",
    "walking_commands",
    "velocity_commands",
    "balance_bend",
    "SideReflex",
]

#: Bearing at which the turning command saturates, rad (30°).
TURN_SCALE = math.radians(30.0)
#: Distance to the target within which the commands shrink linearly to 0, m.
SLOW_RADIUS = 0.5
#: Gain of the position loop, rad/s of commanded speed per rad of angle error.
POSITION_GAIN = 50.0
#: Time constant τ of the sideways reflex's moving average of the sideways speed, s (20 control steps).
SIDE_TIME_CONSTANT = 0.4


def walking_commands(x: float, y: float, heading: float, target_x: float, target_y: float) -> tuple[float, float, float]:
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


def balance_bend(gain: float, forward_speed: float) -> float:
    """The balance reflex's term of the torso bend, rad: ``−gain·forward_speed``.

    Args:
        gain: The reflex gain k, rad of bend per m/s (the task's ``balance``), >= 0.
        forward_speed: The torso's horizontal speed along its heading, m/s.

    Returns:
        The bend to add, rad (negative: the torso leans back).

    Example:
        >>> balance_bend(0.2, 0.5)
        -0.1
    """
    return -gain * forward_speed


class SideReflex:
    """The sideways and stepping reflexes for one episode (module docstring): ū, and from it the ankle roll
    ``−k_s·(u − ū)`` and the swing hip roll ``k_p·(u − ū)``.

    Args:
        gain: The sideways reflex's gain k_s, rad of ankle roll per m/s (the task's ``side_balance``), >= 0.
        period: The control period Δ, s (the reflex is called once per control step).
        step_gain: The stepping reflex's gain k_p, rad of the swing leg's hip roll per m/s (the task's
            ``side_step``), >= 0.

    Attributes:
        mean: ū, m/s (``None`` before the first call).
        step: The stepping reflex's p^fb of the last call, rad (before the swing weighting of
            :meth:`Gait.step <alliance.walk.gait.Gait.step>`); 0 before the first call.

    Example:
        >>> reflex = SideReflex(0.3, 0.02, step_gain=0.4)
        >>> reflex(0.7)          # the first speed is the average: no roll, no step
        0.0
        >>> round(reflex(0.9), 4)  # 0.2 m/s faster to the left: ū = 0.71, the ankles roll right
        -0.057
        >>> round(reflex.step, 4)  # and the swing foot goes out to the left
        0.076
    """

    def __init__(self, gain: float, period: float, step_gain: float = 0.0) -> None:
        self.gain = float(gain)
        self.step_gain = float(step_gain)
        self._rate = period / SIDE_TIME_CONSTANT
        self.mean: float | None = None
        self.step = 0.0

    def __call__(self, sideways_speed: float) -> float:
        """Take the sideways speed u of this control step, m/s; return the roll to add to both ankles, rad,
        and set :attr:`step`."""
        mean = self.mean
        mean = sideways_speed if mean is None else mean + self._rate * (sideways_speed - mean)
        self.mean = mean
        self.step = self.step_gain * (sideways_speed - mean)
        return self.gain * (mean - sideways_speed)
