"""The storage interface, :class:`Storage`, whose docstring is the contract of every backend."""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from typing import Any

from alliance.errors import StorageError
from alliance.harness.storage._codec import Row, full, row_to_record, same_point, settings_diff, short
from alliance.harness.storage._records import Record, RunInfo
from alliance.optim.problem import Evaluation

__all__ = ["Storage", "not_reproducible"]


class Storage(abc.ABC):
    """Where runs and their evaluations are kept, so that a killed run loses nothing.

    Contract of every implementation (``tests/harness/storage/test_contract.py`` runs the same suite
    against each, with no per-backend skips):

    - A *run* has a unique name and *settings*: a JSON-compatible mapping (method, options, seed, budget,
      problem name and version, limits, ...). Settings are stored canonically (through JSON: tuples become
      lists, NumPy scalars become Python numbers, ``inf`` and ``NaN`` are kept), so two settings are the
      same when their canonical forms are equal.
    - :meth:`open_run` creates a run that does not exist, returns an existing run whose settings are the
      same (this is how a run resumes), and refuses, with :class:`~alliance.errors.StorageError` naming
      the keys that differ, a name that exists with other settings. A refused call changes nothing.
    - :meth:`record` writes evaluation number ``index`` (0-based, in the order the optimizer asked for
      the points) in one transaction: when it returns, the record survives the process being killed.
      Writing the same index with the same point again is a no-op that returns the stored record
      (idempotent); a *different* point at a recorded index raises
      :class:`~alliance.errors.StorageError` (:func:`not_reproducible`), because it means the run is not
      reproducible.
    - Points, objectives, resources, info, settings and results are stored as numbers and JSON, never
      pickles, through one codec (:mod:`alliance.harness.storage._codec`): ``inf`` and ``NaN``
      round-trip (tagged as ``{"$float": "inf"}`` in the JSON), and floats round-trip exactly.
    - :meth:`evaluations` lists a run's records by index; :meth:`completed` maps index to record. Every
      returned object is a fresh, frozen copy: changing it changes nothing stored.
    - :meth:`set_status` marks a run ``"running"``, ``"finished"`` or ``"interrupted"`` and optionally
      stores its result (JSON-compatible, for example the best point and its evaluation).
    - A run is *held* by the storage that created it or last set it ``"running"``, until it sets another
      status or is closed; :attr:`RunInfo.holder` names the holder (``"host:pid"``), empty when nobody
      holds it. A run whose status is ``"running"`` but that nobody holds (its process died) reads as
      ``"interrupted"``. Where several processes share the records (SQLite), another process cannot
      change the status of a held run: :meth:`set_status` raises :class:`~alliance.errors.StorageError`.
    - Whatever is read back was checked: a stored row that this package never writes (a damaged or
      forged file) raises :class:`~alliance.errors.StorageError` naming the run and the row; it is never
      returned as a record.
    - A storage is used by one process, the one that drives the optimizer (workers never touch it);
      calls from several threads of that process are serialized: each call happens as if alone.

    A storage is a context manager: ``with SQLiteStorage(path) as storage: ...`` closes it at the end.

    Example:
        >>> from alliance import Evaluation
        >>> from alliance.harness import InMemoryStorage
        >>> storage = InMemoryStorage()
        >>> run = storage.open_run("demo", {"method": "aa", "seed": 1})
        >>> record = storage.record("demo", 0, [0.5, 0.25], Evaluation(1.5, (2.0,)))
        >>> storage.completed("demo")[0].evaluation.objective
        1.5
    """

    @abc.abstractmethod
    def open_run(self, name: str, settings: Mapping[str, Any]) -> RunInfo:
        """Create run ``name`` with ``settings``, or return it if it exists with the same settings.

        Args:
            name: Unique name of the run.
            settings: JSON-compatible settings that define the run's result.

        Returns:
            The run; ``n_evaluations`` tells whether it is new (0) or resumed.

        Raises:
            StorageError: If a run of that name exists with other settings (the message names the keys
                that differ); nothing is changed.
            ConfigError: If the name is empty or the settings are not JSON-compatible.
        """

    @abc.abstractmethod
    def record(self, run_name: str, index: int, point: Any, evaluation: Evaluation, worker: str = "") -> Record:
        """Write evaluation number ``index`` of a run, in one transaction.

        Args:
            run_name: An existing run.
            index: 0-based position of the point in the order the optimizer asked for points.
            point: The point evaluated (a sequence of numbers).
            evaluation: Its evaluation.
            worker: Who evaluated it, for example ``"host:pid"``.

        Returns:
            The stored record; if ``index`` was already recorded with the same point, the record
            stored first (nothing is written).

        Raises:
            StorageError: If the run does not exist, or ``index`` was recorded with a different point.
            ConfigError: If the index is negative or the evaluation's info is not JSON-compatible.
        """

    @abc.abstractmethod
    def evaluations(self, run_name: str) -> list[Record]:
        """Every record of a run, ordered by index.

        Args:
            run_name: An existing run.

        Returns:
            Fresh records, ordered by index.

        Raises:
            StorageError: If the run does not exist.
        """

    def completed(self, run_name: str) -> dict[int, Record]:
        """Records of a run by index.

        Args:
            run_name: An existing run.

        Returns:
            ``{index: record}``.

        Raises:
            StorageError: If the run does not exist.
        """
        return {record.index: record for record in self.evaluations(run_name)}

    @abc.abstractmethod
    def set_status(self, run_name: str, status: str, result: Any = None) -> RunInfo:
        """Set a run's status and, unless ``result`` is None, its result.

        Args:
            run_name: An existing run.
            status: ``"running"``, ``"finished"`` or ``"interrupted"``.
            result: JSON-compatible result; None keeps the stored one.

        Returns:
            The run as it is now.

        Raises:
            StorageError: If the run does not exist.
            ConfigError: If the status is not one of ``running``, ``finished``, ``interrupted``, or the
                result is not JSON-compatible.
        """

    @abc.abstractmethod
    def get_run(self, name: str) -> RunInfo | None:
        """The run called ``name``, or None if there is none."""

    @abc.abstractmethod
    def runs(self) -> list[RunInfo]:
        """Every run, in the order they were created."""

    def close(self) -> None:  # noqa: B027 - a no-op by default: the in-memory storage holds nothing
        """Release the storage's resources; it must not be used afterwards."""

    def __enter__(self) -> Storage:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _format_point(point: Sequence[float]) -> str:
    return "[" + ", ".join(f"{v:.17g}" for v in point[:6]) + (", ..." if len(point) > 6 else "") + "]"


