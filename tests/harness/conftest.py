"""Fixtures shared by the harness's tests: every storage backend, a cheap picklable problem, call logs,
one local Dask cluster for the session, and command lines held still part-way for a signal.

The problems' functions live in :mod:`alliance.harness._testing` (worker processes import them by name).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest

from alliance import Problem
from alliance.harness import InMemoryStorage, SQLiteStorage, make_executor
from alliance.harness._testing import shifted_sphere

#: The box of the test problems: three variables in [-1, 1].
BOUNDS = [(-1.0, 1.0)] * 3
#: The resource limit of the test problems.
LIMITS = (2.0,)


@pytest.fixture(params=["memory", "sqlite"])
def storage(request, tmp_path):
    """Every storage backend in turn (the contract suite runs once per backend, none skipped)."""
    store = InMemoryStorage() if request.param == "memory" else SQLiteStorage(tmp_path / "runs.sqlite")
    yield store
    store.close()


def _sphere(function=shifted_sphere, limits=LIMITS, version="1"):
    return Problem(BOUNDS, function, limits, name="sphere", version=version)


@pytest.fixture
def sphere():
    """``sphere(function=shifted_sphere, limits=(2.0,), version="1")``: the harness's test problem."""
    return _sphere


def _batches(seed=0, sizes=(4, 1, 6, 3)):
    rng = np.random.default_rng(seed)
    # x[0] stays below 0.9 so that only the points a test marks can trigger Scripted's kill (x[0] > 0.9)
    return [rng.uniform([-1, -1, -1], [0.8, 1, 1], size=(n, 3)) for n in sizes]


@pytest.fixture
def batches():
    """``batches(seed=0, sizes=(4, 1, 6, 3))``: batches of random points of the test box, ``x[0] < 0.8``."""
    return _batches


def _run_all(evaluator, point_batches):
    return [e for batch in point_batches for e in evaluator(list(batch))]


@pytest.fixture
def run_all():
    """``run_all(evaluator, batches)``: every batch through the evaluator; all the evaluations, in order."""
    return _run_all


def _expected(problem, point_batches):
    return [problem.evaluate(x) for batch in point_batches for x in batch]


@pytest.fixture
def expected():
    """``expected(problem, batches)``: the evaluations of a serial run, one point after the other."""
    return _expected


def _stream_all(evaluator, point_batches):
    out_points, out = [], []
    pending = list(point_batches)
    while pending or evaluator.outstanding:
        if pending:
            evaluator.start(list(pending.pop(0)))
        points, evaluations = evaluator.collect()
        assert points, "collect returns at least the oldest outstanding point"
        out_points += points
        out += evaluations
    return out_points, out


@pytest.fixture
def stream_all():
    """``stream_all(evaluator, batches)``: start each batch as soon as the previous collect returned,
    collect everything; ``(points, evaluations)`` in the order handed back."""
    return _stream_all


def _calls(path: Path) -> list[tuple[float, ...]]:
    if not path.exists():
        return []
    return [tuple(float(v) for v in line.split()) for line in path.read_text().splitlines()]


@pytest.fixture
def read_calls():
    """``read_calls(path)``: the points a ``Scripted(calls_file=path)`` function was called with, in order."""
    return _calls


def _history(storage, name):
    return [
        (r.index, r.point, r.objective, r.resources, r.status, r.message, dict(r.info))
        for r in storage.evaluations(name)
    ]


@pytest.fixture
def history():
    """``history(storage, name)``: what a run's result depends on, record by record (not timings or workers)."""
    return _history


# --------------------------------------------------------------------------------------------- executors


def _wait_for(condition, seconds=60.0):
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


@pytest.fixture(scope="session")
def pool():
    """One process pool of two workers for the whole session (a test that kills a worker restarts it)."""
    with make_executor(workers=2) as executor:
        yield executor


@pytest.fixture(scope="session")
def dask_local():
    """One local Dask cluster of two single-threaded workers for the whole session (it takes seconds to
    start); a test that kills a worker waits for the cluster to heal (``healed``)."""
    with make_executor(dask="local:2") as executor:
        yield executor


@pytest.fixture
def wait_for():
    """``wait_for(condition, seconds=60)``: poll until ``condition()`` is true; False if it never was."""
    return _wait_for


def _healed(*executors) -> bool:
    def whole() -> bool:
        workers = set(executors[0].client.scheduler_info(n_workers=-1)["workers"])
        return len(workers) == 2 and all(e._dispatcher.addresses == workers for e in executors)

    return _wait_for(whole)


@pytest.fixture
def healed():
    """``healed(*dask_executors)``: wait until their cluster has both workers again, and each executor an
    evaluation actor on each of them (no more, no fewer); False if not within a minute."""
    return _healed


# --------------------------------------------------------------------------------------------- held commands

#: ``python -c _HOLD MARK N ARGS...`` runs ``alliance ARGS...``; the call that records its N-th evaluation
#: (in any of its threads) creates the file MARK, and it and every later one wait until MARK.go exists.
_HOLD = """
import itertools, sys, time
from pathlib import Path
from alliance.cli import main
from alliance.harness import SQLiteStorage

mark, at, calls = Path(sys.argv[1]), int(sys.argv[2]), itertools.count(1)
go = mark.with_name(mark.name + ".go")
record = SQLiteStorage.record

def record_then_hold(self, *args, **kwargs):
    written = record(self, *args, **kwargs)
    if next(calls) >= at:
        mark.touch()
        while not go.exists():
            time.sleep(0.005)
    return written

SQLiteStorage.record = record_then_hold
sys.exit(main(sys.argv[3:]))
"""


class Hold:
    """A command line that stops still once it has recorded ``at`` evaluations, until :meth:`release`: a
    signal sent after :meth:`wait` always finds its run part-way, however fast or loaded the machine."""

    def __init__(self, folder: Path, at: int) -> None:
        self.mark = folder / f"held-at-{at}"
        self.at = at

    def command(self, *args: object) -> list[str]:
        """The command line running ``alliance *args`` held at the ``at``-th record."""
        return [sys.executable, "-c", _HOLD, str(self.mark), str(self.at), *map(str, args)]

    def wait(self, process, timeout: float = 300.0) -> None:
        """Wait until the run holds; fail (killing it) if it ends first or does not hold within ``timeout``."""
        deadline = time.monotonic() + timeout
        while not self.mark.exists():
            if process.poll() is not None:
                out, err = process.communicate()
                pytest.fail(f"the run ended (rc {process.returncode}) before its record {self.at}:\n{out}\n{err}")
            if time.monotonic() > deadline:
                process.kill()
                pytest.fail(f"the run did not reach its record {self.at} within {timeout:.0f} s")
            time.sleep(0.01)

    def release(self) -> None:
        """Let the held run (and any later record) go on."""
        self.mark.with_name(self.mark.name + ".go").touch()


@pytest.fixture
def hold(tmp_path):
    """``hold(at)``: a :class:`Hold` whose files are in the test's folder."""
    return lambda at: Hold(tmp_path, at)
