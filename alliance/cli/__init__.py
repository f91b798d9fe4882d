"""The ``alliance`` command line: one module per subcommand, and the helpers they share.

Subcommands: :mod:`~alliance.cli.walk`, :mod:`~alliance.cli.validate`, :mod:`~alliance.cli.optimize`,
:mod:`~alliance.cli.runs`, :mod:`~alliance.cli.trace`, :mod:`~alliance.cli.experiment`,
:mod:`~alliance.cli.report`; each module's ``add_parser(subparsers)`` declares its subcommand and its
``handler``, a function ``(args) -> exit status``.
Shared by them: :mod:`~alliance.cli.parsing` (plain help, one-line errors), :mod:`~alliance.cli.options` (the
options several take, the budget and energy-limit checks), :mod:`~alliance.cli.gaits` (presets, ``--params``,
parameters files), :mod:`~alliance.cli.reflexes`, :mod:`~alliance.cli.executor` (``--workers``, ``--dask``,
``--eval-timeout``), :mod:`~alliance.cli.records` (``--db``), :mod:`~alliance.cli.outputs` (output-path
safety) and :mod:`~alliance.cli.interrupts` (Ctrl-C and SIGTERM).

The command line is the top layer: it imports the harness, the walking task and the optimizers, and none of
them imports it.
"""

from __future__ import annotations

import argparse
import sys

from alliance.cli import experiment, optimize, report, runs, trace, validate, walk
from alliance.cli.interrupts import TerminateAsInterrupt, stop_said
from alliance.cli.parsing import one_line_errors, plain
from alliance.cli.streams import one_line, prepare_streams, silence_stdout
from alliance.errors import AllianceError

__all__ = ["build_parser", "main"]

#: The subcommands, in the order ``alliance --help`` lists them.
_COMMANDS = (walk, validate, optimize, runs, trace, experiment, report)

_DESCRIPTION = """Optimize, replay and validate the gaits of a simulated biped with the Alliance Algorithm and
other optimizers; run the paper's experiments and write their report.

Errors are one line on stderr with exit status 2; nothing already recorded is lost. SIGTERM (kill, a batch
scheduler's end of a job) stops a command as Ctrl-C does, marking its run interrupted, with exit status 143;
a second SIGTERM ends it at once."""

_EXAMPLES = """examples:
  alliance walk --preset reference --plot walk.png
  alliance optimize --budget 2000 --energy-limit 700 --output best-700.json
  alliance validate --params-file best-700.json --energy-limit 700
  alliance COMMAND --help"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog="alliance",
        description=plain(_DESCRIPTION),
        epilog=_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in _COMMANDS:
        module.add_parser(sub)
    return one_line_errors(parser)  # an unknown or missing subcommand is one line too


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    prepare_streams()
    words = sys.argv[1:] if argv is None else argv
    for word in words:
        if not isinstance(word, str):
            continue
        try:
            word.encode("utf-8")
        except UnicodeEncodeError:  # a byte that is not UTF-8, which Python decodes as a lone surrogate
            shown = word.encode("utf-8", "surrogateescape").decode("ascii", "backslashreplace")
            _say(
                f"alliance: error: the argument '{shown[:80]}' is not UTF-8 text; alliance reads its arguments as UTF-8"
            )
            return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    with TerminateAsInterrupt(f"alliance {args.command}") as signals:
        try:
            status = int(args.handler(args) or 0)
            sys.stdout.flush()  # a full disk under stdout fails here rather than at exit
            return 143 if signals.terminated and status == 130 else status
        except AllianceError as exc:
            _say(f"alliance {args.command}: error: {exc}")
            return 2
        except KeyboardInterrupt:
            stop_said()
            _say(f"alliance {args.command}: {'terminated' if signals.terminated else 'interrupted'}")
            return 143 if signals.terminated else 130
        except BrokenPipeError:  # the reader went away (`alliance runs | head`): nothing left to say
            silence_stdout()  # so the exit-time flush is silent
            return 0
        except OSError as exc:  # a write to stdout failed (a full disk): what was recorded stays recorded
            silence_stdout()
            _say(f"alliance {args.command}: error: cannot write the output: {exc.strerror or exc}")
            return 2


def _say(line: str) -> None:
    """One line on stderr (a value's line breaks written as ``\\n``), or silence if stderr cannot be written."""
    try:
        print(one_line(line), file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass
