r"""What one episode of the walking task gives: its :class:`WalkOutcome`, or :class:`SimulationDiverged`.

Kept apart from the episode itself (:mod:`alliance.walk.task`) so that what reads outcomes, the robust problems of
:mod:`alliance.walk.robust` among them, needs nothing of the task, which builds on them.

**Walk angle.** How far from where it faces the robot walks, in degrees (:attr:`WalkOutcome.walk_angle`; a
resource with a limit in :meth:`WalkTask.problem <alliance.walk.WalkTask.problem>`). The trajectory's control steps
are cut into windows of :data:`WALK_ANGLE_WINDOW` (1 s, 50 control steps; the last window is what is left, up to
the end or the fall). Window i, from control step a to b, has the torso's horizontal displacement
(Δx_i, Δy_i) = p_b − p_a, its length d_i = |(Δx_i, Δy_i)|, and the heading it faced, the circular mean
φ_i = atan2(Σ_k sin θ_k, Σ_k cos θ_k) of the headings θ_k at the start of its control steps k = a, …, b − 1.
Its angle is α_i = atan2(Δy_i, Δx_i) − φ_i, wrapped into (−180°, 180°] (0 forwards, 90 to the left: the sign of
:attr:`WalkOutcome.walk_direction`), and ::

    walk angle = Σ_i |α_i| · d_i / Σ_i d_i,      or 180° when the path P = Σ_i d_i < v_min · T

with v_min = :data:`WALK_ANGLE_MIN_SPEED` (0.025 m/s) and T the task's duration (0.5 m in the paper's 20 s).

Weighted by the distance each window moved, so that standing, or the slow end of a walk, adds nothing spurious.
Why a window of 1 s and not each control step: the torso sways sideways with every step, so the angle of each
20 ms move measures the sway as much as the way walked. On the reference gait the per-step angle reads 10.1°
and the per-second one 3.5° (its walk direction is +4.1°); on CMA-ES's fast forward gait (seed 2 of
docs/research/data/fragility-gaits.json, 0.758 m/s) 6.4° and 3.3°; on a slower straight gait of the same runs
(seed 7: 0.26 m/s, walk direction +5.6°) 31.4° and 6.8°, so a per-step limit of 30° would reject a gait that
walks straight; on the sideways ``stepping`` 86.2° and 86.0°, either way. A window of 1 s spans at least one
full gait cycle (the period is at most 1 s), so a stride's sway cancels within it, and a turn shows from one
window to the next. Measured on the paper's scenario at 2 ms, 20 s.

**A fallen robot** has the angle of what it walked before it fell (its last window ends at the fall, the fall's
own movement in it). A robot whose path P is below v_min · T has not walked, and its angle is
:data:`NOT_WALKED`, 180°: under a limit, "walks where it faces" then asks that it walk, and a gait that falls at
once or stands is outside the limit rather than at an angle drawn from how it fell. In the paper's 20 s, v_min · T
is 0.5 m: more than a fall alone moves the torso's centre (0.36 m high at the nominal pose, 0.2 to 0.4 m of
ground in the random gaits that fall within a second), and less than any gait that walks for a few seconds (the
reference gait walks 8 m). It scales with the duration, so that a short episode (2 s: 5 cm) is judged on what
it had the time to walk. A fall after a walk is not 180° itself: falls have their own price (the distance where
it fell, and a robust problem's fall limit), and an angle limit that counted them again would be a second fall
limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from alliance.errors import AllianceError, ConfigError
from alliance.walk.gait import CONTROL_PERIOD
from alliance.walk.perturb import PerturbationSample
from alliance.walk.robot import JOINT_NAMES

__all__ = [
    "NOT_WALKED",
    "WALK_ANGLE_MIN_SPEED",
    "WALK_ANGLE_WINDOW",
    "SimulationDiverged",
    "WalkOutcome",
    "check_max_walk_angle",
    "walk_angle_tag",
]

#: The window of the walk angle, s (module docstring): 50 control steps.
WALK_ANGLE_WINDOW = 1.0
#: The slowest mean speed along its path, m/s over the task's duration, at which a robot has walked; below it its
#: walk angle is :data:`NOT_WALKED` (0.5 m in 20 s).
WALK_ANGLE_MIN_SPEED = 0.025
#: The walk angle of a robot that did not walk, degrees.
NOT_WALKED = 180.0
_WINDOW_TICKS = round(WALK_ANGLE_WINDOW / CONTROL_PERIOD)


def check_max_walk_angle(limit: Any, name: str = "max_walk_angle") -> float:
    """A limit on the walk angle: a number of degrees in (0, 180].

    Args:
        limit: The value to check.
        name: How the caller names it in the message (``"--max-walk-angle"``).

    Returns:
        The limit as a float.

    Raises:
        ConfigError: If it is not a number (a bool or a string is not), or not in (0, 180] (NaN is not).

    Example:
        >>> check_max_walk_angle(30)
        30.0
    """
    if isinstance(limit, bool) or not isinstance(limit, int | float | np.integer | np.floating):
        raise ConfigError(f"{name} must be a number of degrees in (0, 180], got {type(limit).__name__} {limit!r}")
    value = float(limit)
    if not 0.0 < value <= NOT_WALKED:  # NaN fails too
        raise ConfigError(
            f"{name} must be a number of degrees in (0, 180] (the mean angle between where the robot walks and "
            f"where it faces), got {limit!r}"
        )
    return value


def walk_angle_tag(limit: float) -> str:
    """What a limit on the walk angle adds to a walking problem's version string.

    Example:
        >>> walk_angle_tag(30.0)
        ';max_walk_angle=30'
    """
    return f";max_walk_angle={limit:g}"


class SimulationDiverged(AllianceError, RuntimeError):
    """The physics simulation became unstable (NaN state or a MuJoCo instability warning)."""


@dataclass(frozen=True)
class WalkOutcome:
    """The outcome of one episode.

    Attributes:
        distance: Final distance from the torso (projected on the ground) to the target, m.
        speed: ``(initial distance − distance) / duration``, m/s (the task's duration, fallen or not).
        energy: Motor energy Σ|τ·ω|·h over every physics step and joint, J.
        joint_energy: Energy of each joint, J, in :data:`alliance.walk.robot.JOINT_NAMES` order; they add up
            to ``energy`` (see :attr:`joint_energy_by_name`).
        fell: Whether the robot fell (the episode then ended early).
        fall_time: Simulated time of the fall, s; ``None`` when it did not fall.
        trajectory: Torso ``(x, y, heading)`` at the start of every control step and at the end, shape
            ``(n + 1, 3)``, m and rad (read-only).
        sim_time: Simulated time, s (the duration, or the fall time).
        initial_distance: Distance to the target at the start, m.
        duration: The task's duration, s (a fall does not shorten it; 0 for an outcome made by hand).
        perturbation: The perturbation of the episode (:meth:`WalkTask.episode <alliance.walk.WalkTask.episode>`),
            ``None`` for :meth:`WalkTask.run <alliance.walk.WalkTask.run>`.
    """

    distance: float
    speed: float
    energy: float
    joint_energy: tuple[float, ...]
    fell: bool
    fall_time: float | None
    trajectory: np.ndarray = field(repr=False, compare=False)
    sim_time: float = 0.0
    initial_distance: float = 0.0
    duration: float = 0.0
    perturbation: PerturbationSample | None = field(default=None, repr=False, compare=False)

    @property
    def joint_energy_by_name(self) -> dict[str, float]:
        """Energy of each joint keyed by joint name, J."""
        return dict(zip(JOINT_NAMES, self.joint_energy))

    @property
    def walk_direction(self) -> float | None:
        """The way the torso moved relative to its heading over the episode, degrees in (−180, 180]: 0 is
        forwards, 90 sideways to the left, −90 to the right, 180 backwards; ``None`` if it did not move.

        Each control step's move (Δx, Δy) is resolved along the heading θ at its start, and the sums give
        ``atan2(Σ −sin θ·Δx + cos θ·Δy, Σ cos θ·Δx + sin θ·Δy)``: a gait that sidesteps to its target reads
        about 90, whatever the way it faces on the field.

        Example:
            >>> from alliance.walk import REFERENCE_GAIT, WalkTask
            >>> abs(WalkTask(duration=2.0).run(REFERENCE_GAIT).walk_direction) < 45   # it walks forwards
            True
        """
        xy, heading = self.trajectory[:, :2], self.trajectory[:-1, 2]
        dx, dy = np.diff(xy, axis=0).T
        cos, sin = np.cos(heading), np.sin(heading)
        ahead, left = float(np.sum(cos * dx + sin * dy)), float(np.sum(cos * dy - sin * dx))
        if ahead == 0.0 and left == 0.0:
            return None
        angle = math.degrees(math.atan2(left, ahead))
        return 180.0 if angle <= -180.0 else angle

    @property
    def walk_windows(self) -> np.ndarray:
        """The parts of :attr:`walk_angle`: per window of :data:`WALK_ANGLE_WINDOW`, its angle α_i, degrees in
        (−180, 180] with the sign of :attr:`walk_direction`, and the distance d_i it moved, m; shape ``(m, 2)``.

        Their distance-weighted mean Σ α_i·d_i / Σ d_i is close to :attr:`walk_direction` (which resolves
        each control step's move instead of each window's).
        """
        xy, heading = self.trajectory[:, :2], self.trajectory[:-1, 2]
        starts = np.arange(0, len(heading), _WINDOW_TICKS)
        if not len(starts):
            return np.zeros((0, 2))
        ends = np.append(starts[1:], len(heading))
        moved = xy[ends] - xy[starts]
        faced = np.arctan2(np.add.reduceat(np.sin(heading), starts), np.add.reduceat(np.cos(heading), starts))
        angle = np.degrees(np.arctan2(moved[:, 1], moved[:, 0]) - faced)
        angle = 180.0 - (180.0 - angle) % 360.0  # into (−180, 180]
        return np.column_stack([angle, np.hypot(moved[:, 0], moved[:, 1])])

    @property
    def walk_path(self) -> float:
        """The path P = Σ_i d_i of :attr:`walk_windows`, m: the distance the walk angle is weighted by."""
        return float(self.walk_windows[:, 1].sum())

    @property
    def walk_min_path(self) -> float:
        """The shortest path, m, over which the robot has walked: :data:`WALK_ANGLE_MIN_SPEED` × the duration."""
        return WALK_ANGLE_MIN_SPEED * self.duration

    @property
    def walk_angle(self) -> float:
        """The mean absolute angle between where the torso moved and where it faced, degrees in [0, 180]
        (module docstring): 0 walks where it faces, 90 sideways; :data:`NOT_WALKED` (180) when its path is
        shorter than :attr:`walk_min_path`.

        Example:
            >>> from alliance.walk import REFERENCE_GAIT, WalkTask
            >>> WalkTask(duration=2.0).run(REFERENCE_GAIT).walk_angle < 30   # it walks where it faces
            True
        """
        windows = self.walk_windows
        path = float(windows[:, 1].sum())
        if not (path > 0.0 and path >= self.walk_min_path):
            return NOT_WALKED
        return float(np.abs(windows[:, 0]) @ windows[:, 1] / path)

    def to_dict(self) -> dict[str, Any]:
        """The outcome as JSON-compatible data (the trajectory as a list of ``[x, y, heading]``; the
        perturbation, when there was one, as :meth:`PerturbationSample.to_dict
        <alliance.walk.PerturbationSample.to_dict>`)."""
        out = {
            "distance": self.distance,
            "speed": self.speed,
            "energy": self.energy,
            "joint_energy": self.joint_energy_by_name,
            "fell": self.fell,
            "fall_time": self.fall_time,
            "sim_time": self.sim_time,
            "initial_distance": self.initial_distance,
            "trajectory": self.trajectory.tolist(),
        }
        if self.perturbation is not None:
            out["perturbation"] = self.perturbation.to_dict()
        return out
