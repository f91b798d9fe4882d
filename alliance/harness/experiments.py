"""The paper's experiments as data, and the driver that runs an experiment's runs side by side.

An :class:`Experiment` is a named, versioned description: the scenario (the paper's, with its episode
duration), the budget of episodes per run, the seeds, the *arms* (an :class:`Arm` is a label, a method
of :func:`alliance.minimize` and its options) and whether the energy budget applies. Two are shipped
(:data:`EXPERIMENTS`):

- ``paper-unconstrained``: the paper's figure 3, without an energy limit;
- ``paper-constrained``: its figure 4, with the energy limit chosen from the records of
  ``paper-unconstrained`` by :class:`EnergyRule` (or given in joules).

Both have a budget of 3,000 episodes per run, seeds 0-9 and five arms: ``alliance`` (the paper's AA:
N = 10 tribes, 5% shrink), ``ga`` (the paper's GA, every one of its 60 individuals evaluated in every
generation, as the paper counts: ``reevaluate=True``), ``cma``, ``random`` (the floor) and
``alliance-adaptive``.

:func:`run_experiment` runs every run (one per arm and seed, named ``EXPERIMENT/ARM/sSEED``) through
:func:`alliance.harness.runner.run_recorded` into one storage, several runs at once over one executor:
an AA run evaluates about one episode at a time, so runs side by side are what keeps the workers busy.
Each run is exactly reproducible on its own (its optimizer is replayed from its seed and its results
are taken in the order it asked for them), so the records are the same whatever the number of workers
or of runs at once, and an interrupted experiment resumes to exactly the records of an uninterrupted one.

The experiment's settings are stored with its runs, as a record named ``experiment:NAME`` (its settings
have ``"kind": "experiment"``); running it again with other settings under that name is refused before
anything is written, as for a run.

The energy rule (:class:`EnergyRule`, the paper's way: "after analyzing the solutions found in the first
set of experiments ... to give a sufficient limitation without constraining the solution space too
much"): with ``E_best`` the energies of the best gaits of every run of the unconstrained experiment and
``E_ref`` the energy of the reference gait in the same scenario, the limit is

    L = round_2(max(fraction · median(E_best), margin · E_ref))      (fraction 0.8, margin 1.05)

rounded to 2 significant digits: it binds for the typical fast gait and leaves the reference gait
feasible.

Example:
    >>> from alliance.harness import InMemoryStorage
    >>> tiny = PAPER_UNCONSTRAINED.changed(budget=4, seeds=(0,), only=("random",), duration=0.2)
    >>> outcome = run_experiment(tiny, InMemoryStorage())
    >>> outcome.runs, outcome.simulated
    (1, 4)
"""

from __future__ import annotations

import json
import math
import statistics
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from alliance.errors import ConfigError, StorageError
from alliance.harness.runner import run_recorded
from alliance.harness.storage import FINISHED, INTERRUPTED, RUNNING, Record, RunInfo, Storage
from alliance.optim._json import loads_bounded
from alliance.optim.minimize import make_optimizer
from alliance.optim.problem import Evaluation

__all__ = [
    "EXPERIMENTS",
    "EXPERIMENT_VERSION",
    "PAPER_CONSTRAINED",
    "PAPER_UNCONSTRAINED",
    "Arm",
    "EnergyRule",
    "Experiment",
    "ExperimentOutcome",
    "best_record",
    "choose_energy_limit",
    "experiment_record_name",
    "get_experiment",
    "load_experiment",
    "parse_arm",
    "parse_seeds",
    "run_experiment",
    "stored_experiments",
]

#: Version of what defines an experiment's runs (bump it when the meaning of a setting changes).
EXPERIMENT_VERSION = 1
_PREFIX = "experiment:"


