"""The walk angle: its definition, its parts against the walk direction, and the resource of the walking problems.

The reference gait walks where it faces and the sidestepping preset ``stepping`` about 86° from it; a limit of
30° keeps the one and rejects the other. Every method keeps the limit (a synthetic problem shaped like the
walking one, where the fastest way is sideways, then one real walking search), and a recorded walking run with
the limit resumes to the records of the uninterrupted run.
"""

import math
import pickle

import numpy as np
import pytest

from alliance import ConfigError, Problem, minimize
from alliance.harness import SQLiteStorage
from alliance.harness.runner import run_recorded
from alliance.optim.minimize import METHODS
from alliance.walk import REFERENCE_GAIT, WalkOutcome, WalkTask
from alliance.walk.outcome import NOT_WALKED, WALK_ANGLE_MIN_SPEED, check_max_walk_angle
from alliance.walk.presets import named_gait
from alliance.walk.robust import walk_angle_over
from alliance.walk.task import PROBLEM_VERSION

STEPPING = named_gait("stepping")


def outcome(xy, heading, duration=2.0):
    """An outcome of an episode of ``duration`` s with the given torso positions, one per control step and the
    end, and headings, rad, one per control step (a number: the same at every step)."""
    xy = np.asarray(xy, float)
    heading = np.broadcast_to(np.asarray(heading, float), (len(xy) - 1,))
    trajectory = np.column_stack([xy, np.append(heading, 0.0)])
    return WalkOutcome(1.0, 0.0, 0.0, (), False, None, trajectory, duration=duration)


def line(ticks, step, angle=0.0, start=(0.0, 0.0)):
    """Positions at ``ticks + 1`` control steps, ``step`` m apart along ``angle`` rad."""
    k = np.arange(ticks + 1)[:, None]
    return np.asarray(start) + k * step * np.array([math.cos(angle), math.sin(angle)])


@pytest.fixture(scope="module")
def reference():
    return WalkTask().run(REFERENCE_GAIT)


@pytest.fixture(scope="module")
def stepping():
    return WalkTask(reflexes=STEPPING.gains).run(STEPPING.params)


# --------------------------------------------------------------------------------------------- the definition


def test_the_angle_is_between_where_the_torso_moved_and_where_it_faced():
    north = math.pi / 2
    assert outcome(line(100, 0.01, north), north).walk_angle == pytest.approx(0.0, abs=1e-9)
    assert outcome(line(100, 0.01, math.pi), north).walk_angle == pytest.approx(90.0)  # west: to its left
    assert outcome(line(100, 0.01, 0.0), north).walk_angle == pytest.approx(90.0)  # east: to its right
    assert outcome(line(100, 0.01, -north), north).walk_angle == pytest.approx(180.0)  # backwards
    assert outcome(line(100, 0.01, north + math.radians(30)), north).walk_angle == pytest.approx(30.0)
    signed = outcome(line(100, 0.01, 0.0), north).walk_windows[:, 0]
    assert signed == pytest.approx([-90.0, -90.0])  # two windows of 50 control steps, to its right


def test_the_sway_within_a_window_cancels_and_a_turn_counts_window_by_window():
    # forwards along x, swaying ±5 cm sideways every control step: each 20 ms move is 79° off, each second 0°
    xy = line(100, 0.01)
    xy[1::2, 1] = 0.05
    assert outcome(xy, 0.0).walk_angle == pytest.approx(0.0, abs=1e-9)
    # one second forwards, then one second walking backwards (the heading kept): the mean of 0 and 180
    back = np.vstack([line(50, 0.01), line(50, -0.01, start=(0.5, 0.0))[1:]])
    assert outcome(back, 0.0).walk_angle == pytest.approx(90.0)
    # each window's heading is the mean of its control steps' (here ±10° about +x): a move along x is 0°
    wobble = np.where(np.arange(100) % 2, math.radians(10), -math.radians(10))
    assert outcome(line(100, 0.01), wobble).walk_angle == pytest.approx(0.0, abs=1e-9)


