"""The ``alliance`` command line.

Each subcommand lives beside the layer it drives: its module's ``add_parser(subparsers)`` declares it and
sets ``handler``, a function ``(args) -> exit status`` that carries it out. Errors of the package become a
one-line message on stderr and exit status 2; nothing already recorded is lost.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from alliance.errors import AllianceError

# Modules that declare subcommands with add_parser(subparsers).
_COMMANDS = (
    "alliance.walk.cli",
    "alliance.walk.validate_cli",
    "alliance.harness.cli",
    "alliance.harness.experiment_cli",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(prog="alliance", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module_name in _COMMANDS:
        module = importlib.import_module(module_name)
        module.add_parser(sub)
    from alliance.walk.cli import one_line_errors

    return one_line_errors(parser)  # an unknown or missing subcommand is one line too


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except AllianceError as exc:
        print(f"alliance {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"alliance {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`alliance runs | head`): nothing left to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so the exit-time flush is silent
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