@dataclass(frozen=True)
class Arm:
    """One optimizer of an experiment: a label, a method of :func:`alliance.minimize` and its options.

    Attributes:
        name: The arm's label (a word: letters, digits, ``-``, ``_``, ``.``).
        method: Any method of :func:`alliance.minimize`.
        options: The method's options (JSON values, since they are stored).
    """

    name: str
    method: str
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or not all(c.isalnum() or c in "-_." for c in self.name):
            raise ConfigError(f"an arm's name must be a word of letters, digits, '-', '_' or '.', got {self.name!r}")
        try:
            canonical = json.loads(json.dumps(dict(self.options), sort_keys=True))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"arm {self.name!r}: options must be JSON values: {exc}") from exc
        object.__setattr__(self, "options", canonical)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "method": self.method, "options": dict(self.options)}


def _round_sig(value: float, digits: int) -> float:
    return float(f"{value:.{digits}g}")


@dataclass(frozen=True)
class EnergyRule:
    """How ``--energy-limit auto`` chooses the limit from the unconstrained records (module docstring).

    Attributes:
        fraction: Share of the median energy of the runs' best gaits.
        margin: Factor over the reference gait's energy that the limit keeps at least.
        digits: Significant digits the limit is rounded to.
    """

    fraction: float = 0.8
    margin: float = 1.05
    digits: int = 2

    def describe(self) -> str:
        return (
            f"limit = max({self.fraction:g} x median energy of the unconstrained runs' best gaits, "
            f"{self.margin:g} x the reference gait's energy), rounded to {self.digits} significant digits"
        )

    def apply(self, best_energies: Sequence[float], reference_energy: float) -> tuple[float, dict[str, Any]]:
        """The limit and what it was chosen from (JSON data, kept in the records)."""
        median = float(statistics.median(best_energies))
        limit = _round_sig(max(self.fraction * median, self.margin * reference_energy), self.digits)
        binds = sum(e > limit for e in best_energies)
        return limit, {
            "rule": self.describe(),
            "best_energies": [float(e) for e in best_energies],
            "median_best_energy": median,
            "reference_energy": float(reference_energy),
            "limit": limit,
            "binds_for": f"{binds} of {len(best_energies)} best gaits",
        }


