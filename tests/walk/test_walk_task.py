"""Episodes: reference gait, scenarios, energy bookkeeping, determinism, bad input, the problem."""

import math
import pickle

import mujoco
import numpy as np
import pytest

import alliance
from alliance.errors import ConfigError, ProblemError
from alliance.walk import (
    GAIT_PARAMETERS,
    JOINT_NAMES,
    PARAMETER_NAMES,
    PROBLEM_VERSION,
    REFERENCE_GAIT,
    WalkOutcome,
    WalkTask,
)
from alliance.walk.task import _data_for, _simulate


@pytest.fixture(scope="module")
def paper_outcome():
    return WalkTask().run(REFERENCE_GAIT)


def test_parameters_follow_the_spec_table():
    assert PARAMETER_NAMES == (
        "period",
        "amp_up",
        "amp_forward",
        "amp_side",
        "amp_turn",
        "amp_lean",
        "bend_velocity",
        "bend_acceleration",
        "ema",
    )
    assert [(p.low, p.high) for p in GAIT_PARAMETERS] == [
        (0, 1),
        (0, 40),
        (0, 70),
        (0, 25),
        (0, 40),
        (0, 30),
        (0, 45),
        (0, 40),
        (0, 1),
    ]


def test_reference_gait_walks_the_papers_scenario(paper_outcome):
    o = paper_outcome
    assert not o.fell and o.fall_time is None
    assert o.initial_distance == pytest.approx(21.633, abs=1e-3)
    assert o.initial_distance - o.distance >= 5.0
    assert o.speed >= 0.25
    assert o.sim_time == 20.0
    assert o.trajectory.shape == (1001, 3)
    np.testing.assert_allclose(o.trajectory[0], (-9.0, -6.0, 0.0), atol=1e-9)
    # it turned left towards B
    assert o.trajectory[-1, 2] > math.radians(15)


def test_walk_direction_is_the_way_moved_relative_to_the_heading(paper_outcome):
    def outcome(xy, heading):
        trajectory = np.column_stack([np.asarray(xy, float), np.append(np.asarray(heading, float), 0.0)])
        return WalkOutcome(1.0, 0.0, 0.0, (), False, None, trajectory)

    north = [math.pi / 2] * 2
    assert outcome([(0, 0), (0, 1), (0, 2)], north).walk_direction == pytest.approx(0.0)
    assert outcome([(0, 0), (-1, 0), (-2, 0)], north).walk_direction == pytest.approx(90.0)  # west: its left
    assert outcome([(0, 0), (1, 0), (2, 0)], north).walk_direction == pytest.approx(-90.0)
    assert outcome([(0, 0), (0, -1), (0, -2)], north).walk_direction == pytest.approx(180.0)
    assert outcome([(0, 0), (0, 0), (0, 0)], north).walk_direction is None
    # the heading of each step counts, not the last one: turning while walking forwards stays forwards
    assert outcome([(0, 0), (1, 0), (1, 1)], [0.0, math.pi / 2]).walk_direction == pytest.approx(0.0)
    assert abs(paper_outcome.walk_direction) < 30.0  # the reference gait walks forwards


@pytest.mark.parametrize(
    "target", [(-4.0, -6.0), (-9.0, -1.0), (-9.0, -11.0), (-14.0, -6.0)], ids=["ahead", "left", "right", "behind"]
)
def test_reference_gait_gets_closer_to_a_target_anywhere(target):
    task = WalkTask(target=target, duration=12.0)
    o = task.run(REFERENCE_GAIT)
    assert not o.fell
    assert o.distance < task.initial_distance - 1.0


def test_energy_parts_add_up(paper_outcome):
    o = paper_outcome
    assert len(o.joint_energy) == 22
    assert all(e >= 0 for e in o.joint_energy)
    assert sum(o.joint_energy) == pytest.approx(o.energy, rel=1e-12)
    assert list(o.joint_energy_by_name) == list(JOINT_NAMES)
    # legs do the work
    legs = sum(e for n, e in o.joint_energy_by_name.items() if "hip" in n or "knee" in n or "ankle" in n)
    assert legs > 0.8 * o.energy


