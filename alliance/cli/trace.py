"""``alliance trace``: what a recorded Alliance Algorithm run did, iteration by iteration, from its records.

The replay is :func:`alliance.harness.trace.trace_run` (nothing is simulated; every point is checked against
the recorded one); this prints it as a Markdown table, or with ``--summary`` one line per run. The records
file is only read: it must exist, and it is left as it was.
"""

from __future__ import annotations

import argparse
from typing import Any

from alliance.cli.optimize import DEFAULT_DB
from alliance.cli.parsing import add_command
from alliance.cli.records import add_db_argument, existing_records
from alliance.cli.runs import clean
from alliance.errors import ConfigError
from alliance.harness.trace import RunTrace, summarize, trace_run

__all__ = ["add_parser", "run_trace"]

#: The evaluations at which ``--summary`` gives the box side.
SUMMARY_MARKS = (500, 1000, 2000)


def add_parser(subparsers: Any) -> None:
    """Declare the ``trace`` subcommand."""
    trace = add_command(
        subparsers,
        "trace",
        run_trace,
        help="replay a recorded Alliance Algorithm run, iteration by iteration",
        description="Replay recorded runs of the Alliance Algorithm (methods alliance and alliance-adaptive) from "
        "their records, without simulating anything, and print what each iteration did: the "
        "evaluations it took, the box's largest side as a fraction of the range, whether it began "
        "with a restart, the best objective so far and, on the walking task, the share of its "
        "episodes that fell. The replay is exact: every point it asks for is checked against the "
        "recorded one.\n\n"
        "With --summary, one line per run instead: its iterations, restarts, median evaluations per "
        "iteration, the box side at evaluations 500, 1,000 and 2,000, its best, the evaluations of "
        "the iteration that found it, and the share that fell. The records file is only read.",
        examples=(
            "alliance trace alliance-b2000-s0-free",
            "alliance trace --db alliance-experiments.sqlite --every 5 paper-unconstrained/alliance-adaptive/s1",
            "alliance trace --db alliance-experiments.sqlite --summary paper-unconstrained/alliance/s0 "
            "paper-unconstrained/alliance/s1",
        ),
    )
    trace.add_argument("names", nargs="+", metavar="NAME", help="the runs to trace (see alliance runs)")
    add_db_argument(trace, DEFAULT_DB)
    trace.add_argument(
        "--every",
        type=int,
        default=1,
        metavar="N",
        help="print every N-th iteration, and every restart and the last (default: 1, all)",
    )
    trace.add_argument("--summary", action="store_true", help="one line per run instead of its iterations")


def run_trace(args: argparse.Namespace) -> int:
    """Carry out ``alliance trace``.

    Raises:
        ConfigError: On ``--every`` below 1, a records file that is not there, an unknown run or a run of a
            method that has no iterations to trace.
        StorageError: If the file is not a records file, or a run's records were made by another version of
            its method.
    """
    if args.every < 1:
        raise ConfigError(f"--every must be a whole number >= 1, got {args.every}")
    with existing_records(args.db, "alliance optimize", DEFAULT_DB) as storage:
        traces = [trace_run(storage, name) for name in args.names]  # every run checked before anything prints
    if args.summary:
        _print_summary(traces)
    else:
        for k, trace in enumerate(traces):
            _print_trace(trace, args.every, first=k == 0)
    return 0


def _share(share: float | None) -> str:
    return "–" if share is None else f"{share:.0%}"


def _print_trace(trace: RunTrace, every: int, first: bool) -> None:
    print(("" if first else "\n") + f"### {clean(trace.name)}\n")
    print("| iteration | first evaluation | evaluations | box side (of range) | restart | best so far | fell |")
    print("|---:|---:|---:|---:|---|---:|---:|")
    last = len(trace.iterations) - 1
    for k, it in enumerate(trace.iterations):
        if k % every and not it.restart and k != last:
            continue
        print(
            f"| {it.iteration} | {it.first} | {it.evaluations} | {it.side:.4f} | {'yes' if it.restart else ''} | "
            f"{it.best:.4g} | {_share(it.fell_share)} |"
        )
    fell = trace.fell_share
    unreplayed = trace.recorded - trace.evaluations
    restarts = f"{trace.restarts} restart" + ("" if trace.restarts == 1 else "s")
    iterations = f"{len(trace.iterations)} iteration" + ("" if len(trace.iterations) == 1 else "s")
    print(
        f"\n{iterations}, {trace.evaluations} evaluations, {restarts}"
        + (f", {fell:.0%} of the episodes fell" if fell is not None else "")
        + "."
        + (
            f" The last {unreplayed} recorded evaluations end inside a batch of points, which the replay cannot "
            "tell the optimizer."
            if unreplayed > 0
            else ""
        )
    )


def _print_summary(traces: list[RunTrace]) -> None:
    print(
        "| run | iterations | restarts (first at evaluation) | median evaluations per iteration | "
        + " | ".join(f"box side at {m}" for m in SUMMARY_MARKS)
        + " | best | found in evaluations | fell |"
    )
    print("|---|---:|---|---:|" + "---:|" * len(SUMMARY_MARKS) + "---:|---:|---:|")
    for trace in traces:
        s = summarize(trace, SUMMARY_MARKS)
        restarts = f"{s.restarts}" + (f" ({s.first_restart})" if s.first_restart is not None else "")
        median = "–" if s.median_evaluations is None else f"{s.median_evaluations:.0f}"
        sides = " | ".join("–" if side is None else f"{side:.3f}" for _, side in s.sides)
        found = "–" if s.found is None else f"{s.found[0]}–{s.found[1]}"
        print(
            f"| {clean(s.name)} | {s.iterations} | {restarts} | {median} | {sides} | {s.best:.4g} | {found} | "
            f"{_share(s.fell_share)} |"
        )