@dataclass(frozen=True)
class Experiment:
    """A named, versioned experiment: scenario, budget, seeds, arms, energy limit.

    Attributes:
        name: Its name (the records' run names start with it).
        description: One line.
        budget: Episodes per run.
        seeds: The optimizers' seeds; one run per arm and seed.
        arms: The optimizers.
        constrained: Whether the energy limit applies (given in joules or chosen by ``energy_rule``).
        energy_from: The unconstrained experiment whose records ``--energy-limit auto`` reads.
        duration: Simulated seconds per episode (the paper's 20; shorter for tests).
        energy_rule: The rule of ``--energy-limit auto``.
    """

    name: str
    description: str
    budget: int = 3000
    seeds: tuple[int, ...] = tuple(range(10))
    arms: tuple[Arm, ...] = ()
    constrained: bool = False
    energy_from: str | None = None
    duration: float = 20.0
    energy_rule: EnergyRule = EnergyRule()

    def __post_init__(self) -> None:
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < 1:
            raise ConfigError(f"an experiment's budget must be a positive number of episodes, got {self.budget!r}")
        seeds = tuple(self.seeds)
        if not seeds or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds):
            raise ConfigError(f"seeds must be one or more integers >= 0, got {list(seeds)!r}")
        if len(set(seeds)) != len(seeds):
            raise ConfigError(f"seeds must differ from each other, got {list(seeds)!r}")
        if not self.arms:
            raise ConfigError(f"experiment {self.name!r} has no arms")
        names = [a.name for a in self.arms]
        if len(set(names)) != len(names):
            raise ConfigError(f"arm names must differ from each other, got {names}")
        object.__setattr__(self, "seeds", seeds)
        object.__setattr__(self, "arms", tuple(self.arms))

    # -- what it is ----------------------------------------------------------------------------------
    def task(self) -> Any:
        """The walking task of every episode (the paper's scenario, at this duration)."""
        from alliance.walk import WalkTask

        return WalkTask(duration=self.duration)

    def problem(self, energy_limit: float | None = None) -> Any:
        """The walking problem of the runs."""
        return self.task().problem(energy_limit=energy_limit)

    def run_name(self, arm: Arm | str, seed: int) -> str:
        """The name of the run of ``arm`` and ``seed`` in the records."""
        return f"{self.name}/{arm if isinstance(arm, str) else arm.name}/s{seed}"

    def arm(self, name: str) -> Arm:
        for arm in self.arms:
            if arm.name == name:
                return arm
        raise ConfigError(
            f"experiment {self.name!r} has no arm {name!r} (arms: {', '.join(a.name for a in self.arms)})"
        )

    def jobs(self) -> list[tuple[Arm, int]]:
        """Every run, seed by seed (so that every arm advances together)."""
        return [(arm, seed) for seed in self.seeds for arm in self.arms]

    def settings(self, energy_limit: float | None) -> dict[str, Any]:
        """What defines the experiment's records, as stored (``run``'s listing reads method, seed, budget)."""
        problem = self.problem(energy_limit)
        return {
            "kind": "experiment",
            "experiment_version": EXPERIMENT_VERSION,
            "name": self.name,
            "description": self.description,
            "method": "experiment",
            "seed": self.seeds[0],
            "budget": self.budget,
            "seeds": list(self.seeds),
            "arms": [a.to_dict() for a in self.arms],
            "constrained": self.constrained,
            "energy_limit": energy_limit,
            "energy_from": self.energy_from,
            "scenario": {"duration": self.duration},
            "problem": {"name": problem.name, "version": problem.version},
        }

    # -- variations ----------------------------------------------------------------------------------
    def changed(
        self,
        *,
        name: str | None = None,
        budget: int | None = None,
        seeds: Sequence[int] | None = None,
        arms: Iterable[Arm] = (),
        only: Sequence[str] | None = None,
        duration: float | None = None,
        energy_from: str | None = None,
    ) -> Experiment:
        """A copy with other settings: ``arms`` are added (an arm of an existing name replaces it), ``only``
        keeps those arms (after adding), in their order.

        Raises:
            ConfigError: On an unknown arm in ``only`` or a bad setting.
        """
        current = {a.name: a for a in self.arms}
        for arm in arms:
            current[arm.name] = arm
        if only is not None:
            missing = [n for n in only if n not in current]
            if missing:
                raise ConfigError(f"experiment {self.name!r} has no arm {missing[0]!r} (arms: {', '.join(current)})")
            current = {n: current[n] for n in only}
        if duration is not None:
            from alliance.walk import WalkTask

            WalkTask(duration=duration)  # validates: a whole number of control steps
        return replace(
            self,
            name=self.name if name is None else name,
            budget=self.budget if budget is None else budget,
            seeds=self.seeds if seeds is None else tuple(seeds),
            arms=tuple(current.values()),
            duration=self.duration if duration is None else float(duration),
            energy_from=self.energy_from if energy_from is None else energy_from,
        )

    def check(self, energy_limit: float | None = None) -> None:
        """Build every arm's optimizer once, so that a bad method or option fails before anything is written."""
        problem = self.problem(energy_limit if self.constrained else None)
        for arm in self.arms:
            try:
                make_optimizer(problem, arm.method, self.budget, self.seeds[0], **dict(arm.options))
            except ConfigError as exc:
                raise ConfigError(f"arm {arm.name!r}: {exc}") from None


_PAPER_ARMS = (
    Arm("alliance", "alliance", {}),  # the paper's AA: the defaults are its settings (N = 10, 5% shrink)
    Arm("ga", "ga", {"reevaluate": True}),  # every one of the 60 individuals evaluated each generation
    Arm("cma", "cma", {}),
    Arm("random", "random", {}),
    Arm("alliance-adaptive", "alliance-adaptive", {}),
)

