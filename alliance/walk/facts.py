"""The numbers of the simulated NAO of the 2010–2011 RoboCup 3D server, as data.

The facts live in ``alliance/walk/data/nao_facts.json`` (server frame: +x right, +y forward, +z up; metres,
kilograms, degrees; right side shown, the left side mirrors x). The robot model :mod:`alliance.walk.robot`
is built from them and a test checks the compiled model against them. This module only loads the data and
converts it to MuJoCo's frame (x forward, y left, z up):

    x_mujoco = y_server,  y_mujoco = -x_server,  z_mujoco = z_server.

Example:
    >>> facts = load_facts()
    >>> round(facts["total_mass"], 3)
    4.607
    >>> to_mujoco((0.055, -0.01, -0.115), side="left")
    (-0.01, 0.055, -0.115)
"""

from __future__ import annotations

import copy
import functools
import json
from importlib import resources
from typing import Any

__all__ = ["SIDES", "joint_facts", "load_facts", "to_mujoco"]

#: The two sides, in the order the joints of a side are listed: left first, like NAO's own naming.
SIDES = ("left", "right")


@functools.cache
def _load() -> dict[str, Any]:
    text = resources.files("alliance.walk").joinpath("data/nao_facts.json").read_text(encoding="utf-8")
    return json.loads(text)


def load_facts() -> dict[str, Any]:
    """The facts as a fresh dictionary (a deep copy: callers may modify it)."""
    return copy.deepcopy(_load())


def to_mujoco(point: tuple[float, float, float], side: str | None = None) -> tuple[float, float, float]:
    """A point or axis of the server frame (right side) in MuJoCo's frame, mirrored for ``side="left"``.

    Args:
        point: ``(x, y, z)`` in the server frame, as listed for the right side.
        side: ``"left"`` mirrors the sideways coordinate; ``"right"`` or ``None`` keeps it.

    Returns:
        ``(x, y, z)`` in MuJoCo's frame (x forward, y left, z up).
    """
    x, y, z = (float(v) for v in point)
    if side == "left":
        x = -x
    return (y, -x if x != 0.0 else 0.0, z)


def joint_facts() -> list[dict[str, Any]]:
    """One entry per hinge joint of the model, in model order, with MuJoCo-frame anchor and axis.

    Each entry has ``name`` (e.g. ``"left_knee_pitch"``), ``server`` (e.g. ``"llj4"``), ``side``,
    ``parent``/``child`` body names, ``anchor`` and ``axis`` (MuJoCo frame) and ``range`` (degrees).
    """
    joints = _load()["joints"]
    out = []
    for joint in joints:
        if not joint.get("side"):
            out.append(
                {
                    "name": joint["name"],
                    "server": joint["server"],
                    "side": None,
                    "parent": joint["parent"],
                    "child": joint["child"],
                    "anchor": to_mujoco(joint["anchor"]),
                    "axis": to_mujoco(joint["axis"]),
                    "range": tuple(joint["range"]),
                }
            )
    # limb by limb (arms, then legs), each side's chain from the torso outwards: the model's dof order
    for limb in ("a", "l"):
        for side in SIDES:
            for joint in joints:
                if not joint.get("side") or joint["server"][0] != limb:
                    continue
                axis = joint.get(f"axis_{side}", joint.get("axis"))
                parent = joint["parent"]
                out.append(
                    {
                        "name": f"{side}_{joint['name']}",
                        "server": side[0] + joint["server"],
                        "side": side,
                        "parent": parent if parent == "torso" else f"{side}_{parent}",
                        "child": f"{side}_{joint['child']}",
                        "anchor": to_mujoco(joint["anchor"], side),
                        # axes are listed per side where they differ, so they are not mirrored again
                        "axis": to_mujoco(axis),
                        "range": tuple(joint[f"range_{side}"]),
                    }
                )
    return out
