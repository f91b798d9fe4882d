"""Options that several subcommands take, each defined once, and the checks of budgets and energy limits.

A word means one thing in every subcommand: ``--budget`` is the number of evaluations a run may spend,
``--energy-limit`` the joules one episode may spend, ``--max-walk-angle`` the degrees its walk may be from where
the robot faces, ``--seed`` the seed of what the command draws,
``--perturb`` the perturbation of the episodes, ``--physics`` the physics preset they run under (default:
``default``), ``--duration`` an episode's length, ``--json`` the result as
JSON on standard output, ``--plot`` a figure file, ``--quiet`` no progress display. The episodes a
candidate is scored on in ``alliance optimize`` are ``--episodes``; the held-out episodes of ``alliance
validate`` are ``--held-out``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from alliance.errors import ConfigError
from alliance.optim._checks import check_budget, check_limit
from alliance.walk.outcome import check_max_walk_angle
from alliance.walk.perturb import PRESETS as PERTURBATION_PRESETS
from alliance.walk.perturb import Perturbation
from alliance.walk.physics import PHYSICS_PRESETS, PRESET_HELP

__all__ = [
    "add_budget_argument",
    "add_duration_argument",
    "add_energy_limit_argument",
    "add_json_argument",
    "add_max_walk_angle_argument",
    "add_perturb_argument",
    "add_physics_argument",
    "add_plot_argument",
    "add_quiet_argument",
    "add_seed_argument",
    "check_budget_argument",
    "check_energy_limit",
    "check_max_walk_angle_argument",
    "deprecated_alias",
    "energy_limit_or_auto",
    "option_name",
    "perturbation_spec",
    "warn_deprecated",
]


def add_budget_argument(parser: Any, default: int | None, help: str) -> None:
    """Add ``--budget``: how many evaluations a run may spend (``help``: what one is, and the default)."""
    parser.add_argument("--budget", type=int, default=default, help=help)


def check_budget_argument(budget: int | None) -> int | None:
    """``--budget``, checked: a positive whole number (or ``None``, not given).

    Raises:
        ConfigError: If it is not a whole number >= 1.
    """
    return None if budget is None else check_budget(budget, "--budget")


def add_energy_limit_argument(parser: Any, help: str, auto: bool = False) -> None:
    """Add ``--energy-limit J``: the joules one episode may spend (with ``auto``, also the word ``auto``)."""
    if auto:
        parser.add_argument("--energy-limit", default=None, metavar="auto|J", help=help)
    else:
        parser.add_argument("--energy-limit", type=float, default=None, metavar="J", help=help)


def check_energy_limit(limit: float | None) -> float | None:
    """``--energy-limit``, checked: a positive, finite number of joules (or ``None``, no limit).

    Raises:
        ConfigError: If it is not a positive, finite number.

    Example:
        >>> check_energy_limit(700.0), check_energy_limit(None)
        (700.0, None)
    """
    return None if limit is None else check_limit(limit, "--energy-limit", "joules")


def add_max_walk_angle_argument(parser: Any, help: str) -> None:
    """Add ``--max-walk-angle DEG``: the hard limit on the walk angle, the mean angle between where the robot
    walks and where it faces (:attr:`WalkOutcome.walk_angle <alliance.walk.WalkOutcome.walk_angle>`)."""
    parser.add_argument("--max-walk-angle", type=float, default=None, metavar="DEG", help=help)


def check_max_walk_angle_argument(limit: float | None) -> float | None:
    """``--max-walk-angle``, checked: a number of degrees in (0, 180] (or ``None``, no limit).

    Raises:
        ConfigError: If it is not in (0, 180] (NaN is not).

    Example:
        >>> check_max_walk_angle_argument(30.0), check_max_walk_angle_argument(None)
        (30.0, None)
    """
    return None if limit is None else check_max_walk_angle(limit, "--max-walk-angle")


def energy_limit_or_auto(text: str | None) -> float | str | None:
    """``--energy-limit`` of a command that can choose it (``alliance experiment``): ``auto``, joules, or ``None``.

    Raises:
        ConfigError: If it is neither ``auto`` nor a positive, finite number.

    Example:
        >>> energy_limit_or_auto("auto"), energy_limit_or_auto("650")
        ('auto', 650.0)
    """
    if text is None or text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"--energy-limit expects auto or a positive number of joules, got {text!r}") from None
    return check_energy_limit(value)


def add_seed_argument(parser: Any, what: str) -> None:
    """Add ``--seed``, an integer >= 0 (default 0); ``what`` says what it seeds."""
    parser.add_argument("--seed", type=int, default=0, help=f"seed of {what}, >= 0 (default: 0)")


def add_perturb_argument(parser: Any, default: str | None, help: str, type: Any = None) -> None:
    """Add ``--perturb``: a perturbation preset's name or JSON of kinds and scales; ``help`` ends the help."""
    parser.add_argument(
        "--perturb",
        default=default,
        metavar="NAME_OR_JSON",
        type=type,
        help=f"the perturbation of the episodes: a preset ({', '.join(PERTURBATION_PRESETS)}) or JSON "
        f"of kinds and scales, such as '{{\"push\": 2.0}}' ({help})",
    )


