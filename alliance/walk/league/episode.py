r"""One episode of the paper's scenario on a league robot: through the league's server, or in-process.

Both paths run the same agent (:class:`~.agent.LeagueController`) on the same perceptions:

1. the robot appears; the agent's first action beams it to the start, facing the heading: the server places the
   torso at the model file's height (1.0 m for K1) with every joint at 0, and it drops;
2. for the robot's ``settle`` seconds it is held at its standing pose (no energy counted; a robot that falls here
   is an episode that fell at time 0);
3. the episode: ``duration / 0.02`` control steps; each reads the perception, answers with the PD commands, and
   the robot has fallen when its torso is below the robot's fall height or tilted past its fall tilt.

**Through the server** (:func:`server_episode`): one agent connection per episode, ``(init MODEL Alliance 1)``
first, ``(beam X Y DEG)`` and the effectors after (:mod:`.server`). A server that does not answer within the
timeout, drops the connection or sends a garbled message raises :class:`~alliance.errors.LeagueError`.

**In-process** (:func:`inprocess_episode`): the world's model file (its 5 ms step) with the robot's attached as the
server attaches it, compiled by this project's MuJoCo, stepped 4 times per cycle; the perception is the server's:
the sensors of the model file read after the step (MuJoCo computes them before the step's last integration, as the
server reads them), truncated as the server truncates them (angles to 0.01°, speeds to 0.01°/s, positions to
1 mm, the quaternion to 0.001). The PD commands are the server's actuators: position and velocity actuators with
the gains written in and the joint's force range clipping their sum. It also measures MuJoCo's exact actuator
energy, Σ_k Σ_j |τ_{j,k}·ω_{j,k+1}|·h over every 5 ms step (``exact_energy``), beside the agent's estimate that both
paths report.

Example:
    >>> from alliance.walk.gait import REFERENCE_GAIT
    >>> from alliance.walk.league import LeagueTask
    >>> task = LeagueTask("K1", duration=1.0)  # doctest: +SKIP
    >>> inprocess_episode(task, REFERENCE_GAIT).outcome.fell  # doctest: +SKIP
    False
"""

from __future__ import annotations

import copy
import functools
import math
import threading
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from alliance.errors import ConfigError, LeagueError
from alliance.walk.gait import CONTROL_PERIOD, check_params
from alliance.walk.league.agent import LeagueController, Perception, effector_message, parse_perception
from alliance.walk.league.robots import Robot
from alliance.walk.league.server import Address, Connection
from alliance.walk.outcome import WalkOutcome


class LeagueTask(Protocol):
    """What an episode reads of its task (:class:`alliance.walk.league.LeagueTask`): the scenario."""

    @property
    def start(self) -> tuple[float, float]: ...
    @property
    def heading(self) -> float: ...
    @property
    def target(self) -> tuple[float, float]: ...
    @property
    def duration(self) -> float: ...
    @property
    def initial_distance(self) -> float: ...


__all__ = ["LeagueEpisode", "inprocess_episode", "server_episode"]

_TEAM = "Alliance"
_SERVER_STEP = 0.005  # s: the world file's step; 4 per cycle


@dataclass(frozen=True)
class LeagueEpisode:
    """An episode's outcome and what the path measured beside it.

    Attributes:
        outcome: The outcome (distance, speed, the agent's energy, fall, trajectory).
        exact_energy: MuJoCo's exact actuator energy per joint, J (in-process only; ``None`` through the server).
        server_time: The server's clock at the first and the last perception, s (``None`` in-process).
    """

    outcome: WalkOutcome
    exact_energy: tuple[float, ...] | None = None
    server_time: tuple[float, float] | None = None


