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
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from alliance.errors import ConfigError, OutputError, StorageError
from alliance.harness.executors import check_eval_timeout, make_executor
from alliance.harness.runner import RunPlan
from alliance.harness.storage import RUNNING, SQLiteStorage, check_records_path, dumps
from alliance.harness.storage._records import check_new_name
from alliance.optim._checks import check_budget, check_limit
from alliance.optim.problem import Evaluation
from alliance.walk.cli import add_reflex_arguments, check_output_file, given_gains, one_line_errors, reflex_words

DEFAULT_DB = "alliance-runs.sqlite"
#: The word of each reflex gain in derived run names (``-balance0.2-sidebalance0.2-step0.4``).
RUN_NAME_WORDS = {"balance": "balance", "side_balance": "sidebalance", "side_step": "step"}


def add_parser(subparsers: Any) -> None:
    """Declare the ``optimize`` and ``runs`` subcommands."""
    opt = subparsers.add_parser(
        "optimize",
        help="optimize the gait on the walking task, recorded and resumable",
        description=__doc__.split("\n\n")[1],
    )
    opt.add_argument("--method", default="alliance", help="alliance (the paper's AA), alliance-adaptive, ga, cma, optuna, random or nevergrad:<Name> (default: alliance)")
    opt.add_argument("--budget", type=int, default=2000, help="number of candidate gaits to evaluate, each on --episodes episodes (default: 2000)")
    opt.add_argument("--seed", type=int, default=0, help="seed of the optimizer (default: 0)")
    opt.add_argument("--energy-limit", type=float, default=None, metavar="J", help="energy budget per episode in joules (with --episodes: of the mean episode; default: none, unconstrained)")
    robust = opt.add_argument_group("robust gaits", "score each candidate over K perturbed episodes (the same K for every candidate)")
    robust.add_argument("--episodes", type=int, default=1, metavar="K", help="perturbed episodes per candidate (default: 1, the paper's single unperturbed episode)")
    robust.add_argument("--perturb", default=None, metavar="NAME_OR_JSON", help="what each episode perturbs: a preset (none, start, default) or JSON such as '{\"push\": 2.0}' (default: default when robust)")
    robust.add_argument("--objective", default="mean", choices=("mean", "cvar", "worst"), help="of the K final distances (default: mean)")
    robust.add_argument("--cvar-level", type=float, default=0.25, metavar="A", help="share of the worst episodes --objective cvar averages (default: 0.25)")
    robust.add_argument("--fall-limit", type=float, default=None, metavar="P", help="hard limit on the share of the K episodes that fall, in [0, 1] (default: none)")
    robust.add_argument("--verify-episodes", type=int, default=0, metavar="M", help="score a candidate within the limits on its K episodes on M more, and judge it on all K + M (needs --fall-limit or --energy-limit; default: 0)")
    robust.add_argument("--episode-seed", type=int, default=0, metavar="S", help="seed of the K episodes' perturbations (default: 0)")
    add_reflex_arguments(opt, default=0.0, default_help="default: 0, none; written to the output file, which alliance "
                                                        "walk and alliance validate then use")
    where = opt.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core; 0: in this process)")
    where.add_argument("--dask", metavar="ADDRESS", help="local:N to start a local Dask cluster, or tcp://HOST:PORT (tls://HOST:PORT if secured with TLS) to join a scheduler")
    opt.add_argument("--eval-timeout", type=float, default=None, metavar="S", help="seconds one episode may run; a longer one is recorded as failed and the run goes on (default: no limit)")
    opt.add_argument("--db", default=DEFAULT_DB, help=f"SQLite records file (default: ./{DEFAULT_DB})")
    opt.add_argument("--name", default=None, help="run name (default: derived from the settings, so that the same command resumes)")
    opt.add_argument("--start-from", default=None, metavar="GAIT", help="start the search at a gait: a preset (reference, robust, balanced: pair it with --balance 0.2, sidestep: with --balance 0.2 --side-balance 0.2, stepping: with --balance 0.2 --side-balance 0.4 --side-step 0.4) or a JSON parameters file such as this command writes; for cma (pair with --option sigma0=0.1) and alliance-adaptive (pair with --option side0=0.2)")
    opt.add_argument("--option", action="append", default=[], metavar="KEY=VALUE", help="an option of the method, e.g. --option n_tribes=10 --option batch=4 (values are JSON)")
    opt.add_argument("--output", default=None, metavar="FILE.json", help="where to write the best parameters (default: best-<name>.json)")
    opt.add_argument("--quiet", action="store_true", help="no progress display")
    opt.set_defaults(handler=run_optimize)
    one_line_errors(opt)

    runs = subparsers.add_parser("runs", help="list the runs in a records file, or show one")
    runs.add_argument("name", nargs="?", help="the run to show")
    runs.add_argument("--db", default=DEFAULT_DB, help=f"SQLite records file (default: ./{DEFAULT_DB})")
    runs.set_defaults(handler=run_runs)
    one_line_errors(runs)


