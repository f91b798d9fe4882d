"""How every subcommand's parser is made: plain-text help, errors in one line, negative numbers as values.

:func:`add_command` declares a subcommand with a plain description and an epilog of examples (no
reStructuredText in ``--help``), and :func:`one_line_errors` makes its parser report a bad argument in one
line.
"""

from __future__ import annotations

import argparse
import re
import textwrap
from collections.abc import Callable, Sequence
from typing import Any

from alliance.cli.streams import one_line

__all__ = ["add_command", "one_line_errors"]

#: What argparse should read as a negative number, not an option: -1, -0.5, -1e3, -inf, -nan.
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)
#: Width of the description's lines in ``--help``.
_WIDTH = 100


def one_line_errors(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Make a parser report a bad argument in one line, and take ``-inf`` or ``-1e3`` as values.

    argparse prints its usage block before an error, and reads an argument such as ``-inf`` as an
    option (its own test of a negative number knows only ``-1`` and ``-.5``); both are changed through
    the hooks argparse has for them (``error`` and ``_negative_number_matcher``), and arguments it does not
    know are reported by the subcommand itself, in one line, rather than by the main parser.

    Args:
        parser: The parser.

    Returns:
        The same parser.
    """
    parser._negative_number_matcher = _NEGATIVE_NUMBER  # argparse's own hook for negative numbers

    def error(message: str) -> None:
        parser.exit(2, f"{parser.prog}: error: {one_line(_shortened(message))} (see {parser.prog} --help)\n")

    parser.error = error  # type: ignore[method-assign, assignment]
    known = parser.parse_known_args

    def parse_known_args(args: Any = None, namespace: Any = None) -> Any:
        # The main parser would report what is left with its own usage block; say it here, in one line.
        namespace, extras = known(args, namespace)
        if extras:
            error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace, extras

    parser.parse_known_args = parse_known_args  # type: ignore[method-assign]
    return parser


def _shortened(message: str, longest: int = 80) -> str:
    """An argparse message with each quoted value of more than ``longest`` characters cut, its length said.

    Example:
        >>> _shortened("invalid int value: '" + "9" * 500 + "'")
        "invalid int value: '9999999999999999999999999999999999999999...' (500 characters)"
    """
    import re

    def cut(match: re.Match[str]) -> str:
        value = match.group(1)
        return f"'{value[:40]}...' ({len(value)} characters)" if len(value) > longest else match.group(0)

    return re.sub(r"'([^']*)'", cut, message)


def plain(text: str) -> str:
    """Text for ``--help``: each paragraph (blank-line separated) filled to the help's width.

    Example:
        >>> print(plain("one two\\nthree\\n\\nfour"))
        one two three
        <BLANKLINE>
        four
    """
    return "\n\n".join(textwrap.fill(" ".join(p.split()), _WIDTH) for p in text.strip().split("\n\n"))


def add_command(
    subparsers: Any,
    name: str,
    handler: Callable[[argparse.Namespace], int],
    *,
    help: str,
    description: str,
    examples: Sequence[str] = (),
) -> argparse.ArgumentParser:
    """Declare a subcommand: its one-line help, a plain description, its examples, and its handler.

    Args:
        subparsers: What ``ArgumentParser.add_subparsers`` returned.
        name: The subcommand.
        handler: ``(args) -> exit status``, set as the parsed arguments' ``handler``.
        help: One line for ``alliance --help``.
        description: Plain text (no markup), filled to the help's width paragraph by paragraph.
        examples: Command lines, shown as they are under "examples:".

    Returns:
        The subcommand's parser, which reports its errors in one line (:func:`one_line_errors`).
    """
    epilog = "examples:\n" + "\n".join(f"  {line}" for line in examples) if examples else None
    parser = subparsers.add_parser(
        name,
        help=help,
        description=plain(description),
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.set_defaults(handler=handler)
    return one_line_errors(parser)
