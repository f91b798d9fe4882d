r"""The league's robots as data: what the walking task needs to know of a robot it did not build.

A robot is a description (``alliance/walk/data/robots/<name>.json``), read into a :class:`RobotSpec`:

- ``model``: the name of its folder in the league's package (``resources/robots/<model>/robot.xml``), used as it
  ships, with its ``license``;
- ``legs``: the joint of the model behind each of the gait generator's 12 leg angles (left leg, then right; each
  hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll) and the sign that turns the generator's convention
  into the joint's (the generator's: :mod:`alliance.walk.gait`, a positive hip pitch swings the foot forward, a
  positive roll moves it to the left, a negative hip yaw turns the foot outwards);
- ``nominal_deg``: the standing pose of the legs in the generator's convention (the hip pitch, knee and ankle pitch
  of both legs; the rest 0), and ``hold_deg``: the angle every other joint is held at (0 unless named);
- ``gains``: the PD gains (kp in N·m/rad, kd in N·m·s/rad) of the leg joints, of the others, and of any joint named
  in ``joints`` (kept where the 5 ms step is stable: kd·h/I < 2 for the joint's inertia I): each control step
  the agent sends every joint ``(q*, 0, kp, kd, 0)``, which the server's position and velocity actuators turn into
  τ = clip(kp·(q* − q) − kd·ω, ±τ_max), τ_max the joint's ``actuatorfrcrange`` in the model file;
- ``fall``: the robot has fallen when its torso is below ``height`` (m) or tilted more than ``tilt_deg``;
- ``settle``: the seconds it stands at its nominal pose after it is placed, before the episode's clock starts;
- ``reference_gait``: a gait that walks the scenario on it (9 parameters) and ``reference_note``, how it was found.

:meth:`RobotSpec.resolve` binds a description to an installation of the server (:mod:`.install`): it loads the
model file with this project's MuJoCo, checks that every joint it names exists, and returns a :class:`Robot` with
the joints in the order the server reports them (its ``jointpos`` sensors), each joint's perception and effector
names, ranges and torque limits, and the digest of the files.

Example:
    >>> spec = robot_spec("K1")
    >>> spec.model, spec.license, len(spec.legs)
    ('K1', 'BSD-3-Clause', 12)
    >>> robot_spec("K9")
    Traceback (most recent call last):
    ...
    alliance.errors.ConfigError: unknown robot 'K9': expected one of K1, T1
"""

from __future__ import annotations

import functools
import json
import math
import types
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from alliance.errors import ConfigError, LeagueError
from alliance.walk.league.install import LeagueInstall, model_digest

__all__ = ["LEG_ANGLES", "ROBOTS", "Robot", "RobotSpec", "robot_spec"]

