r"""The walking task ``walk_v1``: one episode of the paper's scenario, and the task as an optimization problem.

An episode (:meth:`WalkTask.run`) places the robot at its nominal pose at ``start`` facing ``heading``,
then every control step (0.02 s): reads the torso's position and heading and the joint angles, asks the
fixed controller (:mod:`alliance.walk.controller`) for walking commands towards ``target``, asks the gait
(:mod:`alliance.walk.gait`) for joint targets, turns them into motor speed commands (position loop), and
takes ``0.02 / timestep`` physics steps with them. The reflexes the task's gains turn on (beyond the paper,
:mod:`alliance.walk.reflexes`; ``balance``, ``side_balance``, ``side_step``) add their terms to the gait's inputs
on the way: :class:`~alliance.walk.controller.WalkController` composes the controller of one episode, which
the episode loop calls once per control step.

**Energy** is integrated at every physics step, per joint j::

    E_j = Σ_k |τ_{j,k} · ω_{j,k+1}| · h,        E = Σ_j E_j

with h the physics step, τ_{j,k} the motor torque applied during step k (``MjData.actuator_force``) and
ω_{j,k+1} the joint speed that step k integrates the position with (MuJoCo's semi-implicit Euler:
q_{k+1} = q_k + h·ω_{k+1}), so that each term is exactly the absolute work |τ·Δq| of the motor in that step.
(Sampling the power once per control step instead is biased by about −20%.)

**Falls**: the episode ends early when the torso's centre is below :data:`FALL_HEIGHT` (0.20 m; 0.36 m at
the nominal pose) or the torso is tilted more than :data:`FALL_TILT` (60°) from upright, checked at every
control step. The distance is then taken where the robot fell.

**Walk angle**: the mean absolute angle between where the torso moved and where it faced, per second of the
trajectory, weighted by the distance moved (formula in :mod:`alliance.walk.outcome`; 180° for a robot that did
not walk 0.5 m in 20 s): :attr:`WalkOutcome.walk_angle`, and with ``max_walk_angle`` a resource of
:meth:`WalkTask.problem`.

**Divergence**: a NaN in the state or a MuJoCo instability warning raises :class:`SimulationDiverged`; as a
problem, it is a failed evaluation with the message.

**State**: the episode reads and writes the robot through the named views of
:class:`~alliance.walk.state.BipedState` (ground pose, torso height, uprightness, joint angles and speeds,
motor torques), built once per ``MjData``.

**Perturbed episodes** (:meth:`WalkTask.episode` with an :class:`~alliance.walk.perturb.Perturbation` and a
seed): the same loop on a start, model and push drawn from the seed (:mod:`alliance.walk.perturb`); without
one, :meth:`WalkTask.episode` is :meth:`WalkTask.run`, bit for bit.

Example:
    >>> task = WalkTask(duration=2.0)
    >>> outcome = task.run(REFERENCE_GAIT)
    >>> outcome.fell, outcome.sim_time
    (False, 2.0)
"""

from __future__ import annotations

import copy
import math
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from alliance.errors import ConfigError
from alliance.optim._checks import check_limit
from alliance.optim.problem import Evaluation, Problem
from alliance.walk.controller import WalkController
from alliance.walk.gait import (
    CONTROL_PERIOD,
    GAIT_VERSION,
    PARAMETER_BOUNDS,
    PARAMETER_NAMES,
    REFERENCE_GAIT,
    Gait,
    check_params,
)
from alliance.walk.outcome import SimulationDiverged, WalkOutcome, check_max_walk_angle, walk_angle_tag
from alliance.walk.perturb import _PUSH_TICKS, Perturbation, PerturbationSample
from alliance.walk.physics import DEFAULT_PHYSICS, Physics, physics_preset
from alliance.walk.reflexes import (
    MAX_BALANCE,
    MAX_SIDE_BALANCE,
    MAX_SIDE_STEP,
    REGISTRY,
    Reflex,
    ReflexGains,
    check_gain_type,
    get_reflex,
)
from alliance.walk.robot import (
    DEFAULT_TIMESTEP,
    JOINT_NAMES,
    MODEL_VERSION,
    _check_timestep,
    build_model,
)
from alliance.walk.robust import RobustWalkEvaluator
from alliance.walk.state import BipedState

