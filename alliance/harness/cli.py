"""``alliance optimize`` and ``alliance runs``: recorded, resumable gait optimizations from the shell.

``alliance optimize`` runs any method of :func:`alliance.minimize` on the walking task, evaluating on a
process pool (default: one worker per core) or a Dask cluster, recording every evaluation in an SQLite
file; the same command resumes an interrupted run. It ends by printing the best parameters and writing
them to a JSON file that ``alliance walk --params-file`` reads.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from alliance.errors import ConfigError
from alliance.harness.executors import make_executor
from alliance.harness.runner import result_summary, run_recorded
from alliance.harness.storage import SQLiteStorage
from alliance.optim.minimize import make_optimizer
from alliance.optim.problem import Evaluation

DEFAULT_DB = "alliance-runs.sqlite"


def add_parser(subparsers: Any) -> None:
    """Declare the ``optimize`` and ``runs`` subcommands."""
    opt = subparsers.add_parser(
        "optimize",
        help="optimize the gait on the walking task, recorded and resumable",
        description=__doc__.split("\n\n")[1],
    )
    opt.add_argument("--method", default="alliance", help="alliance, ga, cma, optuna, random or nevergrad:<Name> (default: alliance)")
    opt.add_argument("--budget", type=int, default=2000, help="number of episodes to simulate (default: 2000)")
    opt.add_argument("--seed", type=int, default=0, help="seed of the optimizer (default: 0)")
    opt.add_argument("--energy-limit", type=float, default=None, metavar="J", help="energy budget per episode in joules (default: none, unconstrained)")
    where = opt.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core; 0: in this process)")
    where.add_argument("--dask", metavar="ADDRESS", help="local:N to start a local Dask cluster, or tcp://HOST:PORT to join a scheduler")
    opt.add_argument("--db", default=DEFAULT_DB, help=f"SQLite records file (default: ./{DEFAULT_DB})")
    opt.add_argument("--name", default=None, help="run name (default: derived from the settings, so that the same command resumes)")
    opt.add_argument("--option", action="append", default=[], metavar="KEY=VALUE", help="an option of the method, e.g. --option n_tribes=10 --option batch=4 (values are JSON)")
    opt.add_argument("--output", default=None, metavar="FILE.json", help="where to write the best parameters (default: best-<name>.json)")
    opt.add_argument("--quiet", action="store_true", help="no progress display")
    opt.set_defaults(handler=run_optimize)

    runs = subparsers.add_parser("runs", help="list the runs in a records file, or show one")
    runs.add_argument("name", nargs="?", help="the run to show")
    runs.add_argument("--db", default=DEFAULT_DB, help=f"SQLite records file (default: ./{DEFAULT_DB})")
    runs.set_defaults(handler=run_runs)


def parse_options(items: list[str]) -> dict[str, Any]:
    """Parse ``KEY=VALUE`` items; values are read as JSON when they parse, else kept as strings."""
    options: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--option expects KEY=VALUE, got {item!r}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        options[key.strip()] = value
    return options


def default_name(method: str, budget: int, seed: int, energy_limit: float | None, options: dict[str, Any]) -> str:
    """A run name derived from the settings, so that re-running a command resumes its run."""
    parts = [method.replace(":", "-"), f"b{budget}", f"s{seed}", f"e{energy_limit:g}" if energy_limit is not None else "free"]
    parts += [f"{k}{v}" for k, v in sorted(options.items())]
    return "-".join(str(p) for p in parts)


class Progress:
    """One status line: evaluations, best distance and speed, feasible count, rate and time left."""

    def __init__(
        self, budget: int, problem: Any, stream: Any = None, quiet: bool = False, served: Any = ()
    ) -> None:
        stream = sys.stderr if stream is None else stream  # looked up now, not when the module was imported
        self.budget, self.problem, self.stream, self.quiet = budget, problem, stream, quiet
        self.served = frozenset(served)  # indices already recorded: served on resume, not simulated now
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.done = self.feasible = self.replayed_at_start = 0
        self.best: Evaluation | None = None
        self.start = time.perf_counter()
        self.last = 0.0
        self.simulated = 0

    def __call__(self, index: int, point: np.ndarray, evaluation: Evaluation) -> None:
        self.done = index + 1
        if self.problem.feasible(evaluation):
            self.feasible += 1
            if self.best is None or evaluation.objective < self.best.objective:
                self.best = evaluation
        now = time.perf_counter()
        if index not in self.served:
            self.simulated += 1
        if not self.quiet and (now - self.last > (0.5 if self.tty else 10.0) or self.done == self.budget):
            self.last = now
            self.show(now)

    def show(self, now: float) -> None:
        elapsed = max(now - self.start, 1e-9)
        rate = self.simulated / elapsed
        left = (self.budget - self.done) / rate if rate > 0 else math.inf
        if self.best is not None:
            speed = self.best.info.get("speed")
            best = f"best {self.best.objective:.2f} m" + (f" ({speed:.3f} m/s)" if speed is not None else "")
        else:
            best = "no feasible gait yet"
        eta = f"{left:.0f} s left" if math.isfinite(left) else "--"
        line = f"{self.done}/{self.budget} evaluations | {best} | {self.feasible} feasible | {rate:.1f} eval/s | {eta}"
        if self.tty:
            self.stream.write("\r" + line.ljust(100))
            if self.done == self.budget:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _check_db_path(path: str) -> None:
    parent = Path(path).expanduser().resolve().parent
    if not parent.is_dir():
        raise ConfigError(f"--db {path}: the folder {parent} does not exist")
    if Path(path).exists() and not os.access(path, os.R_OK | os.W_OK):
        raise ConfigError(f"--db {path}: the file cannot be read and written")


def run_optimize(args: argparse.Namespace) -> int:
    """Carry out ``alliance optimize``."""
    from alliance.walk import PARAMETER_NAMES, WalkTask

    if args.budget <= 0:
        raise ConfigError(f"--budget must be a positive number of evaluations, got {args.budget}")
    if args.energy_limit is not None and not (args.energy_limit > 0 and math.isfinite(args.energy_limit)):
        raise ConfigError(f"--energy-limit must be a positive number of joules, got {args.energy_limit:g}")
    options = parse_options(args.option)
    problem = WalkTask().problem(energy_limit=args.energy_limit)
    make_optimizer(problem, args.method, args.budget, args.seed, **options)  # unknown method/option: fail now
    name = args.name or default_name(args.method, args.budget, args.seed, args.energy_limit, options)
    _check_db_path(args.db)
    # An existing file is checked (read-only) before any worker starts; a new one is only created once the
    # executor is up, so that a Dask address that does not answer leaves no file behind.
    storage = SQLiteStorage(args.db) if Path(args.db).exists() else None
    try:
        with make_executor(workers=args.workers, dask=args.dask) as executor:
            if storage is None:
                storage = SQLiteStorage(args.db)
            existing = storage.get_run(name)
            served = storage.completed(name).keys() if existing is not None else ()
            if not args.quiet:
                print(f"run {name!r} in {args.db}: {args.method}, budget {args.budget}, seed {args.seed}, "
                      f"{'energy limit %g J' % args.energy_limit if args.energy_limit else 'no energy limit'}; "
                      f"{executor.description}", file=sys.stderr)
            progress = Progress(args.budget, problem, quiet=args.quiet, served=served)
            try:
                outcome = run_recorded(
                    problem, args.method, args.budget, args.seed, options, storage, name,
                    executor=None if executor.in_process else executor, on_result=progress,
                )
            except KeyboardInterrupt:
                done = len(storage.completed(name))
                print(f"\ninterrupted: {done} evaluations are recorded in {args.db}; "
                      "run the same command again to resume", file=sys.stderr)
                return 130
    finally:
        if storage is not None:
            storage.close()
    result = outcome.result
    summary = result_summary(problem, result)
    record = {
        "run": name,
        "method": args.method,
        "seed": args.seed,
        "budget": args.budget,
        "energy_limit": args.energy_limit,
        "params": dict(zip(PARAMETER_NAMES, summary["x"])),
        "distance": summary["objective"],
        "energy": summary["resources"][0] if summary["resources"] else None,
        "feasible": summary["feasible"],
        "evaluations": result.evaluations,
    }
    record.update(_best_info(args.db, name, result.x))
    output = args.output or f"best-{name}.json"
    Path(output).write_text(json.dumps(record, indent=2) + "\n")
    print(f"{'resumed' if outcome.resumed else 'finished'} run {name!r}: {result.evaluations} evaluations "
          f"({outcome.simulated} simulated now, {outcome.replayed} from the records)")
    distance = record["distance"]
    print((f"best distance {distance:.3f} m" if distance is not None else "no evaluation succeeded")
          + ("" if record["feasible"] or distance is None else " (infeasible: over the energy limit)")
          + (f", speed {record.get('speed', float('nan')):.3f} m/s" if "speed" in record else "")
          + (f", energy {record['energy']:.0f} J" if record.get("energy") is not None else "")
          + (f", fell at {record['fall_time']:.1f} s" if record.get("fell") else ", did not fall"))
    print("parameters: " + ", ".join(f"{k}={v:.4g}" for k, v in record["params"].items()))
    print(f"wrote {output} (alliance walk --params-file {output})")
    return 0


def _best_info(storage_path: str, name: str, x: np.ndarray) -> dict[str, Any]:
    """Speed, energy and fall of the best point, read back from its record."""
    with SQLiteStorage(storage_path) as storage:
        for rec in storage.evaluations(name):
            if np.array_equal(rec.point_array, x):
                info = dict(rec.evaluation.info)
                return {k: info[k] for k in ("speed", "energy", "fell", "fall_time") if k in info}
    return {}


def run_runs(args: argparse.Namespace) -> int:
    """Carry out ``alliance runs``."""
    if not Path(args.db).exists():
        raise ConfigError(f"no records file at {args.db} (run `alliance optimize` first, or give --db)")
    with SQLiteStorage(args.db) as storage:
        if args.name is None:
            runs = storage.runs()
            if not runs:
                print(f"no runs in {args.db}")
                return 0
            width = max(4, *(len(info.name) for info in runs))  # the name column fits the longest name
            print(f"{'name':{width}} {'method':16} {'seed':>4} {'evals':>11} {'status':11} {'best':>9}")
            for info in runs:
                s = info.settings
                best = (info.result or {}).get("objective")
                print(f"{info.name:{width}} {s['method']:16} {s['seed']:>4} {info.n_evaluations:>5}/{s['budget']:<5} "
                      f"{info.status:11} {best if best is None else f'{best:9.3f}'}")
            return 0
        info = storage.get_run(args.name)
        if info is None:
            names = ", ".join(r.name for r in storage.runs()) or "none"
            raise ConfigError(f"no run named {args.name!r} in {args.db} (runs: {names})")
        records = storage.evaluations(args.name)
        print(f"run {info.name!r}: {info.status}, {len(records)}/{info.settings['budget']} evaluations, "
              f"{sum(r.failed for r in records)} failed")
        print("settings: " + json.dumps(info.settings, indent=2))
        if info.result:
            print("best: " + json.dumps(info.result, indent=2))
        return 0
