"""An evaluation that runs past the executor's time limit is recorded as failed, and the run goes on
(issue 12, item 3): ``make_executor(eval_timeout=S)`` for the serial executor, the process pool and a local
Dask cluster, and a resumed run is served the same failure.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from alliance import ConfigError, Problem
from alliance.harness import BatchEvaluator, InMemoryStorage, make_executor
from alliance.harness.executors import EvaluationTimeout, _call_timed

LIMIT = 0.5  # s
MESSAGE = "evaluation timed out after 0.5 s"


@dataclass(frozen=True)
class SlowAbove:
    """``sum(x^2)``, with one resource; a point with ``x[0] > 0.5`` runs for a minute (in short steps, as an
    episode does), unless interrupted. Module level, so that worker processes can import it."""

    def __call__(self, x: np.ndarray) -> tuple[float, list[float]]:
        if x[0] > 0.5:
            end = time.monotonic() + 60
            while time.monotonic() < end:
                time.sleep(0.01)
        return float(x @ x), [float(abs(x).sum())]


PROBLEM = Problem([(-1.0, 1.0)] * 2, SlowAbove(), resource_limits=[5.0], name="slow-above")
POINTS = [np.array([0.1, 0.2]), np.array([0.9, 0.0]), np.array([-0.3, 0.4])]


def _evaluate_and_resume(executor) -> None:
    storage = InMemoryStorage()
    storage.open_run("timed", {"seed": 0})
    first = BatchEvaluator(PROBLEM, executor, storage=storage, run_name="timed")(POINTS)
    assert [e.failed for e in first] == [False, True, False], "only the slow point fails, and the run goes on"
    assert first[1].message == MESSAGE and math.isinf(first[1].objective) and first[1].resources == (math.inf,)
    assert first[0].objective == pytest.approx(0.05) and first[2].objective == pytest.approx(0.25)
    assert storage.completed("timed")[1].worker, "the worker that ran it is recorded"
    resumed = BatchEvaluator(PROBLEM, executor, storage=storage, run_name="timed")
    assert resumed(POINTS) == first and (resumed.replayed, resumed.simulated) == (3, 0)


def test_a_slow_evaluation_in_the_process_pool_is_recorded_as_failed_and_served_on_resume():
    with make_executor(workers=1, eval_timeout=LIMIT) as executor:
        _evaluate_and_resume(executor)
        assert executor.generation == 0, "the worker stopped its evaluation itself: no restart was needed"


def test_a_slow_evaluation_in_this_process_is_recorded_as_failed():
    with make_executor(workers=0, eval_timeout=LIMIT) as executor:
        _evaluate_and_resume(executor)


def test_a_slow_evaluation_on_a_dask_worker_is_recorded_as_failed_and_frees_the_worker():
    with make_executor(dask="local:1", eval_timeout=LIMIT) as executor:
        _evaluate_and_resume(executor)
        assert executor.submit(sum, [1, 2]).result(timeout=30) == 3


def test_no_limit_by_default():
    with make_executor(workers=0) as executor:
        assert executor.eval_timeout is None
        assert executor.submit(time.sleep, 0.05).result() is None


@pytest.mark.parametrize("seconds", [0, -1, math.inf, math.nan, True, "5", [5]])
def test_bad_time_limits_are_config_errors(seconds):
    with pytest.raises(ConfigError, match="eval_timeout must be"):
        make_executor(workers=0, eval_timeout=seconds)


@pytest.mark.parametrize("where", ["main thread", "other thread"])
def test_a_limit_that_expires_as_the_call_returns_never_escapes(where):
    # Calls about as long as their limit of 5 ms: each ends in its result or an EvaluationTimeout, never in
    # the internal interruption leaking out after the call (or into the next one).
    outcomes: list[str] = []

    def calls() -> None:
        for i in range(150):
            try:
                _call_timed(0.005, False, _spin, (0.001, 0.004, 0.005, 0.006, 0.05)[i % 5])
                outcomes.append("result")
            except EvaluationTimeout:
                outcomes.append("timeout")
            time.sleep(0.001)  # an interruption set late would surface here
        outcomes.append("done")

    if where == "main thread":
        calls()
    else:
        thread = threading.Thread(target=calls)
        thread.start()
        thread.join(60)
    assert outcomes[-1] == "done" and len(outcomes) == 151
    assert outcomes[4::5] == ["timeout"] * 30, "the calls of 50 ms ran past their limit"


def _spin(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


@dataclass(frozen=True)
class StuckInC:
    """Blocks the alarm, then waits a minute: an evaluation the limit cannot interrupt, as a simulator
    stuck in one C call would be."""

    def __call__(self, x: np.ndarray) -> float:
        import signal

        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
        time.sleep(60)
        return 0.0


@pytest.mark.slow
def test_a_pool_worker_stuck_past_its_limit_is_ended_and_its_evaluation_recorded_as_failed():
    # 2 x (0.5 s + HARD_STOP_GRACE): the worker ends itself, the evaluation is retried alone, and fails
    stuck = Problem([(-1.0, 1.0)], StuckInC(), name="stuck")
    with make_executor(workers=1, eval_timeout=LIMIT) as executor:
        (evaluation,) = BatchEvaluator(stuck, executor)([np.array([0.0])])
        assert evaluation.failed and evaluation.message.startswith("worker died twice")
        assert executor.submit(sum, [1, 2]).result(timeout=60) == 3