def test_energy_matches_an_independent_integration():
    """|tau * dq| summed over physics steps from joint angle differences, with a plain step loop."""
    task = WalkTask(duration=2.0)
    model, data = _data_for(task.timestep)
    controls = []
    outcome = _simulate(task, np.array(REFERENCE_GAIT), model, data, lambda m, d: controls.append(d.ctrl.copy()))
    task.initial_state(model, data)
    per_joint = np.zeros(model.nu)
    sampled = np.zeros(model.nu)
    for ctrl in controls:
        data.ctrl[:] = ctrl
        for _ in range(task.substeps):
            before = data.qpos[7:].copy()
            mujoco.mj_step(model, data)
            per_joint += np.abs(data.actuator_force * (data.qpos[7:] - before))
        sampled += np.abs(data.actuator_force * data.qvel[6:]) * 0.02  # once per control step: biased
    np.testing.assert_allclose(outcome.joint_energy, per_joint, rtol=1e-6, atol=1e-9)
    assert outcome.energy == pytest.approx(per_joint.sum(), rel=1e-6)
    assert abs(sampled.sum() - outcome.energy) > 1e-3 * outcome.energy


def test_same_parameters_same_outcome_bit_for_bit(paper_outcome):
    again = WalkTask().run(list(REFERENCE_GAIT))
    assert again == paper_outcome
    assert again.joint_energy == paper_outcome.joint_energy
    assert np.array_equal(again.trajectory, paper_outcome.trajectory)
    other = WalkTask(duration=2.0).run(REFERENCE_GAIT)  # interleaved with another task
    assert WalkTask().run(REFERENCE_GAIT).distance == paper_outcome.distance
    assert other.sim_time == 2.0


def test_random_parameters_give_valid_outcomes():
    rng = np.random.default_rng(7)
    low = np.array([p.low for p in GAIT_PARAMETERS])
    high = np.array([p.high for p in GAIT_PARAMETERS])
    task = WalkTask(duration=5.0)
    for _ in range(12):
        o = task.run(low + (high - low) * rng.random(9))
        assert isinstance(o, WalkOutcome)
        assert math.isfinite(o.distance) and math.isfinite(o.energy) and o.energy >= 0
        assert o.fell == (o.fall_time is not None)
        if o.fell:
            assert 0 < o.fall_time <= 5.0 and o.sim_time == o.fall_time
            assert len(o.trajectory) == round(o.fall_time / 0.02) + 1


@pytest.mark.parametrize(
    "params",
    [
        [0.0, 14, 13.5, 9, 17, 5, 17, 0, 0.09],  # period 0
        [0.47, 14, 13.5, 9, 17, 5, 17, 0, 0.0],  # ema 0
        [0.47, 0, 0, 0, 0, 0, 17, 40, 0.09],  # all amplitudes 0
        [0.0] * 9,
        [1.0, 40, 70, 25, 40, 30, 45, 40, 1.0],  # every upper bound
    ],
    ids=["period0", "ema0", "amplitudes0", "zeros", "upper"],
)
def test_degenerate_parameters_give_valid_episodes(params):
    o = WalkTask(duration=4.0).run(params)
    assert math.isfinite(o.distance) and math.isfinite(o.energy)


def test_ema_zero_stands_still():
    o = WalkTask(duration=4.0).run([0.47, 14, 13.5, 9, 17, 5, 17, 0, 0.0])
    assert not o.fell and o.distance == pytest.approx(o.initial_distance, abs=0.02)


@pytest.mark.parametrize(
    "params, match",
    [
        ([0.5] * 8, "expected 9 gait parameters"),
        ([0.5] * 10, "expected 9 gait parameters"),
        ([math.nan] + [0.0] * 8, "period must be a finite"),
        ([0.5, 50] + [0.0] * 7, r"amp_up must be in \[0, 40\]"),
        ([-0.1] + [0.0] * 8, r"period must be in \[0, 1\]"),
        ("abc", "expected 9 gait parameters"),
    ],
)
def test_bad_parameters_are_refused(params, match):
    with pytest.raises(ProblemError, match=match):
        WalkTask(duration=1.0).run(params)