#: Arguments of ``alliance optimize`` itself: an ``--option`` of one of these names is a mistake.
MAIN_ARGUMENTS = ("method", "budget", "seed", "energy_limit", "workers", "dask", "db", "name", "option", "output",
                  "quiet", "problem", "episodes", "perturb", "objective", "cvar_level", "fall_limit", "episode_seed",
                  "verify_episodes", "eval_timeout", "start_from")

#: Methods that take a starting point (the option ``x0``), for ``--start-from``.
WARM_START_METHODS = ("cma", "alliance-adaptive")


def parse_options(items: list[str]) -> dict[str, Any]:
    """Parse ``KEY=VALUE`` items; values are read as JSON when they parse, else kept as strings.

    Raises:
        ConfigError: On an item without ``=``, or a key that names an argument of ``alliance optimize``
            itself (``--option seed=5`` is ``--seed 5``).
    """
    options: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--option expects KEY=VALUE, got {item!r}")
        if key.replace("-", "_") in MAIN_ARGUMENTS:
            flag = "--" + key.replace("_", "-")
            raise ConfigError(f"--option {item}: {key} is an argument of alliance optimize itself, not an option of "
                              f"the method; give {flag} {text}".rstrip())
        try:
            value = json.loads(text)
        except (json.JSONDecodeError, RecursionError):
            value = text
        options[key] = value
    return options


def default_name(
    method: str, budget: int, seed: int, energy_limit: float | None, options: dict[str, Any], robust: str = ""
) -> str:
    """A run name derived from the settings, so that re-running a command resumes its run (``robust``: the
    robust problem's settings, as :func:`robust_name` writes them)."""
    parts = [method.replace(":", "-"), f"b{budget}", f"s{seed}", f"e{energy_limit:g}" if energy_limit is not None else "free"]
    if robust:
        parts.append(robust)
    parts += [f"{k}{v}" for k, v in sorted(options.items())]
    return "-".join(str(p) for p in parts)


def perturbation_word(spec: str) -> str:
    """A ``--perturb`` value as a word of a run's name: a preset's name as it is, JSON as ``p`` and 8
    hexadecimal digits of its text's digest (so that the name stays a file-name-safe word).

    Example:
        >>> perturbation_word("default"), perturbation_word('{"push": 1.5}')
        ('default', 'p5e12d2f2')
    """
    if spec.strip().startswith("{"):
        import hashlib

        return "p" + hashlib.sha256(spec.encode()).hexdigest()[:8]
    return spec


