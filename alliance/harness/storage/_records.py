"""What a storage hands back: a run (:class:`RunInfo`) and a recorded evaluation (:class:`Record`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from alliance.errors import ConfigError
from alliance.optim.problem import Evaluation

__all__ = ["FINISHED", "INTERRUPTED", "RUNNING", "RUN_STATUSES", "Record", "RunInfo"]

RUNNING = "running"
FINISHED = "finished"
INTERRUPTED = "interrupted"
RUN_STATUSES = (RUNNING, FINISHED, INTERRUPTED)

_MAX_NAME = 200


def check_name(name: Any) -> str:
    """A run name, or ConfigError: a non-empty printable string of at most 200 characters."""
    if not isinstance(name, str) or not name or len(name) > _MAX_NAME or not name.isprintable():
        raise ConfigError(
            f"a run name must be a non-empty printable string of at most {_MAX_NAME} characters, got {name!r}"
        )
    return name


def check_new_name(name: Any) -> str:
    """The name of a run to create: :func:`check_name`, and not all spaces nor with spaces around it."""
    check_name(name)
    if name != name.strip():
        raise ConfigError(
            f"a run name must not be all spaces or begin or end with spaces (they are easy to miss), got {name!r}"
        )
    return name


def check_status(status: Any) -> str:
    """A run status, or ConfigError: one of :data:`RUN_STATUSES`."""
    if status not in RUN_STATUSES:
        raise ConfigError(f"a run status must be one of {', '.join(RUN_STATUSES)}; got {status!r}")
    return status


@dataclass(frozen=True)
class RunInfo:
    """A run as stored.

    Attributes:
        name: Unique name of the run.
        settings: Canonical settings (a fresh dict: changing it changes nothing stored).
        status: ``"running"``, ``"finished"`` or ``"interrupted"``.
        result: What :meth:`Storage.set_status` stored last as the result (JSON-compatible), or None.
        created: When the run was created, Unix time (s).
        updated: When the run last changed (status or a new record), Unix time (s).
        n_evaluations: Number of recorded evaluations.
        holder: Who is running it now (``"host:pid"`` of the live process that holds it), empty when
            nobody is; a ``"running"`` run always has one (in a records file, a run whose process died
            reads as ``"interrupted"``).

    Raises:
        ConfigError: On a bad name, status, settings or count.
    """

    name: str
    settings: dict[str, Any]
    status: str = RUNNING
    result: Any = None
    created: float = 0.0
    updated: float = 0.0
    n_evaluations: int = 0
    holder: str = ""

    def __post_init__(self) -> None:
        check_name(self.name)
        check_status(self.status)
        if not isinstance(self.settings, dict):
            raise ConfigError(f"settings must be a dict, got {type(self.settings).__name__}")
        if self.n_evaluations < 0:
            raise ConfigError(f"n_evaluations must be >= 0, got {self.n_evaluations}")


@dataclass(frozen=True, eq=False)
class Record:
    """One recorded evaluation: which run, at which index, which point, its evaluation, where and when.

    Two records are equal when every field is, the evaluation's ``info`` and ``seconds`` included (which
    :class:`~alliance.Evaluation`'s own equality leaves out): a record is what was written.

    Attributes:
        run_name: Run it belongs to.
        index: Its 0-based position in the order the optimizer asked for points.
        point: The point evaluated.
        evaluation: The evaluation, equal to the one that was recorded (info and seconds included).
        worker: Who evaluated it (``"host:pid"``), empty when unknown.
        written: When it was written, Unix time (s).

    Raises:
        ConfigError: On a negative index, a point that is not a tuple, or an evaluation that is not an
            :class:`~alliance.Evaluation`.
    """

    run_name: str
    index: int
    point: tuple[float, ...]
    evaluation: Evaluation
    worker: str = ""
    written: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.index, bool) or not isinstance(self.index, int) or self.index < 0:
            raise ConfigError(f"a record index must be an integer >= 0, got {self.index!r}")
        if not isinstance(self.point, tuple):
            raise ConfigError(f"Record.point must be a tuple of floats, got {type(self.point).__name__}")
        if not isinstance(self.evaluation, Evaluation):
            raise ConfigError(f"Record.evaluation must be an alliance.Evaluation, got {type(self.evaluation).__name__}")

    def _key(self) -> tuple:
        e = self.evaluation
        return (self.run_name, self.index, self.point, e, dict(e.info), e.seconds, self.worker, self.written)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Record):
            return NotImplemented
        return self._key() == other._key()

    __hash__ = None  # type: ignore[assignment]  # typeshed has object.__hash__ a method; None marks it unhashable

    @property
    def objective(self) -> float:
        """The evaluation's objective (``inf`` for a failed evaluation)."""
        return self.evaluation.objective

    @property
    def resources(self) -> tuple[float, ...]:
        """The evaluation's consumption of each resource."""
        return self.evaluation.resources

    @property
    def status(self) -> str:
        """``"ok"`` or ``"failed"``."""
        return self.evaluation.status

    @property
    def message(self) -> str:
        """Why the evaluation failed (empty when it did not)."""
        return self.evaluation.message

    @property
    def info(self) -> Any:
        """Extra details returned by the evaluation function."""
        return self.evaluation.info

    @property
    def seconds(self) -> float:
        """Wall time of the evaluation, s."""
        return self.evaluation.seconds

    @property
    def failed(self) -> bool:
        """Whether the evaluation failed."""
        return self.evaluation.failed

    @property
    def point_array(self) -> np.ndarray:
        """The point as a float vector."""
        return np.array(self.point, dtype=float)
