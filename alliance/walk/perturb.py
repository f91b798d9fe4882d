r"""Perturbed episodes: small seeded differences in start, ground and robot, to find gaits that keep walking.

A :class:`Perturbation` says which kinds of difference an episode gets and how large (its *scales*); a seed
draws one :class:`PerturbationSample`, the concrete values of one episode; :meth:`WalkTask.episode
<alliance.walk.WalkTask.episode>` runs it. The kinds, each off (``None``) unless given a scale, with the
draw (U(a, b) uniform, each joint, body or motor independently):

=================  ===============  ==========================================================================
kind               default scale    what one episode gets
=================  ===============  ==========================================================================
``start_position`` 0.05 m           start (x, y) moved by (U(−s, s), U(−s, s)), m
``start_heading``  5°               initial heading turned by U(−s, s), degrees
``joint_angles``   1°               each of the 22 initial joint angles moved by U(−s, s) (then clipped to
                                    its range); the soles still start 5 mm above the ground
``friction``       0.3              sliding friction of every contact × f, f ~ U(1 − s, 1 + s) (0.7–1.3)
``mass``           0.05             each body's mass and inertia × U(1 − s, 1 + s) (±5%)
``motor_gain``     0.10             each motor's gain kv × U(1 − s, 1 + s) (±10%)
``push``           1.0 N·s          one horizontal force of s / 0.1 s on the torso's centre of mass for
                                    0.1 s (5 control steps), starting at a control step drawn uniformly from
                                    those where it ends within the episode, in a direction U(0°, 360°)
``timesteps``      (0.002, 0.001)   the physics step, s, one of these, equally likely
=================  ===============  ==========================================================================

MuJoCo gives a contact the larger friction of its two geoms, so ``friction`` scales every geom's (the
ground's and the robot's) sliding coefficient by the same f; the torsional and rolling coefficients stay.
``mass`` recomputes MuJoCo's derived constants (``mj_setConst``: subtree masses, the constraint solver's
inverse weights), as if the robot had been built with those masses.

**Reproducibility.** One seed gives one sample: the seed (an int ≥ 0; a ``numpy.random.Generator`` gives
one; ``None`` fresh entropy) makes a ``numpy.random.SeedSequence``, which spawns one stream per kind, in the
fixed order of :data:`KINDS`. A kind's draw therefore depends only on the seed and its own scale
(proportionally: the draws are the scale times a unit draw), never on which other kinds are on: K episodes
with seeds 0..K−1 are common random numbers for any two gaits and any two perturbations. The sample keeps
the seed actually used (``sample.seed``), also for ``None``.

**The cached model is never modified.** The model and data that :class:`~alliance.walk.WalkTask` caches per
process are used as they are when a sample leaves the model alone (start, heading, joints, push). Samples
that change the model (friction, mass, motor gain) run on a working copy made once per process and physics
step, into which each episode writes every perturbable field from the pristine model (times its factors)
before it runs: nothing depends on the episode before. That costs 0.23 ms per episode against 0.31 ms for
modifying the cached model and restoring it afterwards (and 1.8 ms once for the copy; see docs/research/walking.md).

Presets (module constants): :data:`NONE` (no perturbation: the unperturbed episode, bit for bit),
:data:`START` (start position and heading), :data:`DEFAULT` (every kind at its default scale),
:data:`FIXED_STEP` (``fixed-step``: every kind but the physics step, at the task's own step);
:data:`PRESETS` names them for the command line, and :meth:`Perturbation.parse` reads a name or JSON.

Example:
    >>> from alliance.walk import REFERENCE_GAIT, WalkTask
    >>> task = WalkTask(duration=1.0)
    >>> a = task.episode(REFERENCE_GAIT, DEFAULT, seed=7)
    >>> b = task.episode(REFERENCE_GAIT, DEFAULT, seed=7)
    >>> a.distance == b.distance, a.distance == task.run(REFERENCE_GAIT).distance
    (True, False)
    >>> Perturbation.of("friction", mass=0.02)
    Perturbation(friction=0.3, mass=0.02)
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np

from alliance.errors import ConfigError
from alliance.optim._json import loads_bounded
from alliance.optim._rng import fresh_seed
from alliance.walk.facts import joint_facts
from alliance.walk.gait import CONTROL_PERIOD
from alliance.walk.robot import JOINT_NAMES, _check_timestep

__all__ = [
    "BODY_NAMES",
    "DEFAULT",
    "DEFAULT_SCALES",
    "FIXED_STEP",
    "KINDS",
    "NONE",
    "PRESETS",
    "PUSH_DURATION",
    "PUSH_SECTORS",
    "START",
    "Perturbation",
    "PerturbationSample",
    "Push",
]

#: The kinds of perturbation, in the order of their random streams (see the module docstring).
KINDS: tuple[str, ...] = (
    "start_position",
    "start_heading",
    "joint_angles",
    "friction",
    "mass",
    "motor_gain",
    "push",
    "timesteps",
)

#: Default scale of each kind: m, degrees, degrees, relative, relative, relative, N·s, physics steps in s.
DEFAULT_SCALES: Mapping[str, Any] = {
    "start_position": 0.05,
    "start_heading": 5.0,
    "joint_angles": 1.0,
    "friction": 0.3,
    "mass": 0.05,
    "motor_gain": 0.10,
    "push": 1.0,
    "timesteps": (0.002, 0.001),
}

#: The quarters of a push's direction relative to the robot's heading (:meth:`Push.sector`).
PUSH_SECTORS: tuple[str, ...] = ("front", "left", "back", "right")

#: How long a push lasts, s (5 control steps).
PUSH_DURATION = 0.1
_PUSH_TICKS = int(round(PUSH_DURATION / CONTROL_PERIOD))

_UNITS = {
    "start_position": "m",
    "start_heading": "degrees",
    "joint_angles": "degrees",
    "push": "N·s",
}
_RELATIVE = ("friction", "mass", "motor_gain")
#: The largest scale of each absolute kind: far beyond any perturbation of interest (a push of 20 N·s changes the
#: robot's velocity by 4.4 m/s), and below what breaks the simulation (MuJoCo's "unstable" warnings at 1e6 N·s).
_MAX = {"start_position": 5.0, "start_heading": 180.0, "joint_angles": 45.0, "push": 20.0}

#: The bodies whose masses ``mass`` scales, in the model's order (every body but the world): the torso, then
#: the child of each joint in joint order.
BODY_NAMES: tuple[str, ...] = ("torso", *(joint["child"] for joint in joint_facts()))


def _scale(name: str, value: Any) -> float | tuple[float, ...] | None:
    """A checked scale for kind ``name`` (``None`` stays off)."""
    if value is None:
        return None
    if name == "timesteps":
        steps = (value,) if isinstance(value, int | float) and not isinstance(value, bool) else value
        try:
            steps = tuple(float(v) for v in steps)
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f"timesteps must be a physics step or a list of them, s (for example [0.002, 0.001]), got {value!r}"
            ) from exc
        if not steps:
            raise ConfigError("timesteps must name at least one physics step, s (for example [0.002, 0.001])")
        for step in steps:
            try:
                _check_timestep(step)
            except ConfigError as exc:
                raise ConfigError(f"timesteps: {exc}") from None
        return steps
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(f"{name} must be a number (its scale), got {value!r}")
    scale = float(value)
    if not math.isfinite(scale) or scale < 0:
        unit = f" {_UNITS[name]}" if name in _UNITS else ""
        raise ConfigError(f"{name} must be a scale >= 0{unit} (default {DEFAULT_SCALES[name]}), got {value!r}")
    if name in _RELATIVE and scale >= 1:
        raise ConfigError(
            f"{name} must be a relative scale in [0, 1): the factor is drawn from [1 - {name}, 1 + {name}] "
            f"and must stay positive (default {DEFAULT_SCALES[name]}: {1 - DEFAULT_SCALES[name]:g}-"
            f"{1 + DEFAULT_SCALES[name]:g}), got {value!r}"
        )
    if name in _MAX and scale > _MAX[name]:
        raise ConfigError(f"{name} must be at most {_MAX[name]:g} {_UNITS[name]}, got {value!r}")
    return scale


def seed_entropy(seed: Any) -> int:
    """The seed as the non-negative integer entropy of a ``SeedSequence`` (drawn for a Generator or None).

    Raises:
        ConfigError: If it is not an int >= 0, a ``numpy.random.Generator`` or None.
    """
    if seed is None:
        return fresh_seed()
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(0, 2**63))
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed must be an integer >= 0, a numpy.random.Generator or None, got {seed!r}")
    return int(seed)


@dataclass(frozen=True)
class Push:
    """One push of a perturbed episode: a horizontal force on the torso's centre of mass.

    Attributes:
        time: When it starts, s (a whole number of control steps).
        force: Its (x, y) components, N, world frame; held for :data:`PUSH_DURATION`.
    """

    time: float
    force: tuple[float, float]

    @property
    def impulse(self) -> float:
        """Its impulse, N·s."""
        return math.hypot(*self.force) * PUSH_DURATION

    @property
    def control_step(self) -> int:
        """The control step it starts at (its time is a whole number of control steps)."""
        return int(round(self.time / CONTROL_PERIOD))

    def direction(self, heading: float) -> float:
        """The push's direction relative to a robot facing ``heading`` (rad), degrees in (−180, 180]:
        0 pushes it forward, 90 to its left, ±180 backward, −90 to its right.

        Example:
            >>> Push(1.0, (0.0, 10.0)).direction(math.pi / 2), Push(1.0, (0.0, 10.0)).direction(0.0)
            (0.0, 90.0)
        """
        angle = math.degrees(math.atan2(self.force[1], self.force[0]) - heading) % 360.0
        return angle - 360.0 if angle > 180.0 else angle

    @staticmethod
    def sector(direction: float) -> str:
        """The quarter a relative direction (degrees, :meth:`direction`) falls in: one of
        :data:`PUSH_SECTORS`, each 90° wide and centred on 0 (front), 90 (left), 180 (back), −90 (right);
        a direction on a border belongs to front or back.

        Example:
            >>> [Push.sector(a) for a in (0.0, 45.0, 60.0, 180.0, -100.0)]
            ['front', 'front', 'left', 'back', 'right']
        """
        a = abs(direction)
        if a <= 45.0:
            return "front"
        if a >= 135.0:
            return "back"
        return "left" if direction > 0 else "right"


@dataclass(frozen=True)
class PerturbationSample:
    """The concrete perturbation of one episode, drawn by :meth:`Perturbation.sample` (``None``: not perturbed).

    Attributes:
        seed: The seed the draw was made from (an int; give it to :meth:`Perturbation.sample` to draw again).
        start_offset: Added to the start (x, y), m.
        heading_offset: Added to the initial heading, degrees.
        joint_offsets: Added to the 22 initial joint angles, rad, in ``JOINT_NAMES`` order.
        friction: Factor on the sliding friction of every contact.
        mass: Factor on the mass and inertia of each body, in :data:`BODY_NAMES` order.
        motor_gain: Factor on the gain of each motor, in ``JOINT_NAMES`` order.
        push: The push, or ``None``.
        timestep: The physics step, s, or ``None`` for the task's.
    """

    seed: int
    start_offset: tuple[float, float] | None = None
    heading_offset: float | None = None
    joint_offsets: tuple[float, ...] | None = None
    friction: float | None = None
    mass: tuple[float, ...] | None = None
    motor_gain: tuple[float, ...] | None = None
    push: Push | None = None
    timestep: float | None = None

    def __post_init__(self) -> None:
        # normally made by Perturbation.sample; checked anyway, since one can be built by hand and replayed
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) or self.seed < 0:
            raise ConfigError(f"a sample's seed must be an integer >= 0, got {self.seed!r}")
        sizes = {"joint_offsets": len(JOINT_NAMES), "mass": len(BODY_NAMES), "motor_gain": len(JOINT_NAMES)}
        for name, n in sizes.items():
            value = getattr(self, name)
            if value is not None and len(value) != n:
                raise ConfigError(f"a sample's {name} must hold {n} values, got {len(value)}")
        for name in ("friction", "mass", "motor_gain"):
            value = getattr(self, name)
            if value is not None and not all(math.isfinite(v) and v > 0 for v in np.atleast_1d(value)):
                raise ConfigError(f"a sample's {name} factors must be positive and finite, got {value!r}")
        if self.timestep is not None:
            _check_timestep(self.timestep)

    @property
    def changes_model(self) -> bool:
        """Whether the episode runs on a modified model (friction, mass or motor gain)."""
        return self.friction is not None or self.mass is not None or self.motor_gain is not None

    def to_dict(self) -> dict[str, Any]:
        """The sample as JSON-compatible data (only what is perturbed; per-joint and per-body factors by name)."""
        out: dict[str, Any] = {"seed": self.seed}
        if self.start_offset is not None:
            out["start_offset"] = list(self.start_offset)
        if self.heading_offset is not None:
            out["heading_offset"] = self.heading_offset
        if self.joint_offsets is not None:
            out["joint_offsets"] = dict(zip(JOINT_NAMES, self.joint_offsets))
        if self.friction is not None:
            out["friction"] = self.friction
        if self.mass is not None:
            out["mass"] = dict(zip(BODY_NAMES, self.mass))
        if self.motor_gain is not None:
            out["motor_gain"] = dict(zip(JOINT_NAMES, self.motor_gain))
        if self.push is not None:
            out["push"] = {"time": self.push.time, "force": list(self.push.force)}
        if self.timestep is not None:
            out["timestep"] = self.timestep
        return out

    def apply_to(self, model: mujoco.MjModel, pristine: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Write every perturbable field of ``model`` from ``pristine`` times this sample's factors.

        Friction, masses, inertias and motor gains are all rewritten (unperturbed ones as the pristine
        values), then MuJoCo's derived constants recomputed, so that the result depends on this sample alone.

        Args:
            model: The working copy to write (never the cached model).
            pristine: The unmodified model of the same physics step.
            data: Scratch data of the model, for ``mj_setConst`` (its state is overwritten).
        """
        np.copyto(model.geom_friction, pristine.geom_friction)
        if self.friction is not None:
            model.geom_friction[:, 0] *= self.friction
        np.copyto(model.body_mass, pristine.body_mass)
        np.copyto(model.body_inertia, pristine.body_inertia)
        if self.mass is not None:
            factors = np.array(self.mass)
            model.body_mass[1:] *= factors
            model.body_inertia[1:] *= factors[:, None]
        # a velocity motor: force = kv·ctrl − kv·ω (gainprm[0] = kv, biasprm[2] = −kv)
        np.copyto(model.actuator_gainprm, pristine.actuator_gainprm)
        np.copyto(model.actuator_biasprm, pristine.actuator_biasprm)
        if self.motor_gain is not None:
            factors = np.array(self.motor_gain)
            model.actuator_gainprm[:, 0] *= factors
            model.actuator_biasprm[:, 2] *= factors
        mujoco.mj_setConst(model, data)


