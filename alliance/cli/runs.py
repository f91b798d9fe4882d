"""``alliance runs``: list the runs of a records file, or show one."""

from __future__ import annotations

import argparse
import json
from typing import Any

from alliance.cli.optimize import DEFAULT_DB
from alliance.cli.parsing import add_command
from alliance.cli.records import add_db_argument, existing_records
from alliance.errors import ConfigError
from alliance.harness.storage import RunInfo, SQLiteStorage

__all__ = ["add_parser", "clean", "run_runs"]

_EXPERIMENT_PREFIX = "experiment:"


def add_parser(subparsers: Any) -> None:
    """Declare the ``runs`` subcommand."""
    runs = add_command(
        subparsers,
        "runs",
        run_runs,
        help="list the runs in a records file, or show one",
        description="List the runs in a records file (every row is read, and so checked), or show one run's "
        "settings and best result. An experiment's own records are listed apart, under the runs.",
        examples=(
            "alliance runs",
            "alliance runs --db alliance-experiments.sqlite",
            "alliance runs alliance-b2000-s0-free",
        ),
    )
    runs.add_argument("name", nargs="?", help="the run to show")
    add_db_argument(runs, DEFAULT_DB)


def clean(value: Any) -> str:
    """Text from a records file, safe to print: every control character (escape sequences) shown as ``?``."""
    return "".join(c if c.isprintable() else "?" for c in str(value))


def run_runs(args: argparse.Namespace) -> int:
    """Carry out ``alliance runs``.

    Every run's records are read (and so checked: a damaged file is refused, naming the run and the row).
    Experiment records (``experiment:NAME``, which hold an experiment's settings, not evaluations) are listed
    apart, under the runs.
    """
    storage = existing_records(args.db, "alliance optimize", DEFAULT_DB)
    with storage:
        if args.name is None:
            _list_runs(storage, args.db)
        else:
            _show_run(storage, args.db, args.name)
    return 0


def _list_runs(storage: SQLiteStorage, db: str) -> None:
    everything = storage.runs()
    for info in everything:
        storage.evaluations(info.name)  # checks every row
    experiments = [
        i for i in everything if i.name.startswith(_EXPERIMENT_PREFIX) and i.settings.get("kind") == "experiment"
    ]
    runs = [i for i in everything if i not in experiments]
    if not everything:
        print(f"no runs in {clean(db)}")
        return
    if runs:
        _print_runs(runs)
    if experiments:
        print(("\n" if runs else "") + "experiments (their runs are listed above):")
        for info in experiments:
            s = info.settings
            arms, seeds = s.get("arms"), s.get("seeds")
            size = (
                f"{len(arms)} arms x {len(seeds)} seeds" if isinstance(arms, list) and isinstance(seeds, list) else ""
            )
            print(f"  {clean(info.name[len(_EXPERIMENT_PREFIX) :])}: {info.status}" + (f", {size}" if size else ""))


def _print_runs(runs: list[RunInfo]) -> None:
    width = max(4, *(len(clean(info.name)) for info in runs))  # the name column fits the longest name
    print(f"{'name':{width}} {'method':16} {'seed':>4} {'evals':>11} {'status':11} {'best':>9}")
    for info in runs:
        s = info.settings
        best = (info.result or {}).get("objective") if isinstance(info.result, dict) else None
        best_text = f"{best:9.3f}" if isinstance(best, int | float) and not isinstance(best, bool) else "--"
        print(
            f"{clean(info.name):{width}} {clean(s.get('method', '?')):16} {clean(s.get('seed', '?')):>4} "
            f"{info.n_evaluations:>5}/{clean(s.get('budget', '?')):<5} {info.status:11} {best_text}"
        )


def _show_run(storage: SQLiteStorage, db: str, name: str) -> None:
    info = storage.get_run(name)
    if info is None:
        names = ", ".join(clean(r.name) for r in storage.runs()) or "none"
        raise ConfigError(f"no run named {clean(name)!r} in {db} (runs: {names})")
    records = storage.evaluations(name)
    budget = info.settings.get("budget", "?")
    print(
        f"run {clean(info.name)!r}: {info.status}, {len(records)}/{clean(budget)} evaluations, "
        f"{sum(r.failed for r in records)} failed" + (f", run by {clean(info.holder)}" if info.holder else "")
    )
    print("settings: " + json.dumps(info.settings, indent=2))
    if info.result:
        print("best: " + json.dumps(info.result, indent=2))