#: The paper's figure 3: no energy limit.
PAPER_UNCONSTRAINED = Experiment(
    "paper-unconstrained",
    "the paper's section 5, first set: walk from A to B, no energy limit (figure 3)",
    arms=_PAPER_ARMS,
)
#: The paper's figure 4: the energy limit chosen from the unconstrained records.
PAPER_CONSTRAINED = Experiment(
    "paper-constrained",
    "the paper's section 5, second set: walk from A to B within an energy limit (figure 4)",
    arms=_PAPER_ARMS,
    constrained=True,
    energy_from="paper-unconstrained",
)
#: The shipped experiments by name.
EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (PAPER_UNCONSTRAINED, PAPER_CONSTRAINED)}


def get_experiment(name: str) -> Experiment:
    """The shipped experiment called ``name``.

    Raises:
        ConfigError: If there is none (the message lists them).
    """
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise ConfigError(f"unknown experiment {name!r}; known experiments: {', '.join(EXPERIMENTS)}") from None


def parse_arm(text: str) -> Arm:
    """Parse ``NAME=METHOD[,key=value...]`` (values read as JSON when they parse, else kept as text).

    Example:
        >>> parse_arm("ga-lazy=ga,reevaluate=false,population=40")
        Arm(name='ga-lazy', method='ga', options={'population': 40, 'reevaluate': False})
    """
    name, sep, rest = text.partition("=")
    if not sep or not name.strip() or not rest.strip():
        raise ConfigError(f"--arm expects NAME=METHOD[,key=value...], got {text!r}")
    method, *items = rest.split(",")
    options: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--arm {text!r}: options are key=value, got {item!r}")
        try:
            options[key.strip()] = loads_bounded(value, f"--arm {name.strip()}: {key.strip()}")
        except json.JSONDecodeError:
            options[key.strip()] = value
    return Arm(name.strip(), method.strip(), options)


#: The most seeds (runs per arm) an experiment takes, and the largest seed.
MAX_SEEDS = 10_000
MAX_SEED = 2**63 - 1


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"4"``: seeds 0-3; ``"3-6"``: seeds 3, 4, 5, 6; ``"0,2,5"``: those; at most :data:`MAX_SEEDS` of them,
    each at most :data:`MAX_SEED`, checked before any is made.

    Example:
        >>> parse_seeds("2"), parse_seeds("3-5"), parse_seeds("0,7")
        ((0, 1), (3, 4, 5), (0, 7))
    """

    def number(word: str) -> int:
        if len(word.strip().lstrip("+-")) > 19:
            raise ValueError
        return int(word)

    count = 0
    try:
        if not text.strip():
            raise ValueError
        if "," in text:
            count = text.count(",") + 1
            seeds = () if count > MAX_SEEDS else tuple(number(s) for s in text.split(","))
        elif "-" in text.strip("-"):
            lo, hi = (number(s) for s in text.split("-"))
            if hi < lo:
                raise ValueError
            count = hi - lo + 1
            seeds = () if count > MAX_SEEDS else tuple(range(lo, hi + 1))
        else:
            count = number(text)
            if count < 1:
                raise ValueError
            seeds = () if count > MAX_SEEDS else tuple(range(count))
    except ValueError:
        raise ConfigError(
            f"--seeds expects a count (4), a range (3-6) or a list (0,2,5) of seeds in [0, {MAX_SEED}], "
            f"got {text[:60]!r}"
        ) from None
    if count > MAX_SEEDS:  # checked before a tuple of them is made
        raise ConfigError(f"--seeds {text[:40]!r}: {count:,} seeds; at most {MAX_SEEDS:,} (runs per arm)")
    if any(s > MAX_SEED for s in seeds):
        raise ConfigError(f"--seeds expects seeds in [0, {MAX_SEED}], got {text[:60]!r}")
    if any(s < 0 for s in seeds):
        raise ConfigError(f"--seeds expects seeds >= 0, got {text!r}")
    return seeds


# -- the records of an experiment -------------------------------------------------------------------


def experiment_record_name(name: str) -> str:
    """The name of the record that holds experiment ``name``'s settings."""
    return _PREFIX + name