#: The gait generator's leg angles, per leg, in its order.
LEG_ANGLES = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
_NOMINAL_KEYS = ("hip_pitch", "knee", "ankle_pitch")


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """A robot's description (module docstring), as read from its data file.

    Attributes:
        name: The name ``--robot`` picks it by.
        model: Its folder in the league's package.
        maker: Who built it.
        license: The license of its model files.
        legs: 12 pairs (joint name, sign), left leg then right, in :data:`LEG_ANGLES` order.
        nominal_deg: Standing hip pitch, knee and ankle pitch, degrees, in the generator's convention.
        hold_deg: Joint name -> degrees every other joint is held at (0 when not named).
        leg_gains: (kp, kd) of the leg joints.
        other_gains: (kp, kd) of every other joint.
        joint_gains: Joint name -> (kp, kd), over the two above.
        fall_height: Torso height below which it has fallen, m.
        fall_tilt: Torso tilt beyond which it has fallen, rad.
        settle: Seconds it stands after being placed, before the episode starts.
        reference_gait: Its reference gait, the 9 parameters (what ``--preset reference`` and ``--start-from
            reference`` name on this robot), and ``reference_note``: where it comes from.
    """

    name: str
    model: str
    maker: str
    license: str
    legs: tuple[tuple[str, int], ...]
    nominal_deg: Mapping[str, float]
    hold_deg: Mapping[str, float]
    leg_gains: tuple[float, float]
    other_gains: tuple[float, float]
    joint_gains: Mapping[str, tuple[float, float]]
    fall_height: float
    fall_tilt: float
    settle: float
    reference_gait: tuple[float, ...] = ()
    reference_note: str = ""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RobotSpec:
        """A description from its data file's dictionary.

        Raises:
            ConfigError: On a missing or malformed entry (the message names it).
        """
        name = data.get("name", "?")
        try:
            legs = tuple((str(j), int(s)) for side in ("left", "right") for j, s in data["legs"][side])
            nominal = {k: float(data["nominal_deg"][k]) for k in _NOMINAL_KEYS}
            hold = {str(k): float(v) for k, v in data.get("hold_deg", {}).items()}
            kp, kd = (float(v) for v in data["gains"]["legs"])
            okp, okd = (float(v) for v in data["gains"]["others"])
            per_joint = {str(j): (float(g[0]), float(g[1])) for j, g in data["gains"].get("joints", {}).items()}
            spec = cls(
                name=str(data["name"]),
                model=str(data["model"]),
                maker=str(data.get("maker", "")),
                license=str(data["license"]),
                legs=legs,
                nominal_deg=types.MappingProxyType(nominal),
                hold_deg=types.MappingProxyType(hold),
                leg_gains=(kp, kd),
                other_gains=(okp, okd),
                joint_gains=types.MappingProxyType(per_joint),
                fall_height=float(data["fall"]["height"]),
                fall_tilt=math.radians(float(data["fall"]["tilt_deg"])),
                settle=float(data["settle"]),
                reference_gait=tuple(float(v) for v in data.get("reference_gait", ())),
                reference_note=str(data.get("reference_note", "")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"robot {name}: malformed description ({type(exc).__name__}: {exc})") from None
        if len(spec.legs) != 12 or any(s not in (-1, 1) for _, s in spec.legs):
            raise ConfigError(f"robot {name}: legs must name 6 joints per leg, each with a sign of 1 or -1")
        values = (
            *spec.leg_gains,
            *spec.other_gains,
            *(v for g in per_joint.values() for v in g),
            spec.fall_height,
            spec.settle,
        )
        if not all(math.isfinite(v) and v >= 0 for v in values):
            raise ConfigError(f"robot {name}: gains, fall height and settle time must be finite and >= 0")
        if spec.reference_gait and len(spec.reference_gait) != 9:
            raise ConfigError(f"robot {name}: reference_gait must be the 9 gait parameters")
        if round(spec.settle / 0.02, 6) != round(spec.settle / 0.02):
            raise ConfigError(f"robot {name}: settle must be a whole number of 0.02 s control steps")
        return spec

    def resolve(self, install: LeagueInstall) -> Robot:
        """This robot on the model files of ``install`` (module docstring).

        Raises:
            LeagueError: If the package lacks the robot or its model lacks a joint the description names.
        """
        return _resolve(self, install)


def _load_specs() -> dict[str, RobotSpec]:
    folder = resources.files("alliance.walk").joinpath("data/robots")
    specs = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".json"):
            spec = RobotSpec.from_dict(json.loads(entry.read_text(encoding="utf-8")))
            specs[spec.name] = spec
    return specs


#: The league robots by name (read-only).
ROBOTS: Mapping[str, RobotSpec] = types.MappingProxyType(_load_specs())


def robot_spec(name: str) -> RobotSpec:
    """The description of the league robot ``name``.

    Raises:
        ConfigError: On an unknown name (the message lists the known ones).
    """
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown robot {name!r}: expected one of {', '.join(ROBOTS)}") from None


