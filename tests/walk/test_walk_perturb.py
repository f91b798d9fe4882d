"""Perturbed episodes: reproducible, each kind moves what it should, the cached model untouched, clear errors."""

import dataclasses
import json
import math

import mujoco
import numpy as np
import pytest

from alliance.errors import ConfigError
from alliance.walk import (
    JOINT_NAMES,
    PERTURBATIONS,
    REFERENCE_GAIT,
    Perturbation,
    PerturbationSample,
    WalkTask,
    build_model,
)
from alliance.walk.perturb import (
    BODY_NAMES,
    DEFAULT,
    DEFAULT_SCALES,
    FIXED_STEP,
    KINDS,
    NONE,
    PUSH_DURATION,
    PUSH_SECTORS,
    START,
    Push,
)
from alliance.walk.robot import MOTOR_KV
from alliance.walk.task import _data_for

TASK = WalkTask(duration=1.0)


def _same(a, b) -> bool:
    """Two outcomes equal bit for bit, trajectory included."""
    return a == b and np.array_equal(a.trajectory, b.trajectory)


def _model_arrays(model) -> dict:
    out = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        try:
            value = getattr(model, name)
        except Exception:
            continue
        if isinstance(value, np.ndarray):
            out[name] = value.copy()
    out["timestep"] = model.opt.timestep
    out["meaninertia"] = model.stat.meaninertia
    return out


def _seen(perturbation, seed=0, task=TASK, params=REFERENCE_GAIT):
    """The outcome, and the model and data after the 10th control step (feet on the ground), as seen in it."""
    seen = {}
    steps = []

    def grab(m, d):
        steps.append(d.time)
        if len(steps) == 10:
            seen.update(
                model=m,
                timestep=m.opt.timestep,
                mass=m.body_mass.copy(),
                subtree=float(m.body_subtreemass[1]),
                gain=m.actuator_gainprm[:, 0].copy(),
                bias=m.actuator_biasprm[:, 2].copy(),
                contacts=d.contact.friction[: d.ncon, 0].copy(),
                ncon=d.ncon,
            )

    outcome = task.episode(params, perturbation, seed, on_step=grab)
    return outcome, seen


# ------------------------------------------------------------------ reproducible, and a perturbation


def test_a_perturbed_episode_is_reproducible_and_differs_from_the_unperturbed_one():
    a = TASK.episode(REFERENCE_GAIT, DEFAULT, seed=11)
    TASK.episode(REFERENCE_GAIT, DEFAULT, seed=12)  # another draw in between: nothing carries over
    TASK.episode(REFERENCE_GAIT, Perturbation.of("friction"), seed=13)
    b = TASK.episode(REFERENCE_GAIT, DEFAULT, seed=11)
    assert _same(a, b) and a.perturbation == b.perturbation
    plain = TASK.run(REFERENCE_GAIT)
    assert a.distance != plain.distance and a.energy != plain.energy
    assert not np.array_equal(a.trajectory, plain.trajectory)
    assert TASK.episode(REFERENCE_GAIT, DEFAULT, seed=12).distance != a.distance


def test_a_drawn_sample_replays_the_episode():
    a = TASK.episode(REFERENCE_GAIT, START, seed=None)  # fresh entropy, kept in the sample
    assert isinstance(a.perturbation.seed, int)
    assert _same(TASK.episode(REFERENCE_GAIT, START, seed=a.perturbation.seed), a)
    assert _same(TASK.episode(REFERENCE_GAIT, a.perturbation), a)
    rng = np.random.default_rng(5)
    g = TASK.episode(REFERENCE_GAIT, START, seed=rng)
    assert _same(TASK.episode(REFERENCE_GAIT, START, seed=g.perturbation.seed), g)


def test_each_kind_draws_from_its_own_stream():
    """A kind's draw depends on the seed and its own scale only: common random numbers across perturbations."""
    full = DEFAULT.sample(3)
    assert Perturbation.of("friction").sample(3).friction == full.friction
    assert Perturbation.of("mass").sample(3).mass == full.mass
    assert Perturbation.of("push").sample(3).push == full.push
    half, whole = Perturbation(start_position=0.05).sample(3), Perturbation(start_position=0.1).sample(3)
    assert whole.start_offset == pytest.approx(tuple(2 * v for v in half.start_offset), rel=1e-15)