__all__ = [
    "FALL_HEIGHT",
    "FALL_TILT",
    "MAX_BALANCE",
    "MAX_SIDE_BALANCE",
    "MAX_SIDE_STEP",
    "PROBLEM_VERSION",
    "REFERENCE_GAIT",
    "REFLEXES",
    "REFLEX_GAINS",
    "TASK_VERSION",
    "SimulationDiverged",
    "WalkEvaluator",
    "WalkOutcome",
    "WalkTask",
]

#: Version of the task (scenario rules, controller, falls, energy); part of every result's problem version.
TASK_VERSION = "walk_v1"
#: What defines a result of :meth:`WalkTask.problem`: robot model, task, gait.
PROBLEM_VERSION = f"{MODEL_VERSION}/{TASK_VERSION}/{GAIT_VERSION}"
#: The physics engine, with its version: stored with every run's settings (``Problem.engine``), so that a run
#: recorded under another MuJoCo, whose episodes differ in the last digits, is refused on resume.
ENGINE = f"mujoco {mujoco.__version__}"

#: Torso centre height below which the robot has fallen, m.
FALL_HEIGHT = 0.20
#: Torso tilt from upright beyond which the robot has fallen, rad (60°).
FALL_TILT = math.radians(60.0)
_COS_FALL_TILT = math.cos(FALL_TILT)
#: The largest |x| or |y| of a start or target, m (a football pitch is at most 120 m × 90 m).
MAX_COORDINATE = 100.0
#: The longest episode, s.
MAX_DURATION = 3600.0

#: The reflexes of the walking controller (beyond the paper; 0: off), by the key that :class:`WalkTask`'s
#: ``reflexes``, gait files and problem versions name their gains with: the live, read-only view of the reflex
#: registry (:data:`alliance.walk.reflexes.REGISTRY`), each a :class:`~alliance.walk.reflexes.Reflex` with its
#: ``name``, ``unit``, largest gain ``most`` and ``symbol``.
REFLEX_GAINS: Mapping[str, Reflex] = REGISTRY
#: The keys of the built-in reflexes, in order (the balance, sideways and stepping reflexes, also settings of their
#: own: ``WalkTask(balance=...)``, ``task.balance``); a reflex registered later is in :data:`REFLEX_GAINS` only.
REFLEXES: tuple[str, ...] = tuple(REFLEX_GAINS)
_MAX_POWER_BUFFER = 2**30  # bytes: the per-step motor power an episode keeps (steps × joints × 8)

_SOLE_CLEARANCE = 0.005  # m, soles above the ground at the start
_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS)


def _pair(value: Any, name: str) -> tuple[float, float]:
    try:
        if isinstance(value, str | bytes) or any(isinstance(v, bool | str | bytes) for v in value):
            raise TypeError
        x, y = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a pair of numbers (x, y) in metres, got {value!r}") from exc
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ConfigError(f"{name} must be finite, got {(x, y)}")
    if max(abs(x), abs(y)) > MAX_COORDINATE:
        raise ConfigError(
            f"{name} must lie within ±{MAX_COORDINATE:g} m of the field's centre in x and y (the paper's field is "
            f"18 m × 12 m), got {(x, y)}"
        )
    return (x, y)


# Per process (and thread): the MjData of each physics step, so that an evaluator shipped to a worker
# builds its model once and never pickles one; and, for perturbed episodes that change the model, a working
# copy of the model per physics step (the cached model itself is never modified).
_LOCAL = threading.local()


def _data_for(timestep: float, physics: Physics = DEFAULT_PHYSICS) -> tuple[mujoco.MjModel, mujoco.MjData]:
    cache = getattr(_LOCAL, "data", None)
    if cache is None:
        cache = _LOCAL.data = {}
    key = (timestep, physics)
    if key not in cache:
        model = build_model(timestep, physics)
        cache[key] = (model, mujoco.MjData(model))
    return cache[key]


def _state(model: mujoco.MjModel, data: mujoco.MjData) -> BipedState:
    """The named views into ``data``, built once per ``MjData`` (and model) of this thread."""
    cache = getattr(_LOCAL, "states", None)
    if cache is None:
        cache = _LOCAL.states = {}
    entry = cache.get(id(data))
    if entry is None or entry.data is not data or entry.model is not model:
        if len(cache) > 16:  # data made by callers (render, tests) come and go
            cache.clear()
        entry = cache[id(data)] = BipedState(model, data)
    return entry