def stored_experiments(storage: Storage) -> list[RunInfo]:
    """The experiment records of a storage, in the order they were created."""
    return [
        info for info in storage.runs() if info.name.startswith(_PREFIX) and info.settings.get("kind") == "experiment"
    ]


def load_experiment(info: RunInfo) -> Experiment:
    """The :class:`Experiment` an experiment record describes."""
    s = info.settings
    return Experiment(
        s["name"],
        s.get("description", ""),
        budget=int(s["budget"]),
        seeds=tuple(s["seeds"]),
        arms=tuple(Arm(a["name"], a["method"], a["options"]) for a in s["arms"]),
        constrained=bool(s["constrained"]),
        energy_from=s.get("energy_from"),
        duration=float(s["scenario"]["duration"]),
    )


def best_record(records: Sequence[Record], limits: Sequence[float] = ()) -> Record | None:
    """The first record with the smallest objective among the feasible ones (None if none is)."""
    best: Record | None = None
    for rec in records:
        if rec.failed or any(u > L for u, L in zip(rec.resources, limits)):
            continue
        if best is None or rec.objective < best.objective:
            best = rec
    return best


def choose_energy_limit(
    storage: Storage, experiment: Experiment, where: str = "the records"
) -> tuple[float, dict[str, Any]]:
    """Apply ``experiment.energy_rule`` to the finished records of ``experiment.energy_from``.

    Returns:
        The limit in joules and what it was chosen from (the rule, the energies read, the source).

    Raises:
        ConfigError: If the unconstrained experiment is not in the records, not finished, or constrained.
    """
    source = experiment.energy_from
    if source is None:
        raise ConfigError(
            f"experiment {experiment.name!r} names no unconstrained experiment to choose its energy limit from"
        )
    info = storage.get_run(experiment_record_name(source))
    if info is None:
        raise ConfigError(
            f"--energy-limit auto reads the records of {source!r}, and {where} has none: "
            f"run `alliance experiment {source}` first (same --db, budget and seeds), or give --energy-limit J"
        )
    unconstrained = load_experiment(info)
    if unconstrained.constrained or source == experiment.name:
        raise ConfigError(
            f"--energy-from {source}: {source!r} is a constrained experiment; the energy limit is chosen from the "
            "runs of an unconstrained one, such as paper-unconstrained"
        )
    if unconstrained.duration != experiment.duration:
        raise ConfigError(
            f"--energy-limit auto: {source!r} in {where} has episodes of {unconstrained.duration:g} s and "
            f"{experiment.name!r} asks for {experiment.duration:g} s; run both with the same --duration"
        )
    energies: list[float] = []
    missing: list[str] = []
    for arm, seed in unconstrained.jobs():
        name = unconstrained.run_name(arm, seed)
        run = storage.get_run(name)
        if run is None or run.status != FINISHED:
            missing.append(name)
            continue
        best = best_record(storage.evaluations(name))
        if best is not None and "energy" in best.info:
            energies.append(float(best.info["energy"]))
    if missing:
        raise ConfigError(
            f"--energy-limit auto needs the finished experiment {source!r}; {len(missing)} of "
            f"{len(unconstrained.jobs())} runs are not finished in {where} (first: {missing[0]}): "
            f"run `alliance experiment {source}` to finish it, or give --energy-limit J"
        )
    if not energies:
        raise ConfigError(f"--energy-limit auto: no run of {source!r} has a successful episode to read an energy from")
    from alliance.walk import REFERENCE_GAIT

    reference = unconstrained.task().run(REFERENCE_GAIT).energy
    limit, choice = experiment.energy_rule.apply(energies, reference)
    choice["source"] = source
    return limit, choice


# -- running ---------------------------------------------------------------------------------------