def test_the_draws_stay_within_their_scales():
    duration = 4.0
    samples = [DEFAULT.sample(seed, duration=duration) for seed in range(200)]
    start = np.array([s.start_offset for s in samples])
    assert np.abs(start).max() <= 0.05 and np.abs(start).max() > 0.045
    assert max(abs(s.heading_offset) for s in samples) <= 5.0
    joints = np.array([s.joint_offsets for s in samples])
    assert joints.shape == (200, 22) and np.abs(joints).max() <= math.radians(1.0)
    friction = [s.friction for s in samples]
    assert 0.7 <= min(friction) < 0.75 and 1.25 < max(friction) <= 1.3
    mass = np.array([s.mass for s in samples])
    assert mass.shape == (200, len(BODY_NAMES)) and mass.min() >= 0.95 and mass.max() <= 1.05
    gain = np.array([s.motor_gain for s in samples])
    assert gain.shape == (200, 22) and gain.min() >= 0.9 and gain.max() <= 1.1
    for s in samples:
        assert s.push.impulse == pytest.approx(1.0, rel=1e-12)
        ticks = s.push.time / 0.02
        assert abs(ticks - round(ticks)) < 1e-9 and 0.0 <= s.push.time <= duration - PUSH_DURATION + 1e-9
    assert {s.timestep for s in samples} == {0.002, 0.001}


# ------------------------------------------------------------------ each kind moves what it should


def test_a_mass_factor_changes_the_models_total_mass():
    pristine = build_model()
    outcome, seen = _seen(Perturbation(mass=0.05), seed=2)
    factors = np.array(outcome.perturbation.mass)
    np.testing.assert_allclose(seen["mass"][1:], pristine.body_mass[1:] * factors, rtol=1e-15)
    assert abs(seen["mass"].sum() - pristine.body_mass.sum()) > 1e-4
    # MuJoCo's derived constants follow (mj_setConst)
    assert seen["subtree"] == pytest.approx(seen["mass"].sum(), rel=1e-12)
    assert outcome.distance != TASK.run(REFERENCE_GAIT).distance


def test_friction_changes_a_contacts_friction():
    outcome, seen = _seen(Perturbation(friction=0.3), seed=4)
    f = outcome.perturbation.friction
    assert f != 1.0 and seen["ncon"] > 0
    np.testing.assert_allclose(seen["contacts"], f, rtol=1e-15)  # both geoms scaled: the contact's is f·1.0
    _, plain = _seen(None)
    np.testing.assert_array_equal(plain["contacts"], 1.0)


def test_motor_gain_changes_each_motors_gain():
    outcome, seen = _seen(Perturbation(motor_gain=0.1), seed=6)
    factors = np.array(outcome.perturbation.motor_gain)
    np.testing.assert_allclose(seen["gain"], MOTOR_KV * factors, rtol=1e-15)
    np.testing.assert_allclose(seen["bias"], -MOTOR_KV * factors, rtol=1e-15)


def test_the_step_changes_the_step():
    task = WalkTask(duration=0.4)
    outcome, seen = _seen(Perturbation(timesteps=0.001), task=task)
    assert seen["timestep"] == 0.001 and outcome.perturbation.timestep == 0.001
    # and is then the episode of a task with that step, bit for bit
    assert _same(outcome, WalkTask(duration=0.4, timestep=0.001).run(REFERENCE_GAIT))
    drawn = {
        task.episode(REFERENCE_GAIT, Perturbation.of("timesteps"), seed).perturbation.timestep for seed in range(8)
    }
    assert drawn == {0.001, 0.002}


