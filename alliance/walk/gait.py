r"""The gait generator ``gait_v1``: the paper's 9 parameters turned into 22 joint target angles.

Like the paper's generator (after Morimoto et al.), five sinusoidal movements at the gait's phase are
summed on top of a fixed nominal pose, weighted by the walking commands of the higher-level controller
(:mod:`alliance.walk.controller`); the torso is bent forward by a linear function of the filtered walking
speed and acceleration; the commands pass through an exponential moving average first.

Parameters (:data:`GAIT_PARAMETERS`, the table of docs/specification.md §4, in this order; angles in degrees):
``period`` T (s), ``amp_up`` A_u, ``amp_forward`` A_f, ``amp_side`` A_s, ``amp_turn`` A_t, ``amp_lean`` A_l,
``bend_velocity`` B_v, ``bend_acceleration`` B_a, ``ema`` α.

Every control step k (Δ = 0.02 s), given the commands (f_k, s_k, r_k) ∈ [−1, 1]³ (forward, sideways to the
left, turn to the left):

1. **EMA** on the commands, starting from rest (c̄_0 = 0)::

       c̄_k = α·c_k + (1 − α)·c̄_{k−1}        for c in (f, s, r)

   and the filtered forward acceleration ā_k = clip((f̄_k − f̄_{k−1}) / Δ, −1, 1) (command units per s).
   The activity m_k = min(1, max(hypot(f̄_k, s̄_k), |r̄_k|)) scales the movements that only make sense
   while walking (lifting and leaning): with no command the robot stands still.
2. **Phase**: φ_k = φ_{k−1} + 2π·Δ / max(T, 2Δ) (a period below two control steps, 0 included, is taken as
   two control steps: the fastest rhythm that 50 Hz can express). The legs are half a cycle apart:
   ψ_left = φ, ψ_right = φ + π. For each leg, ψ ∈ (0, π) is its swing, ψ ∈ (π, 2π) its stance.
3. **The five movements**, per leg with phase ψ (all in degrees, then converted to radians):

   - up/down (lift in swing): u = m·A_u·max(0, sin ψ):        hip pitch +u, knee −2u, ankle pitch +u
     (the foot rises and stays parallel to the ground);
   - forward/backward (leg swing): x = −f̄·A_f·cos ψ:          hip pitch +x, ankle pitch −x
     (back to front in swing, front to back in stance, which moves the robot forward);
   - left/right: y = −s̄·A_s·cos ψ:                             hip roll +y, ankle roll −y;
   - turn: the hip yaw-pitch joints (45° axis, range −90°..1°) can only open a foot outwards, so a left turn
     (r̄ > 0) uses the left leg and a right turn the right leg: on that leg
     τ = −|r̄|·A_t·(1 − cos ψ)/2 on the hip yaw-pitch (the foot opens in swing and closes in stance,
     turning the body) and hip pitch +τ·cos 45° (cancels the joint's pitch component to first order);
   - lean left/right (weight over the stance foot): w = m·A_l·sin ψ_left, the same for both legs:
     hip roll +w, ankle roll −w (the torso moves over the right foot while the left one swings).

4. **Torso bend** (forward, through both hip pitches): b = B_v·f̄_k + B_a·ā_k + b_k^fb, where b_k^fb is the
   ``bend_offset`` the caller passes (0 unless a reflex acts on it: the balance reflex's b^fb = −k·v, see
   :mod:`alliance.walk.reflexes`).
5. **Ankle roll offset**: the caller's ``roll_offset`` r^fb is added to both ankle rolls (0 unless a reflex
   acts on it: the sideways reflex, :mod:`alliance.walk.reflexes`).
6. **Swing hip roll offset**: the caller's ``step_offset`` p^fb is added to the hip roll of the leg in swing,
   times its sin ψ: left hip roll + p^fb·max(0, sin ψ_left), right hip roll + p^fb·max(0, sin ψ_right) (0 unless
   a reflex acts on it: the stepping reflex; a positive p^fb puts the swing foot down further to the left).

The nominal pose (fixed, part of ``gait_v1``): hip pitch +22°, knee −44°, ankle pitch +22° (knees bent, feet
flat, the torso upright); arms down (shoulder pitch −90°), everything else 0. Targets are clipped to the
joint ranges. Degenerate values are valid: ``period`` 0 gives the two-step rhythm, ``ema`` 0 keeps the
filtered commands at 0 (the robot stands), all amplitudes 0 keep the nominal pose.

Example:
    >>> gait = Gait(REFERENCE_GAIT)
    >>> targets = gait.step(1.0, 0.0, 0.0)
    >>> targets.shape
    (22,)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from alliance.errors import ProblemError
from alliance.walk.robot import JOINT_NAMES

__all__ = [
    "BALANCED_GAIN",
    "BALANCED_GAIT",
    "CONTROL_PERIOD",
    "GAIT_PARAMETERS",
    "GAIT_VERSION",
    "NOMINAL_POSE",
    "PARAMETER_BOUNDS",
    "PARAMETER_NAMES",
    "REFERENCE_GAIT",
    "ROBUST_GAIT",
    "SIDESTEP_BALANCE",
    "SIDESTEP_GAIT",
    "SIDESTEP_SIDE_BALANCE",
    "STEPPING_BALANCE",
    "STEPPING_SIDE_BALANCE",
    "STEPPING_SIDE_STEP",
    "Gait",
    "GaitParameter",
    "check_params",
]

#: Version of the gait generator; part of every result's problem version.
GAIT_VERSION = "gait_v1"

#: The control period of the server, s (50 Hz).
CONTROL_PERIOD = 0.02


@dataclass(frozen=True)
class GaitParameter:
    """One gait parameter: its name, unit, range and meaning."""

    name: str
    unit: str
    low: float
    high: float
    meaning: str


#: The 9 parameters of the paper's table 1 (docs/specification.md §4), in order.
GAIT_PARAMETERS: tuple[GaitParameter, ...] = (
    GaitParameter("period", "s", 0.0, 1.0, "duration of one full gait cycle (two steps)"),
    GaitParameter("amp_up", "deg", 0.0, 40.0, "max up/down amplitude (leg lift in swing)"),
    GaitParameter("amp_forward", "deg", 0.0, 70.0, "max forward/backward amplitude (leg swing)"),
    GaitParameter("amp_side", "deg", 0.0, 25.0, "max sideways amplitude"),
    GaitParameter("amp_turn", "deg", 0.0, 40.0, "max turn amplitude (hip yaw)"),
    GaitParameter("amp_lean", "deg", 0.0, 30.0, "max lean amplitude (lateral weight shift)"),
    GaitParameter("bend_velocity", "deg", 0.0, 45.0, "torso bend per unit of walking speed"),
    GaitParameter("bend_acceleration", "deg", 0.0, 40.0, "torso bend per unit of acceleration"),
    GaitParameter("ema", "", 0.0, 1.0, "EMA filter coefficient on the walking commands"),
)

PARAMETER_NAMES: tuple[str, ...] = tuple(p.name for p in GAIT_PARAMETERS)
PARAMETER_BOUNDS: tuple[tuple[float, float], ...] = tuple((p.low, p.high) for p in GAIT_PARAMETERS)

#: A hand-tuned gait that walks the paper's scenario without falling (see docs/walking.md).
REFERENCE_GAIT: tuple[float, ...] = (0.47, 14.0, 13.5, 9.0, 17.0, 5.0, 17.0, 0.0, 0.09)

#: The most robust gait found so far (docs/research/robustness.md, issue 13): a candidate of the adaptive Alliance
#: Algorithm's robust search with the fall share as a hard limit (8 perturbed episodes per candidate, at most 0.1
#: of them may fall, 2,000 candidates), picked on 16 fresh episodes. Unperturbed it walks 0.513 m/s at 2 ms and
#: 0.517 m/s at 1 ms; on 100 held-out episodes of the ``default`` perturbation it falls in 5 at either step, at a
#: mean 0.500 m/s, against the reference gait's 24 (31 at 1 ms) at 0.357 m/s. It spends 3 times the reference's
#: energy: 1,648 J in the unperturbed episode at 2 ms, against 546 J.
ROBUST_GAIT: tuple[float, ...] = (
    0.22691976429046493,
    26.498416378839476,
    11.129936125042756,
    7.508893207123999,
    14.0455825331837,
    5.625643337355075,
    29.261367309022095,
    11.03675522964712,
    0.044290031497994764,
)

#: The fastest gait that falls in at most 2-3 of 100 held-out episodes (docs/research/robustness.md, section (i)), for the
#: walking controller with the balance reflex at :data:`BALANCED_GAIN` (``WalkTask(balance=BALANCED_GAIN)``;
#: beyond the paper): #81 of the adaptive AA's search from CMA-ES's fast gait (section (e)), which the searches
#: with the reflex picked again. With the reflex it falls in 2 and 3 of two sets of 100 held-out episodes of the
#: ``default`` perturbation, at a mean 0.648 and 0.657 m/s (2 and 3 at 1 ms), against 4 and 11 without it.
BALANCED_GAIT: tuple[float, ...] = (
    0.3571790889530455,
    8.264472202744482,
    3.280030818050506,
    16.761274690626145,
    7.98834502625567,
    0.3494521897128218,
    26.132665098986266,
    2.065041752765457,
    0.08419459691649278,
)
#: The balance reflex's gain :data:`BALANCED_GAIT` walks with, rad of torso bend per m/s of forward speed.
BALANCED_GAIN = 0.2

#: The fastest gait that falls in about 2-4% of held-out episodes (docs/research/robustness.md, section (k)), for the walking
#: controller with both reflexes: the balance reflex at :data:`SIDESTEP_BALANCE` and the sideways reflex at
#: :data:`SIDESTEP_SIDE_BALANCE` (``WalkTask(balance=0.2, side_balance=0.2)``; beyond the paper). Like the other fast
#: gaits it sidesteps, at about 85° to its heading. #133 of the adaptive AA's search from #478 with both reflexes,
#: picked on 96 selection episodes (2 falls, 0.706 m/s). On three sets of 100 held-out episodes of the ``default``
#: perturbation it falls in 1, 3 and 7 at 2 ms (mean 0.706, 0.704, 0.698 m/s) and in 2, 1 and 4 at 1 ms (0.707,
#: 0.716, 0.709 m/s); the third set was run only for it, after it was chosen on the first two.
SIDESTEP_GAIT: tuple[float, ...] = (
    0.3424828715566476,
    8.149381804433382,
    3.9843614562324783,
    17.079277590720736,
    7.822715031508587,
    0.582957846602543,
    25.077615538912916,
    1.091876849783789,
    0.09424319540596833,
)
#: The balance reflex's gain :data:`SIDESTEP_GAIT` walks with, rad of torso bend per m/s of forward speed.
SIDESTEP_BALANCE = 0.2
#: The sideways reflex's gain :data:`SIDESTEP_GAIT` walks with, rad of ankle roll per m/s of change in sideways speed.
SIDESTEP_SIDE_BALANCE = 0.2

#: The reflex gains of the preset ``stepping``: :data:`SIDESTEP_GAIT` walked with all three reflexes (docs/research/robustness.md,
#: section (l); beyond the paper), ``WalkTask(balance=STEPPING_BALANCE, side_balance=STEPPING_SIDE_BALANCE,
#: side_step=STEPPING_SIDE_STEP)``. The gains were chosen on 800 development episodes, where the gait falls in 4
#: with them against 21 with the preset ``sidestep``'s two reflexes. On seven sets of 100 held-out episodes of the
#: ``default`` perturbation it falls in 11 of 700 at 2 ms (1.6%) at a mean 0.706 m/s, and 6 of 700 at 1 ms at
#: 0.710 m/s; at most 2 of 100 on five of the sets at 2 ms and on all seven at 1 ms. The balance reflex's gain, rad per
#: m/s of forward speed:
STEPPING_BALANCE = 0.2
#: The sideways reflex's gain of the preset ``stepping``, rad of ankle roll per m/s of change in sideways speed.
STEPPING_SIDE_BALANCE = 0.4
#: The stepping reflex's gain of the preset ``stepping``, rad of the swing leg's hip roll per m/s of change in
#: sideways speed.
STEPPING_SIDE_STEP = 0.4

_DEG = math.pi / 180.0
_COS45 = math.cos(math.pi / 4)

#: Nominal pose, degrees, per joint name (joints not listed are 0).
NOMINAL_POSE: dict[str, float] = {
    "left_hip_pitch": 22.0,
    "right_hip_pitch": 22.0,
    "left_knee_pitch": -44.0,
    "right_knee_pitch": -44.0,
    "left_ankle_pitch": 22.0,
    "right_ankle_pitch": 22.0,
    "left_shoulder_pitch": -90.0,
    "right_shoulder_pitch": -90.0,
}


def check_params(params: Any) -> np.ndarray:
    """The 9 gait parameters as a float vector, checked against their ranges.

    Args:
        params: 9 numbers in the order of :data:`GAIT_PARAMETERS`.

    Returns:
        A new float64 array of shape (9,).

    Raises:
        ProblemError: On a wrong length, a non-number, NaN, or a value outside its range.

    Example:
        >>> check_params([0.5] + [0.0] * 8).shape
        (9,)
    """
    try:
        x = np.array(params, dtype=float).reshape(-1) if np.ndim(params) <= 1 else None
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"expected 9 gait parameters {PARAMETER_NAMES}, got {params!r}") from exc
    if x is None or x.shape != (len(GAIT_PARAMETERS),):
        shape = np.shape(params)
        raise ProblemError(
            f"expected 9 gait parameters {PARAMETER_NAMES}, got {shape[0] if len(shape) == 1 else shape} values"
        )
    for value, p in zip(x, GAIT_PARAMETERS):
        if not math.isfinite(value):
            raise ProblemError(f"gait parameter {p.name} must be a finite number, got {value}")
        if not p.low <= value <= p.high:
            unit = f" {p.unit}" if p.unit else ""
            raise ProblemError(f"gait parameter {p.name} must be in [{p.low:g}, {p.high:g}]{unit}, got {value:g}")
    return x


def _index(name: str) -> int:
    return JOINT_NAMES.index(name)


_LEG_JOINTS = ("hip_yawpitch", "hip_roll", "hip_pitch", "knee_pitch", "ankle_pitch", "ankle_roll")
_LEG_INDEX = [_index(f"{side}_{j}") for side in ("left", "right") for j in _LEG_JOINTS]
# the leg joints are the model's last 12, left then right, in _LEG_JOINTS order
assert list(range(len(JOINT_NAMES) - 12, len(JOINT_NAMES))) == _LEG_INDEX
_LEG_SLICE = slice(_LEG_INDEX[0], _LEG_INDEX[-1] + 1)
_TWO_PI = 2.0 * math.pi


class Gait:
    """The gait generator's state for one episode: phase, filtered commands.

    Args:
        params: The 9 gait parameters (checked with :func:`check_params`).
        joint_ranges: Optional (22, 2) joint ranges in radians; targets are clipped to them.
        leg_nominal: The nominal pose of the 12 leg joints, radians, left leg then right, each in the order hip
            yaw(-pitch), hip roll, hip pitch, knee, ankle pitch, ankle roll, in this generator's sign conventions
            (default: :data:`NOMINAL_POSE`'s). A robot of another build (:mod:`alliance.walk.league`) stands on
            its own.
        yaw_pitch: How much of the turn's hip yaw(-pitch) angle the hip pitch takes back: cos 45° for the NAO's
            yaw-pitch joint on a 45° axis (the default), 0 for a robot with a hip yaw about the vertical.

    Example:
        >>> gait = Gait([0.5, 20, 15, 0, 0, 5, 0, 0, 0.2])
        >>> first = gait.step(1.0, 0.0, 0.0)
        >>> round(gait.filtered[0], 2)
        0.2
    """

    def __init__(
        self,
        params: Any,
        joint_ranges: np.ndarray | None = None,
        *,
        leg_nominal: tuple[float, ...] | None = None,
        yaw_pitch: float = _COS45,
    ) -> None:
        x = check_params(params)
        self.params = x
        period, up, fwd, side, turn, lean, bend_v, bend_a, ema = (float(v) for v in x)
        self._dphi = 2.0 * math.pi * CONTROL_PERIOD / max(period, 2.0 * CONTROL_PERIOD)
        # amplitudes in radians, once
        self._up, self._fwd, self._side = up * _DEG, fwd * _DEG, side * _DEG
        self._turn, self._lean = turn * _DEG, lean * _DEG
        self._bend_v, self._bend_a, self._ema = bend_v * _DEG, bend_a * _DEG, ema
        self.phase = 0.0
        self.filtered = (0.0, 0.0, 0.0)  # forward, sideways, turn after the EMA
        self.bend = 0.0
        nominal = np.zeros(len(JOINT_NAMES))
        for name, value in NOMINAL_POSE.items():
            nominal[_index(name)] = value * _DEG
        if leg_nominal is not None:
            if len(leg_nominal) != 12:
                raise ProblemError(f"leg_nominal must be 12 angles (left, then right leg), got {len(leg_nominal)}")
            nominal[_LEG_SLICE] = leg_nominal
        self._nominal = nominal
        self._nominal_leg = tuple(nominal[_LEG_SLICE].tolist())
        self._yaw_pitch = float(yaw_pitch)
        self._targets = nominal.copy()
        self._leg_targets = self._targets[_LEG_SLICE]
        # the joint limits (lower, upper), radians, that the targets are clipped to; None for no clipping
        self._limits: tuple[np.ndarray, np.ndarray] | None = None
        if joint_ranges is not None:
            lo = np.ascontiguousarray(joint_ranges[:, 0])
            hi = np.ascontiguousarray(joint_ranges[:, 1])
            self._limits = (lo, hi)
            np.minimum(np.maximum(self._targets, lo, out=self._targets), hi, out=self._targets)

    @property
    def nominal(self) -> np.ndarray:
        """The nominal pose, radians, per joint (a copy)."""
        return self._nominal.copy()

    # Long for a reason: the gait's equations (the module docstring's) in their order, one control step read
    # top to bottom; split into helpers, the per-step cost and the reading order would both suffer.
    def step(
        self,
        forward: float,
        sideways: float,
        turn: float,
        bend_offset: float = 0.0,
        roll_offset: float = 0.0,
        step_offset: float = 0.0,
    ) -> np.ndarray:
        """Advance one control step and return the 22 joint targets, radians.

        Args:
            forward: Forward walking command in [−1, 1].
            sideways: Sideways command in [−1, 1], positive to the left.
            turn: Turning command in [−1, 1], positive to the left.
            bend_offset: Added to the torso bend, rad (the balance reflex's term; 0 leaves the paper's gait
                unchanged bit for bit).
            roll_offset: Added to both ankle rolls, rad (the sideways reflex's term; 0 changes nothing).
            step_offset: Added to the swing leg's hip roll times its sin ψ, rad (the stepping reflex's term,
                positive to the left; 0 changes nothing).

        Returns:
            The target angles (a view into an internal buffer, valid until the next call).
        """
        # written for speed (it runs at every control step): scalars, one sin and one cos
        ema = self._ema
        keep = 1.0 - ema
        f0, s0, r0 = self.filtered
        f = ema * forward + keep * f0
        s = ema * sideways + keep * s0
        r = ema * turn + keep * r0
        self.filtered = (f, s, r)
        acc = (f - f0) / CONTROL_PERIOD
        acc = 1.0 if acc > 1.0 else (-1.0 if acc < -1.0 else acc)
        activity = math.hypot(f, s)
        if abs(r) > activity:
            activity = abs(r)
        if activity > 1.0:
            activity = 1.0
        phi = self.phase + self._dphi
        if phi >= _TWO_PI:
            phi -= _TWO_PI
        self.phase = phi
        sin_l, cos_l = math.sin(phi), math.cos(phi)  # right leg: ψ + π, so −sin, −cos
        bend = self._bend_v * f + self._bend_a * acc
        if bend_offset:
            bend += bend_offset
        self.bend = bend
        lift = activity * self._up
        lift_l = lift * sin_l if sin_l > 0.0 else 0.0
        lift_r = -lift * sin_l if sin_l < 0.0 else 0.0
        swing_l = -f * self._fwd * cos_l
        side_l = -s * self._side * cos_l
        lean = activity * self._lean * sin_l
        roll_l = side_l + lean
        roll_r = lean - side_l
        if r > 0.0:
            yaw_l, yaw_r = -r * self._turn * 0.5 * (1.0 - cos_l), 0.0
        elif r < 0.0:
            yaw_l, yaw_r = 0.0, r * self._turn * 0.5 * (1.0 + cos_l)
        else:
            yaw_l = yaw_r = 0.0
        n = self._nominal_leg
        yaw_pitch = self._yaw_pitch
        self._leg_targets[:] = (
            n[0] + yaw_l,
            n[1] + roll_l,
            n[2] + lift_l + swing_l + bend + yaw_l * yaw_pitch,
            n[3] - 2.0 * lift_l,
            n[4] + lift_l - swing_l,
            n[5] - roll_l,
            n[6] + yaw_r,
            n[7] + roll_r,
            n[8] + lift_r - swing_l + bend + yaw_r * yaw_pitch,
            n[9] - 2.0 * lift_r,
            n[10] + lift_r + swing_l,
            n[11] - roll_r,
        )
        if roll_offset:
            self._leg_targets[5] += roll_offset
            self._leg_targets[11] += roll_offset
        if step_offset:
            if sin_l > 0.0:
                self._leg_targets[1] += step_offset * sin_l
            else:
                self._leg_targets[7] -= step_offset * sin_l
        targets = self._targets
        if self._limits is not None:
            lo, hi = self._limits
            np.maximum(targets, lo, out=targets)
            np.minimum(targets, hi, out=targets)
        return targets
