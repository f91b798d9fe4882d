"""``alliance walk``: evaluate one gait parameter set on the walking task, and see it.

Examples::

    alliance walk --preset reference
    alliance walk --params 0.47 14 13.5 9 17 5 17 0 0.09 --plot walk.png
    alliance walk --params-file best.json --target 9 -6 --duration 10 --json
    MUJOCO_GL=egl alliance walk --preset reference --video walk.mp4
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from alliance.errors import ConfigError
from alliance.walk.gait import GAIT_PARAMETERS, PARAMETER_NAMES, REFERENCE_GAIT, check_params
from alliance.walk.robot import DEFAULT_TIMESTEP
from alliance.walk.task import PROBLEM_VERSION, WalkTask

__all__ = ["add_parser", "run", "load_params_file", "PRESETS"]

#: Named parameter sets for ``--preset``.
PRESETS: dict[str, tuple[float, ...]] = {"reference": REFERENCE_GAIT}


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Declare the ``walk`` subcommand and its options."""
    table = ", ".join(f"{p.name} [{p.low:g}, {p.high:g}]{(' ' + p.unit) if p.unit else ''}" for p in GAIT_PARAMETERS)
    parser = subparsers.add_parser(
        "walk",
        help="evaluate a gait parameter set on the walking task (distance, speed, energy, fall)",
        description=f"Simulate one episode of the walking task ({PROBLEM_VERSION}). Parameters, in order: {table}.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("Examples::", 1)[1],
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--preset", choices=sorted(PRESETS), help="a named parameter set (default: reference)")
    source.add_argument("--params", nargs=9, type=float, metavar="V", help="the 9 gait parameters, in order")
    source.add_argument(
        "--params-file",
        metavar="FILE.json",
        help='JSON: a list of 9 numbers, or an object whose "params" is such a list or a name -> value mapping',
    )
    scenario = parser.add_argument_group("scenario (defaults: the paper's)")
    scenario.add_argument("--start", nargs=2, type=float, metavar=("X", "Y"), default=(-9.0, -6.0),
                          help="start position, m (default: A = -9 -6)")
    scenario.add_argument("--heading", type=float, default=0.0, metavar="DEG",
                          help="initial heading, degrees, 0 along +x (default: 0, facing C)")
    scenario.add_argument("--target", nargs=2, type=float, metavar=("X", "Y"), default=(9.0, 6.0),
                          help="target position, m (default: B = 9 6)")
    scenario.add_argument("--duration", type=float, default=20.0, metavar="S", help="episode length, s (default: 20)")
    scenario.add_argument("--timestep", type=float, default=DEFAULT_TIMESTEP, metavar="S",
                          help=f"physics step, s (default: {DEFAULT_TIMESTEP})")
    out = parser.add_argument_group("output")
    out.add_argument("--json", action="store_true", help="print the outcome as JSON (without the trajectory)")
    out.add_argument("--plot", metavar="FILE.png", help="draw the trajectory on the field (the paper's figure 1)")
    out.add_argument("--video", metavar="FILE.mp4",
                     help="render the episode offscreen to .mp4 (needs ffmpeg) or .gif (needs MUJOCO_GL=egl/osmesa)")
    out.add_argument("--view", action="store_true", help="watch the episode in MuJoCo's interactive viewer")
    parser.set_defaults(handler=run)
    return parser


def load_params_file(path: str) -> list[float]:
    """Read 9 gait parameters from a JSON file.

    Accepts a list of 9 numbers, or an object with a ``"params"`` key holding such a list or a mapping from
    parameter names to values (what ``alliance optimize`` writes).

    Raises:
        ConfigError: If the file cannot be read or has another shape.
    """
    try:
        with open(path, encoding="utf-8") as handle:
            content = json.load(handle)
    except OSError as exc:
        raise ConfigError(f"cannot read the parameters file {path}: {exc.strerror}") from exc
    except json.JSONDecodeError as exc:
        raise ConfigError(f"the parameters file {path} is not valid JSON: {exc}") from exc
    params = content.get("params") if isinstance(content, dict) else content
    if isinstance(params, dict):
        missing = [n for n in PARAMETER_NAMES if n not in params]
        extra = sorted(set(params) - set(PARAMETER_NAMES))
        if missing or extra:
            raise ConfigError(
                f"{path}: the parameter mapping must have exactly the names {list(PARAMETER_NAMES)}; "
                f"missing {missing}, unknown {extra}"
            )
        params = [params[n] for n in PARAMETER_NAMES]
    if not isinstance(params, list) or len(params) != len(PARAMETER_NAMES):
        raise ConfigError(
            f"{path}: expected a list of 9 numbers or an object with \"params\" (a list or a name -> value mapping)"
        )
    try:
        return [float(v) for v in params]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: the parameters must be numbers, got {params!r}") from exc


def run(args: argparse.Namespace) -> int:
    """Carry out ``alliance walk``; returns the exit status."""
    if args.params is not None:
        params, source = list(args.params), "--params"
    elif args.params_file:
        params, source = load_params_file(args.params_file), args.params_file
    else:
        name = args.preset or "reference"
        params, source = list(PRESETS[name]), f"preset {name}"
    params = check_params(params).tolist()
    task = WalkTask(
        start=tuple(args.start), heading=args.heading, target=tuple(args.target),
        duration=args.duration, timestep=args.timestep,
    )
    if args.video:
        from alliance.walk.render import render_video

        outcome = render_video(task, params, args.video)
    elif args.view:
        from alliance.walk.render import view

        outcome = view(task, params)
    else:
        outcome = task.run(params)
    if args.json:
        data = outcome.to_dict()
        del data["trajectory"]
        data["params"] = dict(zip(PARAMETER_NAMES, params))
        data["version"] = PROBLEM_VERSION
        print(json.dumps(data, indent=2))
    else:
        values = " ".join(f"{n}={v:g}" for n, v in zip(PARAMETER_NAMES, params))
        fell = f"yes, at {outcome.fall_time:g} s" if outcome.fell else "no"
        print(f"gait ({source}): {values}")
        print(f"scenario: start ({task.start[0]:g}, {task.start[1]:g}) heading {task.heading:g} deg, "
              f"target ({task.target[0]:g}, {task.target[1]:g}), {task.duration:g} s")
        print(f"distance to target: {outcome.distance:.3f} m (from {outcome.initial_distance:.3f} m)")
        print(f"speed:              {outcome.speed:.3f} m/s")
        print(f"energy:             {outcome.energy:.1f} J")
        print(f"fell:               {fell}")
    if args.plot:
        from alliance.walk.render import plot_trajectory

        print(f"wrote {plot_trajectory(task, outcome, args.plot)}")
    if args.video:
        print(f"wrote {args.video}")
    return 0 if math.isfinite(outcome.distance) else 1
