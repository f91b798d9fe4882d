"""What one episode of the walking task gives: its :class:`WalkOutcome`, or :class:`SimulationDiverged`.

Kept apart from the episode itself (:mod:`alliance.walk.task`) so that what reads outcomes, the robust problems of
:mod:`alliance.walk.robust` among them, needs nothing of the task, which builds on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from alliance.errors import AllianceError
from alliance.walk.perturb import PerturbationSample
from alliance.walk.robot import JOINT_NAMES

__all__ = ["SimulationDiverged", "WalkOutcome"]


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