@dataclass(frozen=True)
class Perturbation:
    """Which perturbations an episode gets and how large: each kind off (``None``) or its scale.

    Args:
        start_position: Half-width of the start's offset in x and in y, m (default scale 0.05).
        start_heading: Half-width of the initial heading's offset, degrees, at most 180 (default 5).
        joint_angles: Half-width of each initial joint angle's offset, degrees (default 1).
        friction: Relative half-width of the friction factor, in [0, 1) (default 0.3: a factor in 0.7–1.3).
        mass: Relative half-width of each body's mass factor, in [0, 1) (default 0.05).
        motor_gain: Relative half-width of each motor's gain factor, in [0, 1) (default 0.10).
        push: Impulse of the one push, N·s (default 1.0; the force is impulse / 0.1 s).
        timesteps: The physics steps an episode picks from, s, each at most 5 ms and dividing 20 ms
            (default (0.002, 0.001)); a single number fixes the step.

    Raises:
        ConfigError: On a negative, non-finite or non-numeric scale, a relative scale of 1 or more, a heading
            scale over 180°, or a physics step the robot refuses.

    Example:
        >>> Perturbation(friction=0.1).kinds
        ('friction',)
        >>> Perturbation(mass=-0.05)
        Traceback (most recent call last):
        ...
        alliance.errors.ConfigError: mass must be a scale >= 0 (default 0.05), got -0.05
    """

    start_position: float | None = None
    start_heading: float | None = None
    joint_angles: float | None = None
    friction: float | None = None
    mass: float | None = None
    motor_gain: float | None = None
    push: float | None = None
    timesteps: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for name in KINDS:
            object.__setattr__(self, name, _scale(name, getattr(self, name)))

    def __repr__(self) -> str:
        on = ", ".join(f"{name}={getattr(self, name)!r}" for name in self.kinds)
        return f"Perturbation({on})"

    @property
    def kinds(self) -> tuple[str, ...]:
        """The kinds that are on, in :data:`KINDS` order."""
        return tuple(name for name in KINDS if getattr(self, name) is not None)

    @classmethod
    def of(cls, *kinds: str, **scales: Any) -> Perturbation:
        """The named kinds at their default scales, and others at given scales.

        Args:
            *kinds: Names from :data:`KINDS`, each at its default scale.
            **scales: Kinds with their own scale.

        Raises:
            ConfigError: On an unknown kind or a bad scale.

        Example:
            >>> Perturbation.of("start_position", push=2.0)
            Perturbation(start_position=0.05, push=2.0)
        """
        for name in (*kinds, *scales):
            if name not in KINDS:
                raise ConfigError(f"unknown perturbation kind {name!r}; expected one of {', '.join(KINDS)}")
        return cls(**{**{name: DEFAULT_SCALES[name] for name in kinds}, **scales})

    @classmethod
    def parse(cls, spec: Any) -> Perturbation:
        """A perturbation from a preset name, a JSON object text, or a mapping (for command lines and files).

        In a JSON object or mapping each key is a kind; its value a scale, ``true`` for the default scale,
        or ``null``/``false`` for off.

        Args:
            spec: A name in :data:`PRESETS` (``"none"``, ``"start"``, ``"default"``), a JSON object such as
                ``'{"friction": 0.2, "push": true}'``, a mapping, or a :class:`Perturbation`.

        Raises:
            ConfigError: On an unknown preset or kind, malformed JSON, or a bad scale.

        Example:
            >>> Perturbation.parse('{"friction": true, "mass": 0.02}')
            Perturbation(friction=0.3, mass=0.02)
            >>> Perturbation.parse("start") == START
            True
        """
        if isinstance(spec, Perturbation):
            return spec
        if isinstance(spec, str):
            text = spec.strip()
            if not text.startswith("{"):
                if text.lower() in PRESETS:
                    return PRESETS[text.lower()]
                raise ConfigError(
                    f"unknown perturbation {spec!r}; expected a preset ({', '.join(PRESETS)}) or a JSON object "
                    f'of kinds and scales such as {{"friction": 0.2, "push": true}}'
                )
            try:
                spec = loads_bounded(text, "--perturb")
            except json.JSONDecodeError as exc:
                raise ConfigError(f"the perturbation is not valid JSON ({exc}): {spec!r}") from None
        if not isinstance(spec, Mapping):
            raise ConfigError(f"expected a perturbation preset name, JSON object or mapping, got {spec!r}")
        scales = {}
        for name, value in spec.items():
            if name not in KINDS:
                raise ConfigError(f"unknown perturbation kind {name!r}; expected one of {', '.join(KINDS)}")
            if value is True:
                value = DEFAULT_SCALES[name]
            elif value is False:
                value = None
            scales[name] = value
        return cls(**scales)

    def to_dict(self) -> dict[str, Any]:
        """The kinds that are on and their scales, as JSON-compatible data (:meth:`parse` reads it back)."""
        out: dict[str, Any] = {name: getattr(self, name) for name in self.kinds}
        if "timesteps" in out:
            out["timesteps"] = list(out["timesteps"])
        return out

    def sample(self, seed: int | np.random.Generator | None = None, *, duration: float = 20.0) -> PerturbationSample:
        """Draw the perturbation of one episode.

        Args:
            seed: An int >= 0, a ``numpy.random.Generator`` (one integer is drawn from it) or ``None`` (fresh
                entropy); the sample keeps the int used.
            duration: The episode's length, s, for the time of the push.

        Returns:
            The :class:`PerturbationSample`; the same seed and scales give the same sample.

        Raises:
            ConfigError: On a bad seed or duration.

        Example:
            >>> START.sample(3) == START.sample(3), START.sample(3) == START.sample(4)
            (True, False)
        """
        entropy = seed_entropy(seed)
        try:
            ticks = int(round(float(duration) / CONTROL_PERIOD))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"duration must be a number of seconds, got {duration!r}") from exc
        if ticks < 1:
            raise ConfigError(f"duration must be at least one control step (0.02 s), got {duration!r}")
        streams = dict(zip(KINDS, np.random.SeedSequence(entropy).spawn(len(KINDS))))

        def rng(name: str) -> np.random.Generator:
            return np.random.Generator(np.random.PCG64(streams[name]))

        values: dict[str, Any] = {}
        if self.start_position is not None:
            dx, dy = (self.start_position * rng("start_position").uniform(-1.0, 1.0, 2)).tolist()
            values["start_offset"] = (dx, dy)
        if self.start_heading is not None:
            values["heading_offset"] = self.start_heading * float(rng("start_heading").uniform(-1.0, 1.0))
        if self.joint_angles is not None:
            unit = rng("joint_angles").uniform(-1.0, 1.0, len(JOINT_NAMES))
            values["joint_offsets"] = tuple((np.radians(self.joint_angles) * unit).tolist())
        if self.friction is not None:
            values["friction"] = 1.0 + self.friction * float(rng("friction").uniform(-1.0, 1.0))
        if self.mass is not None:
            values["mass"] = tuple((1.0 + self.mass * rng("mass").uniform(-1.0, 1.0, len(BODY_NAMES))).tolist())
        if self.motor_gain is not None:
            unit = rng("motor_gain").uniform(-1.0, 1.0, len(JOINT_NAMES))
            values["motor_gain"] = tuple((1.0 + self.motor_gain * unit).tolist())
        if self.push is not None:
            r = rng("push")
            tick = int(r.integers(0, max(ticks - _PUSH_TICKS, 0) + 1))
            angle = float(r.uniform(0.0, 2.0 * math.pi))
            magnitude = self.push / PUSH_DURATION
            values["push"] = Push(
                round(tick * CONTROL_PERIOD, 10), (magnitude * math.cos(angle), magnitude * math.sin(angle))
            )
        if self.timesteps is not None:
            values["timestep"] = self.timesteps[int(rng("timesteps").integers(len(self.timesteps)))]
        return PerturbationSample(entropy, **values)


#: No perturbation: the unperturbed episode, bit for bit.
NONE = Perturbation()
#: The start only: position (±5 cm) and heading (±5°).
START = Perturbation.of("start_position", "start_heading")
#: Every kind at its default scale.
DEFAULT = Perturbation.of(*KINDS)
#: Every kind at its default scale but the physics step: the episodes run at the task's own step (for a physics
#: that has converged there, where the finer steps are checked apart: ``alliance optimize``'s default problem).
FIXED_STEP = Perturbation.of(*(kind for kind in KINDS if kind != "timesteps"))
#: The presets by name (``alliance`` command lines: ``--perturb NAME``).
PRESETS: Mapping[str, Perturbation] = {"none": NONE, "start": START, "default": DEFAULT, "fixed-step": FIXED_STEP}

assert set(DEFAULT_SCALES) == set(KINDS) == {f.name for f in fields(Perturbation)}