def test_a_start_offset_is_the_episode_of_a_moved_start():
    outcome = TASK.episode(REFERENCE_GAIT, Perturbation(start_position=0.05, start_heading=5.0), seed=8)
    s = outcome.perturbation
    moved = WalkTask(start=(-9.0 + s.start_offset[0], -6.0 + s.start_offset[1]), heading=s.heading_offset, duration=1.0)
    assert 0 < abs(s.heading_offset) <= 5.0 and 0 < max(map(abs, s.start_offset)) <= 0.05
    assert _same(outcome, moved.run(REFERENCE_GAIT))
    assert outcome.initial_distance == moved.initial_distance != TASK.initial_distance


def test_joint_offsets_move_the_initial_pose_and_keep_the_soles_above_the_ground():
    sample = Perturbation(joint_angles=1.0).sample(9)
    model = build_model()
    plain, moved = mujoco.MjData(model), mujoco.MjData(model)
    TASK.initial_state(model, plain)
    TASK.initial_state(model, moved, sample)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    expected = np.clip(plain.qpos[7:] + np.array(sample.joint_offsets), lo, hi)
    np.testing.assert_allclose(moved.qpos[7:], expected, atol=1e-15)
    assert np.count_nonzero(moved.qpos[7:] != plain.qpos[7:]) >= 15
    assert TASK.episode(REFERENCE_GAIT, sample).distance != TASK.run(REFERENCE_GAIT).distance
    from alliance.walk import BipedState

    assert BipedState(model, moved).lowest_sole() == pytest.approx(0.005, abs=1e-9)


def test_a_push_changes_the_trajectory_from_the_push_on():
    forces = []
    pert = Perturbation(push=2.0)
    task = WalkTask(duration=2.0)
    sample = pert.sample(1, duration=task.duration)
    outcome = task.episode(
        REFERENCE_GAIT, sample, on_step=lambda m, d: forces.append(d.xfrc_applied[m.body("torso").id].copy())
    )
    plain = task.run(REFERENCE_GAIT)
    start = round(sample.push.time / 0.02)
    forces = np.array(forces)
    np.testing.assert_array_equal(forces[start : start + 5, :2], [sample.push.force] * 5)
    assert not forces[:start].any() and not forces[start + 5 :].any() and not forces[:, 2:].any()
    assert math.hypot(*sample.push.force) * PUSH_DURATION == pytest.approx(2.0)
    # the same as the unperturbed episode up to the push, different after it
    np.testing.assert_array_equal(outcome.trajectory[: start + 1], plain.trajectory[: start + 1])
    assert not np.array_equal(outcome.trajectory[start + 2 :], plain.trajectory[start + 2 :])
    # and the next episode starts unpushed
    assert _same(task.run(REFERENCE_GAIT), plain)


def test_a_push_direction_is_the_way_the_push_moves_the_robot_relative_to_its_heading():
    task = WalkTask(duration=2.0)
    plain = task.run(REFERENCE_GAIT)
    for seed in range(4):
        sample = Perturbation(push=2.0).sample(seed, duration=task.duration)
        outcome = task.episode(REFERENCE_GAIT, sample)
        start = round(sample.push.time / 0.02)
        heading = plain.trajectory[start, 2]
        dx, dy = outcome.trajectory[start + 5, :2] - plain.trajectory[start + 5, :2]  # moved by the push
        moved = math.degrees(math.atan2(dy, dx) - heading)
        off = (sample.push.direction(heading) - moved + 180.0) % 360.0 - 180.0
        assert abs(off) < 20.0, (seed, sample.push.direction(heading), moved)


def test_push_directions_and_their_quarters():
    push = Push(1.0, (-10.0, 0.0))
    assert push.direction(0.0) == 180.0 and push.direction(math.pi) == 0.0
    assert Push(1.0, (0.0, -3.0)).direction(0.0) == -90.0  # to the right
    assert -180.0 < Push(1.0, (-10.0, -1e-9)).direction(0.0) <= 180.0
    assert [Push.sector(a) for a in (-45.0, -46.0, 134.0, 135.0, -180.0, 90.0)] == [
        "front",
        "right",
        "left",
        "back",
        "back",
        "left",
    ]
    assert set(PUSH_SECTORS) == {"front", "left", "back", "right"}


# ------------------------------------------------------------------ the cached model


