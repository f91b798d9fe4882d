"""Divisible evaluations: the pieces of one point go to the workers separately and are joined in the driver."""

from __future__ import annotations

import os

import numpy as np
import pytest

from alliance import Problem
from alliance.harness import BatchEvaluator, InMemoryStorage, SQLiteStorage, make_executor
from alliance.harness._testing import Divided
from alliance.harness.evaluator import n_pieces
from alliance.harness.runner import run_recorded
from alliance.walk import WalkTask
from alliance.walk.perturb import START


def divided(**kwargs):
    return Problem([(-1.0, 1.0)] * 5, Divided(**kwargs), (3.0,), name="divided", version="1")


POINTS = [np.linspace(-0.9, 0.9, 5) * s for s in (1.0, 0.5, -0.7, 0.2)]


def test_a_function_is_divisible_only_with_a_count_piece_and_join():
    assert n_pieces(divided(pieces=4)) == 4
    assert n_pieces(Problem([(0, 1)], lambda x: float(x[0]))) is None
    assert n_pieces(WalkTask(duration=1.0).problem()) is None
    assert n_pieces(WalkTask(duration=1.0).problem(episodes=8)) == 8


def test_the_pieces_of_one_point_run_on_several_workers_and_join_to_the_evaluation(tmp_path):
    problem = divided(pieces=4, sleep=0.3)
    with make_executor(workers=2) as executor, SQLiteStorage(tmp_path / "r.sqlite") as storage:
        storage.open_run("r", {"seed": 0})
        results = BatchEvaluator(problem, executor, storage, "r")(POINTS[:1])
        records = storage.evaluations("r")
    direct = problem.evaluate(POINTS[0])
    assert results[0].objective == direct.objective and results[0].resources == direct.resources
    assert len(records) == 1  # one record per point, whatever the pieces
    workers = records[0].worker.split(",")
    assert len(workers) == 2 and str(os.getpid()) not in records[0].worker  # both workers took pieces of it


class _Stop(Exception):
    pass


@pytest.mark.parametrize(
    "kwargs, seed, kept",
    [({"pieces": 3}, 1, 15), ({"pieces": 2, "more": 2, "more_below": 0.2}, 4, 12)],
    ids=["one stage", "two stages"],
)
def test_a_divisible_run_killed_midway_resumes_on_a_pool_to_the_serial_run(kwargs, seed, kept):
    problem = divided(**kwargs)
    whole = run_recorded(problem, "alliance", 40, seed, {}, InMemoryStorage(), "r")
    storage = InMemoryStorage()

    def stop_after_kept(index, point, evaluation):
        if index == kept - 1:
            raise _Stop

    with pytest.raises(_Stop):
        run_recorded(problem, "alliance", 40, seed, {}, storage, "r", on_result=stop_after_kept)
    with make_executor(workers=2) as executor:
        resumed = run_recorded(problem, "alliance", 40, seed, {}, storage, "r", executor=executor)
    assert resumed.result == whole.result
    assert (resumed.replayed, resumed.simulated) == (kept, 40 - kept)


def test_a_piece_that_raises_fails_its_point_and_the_run_goes_on():
    problem = divided(pieces=3, raise_above=0.0)
    with make_executor(workers=2) as executor:
        results = BatchEvaluator(problem, executor)(POINTS)
    assert [r.failed for r in results] == [p[0] > 0.0 for p in POINTS]
    failed = next(r for r in results if r.failed)
    assert "piece 1: ValueError: x[0] =" in failed.message
    assert sum(r.failed for r in results) == 1  # the others completed


def test_a_piece_whose_worker_dies_is_retried_and_the_point_completes(tmp_path):
    problem = divided(pieces=3, kill_once_marker=str(tmp_path / "killed"))
    with make_executor(workers=2) as executor:
        evaluator = BatchEvaluator(problem, executor)
        results = evaluator(POINTS[:2])
    assert evaluator.lost_attempts >= 1 and (tmp_path / "killed").exists()
    assert [r.objective for r in results] == [problem.evaluate(p).objective for p in POINTS[:2]]


def test_a_staged_point_runs_its_second_stage_on_the_workers_and_joins_to_the_evaluation(tmp_path):
    problem = divided(pieces=2, more=3, more_below=0.0, sleep=0.05)
    staged = [p[0] < 0.0 for p in POINTS]
    assert any(staged) and not all(staged)
    with make_executor(workers=2) as executor, SQLiteStorage(tmp_path / "r.sqlite") as storage:
        storage.open_run("r", {"seed": 0})
        results = BatchEvaluator(problem, executor, storage, "r")(POINTS)
        records = storage.evaluations("r")
    assert [r.objective for r in results] == [problem.evaluate(p).objective for p in POINTS]
    unstaged = divided(pieces=2)
    assert [r.objective != unstaged.evaluate(p).objective for r, p in zip(results, POINTS)] == staged
    assert len(records) == len(POINTS)  # still one record per point


class _BadStage(Divided):
    def more_pieces(self, x, pieces):
        return -1 if x[0] < 0.0 else 0


def test_a_second_stage_that_cannot_be_counted_fails_its_point_only():
    problem = Problem([(-1.0, 1.0)] * 5, _BadStage(pieces=2), (3.0,), name="bad", version="1")
    with make_executor(workers=2) as executor:
        results = BatchEvaluator(problem, executor)(POINTS)
    assert [r.failed for r in results] == [p[0] < 0.0 for p in POINTS]
    assert "more_pieces must return a whole number >= 0, got -1" in next(r for r in results if r.failed).message


@pytest.mark.parametrize("where", [{"workers": 0}, {"workers": 2}, {"dask": "local:2"}], ids=["serial", "pool", "dask"])
def test_a_robust_walking_run_is_the_same_with_any_number_of_workers(where):
    problem = WalkTask(duration=0.5).problem(episodes=3, perturbation=START, fall_limit=0.5)
    serial = run_recorded(problem, "random", 4, 2, {}, InMemoryStorage(), "r")
    with make_executor(**where) as executor:
        run = run_recorded(problem, "random", 4, 2, {}, InMemoryStorage(), "r", executor=executor)
    assert run.result == serial.result
    assert run.result.info["episodes"] == serial.result.info["episodes"]


def test_a_piece_past_the_evaluation_timeout_fails_its_point():
    problem = divided(pieces=2, sleep=2.0)
    with make_executor(workers=2, eval_timeout=0.5) as executor:
        results = BatchEvaluator(problem, executor)(POINTS[:1])
    assert results[0].failed
    assert "piece 0: evaluation timed out after 0.5 s" in results[0].message
