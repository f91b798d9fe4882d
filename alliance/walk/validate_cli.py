"""``alliance validate``: run a gait on held-out perturbed episodes at 2 ms and 1 ms, and say how it holds up.

Examples::

    alliance validate --preset reference
    alliance validate --params-file best.json --episodes 100 --seed 0 --plot validate.png
    alliance validate --params 0.47,14,13.5,9,17,5,17,0,0.09 --perturb start --json
    alliance validate --preset reference --perturb '{"push": 2.0, "friction": true}' --timesteps 0.002
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from alliance.errors import ConfigError
from alliance.harness import available_cores
from alliance.walk.cli import (
    PLOT_TYPES,
    PRESETS,
    add_reflex_arguments,
    check_output_file,
    gait_gains,
    given_gains,
    read_gait_file,
    one_line_errors,
    way_in_words,
)
from alliance.walk.gait import PARAMETER_NAMES, check_params
from alliance.walk.perturb import PRESETS as PERTURBATION_PRESETS
from alliance.walk.perturb import Perturbation
from alliance.walk.task import PROBLEM_VERSION, REFLEX_GAINS, WalkTask
from alliance.walk.validate import DEFAULT_TIMESTEPS, TimestepSummary, ValidationReport, plot_validation, validate

__all__ = ["add_parser", "run", "parse_params"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Declare the ``validate`` subcommand and its options."""
    parser = subparsers.add_parser(
        "validate",
        help="run a gait on held-out perturbed episodes at 2 ms and 1 ms: fall share, speed, energy",
        description=(
            f"Run a gait ({PROBLEM_VERSION}) on N held-out perturbed episodes, each at every physics step,\n"
            "plus the unperturbed episode; report per step the share that fall (95% Wilson interval),\n"
            "distance, speed and energy (mean, 95% t interval, worst) and when the falls happen. The\n"
            "episodes' seeds are derived from --seed in [2**62, 2**63), where no training seed lies\n"
            "(alliance.walk.validate). A simulator failure counts as an episode that did not walk."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("Examples::", 1)[1],
    )
    source = parser.add_mutually_exclusive_group()
    # the presets of `alliance walk`: one entry in alliance.walk.cli.PRESETS names a gait for both commands
    source.add_argument("--preset", choices=sorted(PRESETS), help="a named gait (default: reference; balanced walks with the balance reflex at its gain, 0.2, sidestep with the balance and sideways reflexes at 0.2 and 0.2, and stepping, the same gait, with all three at 0.2, 0.4 and 0.4)")
    source.add_argument(
        "--params", nargs="+", metavar="V",
        help="the 9 gait parameters, in order: 9 numbers, one comma-separated list, or JSON (a list or a "
             "name -> value object)",
    )
    source.add_argument(
        "--params-file", metavar="FILE.json",
        help='JSON: a list of 9 numbers, or an object whose "params" is such a list or mapping (what '
             "`alliance optimize` writes)",
    )
    episodes = parser.add_argument_group("episodes")
    episodes.add_argument("--episodes", type=int, default=100, metavar="N",
                          help="held-out perturbed episodes, each run at every physics step (default: 100)")
    episodes.add_argument("--seed", type=int, default=0, help="validation seed, >= 0 (default: 0)")
    episodes.add_argument(
        "--perturb", default="default", metavar="NAME_OR_JSON",
        help=f"the perturbation: a preset ({', '.join(PERTURBATION_PRESETS)}) or JSON of kinds and scales, "
             'such as \'{"friction": 0.2, "push": true}\' (default: default, every kind); its timesteps kind is '
             "replaced by --timesteps",
    )
    episodes.add_argument(
        "--timesteps", nargs="+", type=float, default=list(DEFAULT_TIMESTEPS), metavar="S",
        help="physics steps, s, each episode runs at (default: 0.002 0.001)",
    )
    episodes.add_argument("--duration", type=float, default=20.0, metavar="S",
                          help="episode length, s (default: 20, the paper's scenario)")
    add_reflex_arguments(episodes)
    episodes.add_argument("--workers", type=int, default=None, metavar="N",
                          help="worker processes (default: one per core; 0: in this process)")
    out = parser.add_argument_group("output")
    out.add_argument("--json", action="store_true", help="print the report as JSON (every episode, no trajectories)")
    out.add_argument("--plot", metavar="FILE.png", help="overlay every trajectory on the field, one panel per step")
    parser.set_defaults(handler=run)
    return one_line_errors(parser)


def parse_params(tokens: list[str]) -> list[float]:
    """The 9 gait parameters of ``--params``: 9 numbers, one comma-separated list, or JSON.

    Raises:
        ConfigError: If they are not 9 numbers (or a mapping of the 9 names).

    Example:
        >>> parse_params(["0.47,14,13.5,9,17,5,17,0,0.09"]) == parse_params("0.47 14 13.5 9 17 5 17 0 0.09".split())
        True
    """
    text = " ".join(tokens).strip()
    if text.startswith(("[", "{")):
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"--params is not valid JSON ({exc}): {text!r}") from None
        if isinstance(value, dict):
            missing = [n for n in PARAMETER_NAMES if n not in value]
            extra = sorted(set(value) - set(PARAMETER_NAMES))
            if missing or extra:
                raise ConfigError(f"--params: the mapping must have exactly the names {list(PARAMETER_NAMES)}; "
                                  f"missing {missing}, unknown {extra}")
            value = [value[n] for n in PARAMETER_NAMES]
        items = value if isinstance(value, list) else [value]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in items):
            raise ConfigError(f"--params: the parameters must be numbers (not booleans or strings), got {text!r}")
    else:
        items = [item for item in text.replace(",", " ").split() if item]
    if len(items) != len(PARAMETER_NAMES):
        raise ConfigError(f"--params: expected {len(PARAMETER_NAMES)} values ({', '.join(PARAMETER_NAMES)}), "
                          f"got {len(items)}: {text!r}")
    try:
        return [float(v) for v in items]
    except (TypeError, ValueError):
        raise ConfigError(f"--params: the parameters must be numbers, got {text!r}") from None


