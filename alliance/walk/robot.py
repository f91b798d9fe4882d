"""The robot: a NAO-scale biped in MuJoCo, model ``nao_v1``, built from :mod:`alliance.walk.facts`.

The MJCF is generated from the facts file (``data/nao_facts.json``), so the numbers live in one place and a
test checks the compiled model against them: 22 hinge joints with the server's anchors, axes (the hip
yaw-pitch at 45°) and ranges; the server's body sizes and masses (total 4.607 kg); every part colliding
with the ground only, never with another part; one velocity motor per joint.

Motors (like the server's): each joint has a MuJoCo ``velocity`` actuator whose control is the commanded
joint speed, limited to ±6.1395 rad/s (``ctrlrange``), reached with a force ``kv·(ω_cmd − ω)`` limited to
±10 N·m (``forcerange``). The position loop on top lives in :mod:`alliance.walk.controller`.

Version history:
    ``nao_v1``: first version.

Departures from the facts (and why):
    - **Armature** 0.01 kg·m² on every joint (the reflected inertia of the motor rotor, which the server's
      model has not). Without it the lightest chains (elbow, head) are so light that a 10 N·m motor changes
      their speed by more than the whole speed range within one 2–5 ms step, and the force-limited motor
      chatters between ±10 N·m, spending phantom energy. The real NAO's geared motors have an armature of
      this order.
    - **Motor gain** ``kv`` = 5 N·m·s/rad: the server's ODE motor reaches the commanded speed within its
      step when 10 N·m allow; MuJoCo's force-limited actuator is integrated explicitly once it saturates,
      so the gain is kept where the motor does not chatter at the 2 ms step (kv·h/(I + armature) < 2 for
      the lightest chain). With the position loop's gain of 50 s⁻¹ a joint is held with about 250 N·m/rad.
      Softer motors (kv = 2) made every gait fall within seconds; see docs/walking.md.
    - **Joint damping** 0.05 N·m·s/rad (numerical hygiene; the server's joints had none).
    - **Drag** of 0.01·v is left out: at walking speeds it is below 0.01 N against a weight of 45 N.
    - **Mass-only bodies** (shoulder, elbow, hip1, hip2, ankle) get the inertia of a 2 cm sphere of their mass.
    - **Friction** μ = 1.0 (sliding; torsional 0.005 m, rolling 0.0001 m), pyramidal cone, condim 3, MuJoCo's
      default soft contacts. The server's friction was effectively unbounded.
    - **Start**: the robot is placed at the gait's nominal pose with its soles 5 mm above the ground
      (the server dropped it from a torso height of 0.4 m with straight legs).
    - **Arms** are held by their motors at a fixed pose, arms down (the server's agents did the same).

Physics: integrator ``implicitfast``, the pyramidal cone, 20 solver iterations at MuJoCo's tolerance 1e-8, unless
another :class:`~alliance.walk.physics.Physics` is given (:mod:`alliance.walk.physics`: the ``converged`` preset).

Example:
    >>> model = build_model()
    >>> model.nu, model.njnt - 1
    (22, 22)
    >>> round(float(model.body_subtreemass[1]), 3)
    4.607
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from alliance.errors import ConfigError
from alliance.walk.facts import SIDES, joint_facts, load_facts, to_mujoco
from alliance.walk.physics import DEFAULT_PHYSICS, Physics

__all__ = [
    "ARMATURE",
    "DEFAULT_TIMESTEP",
    "FRICTION",
    "JOINT_NAMES",
    "MODEL_VERSION",
    "MOTOR_KV",
    "MOTOR_MAX_SPEED",
    "MOTOR_MAX_TORQUE",
    "build_model",
    "build_xml",
]

#: Version of the robot model; part of every result's problem version.
MODEL_VERSION = "nao_v1"

#: Physics step, s: 10 per 20 ms control step (see docs/research/walking.md for the measurement behind the choice).
DEFAULT_TIMESTEP = 0.002

_FACTS = load_facts()
_JOINTS = joint_facts()

#: The 22 hinge joints, in the model's order (also the actuators' order).
JOINT_NAMES: tuple[str, ...] = tuple(j["name"] for j in _JOINTS)

#: Motor limits of every joint: N·m and rad/s.
MOTOR_MAX_TORQUE = float(_FACTS["motor"]["max_torque"])
MOTOR_MAX_SPEED = float(_FACTS["motor"]["max_speed"])

#: Reflected rotor inertia on every joint, kg·m² (a departure, see the module docstring).
ARMATURE = 0.01
#: Velocity-motor gain, N·m per rad/s of speed error.
MOTOR_KV = 5.0
#: Joint damping, N·m·s/rad.
DAMPING = 0.05
#: Sliding friction coefficient between the robot and the ground.
FRICTION = 1.0

_SMALL_RADIUS = 0.02  # m, mass-only bodies are treated as spheres of this radius


def _fmt(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def _sub(a, b):
    return tuple(x - y for x, y in zip(a, b))


def _body_facts() -> dict[str, dict]:
    """MuJoCo-frame facts of each body, keyed by model body name (``left_thigh``, ``torso``...)."""
    bodies = {}
    for body in _FACTS["bodies"]:
        sides = SIDES if body.get("side") else (None,)
        for side in sides:
            name = f"{side}_{body['name']}" if side else body["name"]
            entry = {"mass": float(body["mass"]), "centre": to_mujoco(body["centre"], side), "shape": body.get("shape")}
            if body.get("shape") == "box":
                sx, sy, sz = body["size"]  # server frame: sideways, forward, up
                entry["half"] = (sy / 2, sx / 2, sz / 2)
            elif body.get("shape") == "capsule":
                entry["radius"] = float(body["radius"])
                entry["length"] = float(body["length"])
            elif body.get("shape") == "sphere":
                entry["radius"] = float(body["radius"])
            bodies[name] = entry
    return bodies


# Long for a reason: the model's MJCF text, written out body by body in the order MuJoCo reads it.
def build_xml(timestep: float = DEFAULT_TIMESTEP, physics: Physics = DEFAULT_PHYSICS) -> str:
    """The MJCF text of model ``nao_v1`` with the given physics step and physics.

    Args:
        timestep: Physics step, s; at most 0.005 and a whole fraction of the 0.02 s control period.
        physics: Integrator, friction cone and solver (:mod:`alliance.walk.physics`); the default's text is the
            model's as it always was.

    Returns:
        The MJCF document as a string.

    Raises:
        ConfigError: On a bad step, or a physics that is not a :class:`~alliance.walk.physics.Physics`.
    """
    _check_timestep(timestep)
    _check_physics(physics)
    bodies = _body_facts()
    root = ET.Element("mujoco", model=MODEL_VERSION)
    ET.SubElement(root, "compiler", angle="degree", autolimits="true")
    option = ET.SubElement(
        root,
        "option",
        {
            "timestep": f"{timestep:.6g}",
            "gravity": f"0 0 {-float(_FACTS['gravity']):.6g}",
            **physics.mjcf_option(),
            "ls_iterations": "8",
        },
    )
    # a diverging simulation must show as NaN (our check), not be reset silently by MuJoCo
    ET.SubElement(option, "flag", autoreset="disable")
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth="960", offheight="540")
    ET.SubElement(visual, "quality", shadowsize="2048")
    asset = ET.SubElement(root, "asset")
    ET.SubElement(
        asset,
        "texture",
        name="grid",
        type="2d",
        builtin="checker",
        rgb1=".25 .45 .25",
        rgb2=".22 .40 .22",
        width="512",
        height="512",
    )
    ET.SubElement(asset, "material", name="grass", texture="grid", texrepeat="18 12", reflectance="0")
    ET.SubElement(asset, "material", name="body", rgba=".85 .85 .9 1")
    ET.SubElement(asset, "material", name="limb", rgba=".3 .45 .8 1")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "joint", type="hinge", armature=f"{ARMATURE:g}", damping=f"{DAMPING:g}", limited="true")
    ET.SubElement(
        default,
        "geom",
        contype="1",
        conaffinity="0",
        condim="3",
        friction=f"{FRICTION:g} 0.005 0.0001",
        material="limb",
    )
    ET.SubElement(
        default,
        "velocity",
        kv=f"{MOTOR_KV:g}",
        ctrlrange=f"{-MOTOR_MAX_SPEED:.6g} {MOTOR_MAX_SPEED:.6g}",
        forcerange=f"{-MOTOR_MAX_TORQUE:.6g} {MOTOR_MAX_TORQUE:.6g}",
    )

    world = ET.SubElement(root, "worldbody")
    half_l, half_w = _FACTS["field"]["length"] / 2, _FACTS["field"]["width"] / 2
    ET.SubElement(world, "light", pos="0 0 6", dir="0 0 -1", directional="true")
    # the ground is infinite; the material shows the 18 m x 12 m field
    ET.SubElement(
        world,
        "geom",
        name="floor",
        type="plane",
        size=f"{half_l + 3:g} {half_w + 3:g} 0.1",
        contype="0",
        conaffinity="1",
        material="grass",
        friction=f"{FRICTION:g} 0.005 0.0001",
    )
    for label, (x, y), rgba in (
        ("A", (-half_l, -half_w), "1 .2 .2 1"),
        ("B", (half_l, half_w), "1 .9 .1 1"),
        ("C", (half_l, -half_w), ".2 .6 1 1"),
    ):
        ET.SubElement(
            world,
            "site",
            name=f"corner_{label}",
            type="cylinder",
            pos=f"{x:g} {y:g} 0.001",
            size="0.15 0.001",
            rgba=rgba,
        )

    torso = ET.SubElement(world, "body", name="torso", pos="0 0 0.4")
    ET.SubElement(torso, "freejoint", name="root")
    ET.SubElement(torso, "camera", name="track", mode="trackcom", pos="0 -2.2 0.6", xyaxes="1 0 0 0 0.26 0.97")
    _add_geom(torso, "torso", bodies["torso"], (0.0, 0.0, 0.0), material="body")
    elements = {"torso": (torso, (0.0, 0.0, 0.0))}
    for joint in _JOINTS:
        parent, parent_anchor = elements[joint["parent"]]
        child = ET.SubElement(parent, "body", name=joint["child"], pos=_fmt(_sub(joint["anchor"], parent_anchor)))
        lo, hi = joint["range"]
        ET.SubElement(child, "joint", name=joint["name"], axis=_fmt(joint["axis"]), range=f"{lo:g} {hi:g}")
        facts = bodies[joint["child"]]
        offset = _sub(facts["centre"], joint["anchor"])
        if facts["shape"] is None:
            inertia = 0.4 * facts["mass"] * _SMALL_RADIUS**2
            ET.SubElement(
                child, "inertial", pos=_fmt(offset), mass=f"{facts['mass']:.6g}", diaginertia=_fmt((inertia,) * 3)
            )
        else:
            _add_geom(child, joint["child"], facts, offset)
        elements[joint["child"]] = (child, joint["anchor"])

    actuator = ET.SubElement(root, "actuator")
    for joint in _JOINTS:
        ET.SubElement(actuator, "velocity", name=joint["name"], joint=joint["name"])
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def _add_geom(parent: ET.Element, name: str, facts: dict, offset, material: str | None = None) -> None:
    attrs = {"name": name, "pos": _fmt(offset), "mass": f"{facts['mass']:.6g}"}
    if material:
        attrs["material"] = material
    if facts["shape"] == "box":
        attrs.update(type="box", size=_fmt(facts["half"]))
    elif facts["shape"] == "capsule":
        # the server's (ODE's) capsule length is that of its cylinder, without the caps
        attrs.update(type="capsule", size=f"{facts['radius']:.6g} {facts['length'] / 2:.6g}")
    elif facts["shape"] == "sphere":
        attrs.update(type="sphere", size=f"{facts['radius']:.6g}")
    ET.SubElement(parent, "geom", attrs)


def _check_timestep(timestep: float) -> None:
    control_period = float(_FACTS["control_period"])
    if not (isinstance(timestep, int | float) and math.isfinite(timestep) and 1e-6 <= timestep <= 0.005):
        raise ConfigError(f"the physics step must be a number in [1e-06, 0.005] s, got {timestep!r}")
    n = control_period / timestep
    if abs(n - round(n)) > 1e-6:
        raise ConfigError(
            f"the control period ({control_period} s) must be a whole multiple of the physics step; "
            f"got timestep={timestep} s ({n:.4g} steps per control period); try 0.001, 0.002, 0.004 or 0.005"
        )


def _check_physics(physics: Physics) -> None:
    if not isinstance(physics, Physics):
        raise ConfigError(
            f"physics must be an alliance.walk.Physics (for a preset's name use physics_preset()), got "
            f"{type(physics).__name__} {physics!r}"
        )


def build_model(timestep: float = DEFAULT_TIMESTEP, physics: Physics = DEFAULT_PHYSICS) -> mujoco.MjModel:
    """The compiled model ``nao_v1`` (cached per step and physics; treat it as read-only).

    Args:
        timestep: Physics step, s (see :func:`build_xml`).
        physics: Integrator, friction cone and solver (:mod:`alliance.walk.physics`).

    Returns:
        The compiled :class:`mujoco.MjModel`.

    Raises:
        ConfigError: If the step is not in [1e-06, 0.005] s or does not divide the control period, or the physics is
            not a :class:`~alliance.walk.physics.Physics`.
    """
    _check_physics(physics)
    return _compiled(timestep, physics)


# Unbounded: the episodes' per-thread data hold on to the model they were made for, which must stay the one
# build_model (and WalkTask.model) returns, however many steps and physics a process has used.
@functools.cache
def _compiled(timestep: float, physics: Physics) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(build_xml(timestep, physics))


def joint_ranges(model: mujoco.MjModel) -> np.ndarray:
    """Range of each of the 22 hinge joints, radians, shape (22, 2), in :data:`JOINT_NAMES` order."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in JOINT_NAMES]
    return np.array(model.jnt_range[ids])
