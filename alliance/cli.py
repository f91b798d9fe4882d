"""The ``alliance`` command line.

Each subcommand lives beside the layer it drives: its module's ``add_parser(subparsers)`` declares it and
sets ``handler``, a function ``(args) -> exit status`` that carries it out. Errors of the package become a
one-line message on stderr and exit status 2; nothing already recorded is lost. SIGTERM (``kill``, a batch
scheduler's end of a job) stops a command as Ctrl-C does, marking its run interrupted, with exit status 143;
a second SIGTERM ends it at once.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading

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


_terminated = threading.Event()


def _on_sigterm(signum: int, frame: object) -> None:
    """Take SIGTERM as Ctrl-C is taken (the run is marked interrupted); a second one kills at once."""
    _terminated.set()
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if in_main_thread else None
    _terminated.clear()
    try:
        status = int(args.handler(args) or 0)
        return 143 if _terminated.is_set() and status == 130 else status
    except AllianceError as exc:
        print(f"alliance {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"alliance {args.command}: {'terminated' if _terminated.is_set() else 'interrupted'}", file=sys.stderr)
        return 143 if _terminated.is_set() else 130
    except BrokenPipeError:  # the reader went away (`alliance runs | head`): nothing left to say
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so the exit-time flush is silent
        return 0
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
