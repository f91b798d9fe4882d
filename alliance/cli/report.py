"""``alliance report``: the report of the experiments in a records file (Markdown, PNG, SVG).

The report is drawn into a temporary folder inside ``--out`` and its files then renamed into place one by one, so
that a failure part way leaves the previous report as it was. Before anything is read, every file the report
could write (:data:`~alliance.harness.report.REPORT_FILES`) is checked: none may be the records file, and one
that exists must be a file an alliance command wrote, unchanged since (:mod:`alliance.cli.outputs`), unless
``--force``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from alliance.cli.experiment import DEFAULT_DB
from alliance.cli.outputs import (
    add_force_argument,
    check_not_records,
    check_replaceable,
    check_writable_folder,
    record_written,
)
from alliance.cli.parsing import add_command
from alliance.cli.records import add_db_argument, existing_records
from alliance.errors import AllianceError, ConfigError, OutputError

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
    add_force_argument(rep)


def check_report_files(out: Path, db: str, force: bool) -> None:
    """Refuse a report whose files would replace the records file, or a file alliance did not write.

    Raises:
        ConfigError: If one of :data:`~alliance.harness.report.REPORT_FILES` in ``out`` is the records file (or
            SQLite's file beside it), is not a regular file, or exists and is not ours (without ``force``).
    """
    from alliance.harness.report import REPORT_FILES

    for name in REPORT_FILES:
        path = out / name
        check_not_records(path, db, "--out: the report's file")
        if os.path.lexists(path) and (path.is_symlink() or not path.is_file()):
            raise OutputError(
                f"cannot write the report into --out {out}: {path} exists and is not a regular file; "
                "move it away or give another --out"
            )
        if not force:
            check_replaceable(path, "--out: the report's file")


def run_report_command(args: argparse.Namespace) -> int:
    """Carry out ``alliance report``."""
    from alliance.harness.report import write_report

    if not str(args.out).strip():
        raise ConfigError(f"--out is empty; give the folder to write the report into, e.g. --out {DEFAULT_REPORT}")
    out = Path(args.out)

    def check_outputs() -> None:
        check_writable_folder(args.out, "the report into --out")
        check_report_files(out, args.db, args.force)

    storage = existing_records(args.db, "alliance experiment paper-unconstrained", DEFAULT_DB, check_outputs)
    created = not out.exists()
    staging: Path | None = None
    with storage:
        try:
            out.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=".alliance-report-", dir=out))
            written = write_report(
                storage,
                staging,
                unconstrained=args.unconstrained,
                constrained=args.constrained,
                recheck=not args.no_recheck,
                source=args.db,
                warn=lambda m: print(f"alliance report: warning: {m}", file=sys.stderr),
            )
            check_report_files(out, args.db, args.force)  # again: a file may have appeared meanwhile
            for name in (written.markdown.name, *written.figures):
                os.replace(staging / name, out / name)
                record_written(out / name, "alliance report")
        except AllianceError:
            raise
        except OSError as exc:  # the folder filled up or went away while the figures were written
            raise OutputError(f"cannot write the report into --out {args.out}: {exc.strerror or exc}") from exc
        finally:
            if staging is not None:
                shutil.rmtree(staging, ignore_errors=True)
            if created and out.is_dir() and not any(out.iterdir()):
                out.rmdir()  # refused (no experiment to report): leave no empty folder behind
    print(f"wrote {out / written.markdown.name} and {len(written.figures)} figures")
    return 0  # what is missing was warned about; what exists is drawn