class _Run:
    """The agent's side of an episode, shared by both paths: each perception in, the targets to answer it with out
    (settle, then the control steps, fall checks and the trajectory), ``None`` once the episode is over."""

    def __init__(self, task: LeagueTask, robot: Robot, params: np.ndarray) -> None:
        self.task, self.robot = task, robot
        self.control = LeagueController(robot, params, task.target)
        self.settle_left = round(robot.spec.settle / CONTROL_PERIOD)
        self.ticks = round(task.duration / CONTROL_PERIOD)
        self.tick = 0
        self.trajectory: list[tuple[float, float, float]] = []
        self.fall_tick: int | None = None
        self.last: Perception | None = None
        self._cos_tilt = math.cos(robot.spec.fall_tilt)

    def reply(self, p: Perception) -> np.ndarray | None:
        self.last = p
        if p.position[2] < self.robot.spec.fall_height or p.uprightness < self._cos_tilt:
            self.fall_tick = self.tick
            if self.settle_left == 0:
                self.control.observe(p)  # the cycle it fell in counts
            return None
        if self.settle_left > 0:
            self.settle_left -= 1
            return self.control.standing()
        self.control.observe(p)
        if self.tick == self.ticks:
            return None
        self.trajectory.append((p.position[0], p.position[1], p.heading))
        self.tick += 1
        return self.control(p)

    def outcome(self) -> WalkOutcome:
        last = self.last
        assert last is not None
        x, y, _ = last.position
        self.trajectory.append((x, y, last.heading))
        tx, ty = self.task.target
        distance = math.hypot(tx - x, ty - y)
        initial = self.task.initial_distance
        energy = self.control.joint_energy
        fall_time = None if self.fall_tick is None else round(self.fall_tick * CONTROL_PERIOD, 10)
        path = np.array(self.trajectory)
        path.setflags(write=False)
        return WalkOutcome(
            distance=distance,
            speed=(initial - distance) / self.task.duration,
            energy=float(energy.sum()),
            joint_energy=tuple(energy.tolist()),
            fell=fall_time is not None,
            fall_time=fall_time,
            trajectory=path,
            sim_time=fall_time if fall_time is not None else round(self.ticks * CONTROL_PERIOD, 10),
            initial_distance=initial,
            duration=self.task.duration,
        )


def server_episode(task: LeagueTask, params, robot: Robot, address: Address, timeout: float) -> LeagueEpisode:
    """One episode through the server at ``address`` (module docstring).

    Raises:
        LeagueError: If the server does not answer within ``timeout`` s, drops the connection or garbles a message.
    """
    run = _Run(task, robot, check_params(params))
    names = robot.perception_names
    x0, y0 = task.start
    sent = np.full(len(robot.joints), np.nan)
    with Connection(address, timeout) as conn:
        conn.send(f"(init {robot.spec.model} {_TEAM} 1)".encode())
        first = parse_perception(conn.receive(), names).time
        hold = effector_message(robot, run.control.standing(), sent)
        conn.send(f"(beam {x0:.6g} {y0:.6g} {task.heading:.6g})".encode() + hold + b"(syn)")
        parse_perception(conn.receive(), names)  # still the state before the beam: the answer is applied next cycle
        conn.send(b"(syn)")
        while True:
            p = parse_perception(conn.receive(), names)
            targets = run.reply(p)
            if targets is None:
                break
            conn.send(effector_message(robot, targets, sent) + b"(syn)")
    return LeagueEpisode(run.outcome(), server_time=(first, p.time))


# ---------------------------------------------------------------------------------------------- in-process


@dataclass(frozen=True, eq=False)
class _World:
    model: mujoco.MjModel
    pos_actuators: np.ndarray  # per robot joint, the actuator ids
    vel_actuators: np.ndarray
    tau_actuators: np.ndarray
    qpos_joint: np.ndarray  # per robot joint, its qpos address
    dof_joint: np.ndarray
    free_qpos: int
    free_dof: int
    sensor_angle: np.ndarray  # sensordata address of each joint's angle, speed
    sensor_speed: np.ndarray
    sensor_pos: int
    sensor_quat: int


_PREFIX = "robot-"


@functools.lru_cache(maxsize=8)
def _world(robot: Robot, step: float) -> _World:
    world = mujoco.MjSpec.from_file(str(robot.install.world_file))
    body = mujoco.MjSpec.from_file(str(robot.folder / "robot.xml"))
    world.worldbody.add_frame().attach_body(body.body("torso"), _PREFIX, "")
    world.option.timestep = step
    model = world.compile()

    def ids(kind, names):
        return np.array([mujoco.mj_name2id(model, kind, _PREFIX + n) for n in names])

    act = mujoco.mjtObj.mjOBJ_ACTUATOR
    joints = ids(mujoco.mjtObj.mjOBJ_JOINT, robot.joints)
    speed_names = ["d" + n for n in robot.perception_names]
    sensor = mujoco.mjtObj.mjOBJ_SENSOR
    free = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, _PREFIX + "torso")
    free_joint = model.body_jntadr[free]
    return _World(
        model=model,
        pos_actuators=ids(act, [e + "_pos" for e in robot.effector_names]),
        vel_actuators=ids(act, [e + "_vel" for e in robot.effector_names]),
        tau_actuators=ids(act, [e + "_tau" for e in robot.effector_names]),
        qpos_joint=model.jnt_qposadr[joints],
        dof_joint=model.jnt_dofadr[joints],
        free_qpos=int(model.jnt_qposadr[free_joint]),
        free_dof=int(model.jnt_dofadr[free_joint]),
        sensor_angle=model.sensor_adr[ids(sensor, robot.perception_names)],
        sensor_speed=model.sensor_adr[ids(sensor, speed_names)],
        sensor_pos=int(model.sensor_adr[mujoco.mj_name2id(model, sensor, _PREFIX + "torso_pos")]),
        sensor_quat=int(model.sensor_adr[mujoco.mj_name2id(model, sensor, _PREFIX + "torso_quat")]),
    )


