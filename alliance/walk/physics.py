"""The physics settings of the walking task: MuJoCo's integrator, friction cone and constraint solver.

A :class:`Physics` is part of the robot model the task runs on (:func:`alliance.walk.robot.build_model` compiles
one model per physics step and physics) and, when it is not :data:`DEFAULT_PHYSICS`, of the problem's version
(``;physics=<integrator>/<cone>/<iterations>/<tolerance>``), so that a run recorded under one physics is never
resumed under another.

Presets, by name (:data:`PHYSICS_PRESETS`, :func:`physics_preset`):

- ``default`` (:data:`DEFAULT_PHYSICS`): the model's physics since ``nao_v1``, integrator ``implicitfast``,
  pyramidal friction cone, 20 solver iterations, MuJoCo's default tolerance 1e-8. Every recorded run used it.
- ``converged`` (:data:`CONVERGED`): integrator ``euler``, elliptic cone, 100 iterations, tolerance 1e-10, the
  setting that at the 2 ms step agrees with the finest physics measured (0.25 ms, elliptic cone, 100
  iterations) on 18 of the 19 determinate gaits, never walks where the finest falls, spends within 1.4% of
  its energy and costs the same CPU time as ``default`` (docs/walking.md, "Does the physics converge?";
  docs/research/physics-convergence.md). The physics of ``alliance optimize``'s default problem
  (:mod:`alliance.walk.problems`), not the task's: a gait found under one physics is a different
  result under the other.

Example:
    >>> CONVERGED.label, CONVERGED.version_tag
    ('euler/elliptic/100/1e-10', ';physics=euler/elliptic/100/1e-10')
    >>> DEFAULT_PHYSICS.version_tag, physics_preset("default") is DEFAULT_PHYSICS
    ('', True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco

from alliance.errors import ConfigError

__all__ = [
    "CONE_NAMES",
    "CONVERGED",
    "DEFAULT_PHYSICS",
    "INTEGRATORS",
    "PHYSICS_PRESETS",
    "PRESET_HELP",
    "Physics",
    "physics_preset",
]

#: MuJoCo's integrators, by their names here (MJCF spells two otherwise: :data:`_MJCF_INTEGRATORS`).
INTEGRATORS = {
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
}
_MJCF_INTEGRATORS = {"euler": "Euler", "rk4": "RK4"}
#: MuJoCo's friction cones, by the name MJCF gives them.
CONE_NAMES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}

#: MuJoCo's own solver tolerance: the model's MJCF names a tolerance only when it is another.
MUJOCO_TOLERANCE = 1e-8


@dataclass(frozen=True)
class Physics:
    """MuJoCo's settings of the walking task's model (the rest of the model is ``nao_v1``'s).

    Attributes:
        integrator: ``implicitfast``, ``euler``, ``rk4`` or ``implicit``.
        cone: The friction cone, ``pyramidal`` or ``elliptic``.
        iterations: The constraint solver's iterations at most, >= 1.
        tolerance: The solver's tolerance, a positive number.

    Raises:
        ConfigError: On an unknown integrator or cone, or a bad number.

    Example:
        >>> Physics("rk4").label
        'rk4/pyramidal/20/1e-08'
        >>> Physics(cone="round")
        Traceback (most recent call last):
            ...
        alliance.errors.ConfigError: physics cone must be one of pyramidal, elliptic, got 'round'
    """

    integrator: str = "implicitfast"
    cone: str = "pyramidal"
    iterations: int = 20
    tolerance: float = MUJOCO_TOLERANCE

    def __post_init__(self) -> None:
        if not isinstance(self.integrator, str) or self.integrator not in INTEGRATORS:
            raise ConfigError(f"physics integrator must be one of {', '.join(INTEGRATORS)}, got {self.integrator!r}")
        if not isinstance(self.cone, str) or self.cone not in CONE_NAMES:
            raise ConfigError(f"physics cone must be one of {', '.join(CONE_NAMES)}, got {self.cone!r}")
        if isinstance(self.iterations, bool) or not isinstance(self.iterations, int) or self.iterations < 1:
            raise ConfigError(f"physics iterations must be a whole number >= 1, got {self.iterations!r}")
        tolerance = self.tolerance
        if isinstance(tolerance, bool) or not isinstance(tolerance, int | float):
            raise ConfigError(f"physics tolerance must be a positive number, got {tolerance!r}")
        if not (math.isfinite(tolerance) and tolerance > 0):
            raise ConfigError(f"physics tolerance must be a positive number, got {tolerance!r}")
        object.__setattr__(self, "tolerance", float(tolerance))

    @property
    def label(self) -> str:
        """``<integrator>/<cone>/<iterations>/<tolerance>``, the tolerance exactly (``repr``)."""
        return f"{self.integrator}/{self.cone}/{self.iterations}/{self.tolerance!r}"

    @property
    def version_tag(self) -> str:
        """The problem version's suffix: empty for :data:`DEFAULT_PHYSICS`, else ``;physics=<label>``."""
        return "" if self == DEFAULT_PHYSICS else f";physics={self.label}"

    @property
    def name(self) -> str | None:
        """The preset's name this physics is (:data:`PHYSICS_PRESETS`), or ``None``."""
        return next((name for name, preset in PHYSICS_PRESETS.items() if preset == self), None)

    def mjcf_option(self) -> dict[str, str]:
        """The attributes of the MJCF ``<option>`` this physics sets (no tolerance when it is MuJoCo's own, so
        that the default model's text stays what it always was)."""
        integrator = _MJCF_INTEGRATORS.get(self.integrator, self.integrator)
        attrs = {"integrator": integrator, "cone": self.cone, "iterations": str(self.iterations)}
        if self.tolerance != MUJOCO_TOLERANCE:
            attrs["tolerance"] = repr(self.tolerance)
        return attrs

    def check(self, model: Any) -> bool:
        """Whether a compiled model's ``opt`` has this physics."""
        opt = model.opt
        return (
            int(opt.integrator) == int(INTEGRATORS[self.integrator])
            and int(opt.cone) == int(CONE_NAMES[self.cone])
            and int(opt.iterations) == self.iterations
            and float(opt.tolerance) == self.tolerance
        )


#: The model's physics since ``nao_v1``: every recorded run's.
DEFAULT_PHYSICS = Physics()
#: Where the physics converges at the 2 ms step (module docstring); the default problem's, not the task's default.
CONVERGED = Physics(integrator="euler", cone="elliptic", iterations=100, tolerance=1e-10)

#: The presets, by name.
PHYSICS_PRESETS: dict[str, Physics] = {"default": DEFAULT_PHYSICS, "converged": CONVERGED}
#: What each preset is, in words.
PRESET_HELP = {
    "default": "today's: implicitfast, pyramidal cone, 20 iterations, tolerance 1e-8",
    "converged": "euler, elliptic cone, 100 iterations, tolerance 1e-10: agrees with the finest physics",
}


def physics_preset(name: str | Physics) -> Physics:
    """The physics of a preset's name (a :class:`Physics` is returned as it is).

    Raises:
        ConfigError: On an unknown name, naming the known ones.

    Example:
        >>> physics_preset("converged") == CONVERGED
        True
    """
    if isinstance(name, Physics):
        return name
    if isinstance(name, str) and name in PHYSICS_PRESETS:
        return PHYSICS_PRESETS[name]
    raise ConfigError(f"unknown physics {name!r}; known: {', '.join(PHYSICS_PRESETS)}")