class _Stopped(BaseException):
    """Raised in a run's thread once the experiment is stopping: nothing more is recorded."""


class _GuardedStorage(Storage):
    """The experiment's storage as its runs' threads see it: once :meth:`stop` is called, recording raises.

    A stopping experiment shuts its executor down; a run whose evaluation is cancelled then must not
    record anything (not even a failure), so that the records stay those of an uninterrupted run.
    """

    def __init__(self, inner: Storage) -> None:
        self.inner = inner
        self.stopping = threading.Event()

    def stop(self) -> None:
        self.stopping.set()

    def open_run(self, name: str, settings: Mapping[str, Any]) -> RunInfo:
        if self.stopping.is_set():
            raise _Stopped()
        return self.inner.open_run(name, settings)

    def record(self, run_name: str, index: int, point: Any, evaluation: Evaluation, worker: str = "") -> Record:
        if self.stopping.is_set():
            raise _Stopped()
        return self.inner.record(run_name, index, point, evaluation, worker)

    def evaluations(self, run_name: str) -> list[Record]:
        return self.inner.evaluations(run_name)

    def completed(self, run_name: str) -> dict[int, Record]:
        return self.inner.completed(run_name)

    def set_status(self, run_name: str, status: str, result: Any = None) -> RunInfo:
        if self.stopping.is_set() and status == FINISHED:
            raise _Stopped()
        try:
            return self.inner.set_status(run_name, status, result)
        except StorageError:
            if self.stopping.is_set():  # closed meanwhile: the run stays resumable as it is
                raise _Stopped() from None
            raise

    def get_run(self, name: str) -> RunInfo | None:
        return self.inner.get_run(name)

    def runs(self) -> list[RunInfo]:
        return self.inner.runs()


@dataclass(frozen=True)
class ExperimentOutcome:
    """What :func:`run_experiment` did.

    Attributes:
        name: The experiment.
        runs: Its runs (all finished now).
        simulated: Episodes simulated in this call.
        replayed: Episodes served from the records in this call (runs that were interrupted).
        energy_limit: The energy limit, J (None unconstrained).
        energy_choice: What ``--energy-limit auto`` chose it from, now or when the experiment began (None
            when given or unconstrained).
        seconds: Wall time of this call, s.
        copied: Episodes of a point asked again in its run, copied from its first episode (the walking
            task is deterministic) instead of simulated, in this call.
    """

    name: str
    runs: int
    simulated: int
    replayed: int
    energy_limit: float | None
    energy_choice: dict[str, Any] | None
    seconds: float
    copied: int = 0


#: ``(run name, arm, index, evaluation, feasible, served from the records)``, after each evaluation.
ProgressHook = Callable[[str, Arm, int, Evaluation, bool, bool], None]