def test_each_window_weighs_the_distance_it_moved():
    # 1 s forwards 1 m, then 1 s sideways 0.25 m: (0·1 + 90·0.25) / 1.25
    xy = np.vstack([line(50, 0.02), line(50, 0.005, math.pi / 2, start=(1.0, 0.0))[1:]])
    assert outcome(xy, 0.0).walk_angle == pytest.approx(90 * 0.25 / 1.25)
    assert outcome(xy, 0.0).walk_path == pytest.approx(1.25)
    # standing still after the walk adds nothing
    still = np.vstack([line(50, 0.02), np.repeat([[1.0, 0.0]], 100, axis=0)])
    assert outcome(still, 0.0).walk_angle == pytest.approx(0.0, abs=1e-9)


def test_a_robot_that_walked_less_than_half_a_metre_in_20_s_has_the_angle_180():
    assert outcome(np.zeros((101, 2)), 0.0).walk_angle == NOT_WALKED == 180.0
    assert outcome(np.zeros((101, 2)), 0.0, duration=0.0).walk_angle == 180.0  # nothing moved, whatever the time
    assert WalkOutcome(1.0, 0.0, 0.0, (), False, None, np.zeros((1, 3)), duration=20.0).walk_angle == 180.0
    assert outcome(line(100, 0.0), 0.0, duration=20.0).walk_min_path == pytest.approx(0.5)
    for duration in (2.0, 20.0):
        just = WALK_ANGLE_MIN_SPEED * duration / 100  # per control step, over 100 of them
        assert outcome(line(100, just * 0.99), 0.0, duration).walk_angle == 180.0
        assert outcome(line(100, just * 1.01), 0.0, duration).walk_angle == pytest.approx(0.0, abs=1e-9)
    # a fall ends the trajectory early (here at 1.4 s of 20): the last window is what was walked, up to the fall
    fallen = outcome(line(70, 0.02), 0.0, duration=20.0)
    assert fallen.walk_windows[:, 1] == pytest.approx([1.0, 0.4]) and fallen.walk_angle == pytest.approx(0.0)
    # an episode's outcome knows its duration, fallen or not
    assert WalkTask(duration=2.0).run([0.0] * 9).duration == 2.0


def test_a_limit_is_a_number_of_degrees_in_0_to_180():
    assert check_max_walk_angle(30) == 30.0 and check_max_walk_angle(180.0) == 180.0
    for bad in (0, -5, 200, math.nan, math.inf, True, "30", None):
        with pytest.raises(ConfigError, match=r"max_walk_angle must be a number of degrees in \(0, 180\]"):
            check_max_walk_angle(bad)


# --------------------------------------------------------------------------------------------- real gaits


def test_its_parts_agree_with_the_walk_direction(reference, stepping):
    for walk, low, high in ((reference, 0.0, 10.0), (stepping, 80.0, 90.0)):
        windows = walk.walk_windows
        assert windows.shape == (20, 2)  # one a second
        signed = float(windows[:, 0] @ windows[:, 1] / windows[:, 1].sum())
        assert signed == pytest.approx(walk.walk_direction, abs=1.5)
        assert low <= walk.walk_angle <= high
        assert walk.walk_angle >= abs(signed) - 1e-9  # the mean of |α| is at least |the mean of α|
        assert walk.walk_path == pytest.approx(windows[:, 1].sum())


# --------------------------------------------------------------------------------------------- the problems