def perturbation_spec(text: str) -> str:
    """An argparse ``type`` for a ``--perturb`` value: the text as given, once it parses as a preset name or
    JSON (:meth:`alliance.walk.Perturbation.parse`), so that a bad one stops the command before anything runs.

    Example:
        >>> perturbation_spec('{"push": 1.5}')
        '{"push": 1.5}'
    """
    from alliance.walk import Perturbation

    try:
        Perturbation.parse(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def robust_name(args: argparse.Namespace) -> str:
    """The part of the default run name that says the robust settings; empty for the paper's problem."""
    if (args.episodes == 1 and args.perturb is None and args.objective == "mean" and args.fall_limit is None
            and not args.verify_episodes):
        return ""
    perturb = perturbation_word("default" if args.perturb is None else args.perturb)
    parts = [f"k{args.episodes}", perturb, args.objective + (f"{args.cvar_level:g}" if args.objective == "cvar" else "")]
    if args.fall_limit is not None:
        parts.append(f"falls{args.fall_limit:g}")
    if args.verify_episodes:
        parts.append(f"verify{args.verify_episodes}")
    if args.episode_seed:
        parts.append(f"es{args.episode_seed}")
    return "-".join(parts)


class Progress:
    """The progress display of ``alliance optimize``, an ``on_result`` callback of :func:`run_recorded`.

    On a terminal, a live tqdm bar; otherwise (a log file, a pipe) one plain line every 10 s and at the
    end. Both say: evaluations done of the budget, the best distance and its speed, how many evaluations
    were feasible, the rate of the evaluations simulated now and the time left. A resumed run starts at
    the records already served, and the rate counts only what is simulated.

    Args:
        budget: The run's budget.
        problem: The problem (to tell feasible evaluations).
        served: Indices already recorded: served on resume, not simulated now.
        stream: Where to write (default: standard error, looked up at creation).
        quiet: Show nothing.
    """

    #: Seconds between two plain lines when the stream is not a terminal.
    PLAIN_INTERVAL = 10.0

    def __init__(self, budget: int, problem: Any, served: Any = (), stream: Any = None, quiet: bool = False) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.budget, self.problem = budget, problem
        self.served = frozenset(served)
        self.done = len(self.served)
        self.feasible = 0
        self.best: Evaluation | None = None
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = -math.inf
        self._bar = tqdm(
            total=budget,
            initial=self.done,
            file=self.stream,
            unit="eval",
            desc=self._summary(),
            dynamic_ncols=True,
            mininterval=0.5,
            smoothing=0.1,
            disable=quiet or not self.tty,
            bar_format="{n_fmt}/{total_fmt} evaluations |{bar}| {desc} [{elapsed}<{remaining}, {rate_fmt}]",
        )
        self._quiet = quiet
        self._start = time.monotonic()

    def __call__(self, index: int, point: np.ndarray, evaluation: Evaluation) -> None:
        if self.problem.feasible(evaluation):
            self.feasible += 1
            if self.best is None or evaluation.objective < self.best.objective:
                self.best = evaluation
        if index in self.served:  # counted from the start
            return
        self.done += 1
        self._bar.set_description_str(self._summary(), refresh=False)
        self._bar.update(1)
        if not self.tty and not self._quiet:
            now = time.monotonic()
            if now - self._last >= self.PLAIN_INTERVAL or self.done == self.budget:
                self._last = now
                self.stream.write(self._plain_line() + "\n")
                self.stream.flush()

    def _summary(self) -> str:
        if self.best is None:
            return f"no feasible gait yet | {self.feasible} feasible"
        speed = self.best.info.get("speed")
        best = f"best {self.best.objective:.2f} m" + (f" ({speed:.3f} m/s)" if speed is not None else "")
        return f"{best} | {self.feasible} feasible"

    def _plain_line(self) -> str:
        return tqdm.format_meter(
            n=self.done,
            total=self.budget,
            elapsed=time.monotonic() - self._start,
            initial=len(self.served),
            unit="eval",
            bar_format="{n_fmt}/{total_fmt} evaluations | " + self._summary() + " | {rate_fmt} | {remaining} left",
        )

    def close(self) -> None:
        """End the display (the bar's last state stays on the terminal)."""
        self._bar.close()


def is_our_output(path: Path) -> bool:
    """Whether an existing file is a parameters file written by ``alliance optimize`` (so may be replaced)."""
    try:
        if path.stat().st_size > 1 << 20:
            return False
        content = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return False
    return isinstance(content, dict) and {"run", "method", "params", "distance"} <= content.keys()


def check_output(output: str, db: str, name: str, derived: bool) -> Path:
    """Check, before the run, that the best parameters can be written to ``output`` without destroying anything.

    Args:
        output: The file.
        db: The records file, which it must not be.
        name: The run's name.
        derived: Whether ``output`` was derived from the name (no ``--output``).

    Returns:
        The path.

    Raises:
        ConfigError: If it is the records file (or one of SQLite's files beside it), an existing file that
            is not a previous output of ``alliance optimize``, or a path that cannot be written.
    """
    if derived and ("/" in name or os.sep in name or ".." in name or "\x00" in name):
        raise ConfigError(
            f"--name {name!r}: the default output file best-<name>.json cannot be made of a name with '/' or '..'; "
            "give another --name or an --output file"
        )
    path = check_output_file(output, "--output" if not derived else "the output file (best-<name>.json)")
    records = Path(db).resolve()
    target = path.resolve()
    if target in {records, *(records.with_name(records.name + s) for s in ("-wal", "-shm", "-journal"))}:
        raise ConfigError(f"--output {output} is the records file {db}: writing it would destroy the records; "
                          "give another --output")
    if path.exists() and not is_our_output(path):
        raise ConfigError(
            f"--output {output} exists and is not a parameters file written by alliance optimize; it was left "
            "untouched. Remove it yourself or give another --output"
        )
    return path


def write_output(path: Path, text: str) -> None:
    """Write a file whole or not at all (a temporary file beside it, then renamed over it)."""
    handle = None
    try:
        fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        handle = temporary
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text)
        os.replace(temporary, path)
        handle = None
    except OSError as exc:
        reason = "file too large for the file-size limit (ulimit -f)" if exc.errno == 27 else exc.strerror or str(exc)
        raise OutputError(f"cannot write {path}: {reason}; the run is recorded, so the same command writes it "
                          "again without simulating anything") from exc
    finally:
        if handle is not None:
            try:
                os.unlink(handle)
            except OSError:
                pass


