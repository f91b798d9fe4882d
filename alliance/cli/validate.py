"""``alliance validate``: run a gait on held-out perturbed episodes at 2 ms and 1 ms, and say how it holds up."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from alliance.cli.executor import add_executor_arguments, command_executor, episode_map
from alliance.cli.gaits import add_gait_arguments, chosen_gait, read_gait_file, way_in_words
from alliance.cli.league import (
    add_robot_arguments,
    is_league,
    league_gait,
    league_task,
    league_words,
    reflexes_given,
    refuse_nao_settings,
    robot_of,
)
from alliance.cli.options import (
    add_duration_argument,
    add_energy_limit_argument,
    add_json_argument,
    add_max_walk_angle_argument,
    add_perturb_argument,
    add_physics_argument,
    add_plot_argument,
    add_seed_argument,
    check_energy_limit,
    check_max_walk_angle_argument,
    deprecated_alias,
    option_name,
    warn_deprecated,
)
from alliance.cli.outputs import PLOT_TYPES, add_force_argument, check_output_file, written
from alliance.cli.parsing import add_command
from alliance.cli.reflexes import add_reflex_arguments
from alliance.errors import ConfigError
from alliance.walk.gait import PARAMETER_NAMES
from alliance.walk.perturb import Perturbation
from alliance.walk.task import PROBLEM_VERSION, REFLEX_GAINS, WalkTask
from alliance.walk.validate import (
    DEFAULT_TIMESTEPS,
    MAX_HELD_OUT,
    TimestepSummary,
    ValidationReport,
    check_timesteps,
    plot_validation,
    validate,
)

__all__ = ["add_parser", "run"]

DESCRIPTION = (
    f"Run a gait ({PROBLEM_VERSION}) on N held-out perturbed episodes, each at every physics step, plus the "
    "unperturbed episode; report per step the share that fall (95% Wilson interval), distance, speed and energy "
    "(mean, 95% t interval, worst) and when the falls happen. The episodes' seeds are derived from --seed in "
    "[2**62, 2**63), where no training seed lies. A simulator failure counts as an episode that did not walk."
    "\n\n"
    "With --energy-limit J (the limit the gait was optimized within), it also reports per step how many episodes "
    "spent more than J joules and the median energy, and counts an episode that fell, failed or spent more than J "
    "as outside the budget."
    "\n\n"
    "Every step reports the median walk angle: the mean angle between where the robot walked and where it faced, "
    "per second, weighted by the distance (180 for an episode that moved less than 0.5 m in 20 s). With "
    "--max-walk-angle DEG (the limit the gait was optimized within), it also counts per step the episodes whose "
    "walk angle is over DEG."
)
EXAMPLES = (
    "alliance validate --preset reference",
    "alliance validate --params-file best.json --held-out 100 --seed 0 --plot validate.png",
    "alliance validate --params-file best.json --energy-limit 700",
    "alliance validate --params-file best.json --max-walk-angle 30",
    "alliance validate --params 0.47,14,13.5,9,17,5,17,0,0.09 --perturb start --json",
    'alliance validate --preset reference --perturb \'{"push": 2.0, "friction": true}\' --timesteps 0.002',
    "alliance validate --params-file best.json --physics converged",
    "alliance validate --robot K1 --preset reference --held-out 20   # on the league server, then in-process",
)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Declare the ``validate`` subcommand and its options."""
    parser = add_command(
        subparsers,
        "validate",
        run,
        help="run a gait on held-out perturbed episodes at 2 ms and 1 ms: fall share, speed, energy",
        description=DESCRIPTION,
        examples=EXAMPLES,
    )
    add_gait_arguments(parser)
    episodes = parser.add_argument_group("episodes")
    episodes.add_argument(
        "--held-out",
        type=int,
        default=100,
        metavar="N",
        help="held-out perturbed episodes, each run at every physics step (default: 100)",
    )
    episodes.add_argument(
        "--episodes",
        type=int,
        dest="held_out",
        metavar="N",
        action=deprecated_alias("--held-out"),
        help="deprecated: the old name of --held-out",
    )
    add_seed_argument(episodes, "the held-out episodes (the validation seed)")
    add_perturb_argument(
        episodes, "default", "default: default, every kind; its timesteps kind is replaced by --timesteps"
    )
    episodes.add_argument(
        "--timesteps",
        nargs="+",
        type=float,
        default=list(DEFAULT_TIMESTEPS),
        metavar="S",
        help="physics steps, s, each episode runs at (default: 0.002 0.001)",
    )
    add_duration_argument(episodes, 20.0, "default: 20, the paper's scenario")
    add_physics_argument(episodes, from_file=True)
    add_reflex_arguments(episodes)
    add_energy_limit_argument(
        episodes,
        "energy budget per episode in joules: count per physics step the episodes "
        "over it, and those that fell, failed or went over it (default: none)",
    )
    add_max_walk_angle_argument(
        episodes,
        "limit on the walk angle, degrees in (0, 180]: count per physics step the episodes over it (default: none)",
    )
    add_executor_arguments(parser, "episode")
    out = parser.add_argument_group("output")
    add_json_argument(out, "report (every episode, no trajectories)")
    add_plot_argument(out, "overlay every trajectory on the field, one panel per step")
    add_force_argument(out)
    add_robot_arguments(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    """Carry out ``alliance validate``; returns the exit status."""
    content = read_gait_file(args.params_file)[1] if args.params_file else None
    robot = robot_of(args, content, args.params_file or "")
    if is_league(robot):
        return run_league(args, robot, content)
    gait = chosen_gait(args, content)
    if not 1 <= args.held_out <= MAX_HELD_OUT:
        raise ConfigError(
            f"{option_name(args, 'held_out', '--held-out')} must be a whole number in [1, {MAX_HELD_OUT:,}], "
            f"got {args.held_out}"
        )
    if args.seed < 0:
        raise ConfigError(f"--seed must be an integer >= 0, got {args.seed}")
    energy_limit = check_energy_limit(args.energy_limit)
    max_walk_angle = check_max_walk_angle_argument(args.max_walk_angle)
    perturbation = Perturbation.parse(args.perturb)
    task = WalkTask(duration=args.duration, reflexes=gait.gains, physics=gait.physics)
    if args.plot:
        check_output_file(args.plot, "--plot", PLOT_TYPES, force=args.force)  # before the episodes (minutes)
    check_timesteps(args.timesteps, task)  # here, so that the deprecation line below never precedes an error
    with command_executor(args) as executor:
        warn_deprecated(args, "validate")
        bar = _progress(len(args.timesteps) * (args.held_out + 1))
        try:
            report = validate(
                gait.params,
                args.held_out,
                args.seed,
                perturbation,
                timesteps=args.timesteps,
                task=task,
                energy_limit=energy_limit,
                max_walk_angle=max_walk_angle,
                map_episodes=episode_map(executor),
                on_episode=None if bar is None else (lambda _: bar.update()),
            )
        finally:
            if bar is not None:
                bar.close()
        description = executor.description
    if args.json:
        data = report.to_dict()
        data["source"] = gait.source
        if task.physics.version_tag:  # the default physics leaves the report as it was
            data["physics"] = gait.physics
        print(json.dumps(data, indent=2))
    else:
        _print_report(report, gait.source, description)
    if args.plot:
        title = f"{gait.source}: {report.episodes} held-out episodes, seed {report.seed}"
        with written(Path(args.plot), "alliance validate", "--plot") as temporary:
            plot_validation(report, temporary, title=title)
        print(f"wrote {args.plot}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _progress(total: int) -> Any:
    """A tqdm bar on stderr when it is a terminal, else nothing (scripts read stdout)."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="episode", file=sys.stderr, leave=False)


def _fmt(value: float | None, spec: str, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:{spec}}{unit}"


def _share(count: int, n: int, share: float, interval: tuple[float, float]) -> str:
    low, high = interval
    return f"{count}/{n} = {100 * share:.0f}% [{100 * low:.0f}%, {100 * high:.0f}%]"


def _estimate(e: Any, spec: str) -> str:
    return f"{_fmt(e.mean, spec)} [{_fmt(e.low, spec)}, {_fmt(e.high, spec)}], worst {_fmt(e.worst, spec)}"


#: The rows of the table, and with an energy limit (``{limit}`` its joules) the rows of the budget.
_LABELS = (
    "unperturbed speed",
    "walks (vs heading)",
    "fell or failed (95%)",
    "speed m/s (mean [95%])",
    "distance m (mean [95%])",
    "energy (mean)",
    "time of falls",
    "falls after the push",
    "by push direction",
    "simulator failures",
)
_BUDGET_LABELS = ("energy (median)", "over {limit:g} J", "fell, failed or over (95%)")
#: The row of the walk angle, and with a limit (``{limit}`` its degrees) the row of the episodes over it.
_ANGLE_LABEL = "walk angle (median)"
_ANGLE_LIMIT_LABEL = "walk angle over {limit:g}°"


def _rows(s: TimestepSummary) -> list[str]:
    base = s.unperturbed
    if base.failed:
        unperturbed = f"failed: {base.error}"
    else:
        unperturbed = f"{base.speed:.3f} m/s" + (f", fell at {base.fall_time:g} s" if base.fell else "")
    way = base.walk_direction
    rows = [
        unperturbed,
        "-" if way is None else f"{way:+.0f}° ({way_in_words(way)})",
        _share(s.falls + s.failures, s.episodes, s.fall_share, s.fall_share_interval),
        _estimate(s.speed, ".3f"),
        _estimate(s.distance, ".2f"),
        _fmt(s.energy.mean, ".0f", " J"),
        "-" if s.fall_time_median is None else f"median {s.fall_time_median:g} s, first {s.fall_time_min:g} s",
        "-" if not s.falls_by_push else f"{s.falls_after_push} of {s.falls}",
        "-" if not s.falls_by_push else ", ".join(f"{k} {f}/{n}" for k, (f, n) in s.falls_by_push.items()),
        str(s.failures),
    ]
    if s.energy_limit is not None:
        rows += [
            _fmt(s.energy_median, ".0f", " J"),
            f"{s.over_energy_limit}/{s.episodes - s.failures}",
            _share(s.outside_budget, s.episodes, s.outside_budget_share, s.outside_budget_interval),
        ]
    rows.append(_fmt(s.walk_angle_median, ".1f", "°"))
    if s.max_walk_angle is not None:
        rows.append(f"{s.over_walk_angle}/{s.episodes - s.failures}")
    return rows


def _print_report(report: ValidationReport, source: str, description: str) -> None:
    values = " ".join(f"{n}={v:g}" for n, v in zip(PARAMETER_NAMES, report.params))
    kinds = ", ".join(f"{k}={v:g}" for k, v in report.perturbation.to_dict().items()) or "none"
    task = report.task
    print(f"gait ({source}): {values}")
    print(
        f"validation: {report.episodes} held-out perturbed episodes per physics step (seed {report.seed}), "
        f"{task.duration:g} s each; {description}"
    )
    for key, reflex in REFLEX_GAINS.items():
        if task.reflexes.get(key):
            print(f"controller: {reflex.name} on, gain {task.reflexes[key]:g} {reflex.unit}")
    print(f"perturbation: {kinds}")
    if task.physics.version_tag:
        print(f"physics: {task.physics.name} ({task.physics.label})")
    labels = list(_LABELS)
    if report.energy_limit is not None:
        print(f"energy limit: {report.energy_limit:g} J per episode")
        labels += [label.format(limit=report.energy_limit) for label in _BUDGET_LABELS]
    labels.append(_ANGLE_LABEL)
    if report.max_walk_angle is not None:
        print(f"walk angle limit: {report.max_walk_angle:g}° per episode")
        labels.append(_ANGLE_LIMIT_LABEL.format(limit=report.max_walk_angle))
    columns = [_rows(s) for s in report.summaries]
    steps = [f"{s.timestep * 1000:g} ms" for s in report.summaries]
    widths = [max(len(step), *(len(c) for c in col)) for step, col in zip(steps, columns)]
    label_width = max(len(label) for label in labels)
    header = "  ".join(f"{step:<{w}}" for step, w in zip(steps, widths))
    print((" " * label_width + "  " + header).rstrip())
    for i, label in enumerate(labels):
        print(f"{label:<{label_width}}  " + "  ".join(f"{col[i]:<{w}}" for col, w in zip(columns, widths)).rstrip())


def run_league(args: argparse.Namespace, robot: str, content: Any = None) -> int:
    """``alliance validate --robot K1``: held-out starts on the league's server, and at finer steps in-process
    (:mod:`alliance.walk.league.validate`)."""
    from alliance.walk.league.validate import FINER_TIMESTEPS, league_validate

    given = {
        "--perturb": args.perturb != "default",
        "--physics": getattr(args, "physics", None) is not None,
        "--max-walk-angle": args.max_walk_angle is not None,
        "--plot": bool(args.plot),
    }
    refuse_nao_settings(robot, {**given, **reflexes_given(args)})
    params, source = league_gait(args, robot, content)
    if args.seed < 0:
        raise ConfigError(f"--seed must be an integer >= 0, got {args.seed}")
    energy_limit = check_energy_limit(args.energy_limit)
    task = league_task(args, robot, duration=args.duration)
    steps = FINER_TIMESTEPS if list(args.timesteps) == list(DEFAULT_TIMESTEPS) else tuple(args.timesteps)
    finer = min(20, args.held_out)
    with command_executor(args) as executor:
        bar = _progress(args.held_out + finer * len(steps))
        try:
            report = league_validate(
                task,
                params,
                args.held_out,
                args.seed,
                finer=finer,
                timesteps=steps,
                map_episodes=episode_map(executor),
                on_result=None if bar is None else (lambda *_: bar.update()),
            )
        finally:
            if bar is not None:
                bar.close()
        description = executor.description
    if args.json:
        data = report.to_dict()
        data["source"] = source
        print(json.dumps(data, indent=2))
        return 0
    values = " ".join(f"{n}={v:g}" for n, v in zip(PARAMETER_NAMES, params))
    print(f"gait ({source}): {values}")
    print(
        f"validation: {league_words(task)}; {args.held_out} held-out starts (seed {args.seed}: up to 0.1 m and 10° "
        f"off), {task.duration:g} s each, the first {finer} also in-process at each finer step; {description}"
    )
    print(f"{'path':<10} {'step':>7}  {'fell (95%)':<22} {'speed m/s':>9} {'energy J':>9} {'walk angle':>10}")
    for s in report.summaries:
        low, high = s.fall_interval
        fell = f"{s.falls}/{s.episodes} [{100 * low:.0f}%, {100 * high:.0f}%]"
        print(
            f"{s.path:<10} {s.timestep * 1000:>5g} ms  {fell:<22} {_fmt(s.speed, '.3f'):>9} "
            f"{_fmt(s.energy, '.0f'):>9} {_fmt(s.walk_angle, '.1f', '°'):>10}"
        )
        for error in s.errors:
            print(f"  failed: {error}")
    if energy_limit is not None:
        over = [s for s in report.summaries if not math.isnan(s.energy) and s.energy > energy_limit]
        print(
            f"energy limit {energy_limit:g} J: "
            + (
                "the mean is over it at " + ", ".join(f"{s.path} {s.timestep * 1000:g} ms" for s in over)
                if over
                else "every mean within it"
            )
        )
    return 0
