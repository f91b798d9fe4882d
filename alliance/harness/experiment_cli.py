"""``alliance experiment`` and ``alliance report``: the paper's experiments from the shell, and their report.

``alliance experiment NAME`` runs every run of an experiment (one per arm and seed) into one SQLite records
file, several runs at once over one process pool (or ``--dask``); the same command resumes it. ``alliance
report`` turns a records file into a Markdown report with its figures and a verdict on each of the paper's
claims.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

from alliance.errors import AllianceError, ConfigError, OutputError
from alliance.harness.experiments import (
    EXPERIMENTS,
    Arm,
    Experiment,
    experiment_record_name,
    get_experiment,
    parse_arm,
    parse_seeds,
    run_experiment,
)
from alliance.harness.storage import FINISHED, SQLiteStorage, check_records_path
from alliance.harness.storage._records import check_new_name
from alliance.optim.problem import Evaluation
from alliance.walk.cli import one_line_errors

DEFAULT_DB = "alliance-experiments.sqlite"
DEFAULT_REPORT = "alliance-report"

__all__ = ["ExperimentProgress", "add_parser", "build_experiment", "run_experiment_command", "run_report_command"]


def add_parser(subparsers: Any) -> None:
    """Declare the ``experiment`` and ``report`` subcommands."""
    exp = subparsers.add_parser(
        "experiment",
        help="run one of the paper's experiments (every arm and seed), recorded and resumable",
        description=__doc__.split("\n\n")[1],
    )
    exp.add_argument("experiment", nargs="?", help=f"the experiment: {', '.join(EXPERIMENTS)}")
    exp.add_argument("--list", action="store_true", help="list the experiments and their arms")
    exp.add_argument("--db", default=DEFAULT_DB, help=f"SQLite records file (default: ./{DEFAULT_DB})")
    exp.add_argument("--budget", type=int, default=None, help="episodes per run (default: the experiment's, 3000)")
    exp.add_argument("--seeds", default=None, help="a count (4: seeds 0-3), a range (3-6) or a list (0,2,5) (default: 0-9)")
    exp.add_argument("--arm", action="append", default=[], metavar="NAME=METHOD[,key=value...]",
                     help="add an arm, or replace the arm of that name, e.g. --arm ga60=ga,reevaluate=false")
    exp.add_argument("--arms", default=None, metavar="A,B,...", help="run only these arms (after --arm)")
    exp.add_argument("--energy-limit", default=None, metavar="auto|J",
                     help="constrained experiments: auto (chosen from the unconstrained records; the default) or joules")
    exp.add_argument("--energy-from", default=None, metavar="NAME",
                     help="the unconstrained experiment --energy-limit auto reads (default: paper-unconstrained)")
    exp.add_argument("--name", dest="store_name", default=None, help="store under this name instead of the experiment's (for a variant)")
    exp.add_argument("--duration", type=float, default=None, help="simulated seconds per episode (default: 20, the paper's)")
    where = exp.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core; 0: in this process)")
    where.add_argument("--dask", metavar="ADDRESS", help="local:N to start a local Dask cluster, or tcp://HOST:PORT (tls://HOST:PORT if secured with TLS) to join a scheduler")
    exp.add_argument("--eval-timeout", type=float, default=None, metavar="S", help="seconds one episode may run; a longer one is recorded as failed and the run goes on (default: no limit)")
    exp.add_argument("--concurrent", type=int, default=None, help="runs at once (default: twice the workers)")
    exp.add_argument("--quiet", action="store_true", help="no progress display")
    exp.set_defaults(handler=run_experiment_command)
    one_line_errors(exp)

    rep = subparsers.add_parser("report", help="write the report of the experiments in a records file (Markdown, PNG, SVG)")
    rep.add_argument("--db", default=DEFAULT_DB, help=f"SQLite records file (default: ./{DEFAULT_DB})")
    rep.add_argument("--out", default=DEFAULT_REPORT, help=f"folder to write the report into (default: ./{DEFAULT_REPORT})")
    rep.add_argument("--unconstrained", default="paper-unconstrained", help="the unconstrained experiment (default: paper-unconstrained)")
    rep.add_argument("--constrained", default="paper-constrained", help="the constrained experiment (default: paper-constrained)")
    rep.add_argument("--no-recheck", action="store_true", help="skip re-simulating every best gait at a 1 ms step")
    rep.set_defaults(handler=run_report_command)
    one_line_errors(rep)


def build_experiment(args: argparse.Namespace) -> Experiment:
    """The experiment the command line describes (a shipped one with the changes asked for)."""
    if args.experiment is None:
        raise ConfigError(f"name an experiment: {', '.join(EXPERIMENTS)} (or --list)")
    base = get_experiment(args.experiment)
    if args.budget is not None and args.budget < 1:
        raise ConfigError(f"--budget must be a positive number of episodes, got {args.budget}")
    arms: list[Arm] = [parse_arm(text) for text in args.arm]
    only = [a.strip() for a in args.arms.split(",")] if args.arms else None
    if args.energy_from is not None and not base.constrained:
        raise ConfigError(f"--energy-from: experiment {base.name!r} is unconstrained and takes no energy limit")
    return base.changed(
        name=args.store_name, budget=args.budget, seeds=parse_seeds(args.seeds) if args.seeds else None,
        arms=arms, only=only, duration=args.duration, energy_from=args.energy_from,
    )


def _energy_limit(text: str | None) -> float | str | None:
    if text is None or text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"--energy-limit expects auto or a positive number of joules, got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise ConfigError(f"--energy-limit expects auto or a positive number of joules, got {text!r}")
    return value


def _list() -> int:
    for exp in EXPERIMENTS.values():
        print(f"{exp.name}: {exp.description}")
        print(f"  budget {exp.budget} episodes per run, seeds {exp.seeds[0]}-{exp.seeds[-1]}, "
              + (f"energy limit chosen from {exp.energy_from} (--energy-limit auto)" if exp.constrained else "no energy limit"))
        for arm in exp.arms:
            opts = ",".join(f"{k}={v}" for k, v in arm.options.items())
            print(f"  arm {arm.name} = {arm.method}" + (f" ({opts})" if opts else ""))
    return 0


def run_experiment_command(args: argparse.Namespace) -> int:
    """Carry out ``alliance experiment``."""
    from alliance.harness.executors import make_executor

    from alliance.harness.cli import ignore_file_size_signal

    if args.list:
        return _list()
    ignore_file_size_signal()
    if args.store_name is not None:
        check_new_name(args.store_name)
    experiment = build_experiment(args)
    limit = _energy_limit(args.energy_limit)
    if limit is not None and not experiment.constrained:
        raise ConfigError(f"experiment {experiment.name!r} is unconstrained: it takes no --energy-limit")
    if args.concurrent is not None and args.concurrent < 1:
        raise ConfigError(f"--concurrent must be at least 1, got {args.concurrent}")
    fresh = check_records_path(args.db)  # a folder that is not there or a file that is not ours: fail now
    experiment.check(None if not experiment.constrained else 1.0)  # bad arms fail before any file or worker
    storage: SQLiteStorage | None = None
    if not fresh:
        storage = SQLiteStorage(args.db)
        stored = storage.get_run(experiment_record_name(experiment.name))
        if experiment.constrained and stored is None and limit in (None, "auto"):
            from alliance.harness.experiments import choose_energy_limit

            choose_energy_limit(storage, experiment, args.db)  # fails now, before any worker starts
    elif experiment.constrained and (limit in (None, "auto")):
        raise ConfigError(
            f"--energy-limit auto reads the records of {experiment.energy_from!r}, and there is no records file "
            f"at {args.db}: run `alliance experiment {experiment.energy_from} --db {args.db}` first, or give --energy-limit J"
        )
    try:
        with make_executor(workers=args.workers, dask=args.dask, eval_timeout=args.eval_timeout) as executor:
            if storage is None:
                storage = SQLiteStorage(args.db)
            progress = ExperimentProgress(quiet=args.quiet)
            if not args.quiet:
                print(f"experiment {experiment.name!r} in {args.db}: {len(experiment.arms)} arms x "
                      f"{len(experiment.seeds)} seeds, {experiment.budget} episodes per run; {executor.description}",
                      file=sys.stderr)
            try:
                outcome = run_experiment(
                    experiment, storage, executor, energy_limit=limit, concurrent=args.concurrent,
                    progress=progress, where=args.db,
                )
            except KeyboardInterrupt:
                done = sum(storage.get_run(experiment.run_name(a, s)).n_evaluations
                           for a, s in experiment.jobs() if storage.get_run(experiment.run_name(a, s)) is not None)
                print(f"\ninterrupted: {done} episodes are recorded in {args.db}; run the same command again to resume",
                      file=sys.stderr)
                return 130
    finally:
        if storage is not None:
            storage.close()
    if outcome.energy_choice is not None:
        c = outcome.energy_choice
        print(f"energy limit {outcome.energy_limit:g} J, chosen by the rule: {c['rule']}; median best energy "
              f"{c['median_best_energy']:.1f} J over {len(c['best_energies'])} runs of {c['source']}, reference gait "
              f"{c['reference_energy']:.1f} J; it binds for {c['binds_for']}")
    elif outcome.energy_limit is not None:
        print(f"energy limit {outcome.energy_limit:g} J (given)")
    print(f"experiment {experiment.name!r}: {outcome.runs} runs finished in {args.db} "
          f"({outcome.simulated} episodes simulated now, {outcome.replayed} from the records"
          + (f", {outcome.copied} copies of points asked again" if outcome.copied else "")
          + f", {outcome.seconds:.1f} s); "
          f"`alliance report --db {args.db}` writes the report")
    return 0


def run_report_command(args: argparse.Namespace) -> int:
    """Carry out ``alliance report``."""
    from alliance.harness.report import write_report

    if not Path(args.db).exists():
        raise ConfigError(f"no records file at {args.db} (run `alliance experiment paper-unconstrained` first, or give --db)")
    check_records_path(args.db)
    _writable_folder(args.out)
    with SQLiteStorage(args.db) as storage:
        try:
            written = write_report(storage, args.out, unconstrained=args.unconstrained, constrained=args.constrained,
                                   recheck=not args.no_recheck, source=args.db,
                                   warn=lambda m: print(f"alliance report: warning: {m}", file=sys.stderr))
        except AllianceError:
            raise
        except OSError as exc:  # the folder filled up or went away while the figures were written
            raise OutputError(f"cannot write the report into --out {args.out}: {exc.strerror or exc}") from exc
    print(f"wrote {written.markdown} and {len(written.figures)} figures")
    return 0  # what is missing was warned about; what exists is drawn


def _writable_folder(folder: str) -> None:
    """Raise :class:`OutputError` unless ``folder`` is, or can be made as, a folder this process may write.

    Nothing is created here: the report makes the folder once the records are known to hold something.
    """
    path = Path(folder)
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        what = "it is a file" if existing == path else f"{existing} is a file"
        raise OutputError(f"cannot write the report into --out {folder}: {what}, not a folder; give a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write the report into --out {folder}: {existing} is not writable; give a folder you can write")


class ExperimentProgress:
    """One progress display for an experiment: runs done, episodes done of the total, best per arm, time left.

    On a terminal it is a tqdm bar; otherwise a plain line every ``interval`` seconds and when a run ends.
    """

    def __init__(self, stream: Any = None, quiet: bool = False, interval: float = 10.0) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.quiet, self.interval = quiet, interval
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.lock = threading.Lock()
        self.bar: Any = None
        self.best: dict[str, float] = {}
        self.done = self.total = self.runs = self.runs_done = self.simulated = 0
        self.start_time = self.last = 0.0

    def start(self, experiment: Experiment, storage: Any, energy_limit: float | None) -> None:
        self.total = experiment.budget * len(experiment.jobs())
        self.runs = len(experiment.jobs())
        self.best = {arm.name: math.inf for arm in experiment.arms}
        limits = () if energy_limit is None else (energy_limit,)
        for arm, seed in experiment.jobs():
            info = storage.get_run(experiment.run_name(arm, seed))
            if info is None:
                continue
            self.done += info.n_evaluations
            if info.status == FINISHED:
                self.runs_done += 1
                result = info.result or {}
                resources = result.get("resources") or ()
                objective = result.get("objective", math.inf)
                if result.get("feasible", True) and all(u <= L for u, L in zip(resources, limits)):
                    self.best[arm.name] = min(self.best[arm.name], float(objective))
        self.start_time = self.last = time.perf_counter()
        if not self.quiet and self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, initial=self.done, file=self.stream, unit="ep", dynamic_ncols=True,
                            desc=self._desc(), smoothing=0.05)

    def _desc(self) -> str:
        return f"{self.runs_done}/{self.runs} runs"

    def _bests(self) -> str:
        return ", ".join(f"{k} {v:.2f} m" if math.isfinite(v) else f"{k} --" for k, v in self.best.items())

    def hook(self, name: str, arm: Arm, index: int, evaluation: Evaluation, feasible: bool, served: bool) -> None:
        with self.lock:
            if feasible and evaluation.objective < self.best.get(arm.name, math.inf):
                self.best[arm.name] = float(evaluation.objective)
            if served:
                return
            self.done += 1
            self.simulated += 1
            if self.bar is not None:
                self.bar.update(1)
                now = time.perf_counter()
                if now - self.last > 0.5:
                    self.last = now
                    self.bar.set_postfix_str("best " + self._bests(), refresh=False)
            elif not self.quiet and time.perf_counter() - self.last > self.interval:
                self._line()

    def run_done(self, name: str, arm: Arm, outcome: Any) -> None:
        with self.lock:
            self.runs_done += 1
            if self.bar is not None:
                self.bar.set_description_str(self._desc(), refresh=False)
                self.bar.set_postfix_str("best " + self._bests())
            elif not self.quiet:
                self._line(f"run {name} finished")

    def _line(self, note: str = "") -> None:
        now = time.perf_counter()
        self.last = now
        rate = self.simulated / max(now - self.start_time, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else math.inf
        eta = f"{left:.0f} s left" if math.isfinite(left) else "-- left"
        line = (f"{self.runs_done}/{self.runs} runs | {self.done}/{self.total} episodes | best {self._bests()} | "
                f"{rate:.2f} episodes/s | {eta}" + (f" | {note}" if note else ""))
        self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        with self.lock:
            if self.bar is not None:
                self.bar.close()
                self.bar = None
