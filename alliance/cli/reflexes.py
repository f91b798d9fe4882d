"""The reflex gains on the command line: one option per gain of :data:`alliance.walk.task.REFLEX_GAINS`.

``--balance``, ``--side-balance`` and ``--side-step`` are generated from that table, so that a reflex added
there is an option of ``alliance walk``, ``validate`` and ``optimize`` with nothing written here.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from typing import Any

from alliance.walk.task import REFLEX_GAINS

__all__ = ["add_reflex_arguments", "given_gains", "reflex_flag", "reflex_words"]


def reflex_flag(key: str) -> str:
    """The command-line flag of a reflex gain of :data:`~alliance.walk.task.REFLEX_GAINS`.

    Example:
        >>> reflex_flag("side_step")
        '--side-step'
    """
    return "--" + key.replace("_", "-")


def add_reflex_arguments(
    group: Any, default: float | None = None, default_help: str | None = None, keys: Sequence[str] | None = None
) -> None:
    """Add an option per reflex gain of :data:`~alliance.walk.task.REFLEX_GAINS` (``--balance``, ``--side-balance``,
    ``--side-step``).

    Args:
        group: The parser or argument group.
        default: Each option's default; ``None`` (not given) lets :func:`alliance.cli.gaits.gait_gains` take the
            gait's own.
        default_help: What the help says of the default, with ``{key}`` for the gain's name in gait files;
            ``None``: the parameters file's or the preset's, else 0.
        keys: The reflexes to add an option for (keys of :data:`~alliance.walk.task.REFLEX_GAINS`); ``None``: all.
    """
    if default_help is None:
        default_help = "default: the parameters file's \"{key}\" or the preset's, else 0: none"
    for key in REFLEX_GAINS if keys is None else keys:
        reflex = REFLEX_GAINS[key]
        group.add_argument(
            reflex_flag(key),
            type=float,
            default=default,
            metavar="K",
            help=f"gain of the walking controller's {reflex.name}, {reflex.unit}, in [0, "
            f"{reflex.most:g}] (beyond the paper; {default_help.format(key=key)})",
        )


def given_gains(args: argparse.Namespace) -> dict[str, float | None]:
    """The reflex gains on the command line (the options of :func:`add_reflex_arguments`), ``None`` where not given."""
    return {key: getattr(args, key) for key in REFLEX_GAINS}


def reflex_words(gains: Any) -> list[str]:
    """A phrase per nonzero reflex gain, for a summary line: ``["balance reflex 0.2 rad per m/s", ...]``.

    Args:
        gains: A :class:`~alliance.walk.WalkTask`, or a mapping from the keys of
            :data:`~alliance.walk.task.REFLEX_GAINS` to gains.

    Example:
        >>> reflex_words({"balance": 0.2, "side_balance": 0.0, "side_step": 0.4})
        ['balance reflex 0.2 rad per m/s', 'stepping reflex 0.4 rad per m/s']
    """
    get = gains.get if isinstance(gains, Mapping) else gains.reflexes.get
    return [f"{reflex.name} {get(key, 0.0):g} rad per m/s" for key, reflex in REFLEX_GAINS.items() if get(key, 0.0)]