def test_the_resource_is_the_walk_angle_with_its_limit_after_the_energy():
    task = WalkTask(duration=2.0)
    run = task.run(REFERENCE_GAIT)
    alone = task.problem(max_walk_angle=30.0)
    assert alone.resource_limits == (30.0,)
    evaluation = alone.evaluate(REFERENCE_GAIT)
    assert evaluation.resources == (run.walk_angle,) and evaluation.info["walk_angle"] == run.walk_angle
    assert alone.feasible(evaluation) and run.walk_angle < 30.0
    both = task.problem(energy_limit=700.0, max_walk_angle=30.0)
    assert both.resource_limits == (700.0, 30.0)
    assert both.evaluate(REFERENCE_GAIT).resources == (run.energy, run.walk_angle)
    assert alone.evaluate(REFERENCE_GAIT) == alone.evaluate(REFERENCE_GAIT)  # deterministic
    copy = pickle.loads(pickle.dumps(alone.function))
    assert copy(np.array(REFERENCE_GAIT)) == alone.evaluate(REFERENCE_GAIT)


def test_a_sideways_gait_is_infeasible_under_30_degrees_and_the_reference_gait_is_feasible():
    problem = WalkTask(duration=2.0, reflexes=STEPPING.gains).problem(max_walk_angle=30.0)
    sideways = problem.evaluate(STEPPING.params)
    assert not sideways.failed and sideways.resources[0] > 60.0 and not problem.feasible(sideways)
    reference = WalkTask(duration=2.0).problem(max_walk_angle=30.0).evaluate(REFERENCE_GAIT)
    assert reference.resources[0] < 30.0
    # the same gaits without the limit: both feasible, the sideways one the faster
    free = WalkTask(duration=2.0, reflexes=STEPPING.gains).problem().evaluate(STEPPING.params)
    assert free.resources == () and free.info["speed"] > reference.info["speed"]


def test_without_a_limit_the_problem_is_the_one_it_was_and_with_one_its_version_says_so():
    task = WalkTask(duration=2.0)
    for settings in ({}, {"energy_limit": 500.0}, {"episodes": 2, "fall_limit": 0.5}):
        before = task.problem(**settings)
        same = task.problem(**settings, max_walk_angle=None)
        assert (same.version, same.resource_limits) == (before.version, before.resource_limits)
        assert same.evaluate(REFERENCE_GAIT) == before.evaluate(REFERENCE_GAIT)
        assert "walk_angle" not in same.evaluate(REFERENCE_GAIT).info
        limited = task.problem(**settings, max_walk_angle=30.0)
        assert limited.version == before.version + ";max_walk_angle=30"
        assert limited.resource_limits == (*before.resource_limits, 30.0)
    assert WalkTask().problem().version == PROBLEM_VERSION
    assert WalkTask().problem(max_walk_angle=22.5).version == PROBLEM_VERSION + ";max_walk_angle=22.5"
    for bad in (0, -5, 200, math.nan):
        with pytest.raises(ConfigError, match="max_walk_angle"):
            task.problem(max_walk_angle=bad)
        with pytest.raises(ConfigError, match="max_walk_angle"):
            task.problem(episodes=2, max_walk_angle=bad)


def test_the_robust_resource_is_the_mean_over_the_episodes_weighted_by_their_paths():
    task = WalkTask(duration=2.0)
    problem = task.problem(episodes=3, perturbation="start", fall_limit=0.5, max_walk_angle=30.0)
    assert problem.resource_limits == (0.5, 30.0)
    evaluation = problem.evaluate(REFERENCE_GAIT)
    episodes = evaluation.info["episodes"]
    for episode in episodes:
        run = task.episode(REFERENCE_GAIT, problem.function.perturbation, episode["seed"])
        assert (episode["walk_angle"], episode["walk_path"]) == (run.walk_angle, run.walk_path)
    angle = sum(e["walk_angle"] * e["walk_path"] for e in episodes) / sum(e["walk_path"] for e in episodes)
    assert evaluation.resources[1] == pytest.approx(angle) == evaluation.info["walk_angle"]
    assert evaluation.resources[0] == evaluation.info["fall_share"]
    assert walk_angle_over([{"walk_angle": 0.0, "walk_path": 0.0}] * 2) == 180.0  # none moved


# --------------------------------------------------------------------------------------------- every method


