"""The league's robots on the command line: ``--robot K1|T1`` with ``--league`` in ``optimize``, ``walk``, ``validate``.

``--robot nao`` (the default) is this project's own ``nao_v1`` and every option of the commands; ``--robot K1`` or
``T1`` runs the paper's scenario on the league's robot (:mod:`alliance.walk.league`), where episodes run as
``--league`` says: ``auto`` (each worker starts and owns a server), ``HOST:PORT,...`` (servers the user started) or
``inprocess`` (this project's MuJoCo on the same model files). The robots run the paper's problem: one unperturbed
episode per candidate, optionally under ``--energy-limit``; the options of this project's robust problems, physics
presets and reflexes are ``nao``'s and are refused with a league robot, each by name.

``alliance optimize --robot K1``: by default CMA-ES from the robot's reference gait (step size 0.1 of each range),
300 candidates (:data:`LEAGUE_SEARCH`); ``--problem paper``: the paper's AA from random tribes, 2,000. The run's
name starts with the robot and the path (``K1-server-…``), so that the same command resumes its run; the output
file names the robot, so that ``alliance walk --params-file`` replays it on that robot.
"""

from __future__ import annotations

import argparse
import math
import shlex
from typing import Any

from alliance.cli.gaits import chosen_gait, way_in_words
from alliance.cli.reflexes import reflex_flag
from alliance.errors import ConfigError
from alliance.walk.gait import PARAMETER_NAMES, check_params
from alliance.walk.league import ENV_BIN, INSTALL_LINE, ROBOTS, LeagueTask, robot_spec
from alliance.walk.league.task import DEFAULT_TIMEOUT
from alliance.walk.reflexes import REGISTRY as REFLEXES

__all__ = [
    "LEAGUE_PAPER_SEARCH",
    "LEAGUE_SEARCH",
    "NAO",
    "add_robot_arguments",
    "is_league",
    "league_gait",
    "league_task",
    "league_words",
    "print_league_outcome",
    "reference_of",
    "reflexes_given",
    "refuse_nao_settings",
    "replay_lines",
    "robot_of",
]

#: The name of this project's own robot model on the command line.
NAO = "nao"
#: The search ``alliance optimize --robot K1`` runs unless told otherwise: method, budget, options.
LEAGUE_SEARCH: dict[str, Any] = {"method": "cma", "budget": 300, "start_from": "reference", "options": {"sigma0": 0.1}}
#: The paper's search on a league robot (``--problem paper``).
LEAGUE_PAPER_SEARCH: dict[str, Any] = {"method": "alliance", "budget": 2000, "start_from": None, "options": {}}


def add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--robot``, ``--league``, ``--league-bin`` and ``--league-timeout``."""
    group = parser.add_argument_group("robot", "the league's robots through its own server (RoboCup's rcssservermj)")
    group.add_argument(
        "--robot",
        default=None,
        choices=(NAO, *ROBOTS),
        help=f"{NAO}: this project's nao_v1 (the default); "
        + ", ".join(f"{name}: {spec.maker}'s {name} as the league server ships it" for name, spec in ROBOTS.items())
        + " (a parameters file that names its robot sets it)",
    )
    group.add_argument(
        "--league",
        default=None,
        metavar="WHERE",
        help="where a league robot's episodes run: auto (each worker starts its own server; the default), "
        "HOST:PORT[,HOST:PORT...] (servers you started with --sync --no-realtime), or inprocess (this "
        "project's MuJoCo on the same model files)",
    )
    group.add_argument(
        "--league-bin",
        default=None,
        metavar="PATH",
        help=f"the server's executable (default: ${ENV_BIN}, else .league/bin/rcssservermj, else the PATH; "
        f"install it with: {INSTALL_LINE})",
    )
    group.add_argument(
        "--league-timeout",
        type=float,
        default=DEFAULT_TIMEOUT,
        metavar="S",
        help=f"seconds a server may stay silent in an episode before the episode fails (default: {DEFAULT_TIMEOUT:g})",
    )


def robot_of(args: argparse.Namespace, content: Any = None, where: str = "") -> str:
    """The robot a command runs: ``--robot``, else the parameters file's ``"robot"``, else ``nao``.

    Raises:
        ConfigError: If the file names an unknown robot, or ``--league`` is given for ``nao``.
    """
    robot = args.robot
    if robot is None and isinstance(content, dict) and content.get("robot") is not None:
        robot = content["robot"]
        if robot not in (NAO, *ROBOTS):
            raise ConfigError(f'{where}: "robot" must be one of {", ".join((NAO, *ROBOTS))}, got {robot!r}')
    robot = robot or NAO
    if robot == NAO and (args.league is not None or args.league_bin is not None):
        flag = "--league" if args.league is not None else "--league-bin"
        raise ConfigError(f"{flag} is for the league's robots ({', '.join(ROBOTS)}): add --robot K1 or T1")
    return str(robot)


def is_league(robot: str) -> bool:
    """Whether ``robot`` is one of the league's."""
    return robot != NAO