def test_the_cached_model_is_unchanged_after_perturbed_episodes():
    before = {step: _model_arrays(build_model(step)) for step in (0.002, 0.001)}
    plain = TASK.run(REFERENCE_GAIT)
    for seed in range(4):
        TASK.episode(REFERENCE_GAIT, DEFAULT, seed=seed)
    TASK.episode(REFERENCE_GAIT, Perturbation(mass=0.05, friction=0.3, motor_gain=0.1, timesteps=0.001), seed=1)
    for step in (0.002, 0.001):
        after = _model_arrays(build_model(step))
        assert before[step].keys() == after.keys()
        changed = [k for k in after if not np.array_equal(before[step][k], after[k], equal_nan=True)]
        assert changed == [], f"the cached model of step {step} changed: {changed}"
    model, _ = _data_for(0.002)
    assert model is build_model(0.002)
    assert _same(TASK.run(REFERENCE_GAIT), plain)


def test_a_kind_left_off_is_not_carried_over_from_the_episode_before():
    TASK.episode(REFERENCE_GAIT, DEFAULT, seed=0)  # friction, masses, gains on the working copy
    _, seen = _seen(Perturbation(mass=0.05), seed=2)  # masses only: friction and gains pristine again
    np.testing.assert_array_equal(seen["contacts"], 1.0)
    np.testing.assert_array_equal(seen["gain"], MOTOR_KV)


def test_none_is_the_unperturbed_episode():
    plain = TASK.run(REFERENCE_GAIT)
    assert _same(TASK.episode(REFERENCE_GAIT), plain)
    o = TASK.episode(REFERENCE_GAIT, NONE, seed=1)
    assert _same(o, plain) and o.perturbation == PerturbationSample(1)
    assert plain.perturbation is None and "perturbation" not in plain.to_dict()


# ------------------------------------------------------------------ presets, parsing, records


def test_presets():
    assert NONE.kinds == () and START.kinds == ("start_position", "start_heading") and DEFAULT.kinds == KINDS
    assert PERTURBATIONS == {"none": NONE, "start": START, "default": DEFAULT, "fixed-step": FIXED_STEP}
    assert FIXED_STEP.timesteps is None and dataclasses.replace(DEFAULT, timesteps=None) == FIXED_STEP
    assert all(getattr(DEFAULT, k) == (tuple(v) if k == "timesteps" else v) for k, v in DEFAULT_SCALES.items())
    assert DEFAULT.timesteps == (0.002, 0.001) and DEFAULT.friction == 0.3 and DEFAULT.mass == 0.05


def test_parse_names_json_and_mappings():
    assert Perturbation.parse("default") is DEFAULT and Perturbation.parse(" Start ") is START
    assert Perturbation.parse('{"friction": true, "push": 2}') == Perturbation(friction=0.3, push=2.0)
    assert Perturbation.parse({"mass": 0.02, "friction": False}) == Perturbation(mass=0.02)
    assert Perturbation.parse(json.dumps(DEFAULT.to_dict())) == DEFAULT
    assert Perturbation.parse(START) is START


def test_the_sample_and_the_outcome_are_json():
    o = TASK.episode(REFERENCE_GAIT, DEFAULT, seed=3)
    d = json.loads(json.dumps(o.to_dict()))["perturbation"]
    assert d["seed"] == 3 and list(d["joint_offsets"]) == list(JOINT_NAMES) and list(d["mass"]) == list(BODY_NAMES)
    assert set(d) == {
        "seed",
        "start_offset",
        "heading_offset",
        "joint_offsets",
        "friction",
        "mass",
        "motor_gain",
        "push",
        "timestep",
    }