def _episode_data(
    sample: PerturbationSample, timestep: float, physics: Physics = DEFAULT_PHYSICS
) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The model and data a perturbed episode runs on: the cached ones, or the working copy, rewritten."""
    step = timestep if sample.timestep is None else sample.timestep
    if not sample.changes_model:
        return _data_for(step, physics)
    cache = getattr(_LOCAL, "work", None)
    if cache is None:
        cache = _LOCAL.work = {}
    key = (step, physics)
    if key not in cache:
        work = copy.copy(build_model(step, physics))  # a deep copy of the compiled model
        cache[key] = (work, mujoco.MjData(work))
    model, data = cache[key]
    sample.apply_to(model, build_model(step, physics), data)
    return model, data


@dataclass(frozen=True, init=False)
class WalkTask:
    """The paper's scenario with settings: start, heading, target, duration (and the physics step), and the
    controller's reflex gains.

    Args:
        start: Torso start position on the ground ``(x, y)``, m (paper: corner A = (−9, −6)).
        heading: Initial heading, degrees, 0 along +x, counter-clockwise positive (paper: 0, facing C).
        target: Target ``(x, y)``, m (paper: corner B = (9, 6)).
        duration: Simulated time of an episode, s (paper: 20), at most :data:`MAX_DURATION` (an hour).
        timestep: Physics step, s: at most 0.005, dividing the 0.02 s control period (and with the duration,
            at most 2³⁰ bytes of per-step motor power: 6.1 million steps).
        balance: Gain k of the balance reflex (:mod:`alliance.walk.reflexes.balance`), rad of torso bend per m/s
            of the torso's forward speed, in [0, :data:`MAX_BALANCE`]; 0 (the default) is the paper's open-loop
            gait. Beyond the paper: a gait found with one gain is a different controller under another.
            Given, it sets ``reflexes["balance"]``.
        side_balance: Gain k_s of the sideways reflex (:mod:`alliance.walk.reflexes.sideways`), rad of ankle roll
            per m/s of change in the torso's sideways speed, in [0, :data:`MAX_SIDE_BALANCE`]; 0 (the default):
            none. Beyond the paper, like ``balance``; given, it sets ``reflexes["side_balance"]``.
        side_step: Gain k_p of the stepping reflex (:mod:`alliance.walk.reflexes.stepping`), rad of the swing leg's
            hip roll per m/s of change in the torso's sideways speed, in [0, :data:`MAX_SIDE_STEP`]; 0 (the
            default): none. Beyond the paper, like ``balance``; its average ū is the sideways reflex's. Given, it
            sets ``reflexes["side_step"]``.
        reflexes: The gains of any registered reflexes (:data:`REFLEX_GAINS`), reflex key -> gain (0: off); kept
            as a :class:`~alliance.walk.reflexes.ReflexGains` of those that are on, with the three above.
        physics: MuJoCo's integrator, friction cone and solver (:class:`~alliance.walk.physics.Physics`, or a
            preset's name: ``default``, ``converged``); the default is the model's physics of every recorded
            run, and another one ends the problem's version with ``;physics=<label>``.

    Raises:
        ConfigError: On a malformed setting, an unknown reflex or physics preset.

    Example:
        >>> task = WalkTask(target=(-4.0, -6.0), duration=5.0)   # a straight walk, 5 m ahead
        >>> round(task.initial_distance, 2)
        5.0
        >>> task.run(REFERENCE_GAIT).distance < 5.0
        True
        >>> WalkTask(reflexes={"balance": 0.2}) == WalkTask(balance=0.2), WalkTask(balance=0.2).side_step
        (True, 0.0)
    """

    start: tuple[float, float]
    heading: float
    target: tuple[float, float]
    duration: float
    timestep: float
    reflexes: ReflexGains
    physics: Physics

    def __init__(
        self,
        start: Sequence[float] = (-9.0, -6.0),
        heading: float = 0.0,
        target: Sequence[float] = (9.0, 6.0),
        duration: float = 20.0,
        timestep: float = DEFAULT_TIMESTEP,
        balance: float | None = None,
        side_balance: float | None = None,
        side_step: float | None = None,
        reflexes: Mapping[str, float] | None = None,
        physics: Physics | str = DEFAULT_PHYSICS,
    ) -> None:
        physics = physics_preset(physics)
        if reflexes is not None and not isinstance(reflexes, Mapping):
            raise ConfigError(f"reflexes must be a mapping reflex -> gain, got {type(reflexes).__name__} {reflexes!r}")
        given = dict(reflexes or {})
        # the three keywords name one gain each, over reflexes' (dataclasses.replace passes both)
        for key, value in (("balance", balance), ("side_balance", side_balance), ("side_step", side_step)):
            if value is not None:
                given[key] = value
        for key in given:
            get_reflex(key)
        object.__setattr__(self, "start", _pair(start, "start"))
        object.__setattr__(self, "target", _pair(target, "target"))
        settings = {"heading": heading, "duration": duration, "timestep": timestep}
        for name, value in settings.items():
            if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
                raise ConfigError(f"{name} must be a number, got {type(value).__name__} {value!r}")
        for key in REFLEX_GAINS:
            if key in given:
                check_gain_type(key, given[key])
        heading, duration, timestep = float(heading), float(duration), float(timestep)
        if not math.isfinite(heading):
            raise ConfigError(f"heading must be a finite number of degrees, got {settings['heading']!r}")
        if not (math.isfinite(duration) and duration > 0):
            raise ConfigError(f"duration must be a positive number of seconds, got {settings['duration']!r}")
        ticks = duration / CONTROL_PERIOD
        if round(ticks) < 1:
            raise ConfigError(f"duration must be at least one control step (0.02 s), got {duration:g} s")
        if abs(ticks - round(ticks)) > 1e-6:
            raise ConfigError(f"duration must be a whole number of 0.02 s control steps, got {duration} s")
        if duration > MAX_DURATION:
            raise ConfigError(f"duration must be at most {MAX_DURATION:g} s, got {duration:g} s")
        _check_timestep(timestep)  # before anything is compiled
        steps = round(ticks) * round(CONTROL_PERIOD / timestep)
        needed = steps * len(JOINT_NAMES) * 8
        if needed > _MAX_POWER_BUFFER:
            raise ConfigError(
                f"an episode of {duration:g} s at a {timestep:g} s physics step is {steps} steps, whose motor "
                f"power needs {needed / 2**20:.0f} MiB; at most {_MAX_POWER_BUFFER / 2**20:.0f} MiB: shorten the "
                "duration or coarsen the step"
            )
        gains = ReflexGains(given)
        build_model(timestep, physics)
        object.__setattr__(self, "heading", heading)
        object.__setattr__(self, "duration", duration)
        object.__setattr__(self, "timestep", timestep)
        object.__setattr__(self, "reflexes", gains)
        object.__setattr__(self, "physics", physics)

    @property
    def balance(self) -> float:
        """Gain k of the balance reflex, rad of torso bend per m/s of forward speed (0: off)."""
        return self.reflexes.gain("balance")

    @property
    def side_balance(self) -> float:
        """Gain k_s of the sideways reflex, rad of ankle roll per m/s of change in sideways speed (0: off)."""
        return self.reflexes.gain("side_balance")

    @property
    def side_step(self) -> float:
        """Gain k_p of the stepping reflex, rad of the swing leg's hip roll per m/s of change in sideways speed
        (0: off)."""
        return self.reflexes.gain("side_step")

    @property
    def model(self) -> mujoco.MjModel:
        """The compiled robot model (shared and cached per physics step and physics: do not modify)."""
        return build_model(self.timestep, self.physics)

    @property
    def initial_distance(self) -> float:
        """Distance from start to target, m."""
        return math.hypot(self.target[0] - self.start[0], self.target[1] - self.start[1])

    @property
    def n_control_steps(self) -> int:
        """Control steps in an episode."""
        return int(round(self.duration / CONTROL_PERIOD))

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(CONTROL_PERIOD / self.timestep))

    def initial_state(
        self, model: mujoco.MjModel, data: mujoco.MjData, sample: PerturbationSample | None = None
    ) -> None:
        """Reset ``data`` to the start of an episode: nominal pose, soles 5 mm above the ground, at rest.

        Args:
            model: The robot model.
            data: Its data, overwritten.
            sample: A perturbation sample whose start, heading and joint offsets are added (the rest of it is
                applied by :meth:`episode`); ``None`` for the unperturbed start.
        """
        state = _state(model, data)
        mujoco.mj_resetData(model, data)
        ranges = state.joint_ranges
        pose = Gait(REFERENCE_GAIT, ranges).nominal
        x, y, heading = self.start[0], self.start[1], self.heading
        if sample is not None:
            if sample.joint_offsets is not None:
                pose += sample.joint_offsets
            if sample.start_offset is not None:
                x, y = x + sample.start_offset[0], y + sample.start_offset[1]
            if sample.heading_offset is not None:
                heading = heading + sample.heading_offset
        state.joint_angles[:] = np.clip(pose, ranges[:, 0], ranges[:, 1])
        state.place(0.0, 0.0, 0.4, 0.0)
        mujoco.mj_kinematics(model, data)
        sole = state.lowest_sole()
        state.place(x, y, 0.4 + _SOLE_CLEARANCE - sole, math.radians(heading))
        mujoco.mj_forward(model, data)

    def run(
        self, params: Any, *, on_step: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None
    ) -> WalkOutcome:
        """Simulate one episode with the given gait parameters.

        Args:
            params: The 9 gait parameters, in the order of :data:`alliance.walk.GAIT_PARAMETERS`.
            on_step: Optional callback ``(model, data)`` called after every control step (for rendering);
                it must not change ``data``.

        Returns:
            The :class:`WalkOutcome`; the same parameters give the same outcome bit for bit.

        Raises:
            ProblemError: On a wrong number of parameters, NaN, or a value outside its range.
            SimulationDiverged: If the simulation became unstable.

        Example:
            >>> WalkTask(duration=1.0).run([0.0] * 9).fell      # degenerate gait: stands still
            False
        """
        x = check_params(params)
        model, data = _data_for(self.timestep, self.physics)
        return _simulate(self, x, model, data, on_step)

    def episode(
        self,
        params: Any,
        perturbation: Perturbation | PerturbationSample | None = None,
        seed: int | np.random.Generator | None = None,
        *,
        on_step: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None,
    ) -> WalkOutcome:
        """Simulate one episode, perturbed: one seed gives one perturbed episode, exactly reproducible.

        Args:
            params: The 9 gait parameters.
            perturbation: What to perturb and how much (:class:`~alliance.walk.Perturbation`, for example
                :data:`alliance.walk.perturb.DEFAULT`), or a sample already drawn; ``None`` (or
                :data:`~alliance.walk.perturb.NONE`) for the unperturbed episode of :meth:`run`, bit for bit.
            seed: The seed of the draw (see :meth:`Perturbation.sample <alliance.walk.Perturbation.sample>`);
                ignored without a perturbation or with a sample.
            on_step: As for :meth:`run`.

        Returns:
            The :class:`WalkOutcome`, with the sample drawn in ``outcome.perturbation``. Its
            ``initial_distance`` and ``speed`` count from the perturbed start.

        Raises:
            ProblemError: On bad gait parameters.
            ConfigError: On a bad seed or something else than a perturbation.
            SimulationDiverged: If the simulation became unstable.

        Example:
            >>> from alliance.walk.perturb import DEFAULT
            >>> task = WalkTask(duration=1.0)
            >>> a = task.episode(REFERENCE_GAIT, DEFAULT, seed=1)
            >>> a.distance == task.episode(REFERENCE_GAIT, DEFAULT, seed=1).distance
            True
            >>> a.perturbation.seed
            1
        """
        if perturbation is None:
            return self.run(params, on_step=on_step)
        x = check_params(params)
        if isinstance(perturbation, Perturbation):
            sample = perturbation.sample(seed, duration=self.duration)
        elif isinstance(perturbation, PerturbationSample):
            sample = perturbation
        else:
            raise ConfigError(
                f"perturbation must be an alliance.walk.Perturbation (or a sample of one) or None, got "
                f"{type(perturbation).__name__} {perturbation!r}; for a preset name use Perturbation.parse()"
            )
        model, data = _episode_data(sample, self.timestep, self.physics)
        return _simulate(self, x, model, data, on_step, sample)

    def problem(
        self,
        energy_limit: float | None = None,
        *,
        episodes: int = 1,
        perturbation: Perturbation | str | None = None,
        seed: int = 0,
        objective: str = "mean",
        cvar_level: float = 0.25,
        fall_limit: float | None = None,
        verify_episodes: int = 0,
        max_walk_angle: float | None = None,
        fresh: bool = False,
    ) -> Problem:
        """The task as a problem: minimize the final distance, optionally with an energy limit (J) and a limit on
        the walk angle (degrees).

        With the defaults it is the paper's problem, one unperturbed episode per candidate. Any of
        ``episodes`` > 1, a ``perturbation``, an ``objective`` other than the mean or a ``fall_limit`` makes it
        a robust problem (:mod:`alliance.walk.robust`): each candidate scored over the same K perturbed
        episodes, the energy resource their mean energy, and with ``fall_limit`` the share of episodes that
        fall a second resource with that limit. With ``verify_episodes`` M, a candidate within the limits on
        its K episodes is scored on M more, and judged on all K + M. With ``max_walk_angle``, the walk angle
        (:attr:`WalkOutcome.walk_angle`; a robust problem: the mean over its episodes, weighted by the path each
        walked, :mod:`alliance.walk.robust`) is a resource with that limit, after the others, and the problem's
        version ends with ``;max_walk_angle=<limit>``; without it, the problem is the one it was before the walk
        angle existed, its version too.

        Args:
            energy_limit: Upper limit on the episode's energy (a robust problem: the mean energy), J; ``None``
                for no energy limit.
            episodes: K, the episodes each candidate is scored on.
            perturbation: What each episode perturbs (a :class:`~alliance.walk.Perturbation`, a preset name or
                JSON); ``None``: the ``default`` preset when the problem is robust.
            seed: Seed of the K episodes (common to every candidate).
            objective: ``"mean"``, ``"cvar"`` (at ``cvar_level``) or ``"worst"`` of the final distances.
            cvar_level: Share of the worst episodes the CVaR averages, in (0, 1].
            fall_limit: Upper limit on the share of the K episodes that fall, in [0, 1]; ``None`` for none.
            verify_episodes: M, the episodes more for a candidate within the limits on its K (0: none).
            max_walk_angle: Upper limit on the walk angle, degrees in (0, 180]; ``None`` for none (no resource).
            fresh: Each candidate meets K (+ M) episodes of its own, drawn from its parameters, instead of
                episodes common to every candidate (:mod:`alliance.walk.robust`); makes the problem robust.

        Returns:
            An :class:`alliance.Problem` named ``"walk"`` over the 9 gait parameters; its evaluations carry
            ``speed``, ``energy``, ``joint_energy`` (joint name -> J), ``fell``, ``fall_time`` and
            ``sim_time`` in ``info``, and with ``max_walk_angle`` ``walk_angle`` (a robust problem: see
            :mod:`alliance.walk.robust`).

        Raises:
            ConfigError: If a limit, count, seed, objective or perturbation is malformed.

        Example:
            >>> p = WalkTask(duration=1.0).problem(energy_limit=500.0)
            >>> p.dim, p.resource_limits
            (9, (500.0,))
            >>> WalkTask(duration=1.0).problem(episodes=8, fall_limit=0.1).resource_limits
            (0.1,)
            >>> WalkTask(duration=1.0).problem(episodes=16, fall_limit=0.02, verify_episodes=48).function.seeds[-1]
            63
            >>> p = WalkTask(duration=2.0).problem(max_walk_angle=30.0)
            >>> p.resource_limits, p.version.endswith(";max_walk_angle=30")
            ((30.0,), True)
        """
        limits: tuple[float, ...] = ()
        if energy_limit is not None:
            limits = (check_limit(energy_limit, "energy_limit", "joules"),)
        if max_walk_angle is not None:
            max_walk_angle = check_max_walk_angle(max_walk_angle, "max_walk_angle")
        if isinstance(episodes, bool):
            raise ConfigError(f"episodes must be a whole number in [1, 65536], got {episodes!r}")
        robust = (
            episodes != 1
            or perturbation is not None
            or objective != "mean"
            or fall_limit is not None
            or verify_episodes != 0
            or fresh
        )
        if not robust:
            function: Any = WalkEvaluator(self, constrained=bool(limits), walk_angle=max_walk_angle is not None)
            tag = ""
            if max_walk_angle is not None:
                limits += (max_walk_angle,)
                tag = walk_angle_tag(max_walk_angle)
        else:
            function = RobustWalkEvaluator(
                self,
                episodes=episodes,
                perturbation=Perturbation.parse("default" if perturbation is None else perturbation),
                seed=seed,
                objective=objective,
                cvar_level=cvar_level,
                energy_limit=energy_limit,
                fall_limit=fall_limit,
                verify_episodes=verify_episodes,
                max_walk_angle=max_walk_angle,
                fresh=fresh,
            )
            limits = function.resource_limits
            tag = function.version_tag
        return Problem(
            PARAMETER_BOUNDS,
            function,
            resource_limits=limits,
            names=PARAMETER_NAMES,
            name="walk",
            version=PROBLEM_VERSION + self._scenario_tag() + tag,
            deterministic=True,  # every episode, perturbed or not, is the same bit for bit (tested)
            engine=ENGINE,
        )

    def _scenario_tag(self) -> str:
        default = WalkTask()
        if self == default:
            return ""
        tag = (
            f"/start={self.start[0]:g},{self.start[1]:g};heading={self.heading:g};"
            f"target={self.target[0]:g},{self.target[1]:g};duration={self.duration:g};dt={self.timestep:g}"
        )
        return tag + "".join(f";{key}={gain!r}" for key, gain in self.reflexes.items()) + self.physics.version_tag


@dataclass(frozen=True)
class WalkEvaluator:
    """The picklable evaluation function of :meth:`WalkTask.problem` (holds only the task's settings).

    Each process builds and caches its own model on the first call.

    Attributes:
        task: The scenario.
        constrained: Whether the energy is a resource (the first).
        walk_angle: Whether the walk angle is a resource (after the energy), and in ``info``.
    """

    task: WalkTask
    constrained: bool = False
    walk_angle: bool = False

    def __call__(self, x: Sequence[float]) -> Evaluation:
        n = self.constrained + self.walk_angle
        try:
            outcome = self.task.run(x)
        except SimulationDiverged as exc:
            return Evaluation.failure(f"simulation diverged: {exc}", n)
        info = {
            "speed": outcome.speed,
            "energy": outcome.energy,
            "joint_energy": outcome.joint_energy_by_name,
            "fell": outcome.fell,
            "fall_time": outcome.fall_time,
            "sim_time": outcome.sim_time,
        }
        resources: tuple[float, ...] = (outcome.energy,) if self.constrained else ()
        if self.walk_angle:
            angle = outcome.walk_angle
            info["walk_angle"] = angle
            resources += (angle,)
        return Evaluation(outcome.distance, resources, info=info)


def _power_buffer(n_ticks: int, substeps: int, nu: int) -> tuple[np.ndarray, list[tuple[np.ndarray, ...]]]:
    """A per-process buffer for the motor power of every physics step, and its rows grouped per tick."""
    cache = getattr(_LOCAL, "power", None)
    key = (n_ticks, substeps, nu)
    if cache is None or cache[0] != key:
        power = np.zeros((n_ticks * substeps, nu))
        rows = list(power)
        grouped = [tuple(rows[i * substeps : (i + 1) * substeps]) for i in range(n_ticks)]
        cache = _LOCAL.power = (key, power, grouped)
    return cache[1], cache[2]


def _simulate(
    task: WalkTask,
    params: np.ndarray,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    on_step: Callable[[mujoco.MjModel, mujoco.MjData], None] | None,
    sample: PerturbationSample | None = None,
) -> WalkOutcome:
    """The episode loop of :meth:`WalkTask.run` and :meth:`WalkTask.episode`: every control step, the controller
    writes the motor commands, the physics steps (their motor power kept), and the torso is checked for a fall."""
    task.initial_state(model, data, sample)
    state = _state(model, data)
    control = WalkController(Gait(params, state.joint_ranges), task.target, state, task.reflexes)
    n_ticks = task.n_control_steps
    h = float(model.opt.timestep)
    substeps = int(round(CONTROL_PERIOD / h))

    # preallocated views into MjData and a power buffer: the loop allocates nothing per physics step
    power, tick_rows = _power_buffer(n_ticks, substeps, model.nu)
    force = state.motor_torques
    omega = state.joint_speeds
    ground_pose = state.ground_pose
    torso_height = state.torso_height
    uprightness = state.uprightness
    step = mujoco.mj_step
    multiply = np.multiply
    push_on, push_off, push_force = _push_ticks(sample)
    pushed = state.torso_force

    trajectory = []
    fell = False
    ticks_done = n_ticks
    x, y, heading = start = ground_pose()
    for tick, rows in enumerate(tick_rows):
        trajectory.append((x, y, heading))
        if tick == push_on:
            pushed[:2] = push_force
        elif tick == push_off:
            pushed[:2] = 0.0
        control(x, y, heading)
        for row in rows:
            step(model, data)
            multiply(force, omega, out=row)
        if on_step is not None:
            on_step(model, data)
        x, y, heading = ground_pose()
        z = torso_height()
        up = uprightness()
        if not (z == z and up == up):  # NaN
            raise SimulationDiverged(f"NaN in the state at t = {data.time:.3f} s")
        if z < FALL_HEIGHT or up < _COS_FALL_TILT:
            fell = True
            ticks_done = tick + 1
            break
    if push_on >= 0:
        pushed[:] = 0.0
    trajectory.append((x, y, heading))
    _check_warnings(data)
    fall_time = round(ticks_done * CONTROL_PERIOD, 10) if fell else None
    return _outcome(task, trajectory, _joint_energy(power[: ticks_done * substeps], h), fall_time, start, sample)


def _push_ticks(sample: PerturbationSample | None) -> tuple[int, int, tuple[float, float]]:
    """The control steps at which the sample's push starts and stops (−1, −1 without one) and its force, N."""
    if sample is None or sample.push is None:
        return -1, -1, (0.0, 0.0)
    return sample.push.control_step, sample.push.control_step + _PUSH_TICKS, sample.push.force


def _check_warnings(data: mujoco.MjData) -> None:
    """Raise :class:`SimulationDiverged` if MuJoCo warned of an instability during the episode."""
    for warning in _WARNINGS:
        if data.warning[warning].number > 0:
            raise SimulationDiverged(
                f"MuJoCo warning {mujoco.mjtWarning(warning).name} at t = {data.time:.3f} s "
                f"(step {data.warning[warning].lastinfo})"
            )


def _joint_energy(power: np.ndarray, h: float) -> np.ndarray:
    """E_j = Σ_k |τ_{j,k}·ω_{j,k+1}|·h (module docstring) from the motor power of the steps simulated, J."""
    joint_energy = np.abs(power).sum(axis=0) * h
    if not np.all(np.isfinite(joint_energy)):
        raise SimulationDiverged("non-finite motor power")
    return joint_energy


def _outcome(
    task: WalkTask,
    trajectory: list[tuple[float, float, float]],
    joint_energy: np.ndarray,
    fall_time: float | None,
    start: tuple[float, float, float],
    sample: PerturbationSample | None,
) -> WalkOutcome:
    """The outcome of an episode from its trajectory, its energy per joint, its fall time (``None``: it did not
    fall) and the ground pose it started from."""
    path = np.array(trajectory)
    path.setflags(write=False)
    tx, ty = task.target
    x, y = trajectory[-1][:2]
    distance = math.hypot(tx - x, ty - y)
    if sample is None or sample.start_offset is None:
        initial = task.initial_distance
    else:
        initial = math.hypot(tx - start[0], ty - start[1])
    return WalkOutcome(
        distance=distance,
        speed=(initial - distance) / task.duration,
        energy=float(joint_energy.sum()),
        joint_energy=tuple(joint_energy.tolist()),
        fell=fall_time is not None,
        fall_time=fall_time,
        trajectory=path,
        sim_time=fall_time if fall_time is not None else round(task.n_control_steps * CONTROL_PERIOD, 10),
        initial_distance=initial,
        duration=task.duration,
        perturbation=sample,
    )