def sideways(x):
    """Shaped like the walking problem: the fastest way (objective) is diagonal, 45° from where it "faces"
    (x0's axis), and the walk angle (the second resource) keeps it within 30°; the first is an energy."""
    ahead, side = (x[0] + 1.0) / 2.0, x[1]
    angle = math.degrees(math.atan2(abs(side), ahead))
    return -(ahead + 1.5 * abs(side)) + 0.1 * float(x[2:] @ x[2:]), [float(x @ x), angle]


def test_the_fastest_way_of_the_synthetic_problem_is_over_the_limit():
    free = minimize(Problem([(-1.0, 1.0)] * 4, sideways, (10.0, 180.0)), "cma", budget=300, seed=0)
    assert free.feasible and free.resources[1] > 40.0


#: The methods whose library is an optional extra, and the package each needs.
OPTIONAL = {"optuna": "optuna", "nevergrad:NGOpt": "nevergrad"}


@pytest.mark.parametrize("method", [*METHODS, "nevergrad:NGOpt"])
@pytest.mark.parametrize("limits", [(30.0,), (10.0, 30.0)], ids=["angle", "energy-and-angle"])
def test_every_method_keeps_the_walk_angle_limit(method, limits):
    if method in OPTIONAL:
        pytest.importorskip(OPTIONAL[method], reason=f"needs the {OPTIONAL[method]} extra")
    if len(limits) == 1:
        problem = Problem([(-1.0, 1.0)] * 4, lambda x: (sideways(x)[0], sideways(x)[1][1:]), limits)
    else:
        problem = Problem([(-1.0, 1.0)] * 4, sideways, limits)
    result = minimize(problem, method, budget=200, seed=0)
    assert result.feasible and result.resources[-1] <= 30.0
    assert result.objective < -1.0  # it walks, within the limit


def test_a_walking_search_keeps_the_limit():
    problem = WalkTask(duration=2.0).problem(max_walk_angle=30.0)
    result = minimize(problem, "cma", budget=10, seed=0, x0=list(REFERENCE_GAIT), sigma0=0.1)
    assert result.evaluations == 10 and result.feasible and result.resources[0] <= 30.0
    assert result.info["walk_angle"] == result.resources[0]


# --------------------------------------------------------------------------------------------- records


def history(storage, name):
    """What a run's result depends on, record by record (not timings or worker ids)."""
    return [
        (r.index, r.point, r.objective, r.resources, r.status, r.message, dict(r.info))
        for r in storage.evaluations(name)
    ]


class Stop(Exception):
    """Raised from on_result to interrupt a run."""


def stop_after(n):
    seen = []

    def on_result(index, point, evaluation):
        seen.append(index)
        if len(seen) >= n:
            raise Stop

    return on_result


@pytest.mark.parametrize(
    "settings", [{}, {"episodes": 2, "perturbation": "start", "fall_limit": 0.5}], ids=["one episode", "robust"]
)
def test_a_recorded_walking_run_with_the_limit_resumes_to_the_uninterrupted_records(tmp_path, settings):
    problem = WalkTask(duration=2.0).problem(max_walk_angle=30.0, **settings)
    with SQLiteStorage(tmp_path / "whole.sqlite") as whole:
        reference = run_recorded(problem, "alliance", 12, 3, {}, whole, "r")
        expected = history(whole, "r")
    assert all(len(r[3]) == len(problem.resource_limits) for r in expected)
    with SQLiteStorage(tmp_path / "cut.sqlite") as cut:
        with pytest.raises(Stop):
            run_recorded(problem, "alliance", 12, 3, {}, cut, "r", on_result=stop_after(5))
    with SQLiteStorage(tmp_path / "cut.sqlite") as cut:
        resumed = run_recorded(problem, "alliance", 12, 3, {}, cut, "r")
        assert (resumed.simulated, resumed.replayed) == (7, 5)
        assert resumed.result == reference.result
        assert history(cut, "r") == expected
