"""``alliance optimize``: a recorded, resumable gait optimization on the walking task.

It runs any method of :func:`alliance.minimize` on the walking task, evaluating on a process pool (default:
one worker per core) or a Dask cluster, recording every evaluation in an SQLite file; the same command
resumes an interrupted run. It ends by writing the best parameters to a JSON file that ``alliance walk`` and
``alliance validate`` read, and printing that file's path and the commands that replay and validate it.

A named problem (``--problem``, :mod:`alliance.walk.problems`) gives every setting the command line does not:
``default``, a gait that walks where it faces on perturbed episodes under the converged physics, or ``paper``,
the paper's problem with the run names it always had (:func:`resolve_problem`, :func:`run_name`). With the
problem's check (``--validate N``), the command ends by running the best gait on held-out episodes and printing
the verdict (:mod:`alliance.cli.verdict`).

The command is four parts: :func:`build_optimize` checks every setting and builds the run before any file
or worker is touched, :func:`execute` runs it on the records and the executor, :func:`best_record` and
:func:`print_outcome` say what it found, and :func:`check_best` checks it.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from alliance.cli.executor import (
    add_executor_arguments,
    check_executor_arguments,
    command_executor,
    episode_map,
)
from alliance.cli.gaits import gait_from, gait_gains, preset_help
from alliance.cli.interrupts import report_interrupted
from alliance.cli.league import (
    LEAGUE_PAPER_SEARCH,
    LEAGUE_SEARCH,
    add_robot_arguments,
    is_league,
    league_task,
    league_words,
    reference_of,
    refuse_nao_settings,
    replay_lines,
    robot_of,
)
from alliance.cli.options import (
    add_budget_argument,
    add_energy_limit_argument,
    add_perturb_argument,
    add_physics_argument,
    add_quiet_argument,
    add_seed_argument,
    check_budget_argument,
    check_energy_limit,
    check_max_walk_angle_argument,
)
from alliance.cli.outputs import (
    add_force_argument,
    check_output_file,
    ignore_file_size_signal,
    is_ours,
    write_output,
)
from alliance.cli.parsing import add_command
from alliance.cli.records import (
    Records,
    add_db_argument,
    add_name_argument,
    check_not_running,
    check_run_name,
)
from alliance.cli.reflexes import add_reflex_arguments, given_gains, reflex_flag, reflex_words
from alliance.cli.streams import one_line
from alliance.cli.verdict import GaitCheck, check_gait, print_check
from alliance.errors import ConfigError, NothingSucceeded
from alliance.harness.runner import RunOutcome, RunPlan
from alliance.harness.storage import dumps
from alliance.optim._json import loads_bounded
from alliance.optim.problem import Evaluation, Problem
from alliance.walk.finalists import Finalist, FinalistChoice, choose_finalist
from alliance.walk.gait import PARAMETER_NAMES
from alliance.walk.perturb import DEFAULT, Perturbation
from alliance.walk.presets import GAITS
from alliance.walk.problems import PROBLEMS, problem_preset
from alliance.walk.task import REFLEX_GAINS, WalkTask
from alliance.walk.validate import MAX_HELD_OUT

__all__ = [
    "DEFAULT_DB",
    "MAIN_ARGUMENTS",
    "RUN_NAME_WORDS",
    "WARM_START_METHODS",
    "Progress",
    "add_parser",
    "default_name",
    "parse_options",
    "perturbation_word",
    "robust_name",
    "run_optimize",
]

DEFAULT_DB = "alliance-runs.sqlite"
#: The word of each built-in reflex gain in derived run names (``-balance0.2-sidebalance0.2-step0.4``); another
#: reflex's word is its key without underscores.
RUN_NAME_WORDS = {"balance": "balance", "side_balance": "sidebalance", "side_step": "step"}
#: Arguments of ``alliance optimize`` itself: an ``--option`` of one of these names is a mistake.
MAIN_ARGUMENTS = (
    "method",
    "budget",
    "seed",
    "energy_limit",
    "max_walk_angle",
    "workers",
    "dask",
    "db",
    "name",
    "option",
    "output",
    "quiet",
    "problem",
    "episodes",
    "perturb",
    "objective",
    "cvar_level",
    "fall_limit",
    "episode_seed",
    "verify_episodes",
    "eval_timeout",
    "start_from",
    "physics",
    "fresh_episodes",
    "validate",
)
#: Methods that take a starting point (the option ``x0``), for ``--start-from``.
WARM_START_METHODS = ("cma", "alliance-adaptive", "alliance-cma")

DESCRIPTION = (
    "Optimize the gait of the walking task with any method of alliance.minimize, evaluating on a process pool "
    "(default: one worker per core) or a Dask cluster and recording every evaluation in an SQLite file; the same "
    "command resumes an interrupted run. A named problem (--problem) gives every setting not given: by default, "
    "a gait that walks where it faces on perturbed episodes under the converged physics, then checked on held-out "
    "episodes at 2, 1 and 0.5 ms; --problem paper is the paper's problem. It ends by writing the best parameters to "
    "a JSON file that alliance walk and alliance validate read, and prints the commands that replay and validate it."
)
EXAMPLES = (
    "alliance optimize                         # the default problem: a gait that walks forward, checked",
    "alliance optimize --seed 1 --budget 600 --energy-limit 900",
    "alliance optimize --problem paper         # the paper's problem: its AA, 2,000 episodes",
    "alliance optimize --problem paper --method cma --budget 1000 --start-from reference --option sigma0=0.1",
    "alliance optimize --problem paper --episodes 16 --perturb default --fall-limit 0.1 --balance 0.2",
    "alliance optimize --dask local:4 --budget 800",
)


def add_parser(subparsers: Any) -> None:
    """Declare the ``optimize`` subcommand."""
    opt = add_command(
        subparsers,
        "optimize",
        run_optimize,
        help="optimize the gait on the walking task, recorded and resumable",
        description=DESCRIPTION,
        examples=EXAMPLES,
    )
    opt.add_argument(
        "--problem",
        default="default",
        choices=tuple(PROBLEMS),
        metavar="NAME",
        help="the named problem whose settings fill in every option not given: "
        + "; ".join(f"{name}: {preset.summary}" for name, preset in PROBLEMS.items())
        + " (default: default)",
    )
    opt.add_argument(
        "--method",
        default=None,
        help="alliance (the paper's AA), alliance-adaptive, ga, cma, optuna, random or nevergrad:<Name> "
        f"(default: {problems_default('method')})",
    )
    add_budget_argument(opt, None, f"number of candidate gaits to evaluate (default: {problems_default('budget')})")
    add_seed_argument(opt, "the optimizer")
    add_energy_limit_argument(
        opt, "energy budget per episode in joules (with --episodes: of the mean episode; default: none, unconstrained)"
    )
    opt.add_argument(
        "--max-walk-angle",
        type=limit_or_none,
        default=None,
        metavar="DEG",
        help="hard limit on the walk angle, degrees in (0, 180], or none: the mean angle between where the robot "
        "walks and where it faces, per second, weighted by the distance walked (180 if it walked less than 0.5 m "
        "in 20 s; with --episodes: over the K episodes, weighted by their paths) "
        f"(default: {problems_default('max_walk_angle')})",
    )
    add_physics_argument(opt, default_help=problems_default("physics"))
    robust = opt.add_argument_group(
        "robust gaits", "score each candidate over K perturbed episodes (the same K for every candidate)"
    )
    robust.add_argument(
        "--episodes",
        type=int,
        default=None,
        metavar="K",
        help="perturbed episodes per candidate; 1 and no --perturb: the paper's single unperturbed episode "
        f"(default: {problems_default('episodes')})",
    )
    add_perturb_argument(robust, None, f"default: {problems_default('perturbation')}; default when robust")
    robust.add_argument(
        "--objective",
        default=None,
        choices=("mean", "cvar", "worst"),
        help=f"of the K final distances (default: {problems_default('objective')})",
    )
    robust.add_argument(
        "--cvar-level",
        type=float,
        default=0.25,
        metavar="A",
        help="share of the worst episodes --objective cvar averages (default: 0.25)",
    )
    robust.add_argument(
        "--fall-limit",
        type=limit_or_none,
        default=None,
        metavar="P",
        help="hard limit on the share of the K episodes that fall, in [0, 1], or none "
        f"(default: {problems_default('fall_limit')})",
    )
    robust.add_argument(
        "--verify-episodes",
        type=int,
        default=None,
        metavar="M",
        help="score a candidate within the limits on its K episodes on M more, and judge it on all K + M (needs "
        f"--fall-limit or --energy-limit; default: {problems_default('verify_episodes')})",
    )
    robust.add_argument(
        "--fresh-episodes",
        choices=("yes", "no"),
        default=None,
        help="yes: each candidate meets episodes of its own, drawn from its parameters, so that a search cannot fit "
        "the same K + M; no: the same K + M for every candidate (default: the problem's: "
        + ", ".join(f"{'yes' if p.fresh_episodes else 'no'} for {n}" for n, p in PROBLEMS.items())
        + ")",
    )
    robust.add_argument(
        "--episode-seed", type=int, default=0, metavar="S", help="seed of the K episodes' perturbations (default: 0)"
    )
    for key in REFLEX_GAINS:
        gains = ", ".join(f"{preset.gains.get(key, 0.0):g} for {name}" for name, preset in PROBLEMS.items())
        add_reflex_arguments(
            opt,
            default=None,
            default_help=f"default: the problem's, {gains} (0: none); written to the output file, which alliance "
            "walk and alliance validate then use",
            keys=[key],
        )
    add_executor_arguments(opt, "episode")
    add_db_argument(opt, DEFAULT_DB)
    add_name_argument(opt, "run name (default: derived from the settings, so that the same command resumes)")
    opt.add_argument(
        "--start-from",
        default=None,
        metavar="GAIT",
        help=f"start the search at a gait: a preset ({preset_help()}: pair it with the reflex gains "
        "named) or a JSON parameters file such as this command writes, or none; for cma (pair with --option "
        "sigma0=0.1) and alliance-adaptive (pair with --option side0=0.2) (default: "
        f"{problems_default('start_from')}, for the methods that take a start)",
    )
    opt.add_argument(
        "--finalists",
        type=int,
        default=None,
        metavar="K",
        help="at the end, run the search's K best feasible candidates on episodes none of them met and hand out "
        "the one of the fewest falls, then the fastest (0: the search's best; needs perturbed episodes; default: "
        f"{problems_default('finalists')})",
    )
    opt.add_argument(
        "--finalist-episodes",
        type=int,
        default=None,
        metavar="N",
        help=f"the episodes each finalist runs (default: {problems_default('finalist_episodes')})",
    )
    opt.add_argument(
        "--validate",
        type=int,
        default=None,
        metavar="N",
        help="at the end, run the best gait on N held-out perturbed episodes at the task's step, and on the first "
        "of them at the finer steps, as alliance validate does, and print the verdict (0: not; default: "
        f"{problems_default('held_out')})",
    )
    opt.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option of the method, e.g. --option n_tribes=10 --option batch=4 (values are JSON)",
    )
    opt.add_argument(
        "--output",
        default=None,
        metavar="FILE.json",
        help="where to write the best parameters (default: best-<name>.json)",
    )
    add_robot_arguments(opt)
    add_force_argument(opt)
    add_quiet_argument(opt)


def note_start_gains(start: str, gains: dict[str, float]) -> None:
    """Say, on stderr, where the starting gait walked with reflex gains other than the run searches with.

    The start gives the search its 9 parameters only: the run's gains are its problem's (and the options
    given). A gait found with other gains may walk differently under them, so the difference is named, with
    the options that would search under the start's own gains; a start without gains (the reference gait, a
    file of the paper's problem) says nothing.
    """
    if start in GAITS:
        theirs = {key: GAITS[start].gain(key) for key in REFLEX_GAINS}
    else:
        theirs = gait_gains({}, start)
    differ = {key: value for key, value in theirs.items() if value and abs(value - gains.get(key, 0.0)) > 1e-12}
    if differ:
        mine = ", ".join(f"{reflex_flag(k)} {gains.get(k, 0.0):g}" for k in differ)
        yours = " ".join(f"{reflex_flag(k)} {v:g}" for k, v in differ.items())
        print(
            f"alliance optimize: note: --start-from {start} walked with {yours}; this run searches with {mine} "
            f"(the start gives its parameters only); give {yours} to search with the start's gains",
            file=sys.stderr,
        )


def problems_default(setting: str) -> str:
    """What ``--help`` says of a default that the problem gives: each named problem's value of ``setting``.

    Example:
        >>> problems_default("method")
        "the problem's: cma for default, alliance for paper"
    """
    values = []
    for name, preset in PROBLEMS.items():
        value = getattr(preset, setting)
        values.append(
            f"{'none' if value is None else format(value, 'g') if isinstance(value, float) else value} for {name}"
        )
    return "the problem's: " + ", ".join(values)


def limit_or_none(text: str) -> float | str:
    """An argparse ``type`` for a limit that may be turned off: a number, or the word ``none`` (kept as is).

    Example:
        >>> limit_or_none("20"), limit_or_none("none")
        (20.0, 'none')
    """
    if text.strip().lower() == "none":
        return NONE
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or none, got {text!r}") from None


#: The word that turns off a setting the problem gives (``--max-walk-angle none``, ``--start-from none``).
NONE = "none"

#: The settings a named problem fills in when not given: the argument, and the preset's field it comes from.
PROBLEM_SETTINGS = {
    "method": "method",
    "budget": "budget",
    "energy_limit": "energy_limit",
    "max_walk_angle": "max_walk_angle",
    "physics": "physics",
    "episodes": "episodes",
    "perturb": "perturbation",
    "objective": "objective",
    "fall_limit": "fall_limit",
    "verify_episodes": "verify_episodes",
    "fresh_episodes": "fresh_episodes",
    "start_from": "start_from",
    "finalists": "finalists",
    "finalist_episodes": "finalist_episodes",
    "validate": "held_out",
}


def resolve_problem(args: argparse.Namespace) -> argparse.Namespace:
    """The command line with every setting it did not give taken from its named problem (``--problem``).

    A setting given wins; ``none`` turns off a limit or a start the problem gives. The problem's starting gait
    applies only to a method that takes one (:data:`WARM_START_METHODS`), and its options for a method are added
    under those given. The result also holds ``given``, the names of the settings given, and ``preset``.

    Example:
        >>> args = argparse.Namespace(**{key: None for key in PROBLEM_SETTINGS}, problem="default", option=[],
        ...                           balance=None, side_balance=None, side_step=None)
        >>> resolved = resolve_problem(args)
        >>> resolved.method, resolved.max_walk_angle, resolved.side_step, sorted(resolved.given)
        ('cma', 20.0, 0.8, [])
    """
    preset = problem_preset(args.problem)
    resolved = argparse.Namespace(**vars(args))
    given = {key for key in PROBLEM_SETTINGS if getattr(args, key) is not None}
    for key, field in PROBLEM_SETTINGS.items():
        if key not in given:
            setattr(resolved, key, getattr(preset, field))
        elif getattr(args, key) == NONE:
            setattr(resolved, key, None)
    if isinstance(resolved.fresh_episodes, str):
        resolved.fresh_episodes = resolved.fresh_episodes == "yes"
    if "start_from" not in given and resolved.method not in WARM_START_METHODS:
        resolved.start_from = None
    for key in REFLEX_GAINS:
        if getattr(args, key) is None:
            setattr(resolved, key, preset.gains.get(key, 0.0))
        else:
            given.add(key)
    resolved.preset_options = preset.method_options(resolved.method)
    resolved.given, resolved.preset = frozenset(given), preset
    return resolved


def parse_options(items: list[str]) -> dict[str, Any]:
    """Parse ``KEY=VALUE`` items; values are read as JSON when they parse, else kept as strings.

    Raises:
        ConfigError: On an item without ``=``, or a key that names an argument of ``alliance optimize``
            itself (``--option seed=5`` is ``--seed 5``).
    """
    options: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--option expects KEY=VALUE, got {item!r}")
        if key.replace("-", "_") in MAIN_ARGUMENTS:
            flag = "--" + key.replace("_", "-")
            raise ConfigError(
                f"--option {item}: {key} is an argument of alliance optimize itself, not an option of "
                f"the method; give {flag} {text}".rstrip()
            )
        try:
            value = loads_bounded(text, f"--option {key}")
        except json.JSONDecodeError:
            value = text
        options[key] = value
    return options


def default_name(
    method: str,
    budget: int,
    seed: int,
    energy_limit: float | None,
    options: dict[str, Any],
    robust: str = "",
    max_walk_angle: float | None = None,
) -> str:
    """A run name derived from the settings, so that re-running a command resumes its run (``robust``: the
    robust problem's settings, as :func:`robust_name` writes them; ``max_walk_angle``: the word ``a<DEG>`` after
    the energy's).

    Example:
        >>> default_name("alliance", 300, 0, None, {}), default_name("cma", 300, 0, 700.0, {}, max_walk_angle=30.0)
        ('alliance-b300-s0-free', 'cma-b300-s0-e700-a30')
    """
    parts = [
        method.replace(":", "-"),
        f"b{budget}",
        f"s{seed}",
        f"e{energy_limit:g}" if energy_limit is not None else "free",
    ]
    if max_walk_angle is not None:
        parts.append(f"a{max_walk_angle:g}")
    if robust:
        parts.append(robust)
    parts += [f"{k}{v}" for k, v in sorted(options.items())]
    return "-".join(str(p) for p in parts)


def setting_words(args: argparse.Namespace, start_word: str, gains: dict[str, float]) -> dict[str, str]:
    """Each setting of a resolved command line (:func:`resolve_problem`) as a word of a run name ('' for none)."""
    words = {
        "energy": f"e{args.energy_limit:g}" if args.energy_limit is not None else "free",
        "angle": f"a{args.max_walk_angle:g}" if args.max_walk_angle is not None else "",
        "robust": robust_name(args),
        "start": f"from{start_word}" if start_word else "",
    }
    for key, gain in gains.items():
        words[key] = f"{RUN_NAME_WORDS.get(key, key.replace('_', ''))}{gain:g}" if gain else ""
    words["physics"] = f"physics-{args.physics}" if args.physics != "default" else ""
    return words


def off_word(setting: str) -> str:
    """The word of a run name for a setting of the problem turned off: a reflex's word and 0 (``step0``), else
    ``no<setting>`` (``noangle``)."""
    if setting in REFLEX_GAINS:
        return f"{RUN_NAME_WORDS.get(setting, setting.replace('_', ''))}0"
    return f"no{setting}"


def run_name(args: argparse.Namespace, start_word: str, gains: dict[str, float], options: dict[str, Any]) -> str:
    """The default run name of a resolved command line, so that the same command resumes its run.

    The paper's problem keeps the names it always had (:func:`default_name`). Another named problem's runs are
    ``<problem>-<method>-b<budget>-s<seed>``, then a word for each setting given that is not the problem's own
    (:func:`off_word` where ``none`` or a gain of 0 turned one off), then the options given.
    """
    words = setting_words(args, start_word, gains)
    if args.problem == "paper":
        settings = [words[key] for key in words if key not in ("energy", "angle")]
        return default_name(
            args.method,
            args.budget,
            args.seed,
            args.energy_limit,
            options,
            "-".join(filter(None, settings)),
            max_walk_angle=args.max_walk_angle,
        )
    bare = argparse.Namespace(**{**vars(args), **{key: None for key in PROBLEM_SETTINGS if key != "method"}})
    for key in REFLEX_GAINS:
        setattr(bare, key, None)
    baseline_args = resolve_problem(bare)
    preset_start = baseline_args.start_from
    baseline = setting_words(
        baseline_args, preset_start or "", {key: getattr(baseline_args, key) for key in REFLEX_GAINS}
    )
    parts = [args.problem, args.method.replace(":", "-"), f"b{args.budget}", f"s{args.seed}"]
    parts += [word or off_word(key) for key, word in words.items() if word != baseline.get(key, "")]
    parts += [f"{k}{v}" for k, v in sorted(options.items())]
    return "-".join(str(p) for p in parts)


def perturbation_word(spec: str) -> str:
    """A ``--perturb`` value as a word of a run's name: a preset's name as it is, JSON as ``p`` and 8
    hexadecimal digits of its text's digest (so that the name stays a file-name-safe word).

    Example:
        >>> perturbation_word("default"), perturbation_word('{"push": 1.5}')
        ('default', 'p5e12d2f2')
    """
    if spec.strip().startswith("{"):
        return "p" + hashlib.sha256(spec.encode()).hexdigest()[:8]
    return spec


def robust_name(args: argparse.Namespace) -> str:
    """The part of the default run name that says the robust settings; empty for the paper's problem."""
    if (
        args.episodes == 1
        and args.perturb is None
        and args.objective == "mean"
        and args.fall_limit is None
        and not args.verify_episodes
        and not args.fresh_episodes
    ):
        return ""
    perturb = perturbation_word("default" if args.perturb is None else args.perturb)
    parts = [
        f"k{args.episodes}",
        perturb,
        args.objective + (f"{args.cvar_level:g}" if args.objective == "cvar" else ""),
    ]
    if args.fall_limit is not None:
        parts.append(f"falls{args.fall_limit:g}")
    if args.verify_episodes:
        parts.append(f"verify{args.verify_episodes}")
    if args.fresh_episodes:
        parts.append("fresh")
    if args.episode_seed:
        parts.append(f"es{args.episode_seed}")
    return "-".join(parts)


@dataclass(frozen=True)
class OptimizeRun:
    """What :func:`build_optimize` made of the command line, every setting checked, nothing touched yet.

    Attributes:
        name: The run's name (given, or derived from the settings).
        problem: The walking problem.
        plan: The run, its optimizer built.
        gains: The reflex gains of the controller.
        robust: The robust settings in the run name's words (empty for the paper's problem).
        output: Where the best parameters go.
    """

    name: str
    problem: Problem
    plan: RunPlan
    gains: dict[str, float]
    robust: str
    output: Path


def check_warm_start(method: str, options: dict[str, Any]) -> None:
    """Refuse ``--start-from`` for a method that takes no starting point, or beside ``--option x0=...``.

    Raises:
        ConfigError: Saying which.
    """
    if method not in WARM_START_METHODS:
        raise ConfigError(
            f"--start-from needs a method that takes a starting point "
            f"({', '.join(WARM_START_METHODS)}); got --method {method}"
        )
    if "x0" in options:
        raise ConfigError("give the starting point once: --start-from or --option x0=[...], not both")


def build_optimize(args: argparse.Namespace) -> OptimizeRun:
    """Check the command line and build the run, before any file is written or any worker started.

    Raises:
        ConfigError: On any bad setting (method, option, budget, limit, name, output, starting gait).
    """
    check_budget_argument(args.budget)
    check_energy_limit(args.energy_limit)
    if not 0 <= args.finalists <= MAX_FINALISTS:
        raise ConfigError(f"--finalists must be a whole number in [0, {MAX_FINALISTS}], got {args.finalists}")
    if not 1 <= args.finalist_episodes <= MAX_HELD_OUT:
        raise ConfigError(
            f"--finalist-episodes must be a whole number in [1, {MAX_HELD_OUT:,}], got {args.finalist_episodes}"
        )
    if not 0 <= args.validate <= MAX_HELD_OUT:
        raise ConfigError(
            f"--validate must be a whole number of held-out episodes in [0, {MAX_HELD_OUT:,}], got {args.validate}"
        )
    max_walk_angle = check_max_walk_angle_argument(args.max_walk_angle)
    if args.name is not None:
        check_run_name(args.name)
    given_options = parse_options(args.option)
    options = {**args.preset_options, **given_options}
    start_word = ""
    if args.start_from is not None:
        check_warm_start(args.method, options)
        options["x0"], start_word = gait_from(args.start_from)
    gains = {key: float(gain or 0.0) for key, gain in given_gains(args).items()}
    problem = WalkTask(reflexes=gains, physics=args.physics).problem(
        energy_limit=args.energy_limit,
        episodes=args.episodes,
        perturbation=args.perturb,
        seed=args.episode_seed,
        objective=args.objective,
        cvar_level=args.cvar_level,
        fall_limit=args.fall_limit,
        verify_episodes=args.verify_episodes,
        max_walk_angle=max_walk_angle,
        fresh=args.fresh_episodes,
    )
    check_executor_arguments(args)
    plan = RunPlan(problem, args.method, args.budget, args.seed, options)  # unknown method/option: fail now
    robust = robust_name(args)
    if args.finalists and not robust and "finalists" in args.given:
        raise ConfigError(
            f"--finalists {args.finalists} needs perturbed episodes (--episodes, --perturb): on the one unperturbed "
            "episode a finalist's second run is its first again"
        )
    name = args.name or run_name(args, start_word, gains, given_options)
    check_run_name(name)
    output = check_output(
        args.output or f"best-{name}.json", args.db, name, derived=args.output is None, force=args.force
    )
    return OptimizeRun(name, problem, plan, gains, robust, output)


def execute(args: argparse.Namespace, run: OptimizeRun, first_line: str | None = None) -> RunOutcome | None:
    """Run (or resume) the run on its records and executor; ``None`` when Ctrl-C stopped it (it says so).

    ``first_line``: what the run is, said on standard error before it starts (default: the nao_v1 problem's words).
    """
    with Records(args.db) as records:
        existing = records.existing()
        if existing is not None:
            check_not_running(existing, run.name)
            if existing.get_run(run.name) is not None:
                existing.evaluations(run.name)  # a damaged run is refused now, before any worker starts
        with command_executor(args) as executor:
            storage = records.open()
            served = storage.completed(run.name).keys() if storage.get_run(run.name) is not None else ()
            if args.start_from is not None:  # once every check has passed, so that an error stays one line
                note_start_gains(args.start_from, run.gains)
            if not args.quiet and first_line is not None:
                print(one_line(f"{first_line}; {executor.description}"), file=sys.stderr)
            elif not args.quiet:
                print(
                    one_line(
                        f"run {run.name!r} in {args.db}: problem {args.problem}; {args.method}"
                        f"{f' from {args.start_from}' if args.start_from else ''}, budget {args.budget}, seed {args.seed}, "
                        f"{f'energy limit {args.energy_limit:g} J' if args.energy_limit else 'no energy limit'}"
                        f"{'' if args.max_walk_angle is None else f'; walk angle limit {args.max_walk_angle:g}°'}"
                        f"{'; ' + problem_summary(args) if run.robust else ''}"
                        f"{''.join('; ' + words for words in reflex_words(run.gains))}"
                        f"{'' if args.physics == 'default' else f'; physics {args.physics}'}; "
                        f"{executor.description}"
                    ),
                    file=sys.stderr,
                )
            progress = Progress(args.budget, run.problem, served=served, quiet=args.quiet)
            try:
                outcome = run.plan.run(storage, run.name, executor=executor, on_result=progress)
            except KeyboardInterrupt:
                progress.close()  # before the message, so that the bar does not write over it
                report_interrupted(len(storage.completed(run.name)), "evaluations", args.db)
                return None
            finally:
                progress.close()
            result = outcome.result
            if result.evaluations and result.failed == result.evaluations:
                last = storage.evaluations(run.name)[-1].evaluation.message
                raise NothingSucceeded(
                    f"every one of the {result.evaluations} evaluations of run {run.name!r} failed (the last: "
                    f"{last or 'no reason recorded'}); no best parameters were written. The records are in "
                    f"{args.db}; fix the cause and start a new run under another --name"
                )
            return outcome


def run_optimize(args: argparse.Namespace) -> int:
    """Carry out ``alliance optimize``: build, run, write the best parameters and say what was found."""
    ignore_file_size_signal()
    robot = robot_of(args)
    if is_league(robot):
        return run_league_optimize(args, robot)
    args = resolve_problem(args)
    run = build_optimize(args)
    outcome = execute(args, run)
    if outcome is None:
        return 130
    choice = None
    if args.finalists and run.robust and outcome.result.feasible:
        chosen = pick_finalist(args, run, outcome)
        if chosen is None:
            return 130
        outcome, choice = chosen
    record = best_record(args, run, outcome)
    if choice is not None:
        record["finalists"] = choice.to_dict()
    write_output(run.output, dumps(record, "the best parameters", indent=2, sort_keys=False) + "\n")
    print_outcome(args, run, outcome, record)
    if choice is not None:
        print(finalists_line(choice))
    if not args.validate:
        return 0
    check = check_best(args, run, record)
    if check is None:
        return 130
    record["validation"] = check.to_dict()
    write_output(run.output, dumps(record, "the best parameters", indent=2, sort_keys=False) + "\n")
    print_check(check)
    return 0


#: The options of the nao_v1 problems that a league robot refuses when given (flag -> argument).
NAO_ONLY = {
    "--physics": "physics",
    "--episodes": "episodes",
    "--perturb": "perturb",
    "--objective": "objective",
    "--fall-limit": "fall_limit",
    "--verify-episodes": "verify_episodes",
    "--fresh-episodes": "fresh_episodes",
    "--finalists": "finalists",
    "--finalist-episodes": "finalist_episodes",
    "--validate": "validate",
    "--max-walk-angle": "max_walk_angle",
}


def build_league_optimize(args: argparse.Namespace, robot: str) -> tuple[OptimizeRun, argparse.Namespace, Any]:
    """Check the command line of ``alliance optimize --robot K1`` and build its run (:mod:`alliance.cli.league`).

    Returns:
        The run, the command line with the search's settings filled in, and the task.

    Raises:
        ConfigError: On an option of the nao_v1 problems, an unknown problem, a bad budget, limit, name or start.
        LeagueError: If no server is installed (the problem's engine names the model files' digest).
    """
    given = {flag: getattr(args, dest) is not None for flag, dest in NAO_ONLY.items()}
    given["--episode-seed"] = args.episode_seed != 0
    given.update({reflex_flag(key): getattr(args, key) is not None for key in REFLEX_GAINS})
    refuse_nao_settings(robot, given)
    if args.problem not in ("default", "paper"):
        raise ConfigError(f"--problem {args.problem} is a nao_v1 problem; with --robot {robot}: default or paper")
    search = LEAGUE_PAPER_SEARCH if args.problem == "paper" else LEAGUE_SEARCH
    args = argparse.Namespace(**vars(args))
    args.method = args.method or search["method"]
    args.budget = args.budget if args.budget is not None else search["budget"]
    check_budget_argument(args.budget)
    check_energy_limit(args.energy_limit)
    if args.name is not None:
        check_run_name(args.name)
    given_options = parse_options(args.option)
    options = {**(search["options"] if args.method == search["method"] else {}), **given_options}
    start = args.start_from
    if start is None and args.method in WARM_START_METHODS and args.method == search["method"]:
        start = search["start_from"]
    start_word = ""
    if start is not None and start != NONE:
        check_warm_start(args.method, options)
        if start == "reference":
            options["x0"], start_word = reference_of(robot), "reference"
        elif start in GAITS:
            raise ConfigError(f"--start-from {start} is a nao_v1 gait; on {robot}: reference or a parameters file")
        else:
            options["x0"], start_word = gait_from(start)
    task = league_task(args, robot)
    problem = task.problem(args.energy_limit)
    check_executor_arguments(args)
    plan = RunPlan(problem, args.method, args.budget, args.seed, options)
    if args.name is None:
        path = "inprocess" if task.league == "inprocess" else "server"
        words = [robot, path] + ([] if args.problem == "default" else [args.problem])
        default_start = search["start_from"] if args.method == search["method"] else None
        if start == NONE and default_start:
            start_word = "none"  # the search's own start turned off: a run of its own
        extra = {} if start_word in ("", default_start) else {"from": start_word}
        name = "-".join(
            [*words, default_name(args.method, args.budget, args.seed, args.energy_limit, {**extra, **given_options})]
        )
    else:
        name = args.name
    check_run_name(name)
    output = check_output(
        args.output or f"best-{name}.json", args.db, name, derived=args.output is None, force=args.force
    )
    args.start_from, args.physics, args.max_walk_angle = None, "default", None
    return OptimizeRun(name, problem, plan, {}, "", output), args, task


def run_league_optimize(args: argparse.Namespace, robot: str) -> int:
    """``alliance optimize --robot K1``: the run on the league robot, its best gait written with the robot named."""
    run, args, task = build_league_optimize(args, robot)
    limit = f"energy limit {args.energy_limit:g} J" if args.energy_limit is not None else "no energy limit"
    first = (
        f"run {run.name!r} in {args.db}: {league_words(task)}; the paper's problem; {args.method}, budget "
        f"{args.budget}, seed {args.seed}, {limit}"
    )
    outcome = execute(args, run, first_line=first)
    if outcome is None:
        return 130
    result = outcome.result
    info = result.info
    record = {
        "run": run.name,
        "robot": robot,
        **({} if task.league == "auto" else {"league": task.league}),
        "engine": run.problem.engine,
        "problem": args.problem,
        "method": args.method,
        "seed": args.seed,
        "budget": args.budget,
        "energy_limit": args.energy_limit,
        "params": dict(zip(PARAMETER_NAMES, (float(v) for v in result.x))),
        "distance": float(result.objective),
        "feasible": result.feasible,
        "evaluations": result.evaluations,
        **{k: info[k] for k in ("speed", "energy", "fell", "fall_time", "walk_angle") if k in info},
    }
    write_output(run.output, dumps(record, "the best parameters", indent=2, sort_keys=False) + "\n")
    print(
        f"{'resumed' if outcome.resumed else 'finished'} run {run.name!r}: {result.evaluations} evaluations "
        f"({outcome.simulated} simulated now, {outcome.replayed} from the records)"
    )
    fell = f"fell at {record['fall_time']:.1f} s" if record.get("fell") else "did not fall"
    print(
        f"best distance {record['distance']:.3f} m"
        + ("" if record["feasible"] else " (infeasible: over the energy limit)")
        + (f", speed {record['speed']:.3f} m/s" if "speed" in record else "")
        + (f", energy {record['energy']:.0f} J" if record.get("energy") is not None else "")
        + f", {fell}"
    )
    print("parameters: " + ", ".join(f"{k}={v:.4g}" for k, v in record["params"].items()))
    print(f"wrote the best parameters to {run.output}")
    for line in replay_lines(task, str(run.output), args.energy_limit):
        print(line)
    return 0


def held_out_perturbation(spec: str | None) -> str:
    """The perturbation of the check's held-out episodes: the training episodes' (``default`` when they had
    none), named ``default`` when it is the default but for the physics step, which the check sets itself.

    Example:
        >>> held_out_perturbation("fixed-step"), held_out_perturbation(None), held_out_perturbation("start")
        ('default', 'default', 'start')
    """
    if spec is None:
        return "default"
    steady = dataclasses.replace(Perturbation.parse(spec), timesteps=None)
    return "default" if steady == dataclasses.replace(DEFAULT, timesteps=None) else spec


#: The most finalists (each runs its episodes one after another).
MAX_FINALISTS = 1000


def finalist_candidates(db: str, name: str, problem: Problem, k: int) -> list[Any]:
    """The run's ``k`` best feasible records, each point once, the best first (:func:`alliance.optim.rank_key`'s
    order among feasible points: the lower objective, then the earlier)."""
    from alliance.harness.storage import SQLiteStorage

    with SQLiteStorage(db) as storage:
        records = storage.evaluations(name)
    feasible = sorted(
        (r for r in records if problem.feasible(r.evaluation)), key=lambda r: (r.evaluation.objective, r.index)
    )
    chosen, seen = [], set()
    for record in feasible:
        if record.point not in seen:
            seen.add(record.point)
            chosen.append(record)
        if len(chosen) == k:
            break
    return chosen


def pick_finalist(
    args: argparse.Namespace, run: OptimizeRun, outcome: RunOutcome
) -> tuple[RunOutcome, FinalistChoice] | None:
    """Run the search's best feasible candidates on fresh episodes and take the one to hand out
    (:mod:`alliance.walk.finalists`); ``None`` when Ctrl-C stopped it."""
    candidates = finalist_candidates(args.db, run.name, run.problem, args.finalists)
    if not args.quiet:
        print(
            f"running the {len(candidates)} best feasible candidates on {args.finalist_episodes} episodes none of "
            "them met...",
            file=sys.stderr,
        )
    try:
        with command_executor(args) as executor:
            choice = choose_finalist(
                [(r.index, r.point, r.evaluation.objective) for r in candidates],
                args.finalist_episodes,
                task=WalkTask(reflexes=run.gains, physics=args.physics),
                perturbation=held_out_perturbation(args.perturb),
                max_walk_angle=args.max_walk_angle,
                energy_limit=args.energy_limit,
                map_episodes=episode_map(executor),
            )
    except KeyboardInterrupt:
        print(
            "interrupted the finalists; the search is recorded, and the same command runs them again",
            file=sys.stderr,
        )
        return None
    record = next(r for r in candidates if r.index == choice.chosen.index)
    evaluation = record.evaluation
    result = dataclasses.replace(
        outcome.result,
        x=np.array(record.point, dtype=float),
        objective=evaluation.objective,
        resources=evaluation.resources,
        info=dict(evaluation.info),
    )
    return dataclasses.replace(outcome, result=result), choice


def finalists_line(choice: FinalistChoice) -> str:
    """What the finalists stage chose, in one line."""
    chosen, first = choice.chosen, choice.first
    n = chosen.episodes

    def said(f: Finalist) -> str:
        return f"fell in {f.falls} of {n}, {f.speed:.3f} m/s"

    if chosen is first:
        return (
            f"finalists: kept the search's best, #{first.index}, of the {len(choice.finalists)} best run on {n} "
            f"episodes none of them met ({said(first)})"
        )
    return (
        f"finalists: chose #{chosen.index} ({said(chosen)}) of the {len(choice.finalists)} best run on {n} "
        f"episodes none of them met; the search's best, #{first.index}: {said(first)}"
    )


def check_best(args: argparse.Namespace, run: OptimizeRun, record: dict[str, Any]) -> GaitCheck | None:
    """Run the best gait on held-out episodes (:mod:`alliance.cli.verdict`); ``None`` when Ctrl-C stopped it."""
    preset = args.preset
    task = WalkTask(reflexes=run.gains, physics=args.physics)
    finer = min(preset.finer_held_out, args.validate)  # the first of the held-out episodes, at the finer steps
    if not args.quiet:
        steps = " and ".join(f"{1000 * h:g}" for h in preset.finer_timesteps)
        print(
            f"validating the best gait on {args.validate} held-out perturbed episodes at {1000 * task.timestep:g} ms"
            + (f" and {finer} of them at {steps} ms" if finer and steps else "")
            + "...",
            file=sys.stderr,
        )
    try:
        with command_executor(args) as executor:
            return check_gait(
                list(record["params"].values()),
                task=task,
                perturbation=held_out_perturbation(args.perturb),
                held_out=args.validate,
                finer_held_out=finer,
                finer_timesteps=preset.finer_timesteps,
                pass_fall_share=preset.pass_fall_share,
                max_walk_angle=args.max_walk_angle,
                energy_limit=args.energy_limit,
                executor=executor,
                params_file=str(run.output),
            )
    except KeyboardInterrupt:
        print(
            f"interrupted the validation; the best parameters are in {run.output}; validate them with "
            f"alliance validate --params-file {shlex.quote(str(run.output))}",
            file=sys.stderr,
        )
        return None


def best_record(args: argparse.Namespace, run: OptimizeRun, outcome: RunOutcome) -> dict[str, Any]:
    """The content of the output file: the run's settings, the best parameters and what they did."""
    result = outcome.result
    info = result.info
    record = {
        "run": run.name,
        **({} if args.problem == "paper" else {"problem": args.problem}),  # the paper's files stay as they were
        "method": args.method,
        "seed": args.seed,
        "budget": args.budget,
        "energy_limit": args.energy_limit,
        "params": dict(zip(PARAMETER_NAMES, (float(v) for v in result.x))),
        "distance": float(result.objective),
        "energy": float(result.resources[0]) if result.resources else None,
        "feasible": result.feasible,
        "evaluations": result.evaluations,
        **{k: info[k] for k in ("speed", "energy", "fell", "fall_time") if k in info},
    }
    record.update((key, gain) for key, gain in run.gains.items() if gain)
    if args.physics != "default":  # the default physics leaves the file as it was
        record["physics"] = args.physics
    if args.max_walk_angle is not None:
        record.update(max_walk_angle=args.max_walk_angle, walk_angle=info.get("walk_angle"))
    if run.robust:
        record.update(
            episodes=args.episodes,
            perturbation=args.perturb or "default",
            objective=args.objective,
            fall_limit=args.fall_limit,
            episode_seed=args.episode_seed,
            fall_share=info.get("fall_share"),
            verify_episodes=args.verify_episodes,
            scored_on=len(info.get("episodes", ())) or None,
        )
        if args.fresh_episodes:  # only then: the files of the common episodes stay as they were
            record["fresh_episodes"] = True
    return record


def print_outcome(args: argparse.Namespace, run: OptimizeRun, outcome: RunOutcome, record: dict[str, Any]) -> None:
    """Say what the run did and found, where the best parameters are, and how to replay and validate them."""
    robust = bool(run.robust)
    print(
        f"{'resumed' if outcome.resumed else 'finished'} run {run.name!r}: {outcome.result.evaluations} evaluations "
        f"({outcome.simulated} simulated now, {outcome.replayed} from the records"
        + (f", {outcome.copied} copies of points asked again" if outcome.copied else "")
        + ")"
    )
    distance = record["distance"]
    print(
        (f"best distance {distance:.3f} m" if math.isfinite(distance) else "no evaluation succeeded")
        + (
            ""
            if record["feasible"] or not math.isfinite(distance)
            else f" (infeasible: over {over_what(run.problem, outcome.result)})"
        )
        + (f", {'mean ' if robust else ''}speed {record['speed']:.3f} m/s" if "speed" in record else "")
        + (f", {'mean ' if robust else ''}energy {record['energy']:.0f} J" if record.get("energy") is not None else "")
        + (f", walk angle {record['walk_angle']:.1f}°" if record.get("walk_angle") is not None else "")
        + (
            f", fell in {round(record['fall_share'] * record['scored_on'])} of {record['scored_on']} episodes"
            if robust and record.get("fall_share") is not None
            else f", fell at {record['fall_time']:.1f} s"
            if record.get("fell")
            else ", did not fall"
            if math.isfinite(distance)
            else ""
        )
    )
    print("parameters: " + ", ".join(f"{k}={v:.4g}" for k, v in record["params"].items()))
    path = shlex.quote(str(run.output))
    limit = "" if args.energy_limit is None else f" --energy-limit {args.energy_limit:g}"
    if args.max_walk_angle is not None:
        limit += f" --max-walk-angle {args.max_walk_angle:g}"
    physics = "" if args.physics == "default" else f" --physics {args.physics}"
    limit += physics
    print(f"wrote the best parameters to {run.output}")
    print(f"replay them:   alliance walk --params-file {path}{physics} --plot walk.png")
    print(f"validate them: alliance validate --params-file {path}{limit}")


def problem_summary(args: argparse.Namespace) -> str:
    """The robust settings, for the first line of ``alliance optimize``."""
    objective = f"cvar at {args.cvar_level:g}" if args.objective == "cvar" else args.objective
    falls = f", fall limit {args.fall_limit:g}" if args.fall_limit is not None else ""
    if args.verify_episodes:
        falls += f", {args.verify_episodes} more within the limits"
    if args.fresh_episodes:
        falls += ", each candidate's own episodes"
    return f"{args.episodes} episodes per candidate ({args.perturb or 'default'} perturbation, {objective}{falls})"


def over_what(problem: Any, result: Any) -> str:
    """Which limits an infeasible result is over, in words (the resources come in the order energy, falls, walk
    angle, each when the problem has it)."""
    function = problem.function
    names = ["the energy limit"] * problem.n_resources
    if getattr(function, "walk_angle", False) or getattr(function, "max_walk_angle", None) is not None:
        names[-1] = "the walk angle limit"
    if getattr(function, "fall_limit", None) is not None:
        names[1 if getattr(function, "energy_limit", None) is not None else 0] = "the fall limit"
    over = [n for n, used, limit in zip(names, result.resources, problem.resource_limits) if used > limit]
    return " and ".join(over) or "a limit"


class Progress:
    """The progress display of ``alliance optimize``, an ``on_result`` callback of :func:`run_recorded`.

    On a terminal, a live tqdm bar; otherwise (a log file, a pipe) one plain line every 10 s and at the
    end. Both say: evaluations done of the budget, the best distance and its speed, how many evaluations
    were feasible, the rate of the evaluations simulated now and the time left. A resumed run starts at
    the records already served, and the rate counts only what is simulated.

    Args:
        budget: The run's budget.
        problem: The problem (to tell feasible evaluations).
        served: Indices already recorded: served on resume, not simulated now.
        stream: Where to write (default: standard error, looked up at creation).
        quiet: Show nothing.
    """

    #: Seconds between two plain lines when the stream is not a terminal.
    PLAIN_INTERVAL = 10.0

    def __init__(self, budget: int, problem: Any, served: Any = (), stream: Any = None, quiet: bool = False) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.budget, self.problem = budget, problem
        self.served = frozenset(served)
        self.done = len(self.served)
        self.feasible = 0
        self.best: Evaluation | None = None
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = -math.inf
        self._bar = tqdm(
            total=budget,
            initial=self.done,
            file=self.stream,
            unit="eval",
            desc=self._summary(),
            dynamic_ncols=True,
            mininterval=0.5,
            smoothing=0.1,
            disable=quiet or not self.tty,
            bar_format="{n_fmt}/{total_fmt} evaluations |{bar}| {desc} [{elapsed}<{remaining}, {rate_fmt}]",
        )
        self._quiet = quiet
        self._start = time.monotonic()

    def __call__(self, index: int, point: np.ndarray, evaluation: Evaluation) -> None:
        if self.problem.feasible(evaluation):
            self.feasible += 1
            if self.best is None or evaluation.objective < self.best.objective:
                self.best = evaluation
        if index in self.served:  # counted from the start
            return
        self.done += 1
        self._bar.set_description_str(self._summary(), refresh=False)
        self._bar.update(1)
        if not self.tty and not self._quiet:
            now = time.monotonic()
            if now - self._last >= self.PLAIN_INTERVAL or self.done == self.budget:
                self._last = now
                self.stream.write(self._plain_line() + "\n")
                self.stream.flush()

    def _summary(self) -> str:
        if self.best is None:
            return f"no feasible gait yet | {self.feasible} feasible"
        speed = self.best.info.get("speed")
        best = f"best {self.best.objective:.2f} m" + (f" ({speed:.3f} m/s)" if speed is not None else "")
        return f"{best} | {self.feasible} feasible"

    def _plain_line(self) -> str:
        return tqdm.format_meter(
            n=self.done,
            total=self.budget,
            elapsed=time.monotonic() - self._start,
            initial=len(self.served),
            unit="eval",
            bar_format="{n_fmt}/{total_fmt} evaluations | " + self._summary() + " | {rate_fmt} | {remaining} left",
        )

    def close(self) -> None:
        """End the display (the bar's last state stays on the terminal)."""
        self._bar.close()


def is_our_output(path: Path) -> bool:
    """Whether an existing file is a parameters file written by ``alliance optimize`` (so may be replaced)."""
    try:
        if path.stat().st_size > 1 << 20:
            return False
        content = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(content, dict) and {"run", "method", "params", "distance"} <= content.keys()


def check_output(output: str, db: str, name: str, derived: bool, force: bool = False) -> Path:
    """Check, before the run, that the best parameters can be written to ``output`` without destroying anything.

    Args:
        output: The file.
        db: The records file, which it must not be.
        name: The run's name.
        derived: Whether ``output`` was derived from the name (no ``--output``).
        force: Replace an existing file that is neither a parameters file of ours nor in the folder's ledger.

    Returns:
        The path.

    Raises:
        ConfigError: If it is the records file (or one of SQLite's files beside it), an existing file that
            is not a previous output of ``alliance optimize`` (without ``force``), or a path that cannot be
            written.
    """
    if derived and ("/" in name or os.sep in name or ".." in name or "\x00" in name):
        raise ConfigError(
            f"--name {name!r}: the default output file best-<name>.json cannot be made of a name with '/' or '..'; "
            "give another --name or an --output file"
        )
    what = "--output" if not derived else "the output file (best-<name>.json)"
    path = check_output_file(output, what, records=db, ours=True)
    if path.exists() and not (force or is_our_output(path) or is_ours(path)):
        raise ConfigError(
            f"{what} {output} exists and is not a parameters file written by alliance optimize; it was left "
            "untouched. Remove it yourself, give another --output, or add --force to replace it"
        )
    return path