def add_physics_argument(parser: Any, from_file: bool = False, default_help: str | None = None) -> None:
    """Add ``--physics NAME``: the physics preset of the episodes (:data:`alliance.walk.PHYSICS_PRESETS`).

    Args:
        parser: The parser or argument group.
        from_file: Whether a gait's parameters file may name it (its ``"physics"``, which ``alliance optimize``
            writes): then the option's default is ``None``, not given (:func:`alliance.cli.gaits.chosen_gait`
            settles it), else ``default``.
        default_help: What the help says of the default when something else settles it (then the option's
            default is ``None``, not given).
    """
    presets = "; ".join(f"{name}: {PRESET_HELP[name]}" for name in PHYSICS_PRESETS)
    given_later = from_file or default_help is not None
    if default_help is None:
        default_help = 'the parameters file\'s "physics", else default' if from_file else "default"
    parser.add_argument(
        "--physics",
        default=None if given_later else "default",
        choices=tuple(PHYSICS_PRESETS),
        metavar="NAME",
        help=f"MuJoCo's integrator, friction cone and solver of the episodes ({presets}); a physics other than "
        f"default is part of the problem's version (default: {default_help})",
    )


def add_duration_argument(parser: Any, default: float | None, help: str = "default: 20, the paper's") -> None:
    """Add ``--duration S``, an episode's length in simulated seconds."""
    parser.add_argument("--duration", type=float, default=default, metavar="S", help=f"episode length, s ({help})")


def add_json_argument(parser: Any, what: str) -> None:
    """Add ``--json``: print the result as JSON (``what`` it holds) instead of text."""
    parser.add_argument("--json", action="store_true", help=f"print the {what} as JSON")


def add_plot_argument(parser: Any, what: str) -> None:
    """Add ``--plot FILE.png``: a figure (``what`` it draws)."""
    parser.add_argument("--plot", metavar="FILE.png", help=what)


def add_quiet_argument(parser: Any) -> None:
    """Add ``--quiet``: no progress display."""
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def deprecated_alias(new: str) -> type[argparse.Action]:
    """An argparse action for an old name of an option: it stores the value under the new option's ``dest`` and
    notes the old name for :func:`warn_deprecated`, which says to use ``new``.

    Example:
        >>> parser = argparse.ArgumentParser(prog="alliance validate")
        >>> _ = parser.add_argument("--held-out", type=int, default=100)
        >>> _ = parser.add_argument("--episodes", type=int, dest="held_out", action=deprecated_alias("--held-out"))
        >>> args = parser.parse_args(["--episodes", "5"])
        >>> args.held_out, args.deprecated
        (5, {'held_out': ('--episodes', '--held-out')})
    """

    class DeprecatedAlias(argparse.Action):
        def __call__(
            self,
            parser: argparse.ArgumentParser,
            namespace: argparse.Namespace,
            values: Any,
            option_string: str | None = None,
        ) -> None:
            setattr(namespace, self.dest, values)
            old = dict(getattr(namespace, "deprecated", None) or {})
            old[self.dest] = (option_string, new)
            namespace.deprecated = old

    return DeprecatedAlias


def option_name(args: argparse.Namespace, dest: str, name: str) -> str:
    """The option as the command line named it: ``name``, or the deprecated alias given in its place."""
    return (getattr(args, "deprecated", None) or {}).get(dest, (name,))[0]


def warn_deprecated(args: argparse.Namespace, command: str) -> None:
    """Print one line per deprecated option name given, saying which to use (once the command's checks passed,
    so that an error stays one line)."""
    for old, new in (getattr(args, "deprecated", None) or {}).values():
        print(f"alliance {command}: {old} is deprecated; use {new}", file=sys.stderr)


def perturbation_spec(text: str) -> str:
    """An argparse ``type`` for a ``--perturb`` value: the text as given, once it parses as a preset name or
    JSON (:meth:`alliance.walk.Perturbation.parse`), so that a bad one stops the command before anything runs.

    Example:
        >>> perturbation_spec('{"push": 1.5}')
        '{"push": 1.5}'
    """
    try:
        Perturbation.parse(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text
