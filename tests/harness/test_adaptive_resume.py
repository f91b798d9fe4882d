"""The adaptive and covariance-adapted Alliance Algorithms through the recorded runner: an interrupted run resumes
exactly."""

import pytest

from alliance import Problem
from alliance.harness import InMemoryStorage
from alliance.harness._testing import shifted_sphere
from alliance.harness.runner import run_recorded


class Stop(Exception):
    pass


@pytest.mark.parametrize(
    "method,options",
    [
        ("alliance-adaptive", {}),
        ("alliance-adaptive", {"batch": 3, "schedule": "pipeline"}),
        ("alliance-adaptive", {"x0": [0.2, -0.3, 0.1], "side0": 0.3}),
        ("alliance-cma", {}),
        ("alliance-cma", {"batch": 3, "schedule": "pipeline", "x0": [0.2, -0.3, 0.1], "sigma0": 0.2}),
    ],
)
def test_an_interrupted_adaptive_run_resumes_to_the_uninterrupted_result(method, options):
    problem = Problem([(-1.0, 1.0)] * 3, shifted_sphere, (2.0,), name="sphere", version="1")
    whole = run_recorded(problem, method, 120, 3, options, InMemoryStorage(), "r")
    storage, seen = InMemoryStorage(), []

    def stop_after_47(index, point, evaluation):
        seen.append(index)
        if len(seen) == 47:
            raise Stop

    with pytest.raises(Stop):
        run_recorded(problem, method, 120, 3, options, storage, "r", on_result=stop_after_47)
    resumed = run_recorded(problem, method, 120, 3, options, storage, "r")
    assert resumed.result == whole.result
    assert (resumed.simulated, resumed.replayed) == (120 - 47, 47)
