"""``alliance report``: the report of the experiments in a records file (Markdown, PNG, SVG)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from alliance.cli.experiment import DEFAULT_DB
from alliance.cli.outputs import check_writable_folder
from alliance.cli.parsing import add_command
from alliance.cli.records import add_db_argument, existing_records
from alliance.errors import AllianceError, OutputError

__all__ = ["DEFAULT_REPORT", "add_parser", "run_report_command"]

DEFAULT_REPORT = "alliance-report"


def add_parser(subparsers: Any) -> None:
    """Declare the ``report`` subcommand."""
    rep = add_command(
        subparsers,
        "report",
        run_report_command,
        help="write the report of the experiments in a records file (Markdown, PNG, SVG)",
        description="Turn the records of alliance experiment into a Markdown report with its figures and a verdict "
        "on each of the paper's claims; every best gait is simulated again at a 1 ms step unless "
        "--no-recheck.",
        examples=("alliance report", "alliance report --db alliance-experiments.sqlite --out report --no-recheck"),
    )
    add_db_argument(rep, DEFAULT_DB)
    rep.add_argument(
        "--out", default=DEFAULT_REPORT, help=f"folder to write the report into (default: ./{DEFAULT_REPORT})"
    )
    rep.add_argument(
        "--unconstrained",
        default="paper-unconstrained",
        help="the unconstrained experiment (default: paper-unconstrained)",
    )
    rep.add_argument(
        "--constrained", default="paper-constrained", help="the constrained experiment (default: paper-constrained)"
    )
    rep.add_argument("--no-recheck", action="store_true", help="skip re-simulating every best gait at a 1 ms step")


def run_report_command(args: argparse.Namespace) -> int:
    """Carry out ``alliance report``."""
    from alliance.harness.report import write_report

    storage = existing_records(
        args.db,
        "alliance experiment paper-unconstrained",
        DEFAULT_DB,
        before_opening=lambda: check_writable_folder(args.out, "the report into --out"),
    )
    with storage:
        try:
            written = write_report(
                storage,
                args.out,
                unconstrained=args.unconstrained,
                constrained=args.constrained,
                recheck=not args.no_recheck,
                source=args.db,
                warn=lambda m: print(f"alliance report: warning: {m}", file=sys.stderr),
            )
        except AllianceError:
            raise
        except OSError as exc:  # the folder filled up or went away while the figures were written
            raise OutputError(f"cannot write the report into --out {args.out}: {exc.strerror or exc}") from exc
    print(f"wrote {written.markdown} and {len(written.figures)} figures")
    return 0  # what is missing was warned about; what exists is drawn
