"""``alliance walk``: evaluate one gait parameter set on the walking task, and see it."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from alliance.cli.gaits import add_gait_arguments, chosen_gait, read_gait_file, way_in_words
from alliance.cli.league import (
    add_robot_arguments,
    is_league,
    league_gait,
    league_task,
    print_league_outcome,
    reflexes_given,
    refuse_nao_settings,
    robot_of,
)
from alliance.cli.options import (
    add_duration_argument,
    add_json_argument,
    add_physics_argument,
    add_plot_argument,
)
from alliance.cli.outputs import PLOT_TYPES, VIDEO_TYPES, add_force_argument, check_output_file, written
from alliance.cli.parsing import add_command
from alliance.cli.reflexes import add_reflex_arguments, reflex_words
from alliance.walk.gait import GAIT_PARAMETERS, PARAMETER_NAMES
from alliance.walk.outcome import NOT_WALKED
from alliance.walk.robot import DEFAULT_TIMESTEP
from alliance.walk.task import PROBLEM_VERSION, REFLEX_GAINS, WalkOutcome, WalkTask

__all__ = ["add_parser", "run"]

EXAMPLES = (
    "alliance walk --preset reference",
    "alliance walk --preset robust --plot robust.png",
    "alliance walk --preset balanced                  # with the balance reflex, at the preset's gain",
    "alliance walk --params 0.47 14 13.5 9 17 5 17 0 0.09 --plot walk.png",
    "alliance walk --params-file best.json --target 9 -6 --duration 10 --json",
    "alliance walk --preset reference --video walk.mp4   # no display needed: EGL or OSMesa is picked",
    "alliance walk --preset reference --physics converged   # where the physics converges",
    "alliance walk --robot K1 --preset reference      # the league's K1 on its own server (rcssservermj)",
)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Declare the ``walk`` subcommand and its options."""
    table = ", ".join(f"{p.name} [{p.low:g}, {p.high:g}]{(' ' + p.unit) if p.unit else ''}" for p in GAIT_PARAMETERS)
    parser = add_command(
        subparsers,
        "walk",
        run,
        help="evaluate a gait parameter set on the walking task (distance, speed, energy, fall)",
        description=f"Simulate one episode of the walking task ({PROBLEM_VERSION}). Parameters, in order: {table}.",
        examples=EXAMPLES,
    )
    add_gait_arguments(parser)
    scenario = parser.add_argument_group("scenario (defaults: the paper's)")
    scenario.add_argument(
        "--start",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        default=None,
        help="start position, m (default: A = -9 -6; a league robot: -27 -6, docs/league.md)",
    )
    scenario.add_argument(
        "--heading",
        type=float,
        default=0.0,
        metavar="DEG",
        help="initial heading, degrees, 0 along +x (default: 0, facing C)",
    )
    scenario.add_argument(
        "--target",
        nargs=2,
        type=float,
        metavar=("X", "Y"),
        default=None,
        help="target position, m (default: B = 9 6; a league robot: -9 6)",
    )
    add_duration_argument(scenario, 20.0, "default: 20")
    scenario.add_argument(
        "--timestep",
        type=float,
        default=None,
        metavar="S",
        help=f"physics step, s (default: {DEFAULT_TIMESTEP}; a league robot: 0.005, the server's, and another "
        "only with --league inprocess)",
    )
    add_physics_argument(scenario, from_file=True)
    add_reflex_arguments(scenario)
    out = parser.add_argument_group("output")
    add_json_argument(out, "outcome (without the trajectory)")
    add_plot_argument(out, "draw the path on the field (the paper's figure 1), an arrow each second where it faced")
    out.add_argument(
        "--video",
        metavar="FILE.mp4",
        help="render the episode offscreen to .mp4 or .gif (without a display, EGL or OSMesa; MUJOCO_GL overrides)",
    )
    out.add_argument("--view", action="store_true", help="watch the episode in MuJoCo's interactive viewer")
    add_force_argument(out)
    add_robot_arguments(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    """Carry out ``alliance walk``; returns the exit status."""
    content = read_gait_file(args.params_file)[1] if args.params_file else None
    robot = robot_of(args, content, args.params_file or "")
    if is_league(robot):
        return run_league(args, robot, content)
    if args.timestep is None:
        args.timestep = DEFAULT_TIMESTEP
    args.start = (-9.0, -6.0) if args.start is None else args.start
    args.target = (9.0, 6.0) if args.target is None else args.target
    gait = chosen_gait(args, content)
    if args.plot:
        check_output_file(args.plot, "--plot", PLOT_TYPES, force=args.force)
    if args.video:
        check_output_file(args.video, "--video", VIDEO_TYPES, force=args.force)
    task = WalkTask(
        start=tuple(args.start),
        heading=args.heading,
        target=tuple(args.target),
        duration=args.duration,
        timestep=args.timestep,
        reflexes=gait.gains,
        physics=gait.physics,
    )
    outcome = _episode(task, gait.params, args)
    if args.json:
        data = outcome.to_dict()
        del data["trajectory"]
        data["params"] = dict(zip(PARAMETER_NAMES, gait.params))
        data["version"] = PROBLEM_VERSION
        data.update((key, task.reflexes.get(key, 0.0)) for key in REFLEX_GAINS)
        data["walk_direction"] = outcome.walk_direction
        data["walk_angle"] = outcome.walk_angle
        if task.physics.version_tag:  # the default physics leaves the output as it was
            data["physics"] = gait.physics
        print(json.dumps(data, indent=2))
    else:
        _print_outcome(task, gait.params, gait.source, outcome)
    if args.plot:
        from alliance.walk.render import plot_trajectory

        with written(Path(args.plot), "alliance walk", "--plot") as temporary:
            plot_trajectory(task, outcome, temporary)
        print(f"wrote {args.plot}")
    if args.video:
        print(f"wrote {args.video}")
    return 0 if math.isfinite(outcome.distance) else 1


def _episode(task: WalkTask, params: list[float], args: argparse.Namespace) -> WalkOutcome:
    """The episode, simulated, rendered to ``--video`` or shown in the viewer (``--view``)."""
    if args.video:
        from alliance.walk.render import render_video

        with written(Path(args.video), "alliance walk", "--video") as temporary:
            return render_video(task, params, temporary)
    if args.view:
        from alliance.walk.render import view

        return view(task, params)
    return task.run(params)


def _print_outcome(task: WalkTask, params: list[float], source: str, outcome: WalkOutcome) -> None:
    values = " ".join(f"{n}={v:g}" for n, v in zip(PARAMETER_NAMES, params))
    fell = f"yes, at {outcome.fall_time:g} s" if outcome.fell else "no"
    print(f"gait ({source}): {values}")
    print(
        f"scenario: start ({task.start[0]:g}, {task.start[1]:g}) heading {task.heading:g} deg, "
        f"target ({task.target[0]:g}, {task.target[1]:g}), {task.duration:g} s"
        + "".join(f"; {words}" for words in reflex_words(task))
        + (f"; physics {task.physics.name} ({task.physics.label})" if task.physics.version_tag else "")
    )
    print(f"distance to target: {outcome.distance:.3f} m (from {outcome.initial_distance:.3f} m)")
    print(f"speed:              {outcome.speed:.3f} m/s")
    print(f"energy:             {outcome.energy:.1f} J")
    print(f"fell:               {fell}")
    way = outcome.walk_direction
    if way is not None:
        print(f"walked:             {way:+.0f}° to its heading ({way_in_words(way)})")
    path, shortest = outcome.walk_path, outcome.walk_min_path
    if outcome.walk_angle == NOT_WALKED and path < shortest:
        print(f"walk angle:         {NOT_WALKED:g}° (it moved {path:.2f} m, less than the {shortest:g} m of a walk)")
    else:
        print(f"walk angle:         {outcome.walk_angle:.1f}° from where it faced (per second, over {path:.1f} m)")


def run_league(args: argparse.Namespace, robot: str, content: Any = None) -> int:
    """``alliance walk --robot K1``: one episode of a league robot (:mod:`alliance.cli.league`)."""
    given = {"--physics": getattr(args, "physics", None) is not None, "--video": bool(args.video), "--view": args.view}
    refuse_nao_settings(robot, {**given, **reflexes_given(args)})
    params, source = league_gait(args, robot, content)
    if args.plot:
        check_output_file(args.plot, "--plot", PLOT_TYPES, force=args.force)
    scenario = {"heading": args.heading, "duration": args.duration}
    if args.start is not None:
        scenario["start"] = tuple(args.start)
    if args.target is not None:
        scenario["target"] = tuple(args.target)
    task = league_task(args, robot, **scenario)
    step = None if args.timestep is None or args.timestep == 0.005 else args.timestep
    episode = task.episode(params, step=step)
    outcome = episode.outcome
    if args.json:
        data = outcome.to_dict()
        del data["trajectory"]
        data["params"] = dict(zip(PARAMETER_NAMES, params))
        data["robot"], data["version"], data["engine"] = robot, task.version, task.engine
        data["walk_direction"], data["walk_angle"] = outcome.walk_direction, outcome.walk_angle
        if episode.exact_energy is not None:
            data["exact_energy"] = sum(episode.exact_energy)
        print(json.dumps(data, indent=2))
    else:
        print_league_outcome(outcome, task, params, source, episode.exact_energy)
    if args.plot:
        from alliance.walk.render import plot_trajectory

        with written(Path(args.plot), "alliance walk", "--plot") as temporary:
            plot_trajectory(task, outcome, temporary)  # type: ignore[arg-type]
        print(f"wrote {args.plot}")
    return 0