def ignore_file_size_signal() -> None:
    """Let a write past the file-size limit (``ulimit -f``) fail with an error instead of killing the process.

    The default action of SIGXFSZ ends the process on the spot; ignored, the write raises ``EFBIG``, which
    the records and the output turn into a message. Only the main thread can set it.
    """
    if hasattr(signal, "SIGXFSZ"):
        try:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        except ValueError:  # not the main thread
            pass


def check_not_running(storage: SQLiteStorage, name: str) -> None:
    """Refuse, before any worker starts, a run that another live process is running."""
    info = storage.get_run(name)
    if info is not None and info.status == RUNNING and info.holder:
        raise StorageError(
            f"run {name!r} in {storage.path} is being run by another process ({info.holder}); nothing was changed. "
            "Wait for it to end or stop it, or start a new run under another --name"
        )


def run_optimize(args: argparse.Namespace) -> int:
    """Carry out ``alliance optimize``."""
    from alliance.walk import PARAMETER_NAMES, WalkTask

    ignore_file_size_signal()
    check_budget(args.budget, "--budget")
    if args.energy_limit is not None:
        check_limit(args.energy_limit, "--energy-limit", "joules")
    if args.name is not None:
        check_new_name(args.name)
    options = parse_options(args.option)
    named = dict(options)  # what the default run name lists: the options given, a start by its word
    start_word = ""
    if args.start_from is not None:
        if args.method not in WARM_START_METHODS:
            raise ConfigError(f"--start-from needs a method that takes a starting point "
                              f"({', '.join(WARM_START_METHODS)}); got --method {args.method}")
        if "x0" in options:
            raise ConfigError("give the starting point once: --start-from or --option x0=[...], not both")
        from alliance.walk.cli import gait_from

        options["x0"], start_word = gait_from(args.start_from)
    gains = given_gains(args)
    problem = WalkTask(**gains).problem(
        energy_limit=args.energy_limit,
        episodes=args.episodes,
        perturbation=args.perturb,
        seed=args.episode_seed,
        objective=args.objective,
        cvar_level=args.cvar_level,
        fall_limit=args.fall_limit,
        verify_episodes=args.verify_episodes,
    )
    check_eval_timeout(args.eval_timeout)
    plan = RunPlan(problem, args.method, args.budget, args.seed, options)  # unknown method/option: fail now
    robust = robust_name(args)
    settings = "-".join(filter(None, [robust, f"from{start_word}" if start_word else "",
                                      *(f"{RUN_NAME_WORDS[key]}{gain:g}" for key, gain in gains.items() if gain)]))
    name = args.name or default_name(args.method, args.budget, args.seed, args.energy_limit, named, settings)
    check_new_name(name)
    output = check_output(args.output or f"best-{name}.json", args.db, name, derived=args.output is None)
    # An existing file is checked (read-only) before any worker starts; a new one is only created once the
    # executor is up, so that a Dask address that does not answer leaves no file behind.
    storage = None if check_records_path(args.db) else SQLiteStorage(args.db)
    try:
        if storage is not None:
            check_not_running(storage, name)
            if storage.get_run(name) is not None:
                storage.evaluations(name)  # a damaged run is refused now, before any worker starts
        with make_executor(workers=args.workers, dask=args.dask, eval_timeout=args.eval_timeout) as executor:
            if storage is None:
                storage = SQLiteStorage(args.db)
            served = storage.completed(name).keys() if storage.get_run(name) is not None else ()
            if not args.quiet:
                print(f"run {name!r} in {args.db}: {args.method}, budget {args.budget}, seed {args.seed}, "
                      f"{'energy limit %g J' % args.energy_limit if args.energy_limit else 'no energy limit'}"
                      f"{'; ' + problem_summary(args) if robust else ''}"
                      f"{''.join('; ' + words for words in reflex_words(gains))}; "
                      f"{executor.description}", file=sys.stderr)
            progress = Progress(args.budget, problem, served=served, quiet=args.quiet)
            try:
                outcome = plan.run(storage, name, executor=executor, on_result=progress)
            except KeyboardInterrupt:
                progress.close()
                done = len(storage.completed(name))
                print(f"\ninterrupted: {done} evaluations are recorded in {args.db}; "
                      "run the same command again to resume", file=sys.stderr)
                return 130
            progress.close()
    finally:
        if storage is not None:
            storage.close()
    result = outcome.result
    info = result.info
    record = {
        "run": name,
        "method": args.method,
        "seed": args.seed,
        "budget": args.budget,
        "energy_limit": args.energy_limit,
        "params": dict(zip(PARAMETER_NAMES, (float(v) for v in result.x))),
        "distance": float(result.objective),
        "energy": float(result.resources[0]) if result.resources else None,
        "feasible": result.feasible,
        "evaluations": result.evaluations,
        **{k: info[k] for k in ("speed", "energy", "fell", "fall_time") if k in info},
    }
    record.update((key, gain) for key, gain in gains.items() if gain)
    if robust:
        record.update(
            episodes=args.episodes, perturbation=args.perturb or "default", objective=args.objective,
            fall_limit=args.fall_limit, episode_seed=args.episode_seed, fall_share=info.get("fall_share"),
            verify_episodes=args.verify_episodes, scored_on=len(info.get("episodes", ())) or None,
        )
    write_output(output, dumps(record, "the best parameters", indent=2, sort_keys=False) + "\n")
    print(f"{'resumed' if outcome.resumed else 'finished'} run {name!r}: {result.evaluations} evaluations "
          f"({outcome.simulated} simulated now, {outcome.replayed} from the records"
          + (f", {outcome.copied} copies of points asked again" if outcome.copied else "") + ")")
    distance = record["distance"]
    print((f"best distance {distance:.3f} m" if math.isfinite(distance) else "no evaluation succeeded")
          + ("" if record["feasible"] or not math.isfinite(distance) else f" (infeasible: over {over_what(problem, result)})")
          + (f", {'mean ' if robust else ''}speed {record['speed']:.3f} m/s" if "speed" in record else "")
          + (f", {'mean ' if robust else ''}energy {record['energy']:.0f} J" if record.get("energy") is not None else "")
          + (f", fell in {round(record['fall_share'] * record['scored_on'])} of {record['scored_on']} episodes"
             if robust and record.get("fall_share") is not None
             else f", fell at {record['fall_time']:.1f} s" if record.get("fell")
             else ", did not fall" if math.isfinite(distance) else ""))
    print("parameters: " + ", ".join(f"{k}={v:.4g}" for k, v in record["params"].items()))
    print(f"wrote {output} (alliance walk --params-file {output})")
    return 0