_LOCAL = threading.local()


def _model_and_data(robot: Robot, step: float) -> tuple[_World, mujoco.MjModel, mujoco.MjData]:
    cache = getattr(_LOCAL, "worlds", None)
    if cache is None:
        cache = _LOCAL.worlds = {}
    key = (id(robot), step)
    if key not in cache:
        world = _world(robot, step)
        model = copy.copy(world.model)  # its own copy: the gains are written into it
        cache[key] = (world, model, mujoco.MjData(model))
    return cache[key]


def _perceive(w: _World, data: mujoco.MjData, time: float) -> Perception:
    s = data.sensordata
    angles = np.trunc(np.degrees(s[w.sensor_angle]) * 100.0) / 100.0
    speeds = np.trunc(np.degrees(s[w.sensor_speed]) * 100.0) / 100.0
    pos = np.trunc(s[w.sensor_pos : w.sensor_pos + 3] * 1000.0) / 1000.0
    quat = np.trunc(s[w.sensor_quat : w.sensor_quat + 4] * 1000.0) / 1000.0
    return Perception(
        round(time, 2),
        tuple(pos.tolist()),
        tuple(quat.tolist()),
        np.radians(angles),
        np.radians(speeds),
    )


def inprocess_episode(task: LeagueTask, params, robot: Robot, timestep: float = _SERVER_STEP) -> LeagueEpisode:
    """One episode simulated in this process (module docstring), at the physics step ``timestep`` (the server's
    5 ms unless given; it must divide the 20 ms cycle).

    Raises:
        LeagueError: If the simulation produces a NaN.
    """
    x = check_params(params)
    substeps = round(CONTROL_PERIOD / timestep)
    if substeps < 1 or abs(substeps * timestep - CONTROL_PERIOD) > 1e-9:
        raise ConfigError(f"the physics step must divide the 20 ms cycle, got {timestep:g} s")
    w, model, data = _model_and_data(robot, timestep)
    run = _Run(task, robot, x)
    mujoco.mj_resetData(model, data)
    kp, kd = robot.kp, robot.kd
    model.actuator_gainprm[w.pos_actuators, 0] = kp
    model.actuator_biasprm[w.pos_actuators, 1] = -kp
    model.actuator_gainprm[w.vel_actuators, 0] = kd
    model.actuator_biasprm[w.vel_actuators, 2] = -kd
    data.ctrl[w.vel_actuators] = 0.0
    data.ctrl[w.tau_actuators] = 0.0
    # the beam: the torso at the model's height over the start, turned to the heading, every joint at 0
    qa = w.free_qpos
    data.qpos[qa : qa + 3] = (task.start[0], task.start[1], _torso_height(w))
    half = math.radians(task.heading) / 2.0
    data.qpos[qa + 3 : qa + 7] = (math.cos(half), 0.0, 0.0, math.sin(half))
    data.qpos[w.qpos_joint] = 0.0
    exact = np.zeros(len(robot.joints))
    dofs = w.dof_joint
    h = float(model.opt.timestep)

    def advance(targets: np.ndarray, count: bool) -> None:
        data.ctrl[w.pos_actuators] = targets
        for _ in range(substeps):
            mujoco.mj_step(model, data)
            if count:
                exact[:] += np.abs(data.qfrc_actuator[dofs] * data.qvel[dofs]) * h
        if not math.isfinite(data.qpos[qa + 2]):
            raise LeagueError(f"the in-process simulation of {robot.spec.name} produced a NaN at t = {data.time:.3f} s")

    # the server's sync mode, cycle for cycle: perceive, apply the answer to the previous perception, step
    advance(run.control.standing(), False)  # the beam's cycle
    pending = run.control.standing()  # the answer to the perception from before the beam
    while True:
        targets = run.reply(_perceive(w, data, data.time))
        if targets is None:
            break
        advance(pending, run.tick >= 1)
        pending = targets.copy()
    return LeagueEpisode(run.outcome(), exact_energy=tuple(exact.tolist()))


def _torso_height(w: _World) -> float:
    return float(w.model.qpos0[w.free_qpos + 2])