def test_a_perturbation_is_frozen_and_hashable():
    with pytest.raises(AttributeError):
        DEFAULT.friction = 0.1
    assert len({DEFAULT, Perturbation.of(*KINDS), START}) == 2


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"start_position": -0.05}, r"start_position must be a scale >= 0 m \(default 0.05\), got -0.05"),
        ({"push": -1}, r"push must be a scale >= 0 N·s"),
        ({"joint_angles": math.nan}, "joint_angles must be a scale >= 0"),
        ({"friction": 1.3}, r"friction must be a relative scale in \[0, 1\).*0.7-1.3.*got 1.3"),
        ({"mass": 1.0}, r"mass must be a relative scale in \[0, 1\)"),
        ({"motor_gain": 2}, r"motor_gain must be a relative scale in \[0, 1\)"),
        ({"start_heading": 200}, "start_heading must be at most 180 degrees"),
        ({"friction": "high"}, "friction must be a number"),
        ({"mass": True}, "mass must be a number"),
        ({"timesteps": 0.003}, "timesteps: the control period .* whole multiple"),
        ({"timesteps": (0.002, 0.01)}, r"timesteps: the physics step must be a number in \[1e-06, 0.005\]"),
        ({"timesteps": ()}, "timesteps must name at least one physics step"),
        ({"timesteps": "fast"}, "timesteps must be a physics step or a list"),
    ],
)
def test_bad_scales_are_refused(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        Perturbation(**kwargs)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: Perturbation.of("wind"), "unknown perturbation kind 'wind'; expected one of start_position, "),
        (lambda: Perturbation.of(mass_factor=0.1), "unknown perturbation kind 'mass_factor'"),
        (
            lambda: Perturbation.parse("strong"),
            r"unknown perturbation 'strong'; expected a preset \(none, start, "
            r"default, fixed-step\) or a JSON object",
        ),
        (lambda: Perturbation.parse('{"wind": 1}'), "unknown perturbation kind 'wind'"),
        (lambda: Perturbation.parse('{"friction": 0.2'), "not valid JSON"),
        (lambda: Perturbation.parse('{"friction": -0.2}'), "friction must be a scale >= 0"),
        (lambda: Perturbation.parse(3), "expected a perturbation preset name, JSON object or mapping"),
        (lambda: START.sample(-1), "seed must be an integer >= 0"),
        (lambda: START.sample(1.5), "seed must be an integer >= 0"),
        (lambda: START.sample(1, duration=0.0), "duration must be at least one control step"),
        (
            lambda: TASK.episode(REFERENCE_GAIT, "default", seed=1),
            r"perturbation must be an alliance.walk.Perturbation"
            r".*Perturbation.parse\(\)",
        ),
    ],
)
def test_bad_input_gets_a_clear_error(call, match):
    with pytest.raises(ConfigError, match=match):
        call()


def test_bad_gait_parameters_are_refused_before_drawing():
    from alliance.errors import ProblemError

    with pytest.raises(ProblemError, match="expected 9 gait parameters"):
        TASK.episode([0.5] * 8, DEFAULT, seed=1)


def _episode_in_a_worker(args):
    task, params, perturbation, seed = args
    o = task.episode(params, perturbation, seed)
    return o.distance, o.energy, o.joint_energy, o.trajectory.tobytes()


def test_the_same_episode_in_a_fresh_process():
    """What a worker gets (pickled task, perturbation and seed; its own model and working copy) gives the same."""
    import multiprocessing
    import pickle
    from concurrent.futures import ProcessPoolExecutor

    assert pickle.loads(pickle.dumps(DEFAULT)) == DEFAULT
    TASK.episode(REFERENCE_GAIT, Perturbation(mass=0.05), seed=99)  # some history here, none there
    here = _episode_in_a_worker((TASK, REFERENCE_GAIT, DEFAULT, 21))
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        there = pool.submit(_episode_in_a_worker, (TASK, REFERENCE_GAIT, DEFAULT, 21)).result()
    assert there == here


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"seed": -2}, "seed must be an integer >= 0"),
        ({"seed": 1, "mass": (1.0,) * 3}, "mass must hold 23 values, got 3"),
        ({"seed": 1, "friction": 0.0}, "friction factors must be positive"),
        ({"seed": 1, "motor_gain": (1.0,) * 21 + (math.nan,)}, "motor_gain factors must be positive and finite"),
        ({"seed": 1, "timestep": 0.003}, "whole multiple of the physics step"),
    ],
)
def test_a_bad_hand_made_sample_is_refused(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        PerturbationSample(**kwargs)