def _gait(args: argparse.Namespace) -> tuple[list[float], str, Any]:
    """The gait's parameters, where they came from, and the parameters file's content (``None`` without one)."""
    if args.params is not None:
        return parse_params(args.params), "--params", None
    if args.params_file:
        params, content = read_gait_file(args.params_file)
        return params, args.params_file, content
    name = args.preset or "reference"
    return list(PRESETS[name]), f"preset {name}", None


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


def _rows(s: TimestepSummary) -> list[str]:
    did_not = s.falls + s.failures
    low, high = s.fall_share_interval
    base = s.unperturbed
    if base.failed:
        unperturbed = f"failed: {base.error}"
    else:
        unperturbed = f"{base.speed:.3f} m/s" + (f", fell at {base.fall_time:g} s" if base.fell else "")
    way = base.walk_direction
    def estimate(e: Any, spec: str) -> str:
        return f"{_fmt(e.mean, spec)} [{_fmt(e.low, spec)}, {_fmt(e.high, spec)}], worst {_fmt(e.worst, spec)}"

    return [
        unperturbed,
        "-" if way is None else f"{way:+.0f}° ({way_in_words(way)})",
        f"{did_not}/{s.episodes} = {100 * s.fall_share:.0f}% [{100 * low:.0f}%, {100 * high:.0f}%]",
        estimate(s.speed, ".3f"),
        estimate(s.distance, ".2f"),
        _fmt(s.energy.mean, ".0f", " J"),
        "-" if s.fall_time_median is None else f"median {s.fall_time_median:g} s, first {s.fall_time_min:g} s",
        "-" if not s.falls_by_push else f"{s.falls_after_push} of {s.falls}",
        "-" if not s.falls_by_push else ", ".join(f"{k} {f}/{n}" for k, (f, n) in s.falls_by_push.items()),
        str(s.failures),
    ]


def _print_report(report: ValidationReport, source: str, description: str) -> None:
    values = " ".join(f"{n}={v:g}" for n, v in zip(PARAMETER_NAMES, report.params))
    kinds = ", ".join(f"{k}={v:g}" for k, v in report.perturbation.to_dict().items()) or "none"
    task = report.task
    print(f"gait ({source}): {values}")
    print(f"validation: {report.episodes} held-out perturbed episodes per physics step (seed {report.seed}), "
          f"{task.duration:g} s each; {description}")
    for key, reflex in REFLEX_GAINS.items():
        if getattr(task, key):
            print(f"controller: {reflex.name} on, gain {getattr(task, key):g} {reflex.unit}")
    print(f"perturbation: {kinds}")
    labels = [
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
    ]
    columns = [_rows(s) for s in report.summaries]
    widths = [max(len(f"{s.timestep * 1000:g} ms"), *(len(c) for c in col)) for s, col in zip(report.summaries, columns)]
    label_width = max(len(label) for label in labels)
    header = "  ".join(f"{f'{s.timestep * 1000:g} ms':<{w}}" for s, w in zip(report.summaries, widths))
    print((" " * label_width + "  " + header).rstrip())
    for i, label in enumerate(labels):
        print(f"{label:<{label_width}}  " + "  ".join(f"{col[i]:<{w}}" for col, w in zip(columns, widths)).rstrip())


def run(args: argparse.Namespace) -> int:
    """Carry out ``alliance validate``; returns the exit status."""
    params, source, content = _gait(args)
    params = check_params(params).tolist()
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be at least 1, got {args.episodes}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.workers is not None and args.workers < 0:
        raise ConfigError(f"--workers must be >= 0 (0: in this process), got {args.workers}")
    perturbation = Perturbation.parse(args.perturb)
    gains = gait_gains(given_gains(args), args.params_file, args.preset, content)
    task = WalkTask(duration=args.duration, **gains)
    if args.plot:
        check_output_file(args.plot, "--plot", PLOT_TYPES)  # before the episodes, which may take minutes
    workers = available_cores() if args.workers is None else args.workers
    description = ("in this process" if workers == 0
                   else f"{workers} worker process{'es' if workers != 1 else ''}")
    bar = _progress(len(args.timesteps) * (args.episodes + 1))
    try:
        report = validate(params, args.episodes, args.seed, perturbation, timesteps=args.timesteps, task=task,
                          workers=workers, on_episode=None if bar is None else (lambda _: bar.update()))
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        data = report.to_dict()
        data["source"] = source
        print(json.dumps(data, indent=2))
    else:
        _print_report(report, source, description)
    if args.plot:
        path = plot_validation(report, args.plot, title=f"{source}: {report.episodes} held-out episodes, seed {report.seed}")
        print(f"wrote {path}", file=sys.stderr if args.json else sys.stdout)
    return 0
