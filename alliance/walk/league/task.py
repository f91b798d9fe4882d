"""The paper's scenario on a league robot, as a task and as an optimization problem.

:class:`LeagueTask` holds the settings (robot, start, heading, target, duration, where episodes run); the robot's
model files and the server's executable are found once per process (:mod:`.install`), so the task and its
evaluator pickle to pool and Dask workers as a few strings and numbers, and each worker starts its own server.

Where episodes run (``league``):

- ``"auto"``: each process's own server (:func:`~.server.local_server`); an episode that fails because the server
  died or stopped answering is run once more on a fresh server (as an evaluation is retried once on a fresh pool
  worker), and a second failure is a failed evaluation with the server's reason;
- ``"HOST:PORT,..."``: the user's servers, one episode at a time on each (:func:`~.server.claimed`); a failure is
  a failed evaluation;
- ``"inprocess"``: this project's MuJoCo, on the same model files (:func:`~.episode.inprocess_episode`).

**The scenario** is the paper's, A to B across an 18 m × 12 m field, facing +x (towards C) at the start, but moved
18 m along −x: A = (−27, −6), B = (−9, 6) on the league's 105 m × 68 m field. The league's ball lies on the centre
spot, which the paper's own diagonal, (−9, −6) to (9, 6), crosses half-way (a fast gait reaches it in 20 s), and the
0.2.1 server's simulation thread dies when a robot touches it. Moved, the robot never comes within 9 m of it.

The problem is the paper's: minimize the final distance to the target, optionally under a limit on the episode's
energy (J). In-process it is deterministic. Through the server it is not quite: the same gait gave the same outcome
on one server after other episodes in 31 of 31 gaits measured, and on a fresh server in 30 of 31 (docs/league.md), so
the problem says it is not deterministic: each outcome is recorded as measured, a point the optimizer asks again is
run again rather than copied, and a resumed run is served the outcomes its records hold. Its version names the robot's model, the task, the gait generator and the path; its engine names the
simulator's version and the digest of the model files, so a run recorded on other files or another server is
refused on resume.
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from alliance.errors import ConfigError, LeagueError
from alliance.optim._checks import check_limit
from alliance.optim.problem import Evaluation, Problem
from alliance.walk.gait import CONTROL_PERIOD, GAIT_VERSION, PARAMETER_BOUNDS, PARAMETER_NAMES
from alliance.walk.league.episode import LeagueEpisode, inprocess_episode, server_episode
from alliance.walk.league.install import league_install
from alliance.walk.league.robots import Robot, robot_spec
from alliance.walk.league.server import claimed, local_server, parse_addresses
from alliance.walk.outcome import WalkOutcome
from alliance.walk.task import MAX_DURATION, WalkTask

__all__ = ["LEAGUE_TASK_VERSION", "LeagueEvaluator", "LeagueTask"]

#: Version of the league task (scenario, agent, falls, energy); part of every result's problem version.
LEAGUE_TASK_VERSION = "league_walk_v1"
#: The paper's corners A and B on the league's field: its 18 m × 12 m, moved 18 m along -x into the left half
#: (module docstring: the ball lies on the field's centre spot, which the paper's diagonal crosses).
START = (-27.0, -6.0)
TARGET = (-9.0, 6.0)
#: Seconds a server may stay silent during an episode before it is given up on.
DEFAULT_TIMEOUT = 10.0


@functools.lru_cache(maxsize=8)
def _robot(name: str, league_bin: str | None) -> Robot:
    return robot_spec(name).resolve(league_install(league_bin))


@dataclass(frozen=True)
class LeagueTask:
    """The paper's scenario (start A, heading, target B, duration) on a league robot.

    Args:
        robot: The robot's name (:data:`~.robots.ROBOTS`: ``K1``, ``T1``).
        start: Torso start (x, y), m; x <= 0 (the server beams the left team into its own half); default A,
            :data:`START`.
        heading: Initial heading, degrees (0 along +x).
        target: Target (x, y), m; default B, :data:`TARGET`.
        duration: Seconds of an episode (after the robot's settle time), a whole number of 0.02 s cycles.
        league: ``"auto"``, ``"inprocess"`` or ``"HOST:PORT,..."`` (module docstring).
        league_bin: The server's executable (:func:`~.install.find_executable`), made absolute.
        timeout: Seconds a server may stay silent in an episode.

    Raises:
        ConfigError: On an unknown robot, a malformed setting or address list.

    Example:
        >>> LeagueTask("K1", league="inprocess").initial_distance   # A to B, as in the paper
        21.633307652783937
        >>> LeagueTask("K1", start=(3.0, 0.0))
        Traceback (most recent call last):
        ...
        alliance.errors.ConfigError: start: the league server beams a robot into its own half, x <= 0; got x = 3
    """

    robot: str
    start: tuple[float, float] = START
    heading: float = 0.0
    target: tuple[float, float] = TARGET
    duration: float = 20.0
    league: str = "auto"
    league_bin: str | None = None
    timeout: float = DEFAULT_TIMEOUT

    def __post_init__(self) -> None:
        robot_spec(self.robot)
        scenario = WalkTask(self.start, self.heading, self.target, self.duration)  # the same checks as nao_v1's
        object.__setattr__(self, "start", scenario.start)
        object.__setattr__(self, "target", scenario.target)
        object.__setattr__(self, "heading", scenario.heading)
        object.__setattr__(self, "duration", scenario.duration)
        if self.start[0] > 0:
            raise ConfigError(
                f"start: the league server beams a robot into its own half, x <= 0; got x = {self.start[0]:g}"
            )
        if not isinstance(self.league, str) or not self.league:
            raise ConfigError(f"league must be 'auto', 'inprocess' or HOST:PORT[,...], got {self.league!r}")
        if self.league not in ("auto", "inprocess"):
            parse_addresses(self.league)
        if self.league_bin is not None:
            object.__setattr__(self, "league_bin", os.path.abspath(os.fspath(self.league_bin)))
        if not (isinstance(self.timeout, int | float) and math.isfinite(self.timeout) and 0 < self.timeout <= 3600):
            raise ConfigError(f"timeout must be seconds in (0, 3600], got {self.timeout!r}")
        if self.duration > MAX_DURATION:
            raise ConfigError(f"duration must be at most {MAX_DURATION:g} s")

    @property
    def initial_distance(self) -> float:
        """Distance from the start to the target, m."""
        return math.hypot(self.target[0] - self.start[0], self.target[1] - self.start[1])

    @property
    def n_control_steps(self) -> int:
        """Control steps of an episode."""
        return round(self.duration / CONTROL_PERIOD)

    def resolved(self) -> Robot:
        """The robot on the model files of the installation this task names (found once per process).

        Raises:
            LeagueError: If no server is installed or its package lacks the robot.
        """
        return _robot(self.robot, self.league_bin)

    def episode(self, params: Sequence[float] | np.ndarray, *, step: float | None = None) -> LeagueEpisode:
        """One episode of ``params`` where the task runs them (``step``: the physics step in-process, s).

        Raises:
            LeagueError: If the server cannot be started or reached, or fails twice (``auto``), or once (addresses).
            ConfigError: If ``step`` is given for episodes that run on a server.
        """
        robot = self.resolved()
        if self.league == "inprocess":
            return inprocess_episode(self, params, robot, *(() if step is None else (step,)))
        if step is not None:
            raise ConfigError(
                "the league server's physics step is its own (5 ms): a step is only for --league inprocess"
            )
        if self.league == "auto":
            try:
                return server_episode(self, params, robot, local_server(robot.install).address, self.timeout)
            except LeagueError:  # once more, on a fresh server
                server = local_server(robot.install, fresh=True)
                return server_episode(self, params, robot, server.address, self.timeout)
        with claimed(parse_addresses(self.league)) as address:
            return server_episode(self, params, robot, address, self.timeout)

    def run(self, params: Sequence[float]) -> WalkOutcome:
        """The outcome of one episode of ``params`` (:meth:`episode`)."""
        return self.episode(params).outcome

    @property
    def engine(self) -> str:
        """The simulator and the model files: what a resumed run must find again."""
        robot = self.resolved()
        digest = f"{robot.spec.model} sha256:{robot.digest}"
        if self.league == "inprocess":
            return f"mujoco {mujoco.__version__}; {digest}"
        return f"rcssservermj {robot.install.version} (mujoco {robot.install.mujoco}); {digest}"

    @property
    def version(self) -> str:
        """The problem's version: robot, task, gait generator, path and scenario."""
        path = "inprocess" if self.league == "inprocess" else "server"
        scenario = ""
        if (self.start, self.heading, self.target, self.duration) != (START, 0.0, TARGET, 20.0):
            scenario = (
                f"/start={self.start[0]:g},{self.start[1]:g};heading={self.heading:g};"
                f"target={self.target[0]:g},{self.target[1]:g};duration={self.duration:g}"
            )
        return f"league_{self.robot}/{LEAGUE_TASK_VERSION}/{GAIT_VERSION}/{path}{scenario}"

    def problem(self, energy_limit: float | None = None) -> Problem:
        """The task as the paper's problem: minimize the final distance, optionally with an energy limit, J.

        Raises:
            ConfigError: On a malformed limit.
            LeagueError: If the robot's files cannot be found (the engine names their digest).
        """
        limits: tuple[float, ...] = ()
        if energy_limit is not None:
            limits = (check_limit(energy_limit, "energy_limit", "joules"),)
        return Problem(
            PARAMETER_BOUNDS,
            LeagueEvaluator(self, constrained=bool(limits)),
            resource_limits=limits,
            names=PARAMETER_NAMES,
            name="walk",
            version=self.version,
            # the server repeats an episode nearly always, not always (docs/research/league.md): its outcomes are
            # recorded as measured, a point asked again runs again, and a resumed run is served its records
            deterministic=self.league == "inprocess",
            engine=self.engine,
        )


@dataclass(frozen=True)
class LeagueEvaluator:
    """The picklable evaluation function of :meth:`LeagueTask.problem`.

    A server that cannot be reached or fails in the episode is a failed evaluation with its one-line reason.
    """

    task: LeagueTask
    constrained: bool = False

    def __call__(self, x: Sequence[float] | np.ndarray) -> Evaluation:
        try:
            episode = self.task.episode(x)
        except LeagueError as exc:
            return Evaluation.failure(str(exc), int(self.constrained))
        outcome = episode.outcome
        info: dict[str, Any] = {
            "speed": outcome.speed,
            "energy": outcome.energy,
            "fell": outcome.fell,
            "fall_time": outcome.fall_time,
            "sim_time": outcome.sim_time,
            "walk_angle": outcome.walk_angle,
        }
        if episode.exact_energy is not None:
            info["exact_energy"] = float(sum(episode.exact_energy))
        resources = (outcome.energy,) if self.constrained else ()
        return Evaluation(outcome.distance, resources, info=info)