def test_bad_settings_are_refused():
    with pytest.raises(ConfigError, match="start"):
        WalkTask(start=(1.0,))
    with pytest.raises(ConfigError, match="duration"):
        WalkTask(duration=-1)
    with pytest.raises(ConfigError, match="whole number"):
        WalkTask(duration=1.011)
    with pytest.raises(ConfigError, match="energy_limit"):
        WalkTask().problem(energy_limit=-5)


@pytest.mark.parametrize(
    "settings, match",
    [
        ({"duration": True}, "duration must be a number, got bool"),
        ({"timestep": "0.002"}, "timestep must be a number, got str"),
        ({"start": (True, 0.0)}, "start must be a pair of numbers"),
        ({"target": "9,6"}, "target must be a pair of numbers"),
        ({"target": (1e6, 6.0)}, "within ±100 m"),
        ({"duration": 1e9}, "at most 3600 s"),
        ({"duration": 3600.0, "timestep": 1e-4}, "needs 6042 MiB; at most 1024 MiB"),
    ],
)
def test_settings_that_are_not_numbers_or_would_not_fit_in_memory_are_refused_before_allocating(settings, match):
    with pytest.raises(ConfigError, match=match):
        WalkTask(**settings)


def test_heading_is_an_argument_away():
    task = WalkTask(start=(0.0, 0.0), heading=90.0, target=(0.0, 5.0), duration=4.0)
    o = task.run(REFERENCE_GAIT)
    assert o.trajectory[0, 2] == pytest.approx(math.pi / 2)
    assert not o.fell and o.distance < 4.5


def test_problem_unconstrained_and_constrained():
    task = WalkTask(duration=2.0)
    p = task.problem()
    assert isinstance(p, alliance.Problem)
    assert p.name == "walk" and p.version == PROBLEM_VERSION + p.version[len(PROBLEM_VERSION) :]
    assert WalkTask().problem().version == "nao_v1/walk_v1/gait_v1"
    assert p.names == PARAMETER_NAMES and p.dim == 9 and p.resource_limits == ()
    e = p.evaluate(np.array(REFERENCE_GAIT))
    o = task.run(REFERENCE_GAIT)
    assert e.objective == o.distance and not e.failed
    assert set(e.info) >= {"speed", "energy", "fell", "fall_time"}
    pc = task.problem(energy_limit=1.0)
    ec = pc.evaluate(np.array(REFERENCE_GAIT))
    assert ec.resources == (o.energy,) and not pc.feasible(ec)
    # the evaluation function is picklable and works after the trip
    clone = pickle.loads(pickle.dumps(pc.function))
    assert clone(np.array(REFERENCE_GAIT)).objective == o.distance
    # out-of-range input is a failed evaluation through the problem, never a crash
    bad = p.evaluate(np.array([2.0] + [0.0] * 8))
    assert bad.failed and "period" in bad.message


def test_divergence_is_a_failed_evaluation(monkeypatch):
    import alliance.walk.task as task_module

    def diverge(*args, **kwargs):
        raise task_module.SimulationDiverged("NaN in the state at t = 0.100 s")

    monkeypatch.setattr(task_module, "_simulate", diverge)
    e = WalkTask(duration=1.0).problem(energy_limit=10.0).evaluate(np.array(REFERENCE_GAIT))
    assert e.failed and "diverged" in e.message and e.resources == (math.inf,)


def test_a_real_nan_is_caught_as_divergence():
    import alliance.walk.task as task_module

    task = WalkTask(duration=1.0)
    model, data = _data_for(task.timestep)

    def poison(m, d):
        d.qvel[8] = math.nan

    with pytest.raises(task_module.SimulationDiverged):
        _simulate(task, np.array(REFERENCE_GAIT), model, data, poison)
    # and the next episode is clean again
    assert not WalkTask(duration=1.0).run(REFERENCE_GAIT).fell


def test_the_walking_problem_names_its_physics_engine_so_that_another_mujoco_does_not_resume_its_runs():
    engine = f"mujoco {mujoco.__version__}"
    assert WalkTask(duration=1.0).problem().engine == engine
    assert WalkTask(duration=1.0).problem(energy_limit=500.0, episodes=2, fall_limit=0.5).engine == engine