def run_experiment(
    experiment: Experiment,
    storage: Storage,
    executor: Any = None,
    *,
    energy_limit: float | str | None = None,
    concurrent: int | None = None,
    progress: Any = None,
    where: str = "the records",
    problem: Any = None,
) -> ExperimentOutcome:
    """Run (or resume) every run of an experiment into one storage, several at once over one executor.

    Args:
        experiment: The experiment.
        storage: Where the records go (the experiment's settings too).
        executor: Anything with ``submit`` (shared by every run); None evaluates in this process, one run
            at a time.
        energy_limit: For a constrained experiment: joules, or ``"auto"`` (:func:`choose_energy_limit`);
            None takes the stored limit when the experiment is in the records, else ``"auto"``.
        concurrent: Runs at once; default twice the executor's workers (one run when in this process).
        progress: An object with ``start(experiment, storage, energy_limit)``, ``hook`` (a
            :data:`ProgressHook`-like callable per evaluation), ``run_done(name, arm, info)`` and
            ``close()``; None shows nothing.
        where: How to name the storage in messages (the file's path).
        problem: Every run's problem instead of the experiment's walking task (for benchmarks of the
            driver itself; the records then are not the walking task's).

    Returns:
        The :class:`ExperimentOutcome`.

    Raises:
        ConfigError: On a bad arm, a limit for an unconstrained experiment, or ``auto`` without the
            finished unconstrained records (nothing is written).
        StorageError: If the experiment is in the records with other settings (nothing is written).
    """
    start = time.perf_counter()
    record_name = experiment_record_name(experiment.name)
    limit, choice = _energy_limit(experiment, storage, storage.get_run(record_name), energy_limit, where)
    experiment.check(limit)
    settings = experiment.settings(limit)
    storage.open_run(record_name, settings)  # refuses other settings under this name before writing anything
    if choice is not None:
        storage.set_status(record_name, RUNNING, result={"energy_limit_choice": choice})
    else:
        storage.set_status(record_name, RUNNING)
    if problem is None:
        problem = experiment.problem(limit)
    in_process = executor is None or getattr(executor, "in_process", False)
    concurrent = _concurrent_runs(executor, in_process, concurrent)
    todo: list[tuple[Arm, int]] = []
    for arm, seed in experiment.jobs():
        info = storage.get_run(experiment.run_name(arm, seed))
        if info is None or info.status != FINISHED:
            todo.append((arm, seed))
    runs = _ExperimentRuns(experiment, storage, problem, executor, in_process, progress)
    if progress is not None:
        progress.start(experiment, storage, limit)
    try:
        runs.run_all(todo, concurrent)
    except BaseException:
        storage.set_status(record_name, INTERRUPTED)
        raise
    finally:
        if progress is not None:
            progress.close()
    storage.set_status(record_name, FINISHED)
    counts = runs.counts
    return ExperimentOutcome(
        experiment.name,
        len(experiment.jobs()),
        counts["simulated"],
        counts["replayed"],
        limit,
        choice,
        time.perf_counter() - start,
        counts["copied"],
    )


def _energy_limit(
    experiment: Experiment, storage: Storage, stored: RunInfo | None, energy_limit: float | str | None, where: str
) -> tuple[float | None, dict[str, Any] | None]:
    """The energy limit of a :func:`run_experiment` call, and what ``auto`` chose it from (None if it did not).

    ``energy_limit`` as :func:`run_experiment` takes it; ``stored`` is the experiment's record, if any.

    Raises:
        ConfigError: On a limit for an unconstrained experiment, a limit that is not a positive number, or
            ``auto`` without the finished unconstrained records.
    """
    choice: dict[str, Any] | None = None
    if not experiment.constrained:
        if energy_limit is not None:
            raise ConfigError(f"experiment {experiment.name!r} is unconstrained: it takes no energy limit")
        return None, choice
    if energy_limit is None and stored is not None:  # the same command again: the stored limit
        energy_limit = stored.settings.get("energy_limit")
        choice = (stored.result or {}).get("energy_limit_choice")
    elif energy_limit is None:
        energy_limit = "auto"
    if energy_limit == "auto":
        return choose_energy_limit(storage, experiment, where)
    if energy_limit is None:  # a stored record that holds none
        raise ConfigError("--energy-limit expects auto or a number of joules, got None")
    try:
        limit = float(energy_limit)
    except (TypeError, ValueError):
        raise ConfigError(f"--energy-limit expects auto or a number of joules, got {energy_limit!r}") from None
    if not (limit > 0 and math.isfinite(limit)):
        raise ConfigError(f"--energy-limit must be a positive number of joules, got {energy_limit!r}")
    return limit, choice


def _concurrent_runs(executor: Any, in_process: bool, concurrent: int | None) -> int:
    """How many runs :func:`run_experiment` keeps going at once: ``concurrent``, by default twice the
    executor's workers (one run when evaluations run in this process).

    Raises:
        ConfigError: If ``concurrent`` is not an integer >= 1.
    """
    workers = max(1, int(getattr(executor, "workers", 1) or 1))
    if concurrent is None:
        concurrent = 1 if in_process else 2 * workers
    if isinstance(concurrent, bool) or not isinstance(concurrent, int) or concurrent < 1:
        raise ConfigError(f"concurrent runs must be an integer >= 1, got {concurrent!r}")
    return concurrent