def not_reproducible(run_name: str | None, index: int, stored: Sequence[float], asked: Sequence[float]) -> StorageError:
    """The error for a point asked at an index where another point is recorded.

    Args:
        run_name: The run.
        index: The index.
        stored: The recorded point.
        asked: The point asked now.

    Returns:
        The :class:`~alliance.errors.StorageError` to raise; its message says what to do.
    """
    return StorageError(
        f"run {run_name!r} is not reproducible: evaluation {index} was recorded at point {_format_point(stored)} "
        f"but is now asked at {_format_point(asked)}; the optimizer, its settings or the problem changed "
        "without the stored settings showing it, or the run was recorded on another machine by a method that "
        "uses NumPy's linear algebra (cma, optuna, nevergrad), whose roundings depend on the BLAS kernel the CPU "
        "gets: resume it there, or start a new run under another --name."
    )


def already_recorded(run_name: str, existing: Row, fresh: Record, limits: tuple = (None, None, None)) -> Record:
    """What :meth:`Storage.record` returns for an index recorded already: the record stored first.

    Args:
        run_name: The run.
        existing: The row stored at the index.
        fresh: The record that would have been written.
        limits: The run's ``(budget, dimension, resources)``, to check the stored row against.

    Returns:
        The stored record, if it holds the same point (recording is idempotent).

    Raises:
        StorageError: If it holds another point (:func:`not_reproducible`).
    """
    stored = row_to_record(run_name, existing, limits)
    if not same_point(stored.point, fresh.point):
        raise not_reproducible(run_name, stored.index, stored.point, fresh.point)
    return stored


