"""Sizes are checked before anything is allocated or started (issue 12, item 3): worker counts beyond a
sane multiple of the cores, a local Dask cluster of absurd size, and populations, tribe counts and batches
that cannot fit the budget or the memory are each a ConfigError that names the limit."""

from __future__ import annotations

import os

import pytest

from alliance import ConfigError, Problem, minimize
from alliance.harness import make_executor
from alliance.harness.executors import MAX_WORKERS, MAX_WORKERS_PER_CORE, ProcessPool, available_cores, max_workers
from alliance.optim.base import MAX_POINTS_AT_ONCE


def _square(x):
    return float(x @ x)


SMALL = Problem([(-1.0, 1.0)] * 9, _square)
WIDE = Problem([(-1.0, 1.0)] * 2_000_000, _square)  # 16 MB a point


@pytest.mark.parametrize("cores, limit", [(1, 8), (4, 32), (32, 256), (40, 256)])
def test_the_worker_limit_is_a_multiple_of_the_cores_and_capped(monkeypatch, cores, limit):
    """The limit follows the cores this process may run on (its affinity), 8 a core up to 256 in all, and the
    refusal says so; as many workers as the limit are accepted."""
    assert (MAX_WORKERS_PER_CORE, MAX_WORKERS) == (8, 256)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(cores)), raising=False)
    assert available_cores() == cores and max_workers() == limit
    message = (
        rf"{limit + 1} worker processes is beyond the limit of {limit} on this machine "
        rf"\(8 per core for its {cores} core\(s\), at most 256\)"
    )
    with pytest.raises(ConfigError, match=message):
        ProcessPool(limit + 1)
    with ProcessPool(limit) as pool:  # its workers start on the first submit, so none start here
        assert pool.workers == limit


@pytest.mark.parametrize(
    "build",
    [
        lambda n: make_executor(workers=n),
        lambda n: ProcessPool(n),
        lambda n: make_executor(dask=f"local:{n}"),
    ],
)
def test_too_many_workers_are_refused_before_any_starts(build):
    with pytest.raises(
        ConfigError, match=rf"{max_workers() + 1} .* beyond the limit of {max_workers()} on this machine"
    ):
        build(max_workers() + 1)
    with pytest.raises(ConfigError, match="beyond the limit"):
        build(10**9)


@pytest.mark.parametrize(
    "method, options, limit",
    [
        ("ga", {"population": 10**9}, "population=1000000000 is beyond the limit of 100,000"),
        ("cma", {"popsize": 10**6}, "popsize=1000000 is beyond the limit of 100,000"),
        ("alliance", {"n_tribes": 10**6}, "n_tribes=1000000 is beyond the limit of 10,000"),
        ("alliance-adaptive", {"max_tribes": 10**6}, "max_tribes=1000000 is beyond the limit of 10,000"),
        ("alliance-adaptive", {"n_tribes": 5000}, r"max_tribes \(6 x n_tribes\)=30000 is beyond the limit of 10,000"),
        ("alliance", {"batch": 10**9}, "batch=1000000000 is beyond the limit of 100,000"),
        ("random", {"batch": MAX_POINTS_AT_ONCE + 1}, "batch=100001 is beyond the limit of 100,000"),
        ("optuna", {"batch": 10**9}, "batch=1000000000 is beyond the limit of 100,000"),
        ("nevergrad:DE", {"batch": 10**9}, "batch=1000000000 is beyond the limit of 100,000"),
    ],
)
def test_counts_beyond_the_limit_are_refused(method, options, limit):
    with pytest.raises(ConfigError, match=limit):
        minimize(SMALL, method, budget=10**7, seed=0, **options)


@pytest.mark.parametrize(
    "method, options", [("ga", {"population": 500}), ("alliance", {"n_tribes": 300}), ("cma", {"popsize": 500})]
)
def test_a_population_larger_than_the_budget_is_refused(method, options):
    name = next(iter(options))
    with pytest.raises(
        ConfigError, match=f"{name}={options[name]} cannot fit the budget of 200 evaluations.*at most 200"
    ):
        minimize(SMALL, method, budget=200, seed=0, **options)
    minimize(SMALL, method, budget=options[name], seed=0, **options)  # as large as the budget: accepted


@pytest.mark.parametrize("method", ["ga", "alliance", "alliance-adaptive", "random"])
def test_the_defaults_fit_any_budget(method):
    assert minimize(SMALL, method, budget=3, seed=0).evaluations == 3


@pytest.mark.parametrize("method, options", [("ga", {"population": 100}), ("random", {"batch": 100})])
def test_points_that_would_not_fit_the_memory_are_refused(method, options):
    with pytest.raises(ConfigError, match=r"would take 1\.5 GiB at once, beyond the limit of 1 GiB; use at most 67"):
        minimize(WIDE, method, budget=1000, seed=0, **options)