@dataclass(frozen=True, eq=False)
class Robot:
    """A robot description bound to the model files of one installation of the server.

    Attributes:
        spec: The description.
        install: The installation whose files it uses.
        digest: SHA-256 of its model folder and the world file (:func:`~.install.model_digest`).
        joints: The model's joint names, in the order the server reports them.
        perception_names: Each joint's name in the server's perceptions (``q_llj1``...), in ``joints`` order.
        effector_names: Each joint's effector (``lle1``...), in ``joints`` order.
        ranges: (n, 2) joint ranges, rad.
        torque_limits: (n,) largest |τ| of each joint, N·m.
        kp: (n,) position gains, N·m/rad.
        kd: (n,) damping gains, N·m·s/rad.
        hold: (n,) the angles the joints stand at, rad, legs included (their nominal pose).
        leg_index: (12,) the joint index of each of the generator's leg angles.
        leg_sign: (12,) the sign of each.
        leg_nominal: The 12 nominal leg angles in the generator's convention, rad.
    """

    spec: RobotSpec
    install: LeagueInstall
    digest: str
    joints: tuple[str, ...]
    perception_names: tuple[str, ...]
    effector_names: tuple[str, ...]
    ranges: np.ndarray
    torque_limits: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    hold: np.ndarray
    leg_index: np.ndarray
    leg_sign: np.ndarray
    leg_nominal: tuple[float, ...]

    @property
    def folder(self) -> Path:
        """The robot's folder in the installation."""
        return self.install.robot_folder(self.spec.model)

    @property
    def version(self) -> str:
        """What defines the robot in a problem's version: the package, the model and its files' digest."""
        return f"rcsssmj {self.install.version} {self.spec.model} sha256:{self.digest[:16]}"

    def leg_targets(self, functional: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The generator's 12 leg angles written into the robot's joint targets ``out`` (clipped to the ranges)."""
        out[self.leg_index] = functional * self.leg_sign
        np.clip(out, self.ranges[:, 0], self.ranges[:, 1], out=out)
        return out


@functools.lru_cache(maxsize=8)
def _resolve(spec: RobotSpec, install: LeagueInstall) -> Robot:
    folder = install.robot_folder(spec.model)
    try:
        model_spec = mujoco.MjSpec.from_file(str(folder / "robot.xml"))
        model = model_spec.compile()
    except Exception as exc:  # MuJoCo raises ValueError and its own errors
        raise LeagueError(f"the model of {spec.name} ({folder / 'robot.xml'}) does not load: {exc}") from None
    sensors = [(s.name, s.objname) for s in model_spec.sensors if s.type == mujoco.mjtSensor.mjSENS_JOINTPOS]
    joints = tuple(joint for _, joint in sensors)
    perception = tuple(name for name, _ in sensors)
    effector_of = {}
    for actuator in model_spec.actuators:
        if actuator.name.endswith("_pos"):
            effector_of[actuator.target] = actuator.name[: -len("_pos")]
    missing = [j for j in joints if j not in effector_of]
    named = [j for j, _ in spec.legs] + list(spec.hold_deg) + list(spec.joint_gains)
    unknown = [j for j in named if j not in joints]
    if missing or unknown:
        raise LeagueError(
            f"robot {spec.name}: the model {folder / 'robot.xml'} has no effector for {missing} and no joint "
            f"{unknown}: the description does not fit rcsssmj {install.version}"
        )
    n = len(joints)
    ranges = np.array([model.joint(j).range for j in joints], dtype=float)
    limits = np.array([abs(model.jnt_actfrcrange[model.joint(j).id]).max() for j in joints], dtype=float)
    leg_index = np.array([joints.index(j) for j, _ in spec.legs])
    leg_sign = np.array([float(s) for _, s in spec.legs])
    is_leg = np.zeros(n, dtype=bool)
    is_leg[leg_index] = True
    kp = np.where(is_leg, spec.leg_gains[0], spec.other_gains[0])
    kd = np.where(is_leg, spec.leg_gains[1], spec.other_gains[1])
    for joint, (jkp, jkd) in spec.joint_gains.items():
        kp[joints.index(joint)], kd[joints.index(joint)] = jkp, jkd
    nominal_leg = [0.0] * 12
    for side in (0, 6):
        for key in _NOMINAL_KEYS:
            nominal_leg[side + LEG_ANGLES.index(key)] = math.radians(spec.nominal_deg[key])
    hold = np.zeros(n)
    for joint, degrees in spec.hold_deg.items():
        hold[joints.index(joint)] = math.radians(degrees)
    hold[leg_index] = np.array(nominal_leg) * leg_sign
    np.clip(hold, ranges[:, 0], ranges[:, 1], out=hold)
    for array in (ranges, limits, kp, kd, hold, leg_index, leg_sign):
        array.setflags(write=False)
    return Robot(
        spec=spec,
        install=install,
        digest=model_digest(folder, install.world_file),
        joints=joints,
        perception_names=perception,
        effector_names=tuple(effector_of[j] for j in joints),
        ranges=ranges,
        torque_limits=limits,
        kp=kp,
        kd=kd,
        hold=hold,
        leg_index=leg_index,
        leg_sign=leg_sign,
        leg_nominal=tuple(nominal_leg),
    )