def settings_conflict(name: str, stored: dict, asked: dict) -> StorageError | None:
    """The error for opening run ``name`` with other settings than the stored ones; None if they agree.

    A run stored without a ``"configuration"`` (recorded before the optimizer's full configuration was
    kept), or without the problem's ``"engine"`` (recorded before engines were), is compared on the rest.
    """
    if isinstance(stored, dict) and isinstance(asked, dict) and "configuration" not in stored:
        asked = {k: v for k, v in asked.items() if k != "configuration"}
    if (
        isinstance(stored, dict)
        and isinstance(asked, dict)
        and isinstance(stored.get("problem"), dict)
        and isinstance(asked.get("problem"), dict)
        and "engine" not in stored["problem"]
    ):
        asked = {**asked, "problem": {k: v for k, v in asked["problem"].items() if k != "engine"}}
    keys = sorted(settings_diff(stored, asked), key=_importance)
    if not keys:
        return None
    if "method" in keys:  # another method has another configuration: its keys say nothing more
        keys = [k for k in keys if not k.startswith("configuration")]
    first = keys[0]
    was, now = _lookup(stored, first), _lookup(asked, first)
    detail = f"{'the method differs: ' if first == 'method' else ''}{first}: stored {full(was)}, given {full(now)}"
    if isinstance(was, str) and isinstance(now, str):
        detail += _version_difference(was, now)
    more = f"; {len(keys) - 1} more differ: {', '.join(keys[1:9])}{', ...' if len(keys) > 9 else ''}"
    more = more if len(keys) > 1 else ""
    why = ""
    if all(k.startswith("configuration") for k in keys):
        why = (
            " The method's options are the same, so its defaults must have changed since the run was recorded "
            "(another version of alliance): resuming would mix two algorithms in one run."
        )
    elif keys == ["problem.engine"]:
        why = (
            f" The run was recorded with {short(_lookup(stored, 'problem.engine'))}: another version computes "
            "other evaluations, and resuming would mix the two in one run; install that version to resume it."
        )
    return StorageError(
        f"run {name!r} already exists with other settings ({detail}{more}); nothing was changed.{why} "
        "Resume it with the same settings, or start a new run under another --name."
    )


#: The order in which a refused resume names the settings that differ: what a user chose before what follows.
_ORDER = ("method", "seed", "budget", "problem", "options", "configuration")


def _importance(dotted: str) -> tuple[int, str]:
    top = dotted.split(".", 1)[0]
    return (_ORDER.index(top) if top in _ORDER else len(_ORDER) - 1, dotted)


def _version_difference(stored: str, given: str) -> str:
    """What two version strings (``a/b;c=1``) hold that the other does not, for a message; empty if nothing.

    Example:
        >>> _version_difference("walk_v1/dt=0.002;balance=0", "walk_v1/dt=0.002;balance=0.3")
        ' (only stored: balance=0; only given: balance=0.3)'
    """
    import re

    def parts(text: str) -> list[str]:
        return [p for p in re.split(r"[/;]", text) if p]

    if not any(sep in text for text in (stored, given) for sep in "/;"):
        return ""  # not a version: the two values say it all

    mine, yours = parts(stored), parts(given)
    lost = [p for p in mine if p not in yours]
    new = [p for p in yours if p not in mine]
    said = [f"only stored: {', '.join(lost)}" if lost else "", f"only given: {', '.join(new)}" if new else ""]
    return f" ({'; '.join(w for w in said if w)})" if lost or new else ""


def _lookup(settings: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(settings, dict) or part not in settings:
            return "(absent)"
        settings = settings[part]
    return settings


def missing_run(name: str, where: object, known: Sequence[str]) -> StorageError:
    """The error for a run that does not exist in ``where``; ``known`` names some runs that do."""
    listed = ", ".join(repr(n) for n in known[:10]) or "none"
    return StorageError(f"no run named {name!r} in {where}; runs: {listed}. Create it with open_run() first.")
