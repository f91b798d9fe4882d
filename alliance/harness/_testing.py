"""Picklable evaluation functions for the harness's tests and benchmarks.

They live in the package, not in ``tests/``, because worker processes started with ``spawn`` (and Dask
workers) import an evaluation function by its module path, and ``tests/`` is not an importable package.
Not part of the public API.
"""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["Divided", "Scripted", "pid_after", "shifted_sphere"]


def shifted_sphere(x: np.ndarray) -> tuple[float, list[float]]:
    """A cheap deterministic problem with one resource: ``(sum (x - 0.3)^2, [sum |x|])``."""
    x = np.asarray(x, dtype=float)
    return float(np.sum((x - 0.3) ** 2)), [float(np.sum(np.abs(x)))]


def pid_after(seconds: float, log: str | None = None, kill: bool = False, error: str | None = None) -> int:
    """Sleep, then return this process's id; optionally append it to the file ``log`` first, raise
    ``OSError(error)``, or kill this process with SIGKILL (a worker dying mid-evaluation)."""
    if log is not None:
        with open(log, "a", encoding="utf-8") as out:
            out.write(f"{os.getpid()}\n")
    time.sleep(seconds)
    if kill:
        os.kill(os.getpid(), signal.SIGKILL)
    if error is not None:
        raise OSError(error)
    return os.getpid()


@dataclass(frozen=True)
class Scripted:
    """:func:`shifted_sphere` with side effects that tests observe across processes.

    Attributes:
        calls_file: If set, every call first appends one line (the point) to this file, so that a test
            can count the calls made in any process.
        kill_above: If set, a call whose ``x[0]`` exceeds it kills its own process with SIGKILL, the way
            the out-of-memory killer or a segfaulting simulator would.
        kill_once_marker: With ``kill_above``: kill only if this file does not exist yet (and create it),
            so that the point kills exactly one worker and its retry succeeds.
        sleep: Seconds to sleep per call, to keep several evaluations in flight at once.
        raise_above: If set, a call whose ``x[0]`` exceeds it raises ``ValueError``.
    """

    calls_file: str | None = None
    kill_above: float | None = None
    kill_once_marker: str | None = None
    sleep: float = 0.0
    raise_above: float | None = None

    def __call__(self, x: np.ndarray) -> tuple[float, list[float]]:
        if self.calls_file is not None:
            fd = os.open(self.calls_file, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(fd, (" ".join(repr(float(v)) for v in x) + "\n").encode())  # one write: atomic append
            finally:
                os.close(fd)
        if self.sleep:
            time.sleep(self.sleep)
        if (
            self.kill_above is not None
            and x[0] > self.kill_above
            and (self.kill_once_marker is None or _create(self.kill_once_marker))
        ):
            os.kill(os.getpid(), signal.SIGKILL)
        if self.raise_above is not None and x[0] > self.raise_above:
            raise ValueError(f"x[0] = {x[0]} > {self.raise_above}")
        return shifted_sphere(x)


@dataclass(frozen=True)
class Divided:
    """A divisible function (``n_pieces``, ``piece``, ``join``): :func:`shifted_sphere`'s objective as the sum
    of ``pieces`` terms, piece j the terms of the coordinates ``j, j + pieces, ...``, its resource too.

    Attributes:
        pieces: How many pieces an evaluation divides into.
        sleep: Seconds each piece sleeps, to keep pieces in flight at once.
        raise_above: If set, piece 1 of a point whose ``x[0]`` exceeds it raises ``ValueError``.
        kill_once_marker: If set, piece 1 of the first point to get there kills its own process with SIGKILL
            (and creates the file, so that its retry succeeds).
        more: A second stage: after its ``pieces`` pieces, a point whose ``x[0]`` is below ``more_below``
            needs this many more (``more_pieces``); extra piece j adds ``0.01 · j · (1 + Σx²)`` to the objective.
        more_below: The threshold of the second stage.
    """

    pieces: int = 3
    sleep: float = 0.0
    raise_above: float | None = None
    kill_once_marker: str | None = None
    more: int = 0
    more_below: float = 0.0

    @property
    def n_pieces(self) -> int:
        return self.pieces

    def more_pieces(self, x: np.ndarray, pieces: list[dict[str, float | int]]) -> int:
        return self.more if len(pieces) == self.pieces and x[0] < self.more_below else 0

    def piece(self, x: np.ndarray, j: int) -> dict[str, float | int]:
        if self.sleep:
            time.sleep(self.sleep)
        if j == 1 and self.raise_above is not None and x[0] > self.raise_above:
            raise ValueError(f"x[0] = {x[0]} > {self.raise_above}")
        if j == 1 and self.kill_once_marker is not None and _create(self.kill_once_marker):
            os.kill(os.getpid(), signal.SIGKILL)
        if j >= self.pieces:
            return {"objective": 0.01 * j * (1.0 + float(np.sum(x**2))), "resource": 0.0, "pid": os.getpid()}
        part = np.asarray(x, dtype=float)[j :: self.pieces]
        return {
            "objective": float(np.sum((part - 0.3) ** 2)),
            "resource": float(np.sum(np.abs(part))),
            "pid": os.getpid(),
        }

    def join(self, x: np.ndarray, pieces: list[dict[str, float | int]]) -> tuple[float, list[float]]:
        return sum(p["objective"] for p in pieces), [sum(p["resource"] for p in pieces)]

    def __call__(self, x: np.ndarray) -> tuple[float, list[float]]:
        pieces = [self.piece(x, j) for j in range(self.pieces)]
        pieces += [self.piece(x, j) for j in range(self.pieces, self.pieces + self.more_pieces(x, pieces))]
        return self.join(x, pieces)


def _create(path: str) -> bool:
    try:
        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True