def problem_summary(args: argparse.Namespace) -> str:
    """The robust settings, for the first line of ``alliance optimize``."""
    objective = f"cvar at {args.cvar_level:g}" if args.objective == "cvar" else args.objective
    falls = f", fall limit {args.fall_limit:g}" if args.fall_limit is not None else ""
    if args.verify_episodes:
        falls += f", {args.verify_episodes} more within the limits"
    return f"{args.episodes} episodes per candidate ({args.perturb or 'default'} perturbation, {objective}{falls})"


def over_what(problem: Any, result: Any) -> str:
    """Which limits an infeasible result is over, in words (a robust problem's fall limit is its last resource)."""
    names = ["the energy limit"] * problem.n_resources
    if getattr(problem.function, "fall_limit", None) is not None:
        names[-1] = "the fall limit"
    over = [n for n, used, limit in zip(names, result.resources, problem.resource_limits) if used > limit]
    return " and ".join(over) or "a limit"


_EXPERIMENT_PREFIX = "experiment:"


def clean(value: Any) -> str:
    """Text from a records file, safe to print: every control character (escape sequences) shown as ``?``."""
    return "".join(c if c.isprintable() else "?" for c in str(value))


def run_runs(args: argparse.Namespace) -> int:
    """Carry out ``alliance runs``.

    Every run's records are read (and so checked: a damaged file is refused, naming the run and the row).
    Experiment records (``experiment:NAME``, which hold an experiment's settings, not evaluations) are listed
    apart, under the runs.
    """
    if not str(args.db).strip():
        raise ConfigError("--db is empty; give the records file, e.g. --db alliance-runs.sqlite")
    if not os.path.lexists(args.db):
        raise ConfigError(f"no records file at {args.db} (run `alliance optimize` first, or give --db)")
    check_records_path(args.db)  # a FIFO, a device, a path SQLite would read as a URI: refused, untouched
    with SQLiteStorage(args.db) as storage:
        if args.name is None:
            everything = storage.runs()
            for info in everything:
                storage.evaluations(info.name)  # checks every row
            experiments = [i for i in everything if i.name.startswith(_EXPERIMENT_PREFIX)
                           and i.settings.get("kind") == "experiment"]
            runs = [i for i in everything if i not in experiments]
            if not everything:
                print(f"no runs in {clean(args.db)}")
                return 0
            if runs:
                width = max(4, *(len(clean(info.name)) for info in runs))  # the name column fits the longest name
                print(f"{'name':{width}} {'method':16} {'seed':>4} {'evals':>11} {'status':11} {'best':>9}")
                for info in runs:
                    s = info.settings
                    best = (info.result or {}).get("objective") if isinstance(info.result, dict) else None
                    best_text = f"{best:9.3f}" if isinstance(best, int | float) and not isinstance(best, bool) else "--"
                    print(f"{clean(info.name):{width}} {clean(s.get('method', '?')):16} {clean(s.get('seed', '?')):>4} "
                          f"{info.n_evaluations:>5}/{clean(s.get('budget', '?')):<5} {info.status:11} {best_text}")
            if experiments:
                print(("\n" if runs else "") + "experiments (their runs are listed above):")
                for info in experiments:
                    s = info.settings
                    arms, seeds = s.get("arms"), s.get("seeds")
                    size = (f"{len(arms)} arms x {len(seeds)} seeds" if isinstance(arms, list) and isinstance(seeds, list)
                            else "")
                    print(f"  {clean(info.name[len(_EXPERIMENT_PREFIX):])}: {info.status}" + (f", {size}" if size else ""))
            return 0
        info = storage.get_run(args.name)
        if info is None:
            names = ", ".join(clean(r.name) for r in storage.runs()) or "none"
            raise ConfigError(f"no run named {clean(args.name)!r} in {args.db} (runs: {names})")
        records = storage.evaluations(args.name)
        budget = info.settings.get("budget", "?")
        print(f"run {clean(info.name)!r}: {info.status}, {len(records)}/{clean(budget)} evaluations, "
              f"{sum(r.failed for r in records)} failed" + (f", run by {clean(info.holder)}" if info.holder else ""))
        print("settings: " + json.dumps(info.settings, indent=2))
        if info.result:
            print("best: " + json.dumps(info.result, indent=2))
        return 0
