"""``alliance experiment``: run one of the paper's experiments (every arm and seed), recorded and resumable.

``alliance experiment NAME`` runs every run of an experiment (one per arm and seed) into one SQLite records
file, several runs at once over one process pool (or ``--dask``); the same command resumes it.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from typing import Any

from alliance.cli.executor import (
    add_executor_arguments,
    check_executor_arguments,
    command_executor,
)
from alliance.cli.interrupts import report_interrupted
from alliance.cli.options import (
    add_budget_argument,
    add_duration_argument,
    add_energy_limit_argument,
    add_quiet_argument,
    check_budget_argument,
    energy_limit_or_auto,
)
from alliance.cli.outputs import ignore_file_size_signal
from alliance.cli.parsing import add_command
from alliance.cli.records import (
    Records,
    add_db_argument,
    add_name_argument,
    check_experiment_name,
)
from alliance.errors import ConfigError
from alliance.harness.experiments import (
    EXPERIMENTS,
    Arm,
    Experiment,
    ExperimentOutcome,
    choose_energy_limit,
    experiment_record_name,
    get_experiment,
    parse_arm,
    parse_seeds,
    run_experiment,
)
from alliance.harness.storage import FINISHED
from alliance.optim.problem import Evaluation

DEFAULT_DB = "alliance-experiments.sqlite"

__all__ = ["DEFAULT_DB", "ExperimentProgress", "add_parser", "build_experiment", "run_experiment_command"]

DESCRIPTION = (
    "Run every run of one of the paper's experiments (one per arm and seed) into one SQLite records file, several "
    "runs at once over one process pool (or --dask); the same command resumes it. alliance report then writes its "
    "report."
)
EXAMPLES = (
    "alliance experiment --list",
    "alliance experiment paper-unconstrained",
    "alliance experiment paper-constrained                  # its energy limit chosen from the unconstrained runs",
    "alliance experiment paper-unconstrained --seeds 3 --budget 300 --arms alliance,ga --name quick",
)


def add_parser(subparsers: Any) -> None:
    """Declare the ``experiment`` subcommand."""
    exp = add_command(
        subparsers,
        "experiment",
        run_experiment_command,
        help="run one of the paper's experiments (every arm and seed), recorded and resumable",
        description=DESCRIPTION,
        examples=EXAMPLES,
    )
    exp.add_argument("experiment", nargs="?", help=f"the experiment: {', '.join(EXPERIMENTS)}")
    exp.add_argument("--list", action="store_true", help="list the experiments and their arms")
    add_db_argument(exp, DEFAULT_DB)
    add_budget_argument(exp, None, "episodes per run (default: the experiment's, 3000)")
    exp.add_argument(
        "--seeds", default=None, help="a count (4: seeds 0-3), a range (3-6) or a list (0,2,5) (default: 0-9)"
    )
    exp.add_argument(
        "--arm",
        action="append",
        default=[],
        metavar="NAME=METHOD[,key=value...]",
        help="add an arm, or replace the arm of that name, e.g. --arm ga60=ga,reevaluate=false",
    )
    exp.add_argument("--arms", default=None, metavar="A,B,...", help="run only these arms (after --arm)")
    add_energy_limit_argument(
        exp, "constrained experiments: auto (chosen from the unconstrained records; the default) or joules", auto=True
    )
    exp.add_argument(
        "--energy-from",
        default=None,
        metavar="NAME",
        help="the unconstrained experiment --energy-limit auto reads (default: paper-unconstrained)",
    )
    add_name_argument(exp, "store under this name instead of the experiment's (for a variant)", dest="store_name")
    add_duration_argument(exp, None, "default: 20, the paper's")
    add_executor_arguments(exp, "episode")
    exp.add_argument("--concurrent", type=int, default=None, help="runs at once (default: twice the workers)")
    add_quiet_argument(exp)


def build_experiment(args: argparse.Namespace) -> Experiment:
    """The experiment the command line describes (a shipped one with the changes asked for)."""
    if args.experiment is None:
        raise ConfigError(f"name an experiment: {', '.join(EXPERIMENTS)} (or --list)")
    base = get_experiment(args.experiment)
    check_budget_argument(args.budget)
    arms: list[Arm] = [parse_arm(text) for text in args.arm]
    only = [a.strip() for a in args.arms.split(",")] if args.arms else None
    if args.energy_from is not None and not base.constrained:
        raise ConfigError(f"--energy-from: experiment {base.name!r} is unconstrained and takes no energy limit")
    if args.energy_from in EXPERIMENTS and get_experiment(args.energy_from).constrained:
        raise ConfigError(
            f"--energy-from {args.energy_from}: {args.energy_from!r} is a constrained experiment; the energy limit "
            "is chosen from the runs of an unconstrained one, such as paper-unconstrained"
        )
    return base.changed(
        name=args.store_name,
        budget=args.budget,
        seeds=parse_seeds(args.seeds) if args.seeds is not None else None,
        arms=arms,
        only=only,
        duration=args.duration,
        energy_from=args.energy_from,
    )


def _list() -> int:
    for exp in EXPERIMENTS.values():
        print(f"{exp.name}: {exp.description}")
        print(
            f"  budget {exp.budget} episodes per run, seeds {exp.seeds[0]}-{exp.seeds[-1]}, "
            + (
                f"energy limit chosen from {exp.energy_from} (--energy-limit auto)"
                if exp.constrained
                else "no energy limit"
            )
        )
        for arm in exp.arms:
            opts = ",".join(f"{k}={v}" for k, v in arm.options.items())
            print(f"  arm {arm.name} = {arm.method}" + (f" ({opts})" if opts else ""))
    return 0


def run_experiment_command(args: argparse.Namespace) -> int:
    """Carry out ``alliance experiment``: check everything, run the experiment, say what it did."""
    if args.list:
        return _list()
    ignore_file_size_signal()
    if args.store_name is not None:
        check_experiment_name(args.store_name)
    experiment = build_experiment(args)
    limit = energy_limit_or_auto(args.energy_limit)
    if limit is not None and not experiment.constrained:
        raise ConfigError(f"experiment {experiment.name!r} is unconstrained: it takes no --energy-limit")
    if args.concurrent is not None and args.concurrent < 1:
        raise ConfigError(f"--concurrent must be at least 1, got {args.concurrent}")
    check_executor_arguments(args)
    with Records(args.db) as records:  # a folder that is not there or a file that is not ours: fail now
        experiment.check(None if not experiment.constrained else 1.0)  # bad arms fail before any file or worker
        _check_energy_source(experiment, limit, records, args.db)
        outcome = _run(args, experiment, limit, records)
    if outcome is None:
        return 130
    _print_outcome(experiment, outcome, args.db)
    return 0


def _check_energy_source(experiment: Experiment, limit: float | str | None, records: Records, db: str) -> None:
    """Fail now, before any worker starts, if ``--energy-limit auto`` has no unconstrained records to read."""
    if not experiment.constrained or limit not in (None, "auto"):
        return
    storage = records.existing()
    if storage is None:
        raise ConfigError(
            f"--energy-limit auto reads the records of {experiment.energy_from!r}, and there is no records file "
            f"at {db}: run `alliance experiment {experiment.energy_from} --db {db}` first, or give --energy-limit J"
        )
    if storage.get_run(experiment_record_name(experiment.name)) is None:
        choose_energy_limit(storage, experiment, db)


def _run(
    args: argparse.Namespace, experiment: Experiment, limit: float | str | None, records: Records
) -> ExperimentOutcome | None:
    """Run the experiment on its records and executor; ``None`` when Ctrl-C stopped it (it says so)."""
    records.existing()
    with command_executor(args) as executor:
        storage = records.open()
        progress = ExperimentProgress(quiet=args.quiet)
        if not args.quiet:
            print(
                f"experiment {experiment.name!r} in {args.db}: {len(experiment.arms)} arms x "
                f"{len(experiment.seeds)} seeds, {experiment.budget} episodes per run; {executor.description}",
                file=sys.stderr,
            )
        try:
            return run_experiment(
                experiment,
                storage,
                executor,
                energy_limit=limit,
                concurrent=args.concurrent,
                progress=progress,
                where=args.db,
            )
        except KeyboardInterrupt:
            runs = [storage.get_run(experiment.run_name(arm, seed)) for arm, seed in experiment.jobs()]
            report_interrupted(sum(info.n_evaluations for info in runs if info is not None), "episodes", args.db)
            return None


def _print_outcome(experiment: Experiment, outcome: ExperimentOutcome, db: str) -> None:
    if outcome.energy_choice is not None:
        c = outcome.energy_choice
        print(
            f"energy limit {outcome.energy_limit:g} J, chosen by the rule: {c['rule']}; median best energy "
            f"{c['median_best_energy']:.1f} J over {len(c['best_energies'])} runs of {c['source']}, reference gait "
            f"{c['reference_energy']:.1f} J; it binds for {c['binds_for']}"
        )
    elif outcome.energy_limit is not None:
        print(f"energy limit {outcome.energy_limit:g} J (given)")
    print(
        f"experiment {experiment.name!r}: {outcome.runs} runs finished in {db} "
        f"({outcome.simulated} episodes simulated now, {outcome.replayed} from the records"
        + (f", {outcome.copied} copies of points asked again" if outcome.copied else "")
        + f", {outcome.seconds:.1f} s); "
        f"`alliance report --db {db}` writes the report"
    )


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

            self.bar = tqdm(
                total=self.total,
                initial=self.done,
                file=self.stream,
                unit="ep",
                dynamic_ncols=True,
                desc=self._desc(),
                smoothing=0.05,
            )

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
        line = (
            f"{self.runs_done}/{self.runs} runs | {self.done}/{self.total} episodes | best {self._bests()} | "
            f"{rate:.2f} episodes/s | {eta}" + (f" | {note}" if note else "")
        )
        self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        with self.lock:
            if self.bar is not None:
                self.bar.close()
                self.bar = None
