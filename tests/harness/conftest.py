"""Fixtures shared by the harness's tests: every storage backend, a cheap picklable problem, call logs.

The problems' functions live in :mod:`alliance.harness._testing` (worker processes import them by name).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from alliance import Problem
from alliance.harness import InMemoryStorage, SQLiteStorage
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