class _ExperimentRuns:
    """The runs of one :func:`run_experiment` call: one after another in this process, or several at once, one
    thread each, over the shared executor.

    The first error of a run stops them all: from then on the storage records nothing (:class:`_GuardedStorage`),
    the executor is shut down so that the runs' threads wake up, and the error is raised in the calling thread.

    Attributes:
        counts: Episodes ``"simulated"``, ``"replayed"`` and ``"copied"`` by the runs so far.
    """

    def __init__(
        self, experiment: Experiment, storage: Storage, problem: Any, executor: Any, in_process: bool, progress: Any
    ) -> None:
        self.experiment = experiment
        self.storage = storage
        self.problem = problem
        self.executor = executor
        self.in_process = in_process
        self.progress = progress
        self.guarded = _GuardedStorage(storage)
        self.counts = {"simulated": 0, "replayed": 0, "copied": 0}
        self._lock = threading.Lock()
        self._errors: list[BaseException] = []

    def run_all(self, todo: list[tuple[Arm, int]], concurrent: int) -> None:
        """Run every ``(arm, seed)`` of ``todo``, ``concurrent`` at once.

        Raises:
            BaseException: The first error of a run (Ctrl-C in this thread included), once the others stopped.
        """
        pending = list(todo)
        running: dict[threading.Thread, tuple[Arm, int]] = {}
        try:
            if self.in_process or concurrent == 1:
                for arm, seed in pending:
                    self.run_one(arm, seed)
                pending = []
            while pending or running:
                while pending and len(running) < concurrent and not self._errors:
                    arm, seed = pending.pop(0)
                    thread = threading.Thread(
                        target=self._in_thread,
                        args=(arm, seed),
                        daemon=True,
                        name=f"run {self.experiment.run_name(arm, seed)}",
                    )
                    running[thread] = (arm, seed)
                    thread.start()
                for thread in list(running):
                    thread.join(timeout=0.2)  # short waits: Ctrl-C reaches this (the main) thread
                    if not thread.is_alive():
                        del running[thread]
                if self._errors:
                    raise self._errors[0]
        except BaseException as exc:
            self.guarded.stop()  # from now on a run records nothing, even when its evaluation is cancelled
            shutdown = getattr(self.executor, "shutdown", None)
            if running and callable(shutdown):
                # the runs' threads wake up and end; interrupted, the workers are ended, not waited for
                shutdown(wait=not isinstance(exc, KeyboardInterrupt), cancel_futures=True)
                for thread in running:
                    thread.join(timeout=10.0)
            raise

    def run_one(self, arm: Arm, seed: int) -> None:
        """Run (or resume) the run of ``arm`` and ``seed``, and count its episodes."""
        name = self.experiment.run_name(arm, seed)
        storage, problem, progress = self.storage, self.problem, self.progress
        served = frozenset(storage.completed(name)) if storage.get_run(name) is not None else frozenset()

        def on_result(index: int, point: Any, evaluation: Evaluation) -> None:
            if progress is not None:
                progress.hook(name, arm, index, evaluation, problem.feasible(evaluation), index in served)

        outcome = run_recorded(
            problem,
            arm.method,
            self.experiment.budget,
            seed,
            arm.options,
            self.guarded,
            name,
            executor=None if self.in_process else self.executor,
            on_result=on_result,
        )
        with self._lock:
            self.counts["simulated"] += outcome.simulated
            self.counts["replayed"] += outcome.replayed
            self.counts["copied"] += outcome.copied
        if progress is not None:
            progress.run_done(name, arm, outcome)

    def _in_thread(self, arm: Arm, seed: int) -> None:
        try:
            self.run_one(arm, seed)
        except _Stopped:
            pass
        except BaseException as exc:
            with self._lock:
                self._errors.append(exc)