def refuse_nao_settings(robot: str, given: dict[str, Any]) -> None:
    """Refuse, by name, the options given that only this project's robot has (``given``: flag -> whether given).

    Raises:
        ConfigError: Naming the first such option.
    """
    for flag, was_given in given.items():
        if was_given:
            raise ConfigError(
                f"{flag} is an option of this project's nao_v1 task; the league's {robot} runs the paper's problem "
                "(one unperturbed episode, optionally --energy-limit): leave it out, or use --robot nao"
            )


def reflexes_given(args: argparse.Namespace) -> dict[str, bool]:
    """Each reflex option's flag (``--balance``, ...) and whether the command line gave it, for
    :func:`refuse_nao_settings`."""
    return {reflex_flag(key): getattr(args, key, None) is not None for key in REFLEXES}


def league_gait(args: argparse.Namespace, robot: str, content: Any = None) -> tuple[list[float], str]:
    """The gait a ``walk`` or ``validate`` command line names for a league robot, and where it came from:
    ``--params`` or ``--params-file`` (``content``: the file's, already read), else the robot's reference gait.

    Raises:
        ConfigError: On a nao_v1 preset other than ``reference``, or a bad ``--params`` or file.
    """
    if args.preset not in (None, "reference"):
        raise ConfigError(f"--preset {args.preset} is a nao_v1 gait; on {robot}: reference, --params or --params-file")
    if args.params is not None or args.params_file:
        gait = chosen_gait(args, content)
        return gait.params, gait.source
    return reference_of(robot), f"preset reference of {robot}"


def league_task(args: argparse.Namespace, robot: str, **scenario: Any) -> LeagueTask:
    """The task of a league robot from ``--league``, ``--league-bin``, ``--league-timeout`` and ``scenario``.

    Raises:
        ConfigError: On a malformed setting or address.
    """
    robot_spec(robot)
    timeout = args.league_timeout
    if not (math.isfinite(timeout) and 0 < timeout <= 3600):
        raise ConfigError(f"--league-timeout must be seconds in (0, 3600], got {timeout:g}")
    return LeagueTask(robot, league=args.league or "auto", league_bin=args.league_bin, timeout=timeout, **scenario)


def reference_of(robot: str) -> list[float]:
    """The robot's reference gait (its description's ``reference_gait``), checked."""
    return check_params(robot_spec(robot).reference_gait).tolist()


def league_words(task: LeagueTask) -> str:
    """Where the episodes run, in words, for a command's first line."""
    if task.league == "inprocess":
        return f"{task.robot} in-process ({task.engine.split(';')[0]})"
    where = "a server per worker" if task.league == "auto" else f"the servers at {task.league}"
    return f"{task.robot} on the league server ({where})"


def print_league_outcome(outcome: Any, task: LeagueTask, params: list[float], source: str, exact: Any) -> None:
    """What ``alliance walk --robot K1`` prints."""
    values = " ".join(f"{n}={v:g}" for n, v in zip(PARAMETER_NAMES, params))
    print(f"gait ({source}): {values}")
    print(
        f"robot: {league_words(task)}; scenario: start ({task.start[0]:g}, {task.start[1]:g}) heading "
        f"{task.heading:g} deg, target ({task.target[0]:g}, {task.target[1]:g}), {task.duration:g} s"
    )
    print(f"distance to target: {outcome.distance:.3f} m (from {outcome.initial_distance:.3f} m)")
    print(f"speed:              {outcome.speed:.3f} m/s")
    energy = f"{outcome.energy:.1f} J"
    if exact is not None:
        energy += f" (MuJoCo's exact actuator energy: {sum(exact):.1f} J)"
    print(f"energy:             {energy}")
    print(f"fell:               {f'yes, at {outcome.fall_time:g} s' if outcome.fell else 'no'}")
    way = outcome.walk_direction
    if way is not None:
        print(f"walked:             {way:+.0f}° to its heading ({way_in_words(way)})")


def replay_lines(task: LeagueTask, path: str, energy_limit: float | None) -> list[str]:
    """How to replay and validate a league run's best gait."""
    league = "" if task.league == "auto" else f" --league {shlex.quote(task.league)}"
    quoted = shlex.quote(path)
    limit = "" if energy_limit is None else f" --energy-limit {energy_limit:g}"
    return [
        f"replay them:   alliance walk --params-file {quoted}{league}",
        f"validate them: alliance validate --params-file {quoted}{league}{limit}",
    ]
