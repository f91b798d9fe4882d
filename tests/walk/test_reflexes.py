"""Reflexes as data: the registry, the gains a task holds, and a reflex defined and registered in this file alone,
which a task walks with, which changes the trajectory and shows in the problem version, and which is gone after."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from alliance.errors import ConfigError
from alliance.walk import (
    REFERENCE_GAIT,
    Reflex,
    ReflexGains,
    WalkTask,
    register_reflex,
    unregister_reflex,
)
from alliance.walk.reflexes import REGISTRY, balance, sideways, stepping
from alliance.walk.state import BipedState
from alliance.walk.task import (
    MAX_BALANCE,
    MAX_SIDE_BALANCE,
    MAX_SIDE_STEP,
    REFLEX_GAINS,
    REFLEXES,
)


class SwayLaw:
    """Both ankles roll against the sideways speed itself: r = −k·u (no average: it leans against any sidestep)."""

    def __init__(self, gain: float, period: float) -> None:
        self.gain = gain

    def __call__(self, state: BipedState, heading: float) -> float:
        return -self.gain * state.sideways_speed(heading)


SWAY = Reflex(
    key="sway",
    name="sway reflex",
    unit="rad of ankle roll per m/s of sideways speed",
    most=0.5,
    symbol="k_u",
    acts_on="roll",
    law=SwayLaw,
)


@pytest.fixture
def sway():
    register_reflex(SWAY)
    try:
        yield SWAY
    finally:
        unregister_reflex("sway")


def test_the_built_in_reflexes_are_one_module_each_and_the_tasks_table_reads_the_registry() -> None:
    assert REFLEXES == ("balance", "side_balance", "side_step") == tuple(REGISTRY)
    assert REFLEX_GAINS is REGISTRY
    assert (REGISTRY["balance"], REGISTRY["side_balance"], REGISTRY["side_step"]) == (
        balance.BALANCE,
        sideways.SIDE_BALANCE,
        stepping.SIDE_STEP,
    )
    assert [REFLEX_GAINS[k].most for k in REFLEXES] == [MAX_BALANCE, MAX_SIDE_BALANCE, MAX_SIDE_STEP] == [2.0, 1.0, 1.0]
    assert [REFLEX_GAINS[k].symbol for k in REFLEXES] == ["k", "k_s", "k_p"]
    assert REFLEX_GAINS["side_balance"].name == "sideways reflex"
    assert REFLEX_GAINS["side_step"].unit == "rad of the swing leg's hip roll per m/s of change in sideways speed"
    with pytest.raises(TypeError):
        REGISTRY["mine"] = SWAY  # type: ignore[index]


def test_a_reflex_registered_in_a_test_alone_walks_changes_the_trajectory_and_is_in_the_version(sway) -> None:
    assert tuple(REFLEX_GAINS)[-1] == "sway" and REFLEXES == ("balance", "side_balance", "side_step")
    plain = WalkTask(duration=2.0)
    swaying = WalkTask(duration=2.0, reflexes={"sway": 0.3})
    assert swaying.reflexes == {"sway": 0.3} and swaying.reflexes.gain("sway") == 0.3
    a, b = plain.run(REFERENCE_GAIT), swaying.run(REFERENCE_GAIT)
    assert not np.array_equal(a.trajectory, b.trajectory) and a.energy != b.energy
    again = swaying.run(REFERENCE_GAIT)
    assert np.array_equal(again.trajectory, b.trajectory) and again.energy == b.energy
    assert swaying.problem().version.endswith(";dt=0.002;sway=0.3")
    both = WalkTask(duration=2.0, balance=0.2, reflexes={"sway": 0.3})
    assert both.problem().version.endswith(";balance=0.2;sway=0.3")  # in the registry's order
    with pytest.raises(ConfigError, match=r"sway must be a gain in \[0, 0.5\] rad per m/s \(0: no sway reflex\)"):
        WalkTask(reflexes={"sway": 0.8})


def test_two_reflexes_on_one_gait_input_add_up(sway) -> None:
    # the sway reflex and the sideways reflex both roll the ankles: neither replaces the other
    roll = WalkTask(duration=2.0, side_balance=0.4).run(REFERENCE_GAIT)
    both = WalkTask(duration=2.0, side_balance=0.4, reflexes={"sway": 0.3}).run(REFERENCE_GAIT)
    sway_only = WalkTask(duration=2.0, reflexes={"sway": 0.3}).run(REFERENCE_GAIT)
    assert len({roll.distance, both.distance, sway_only.distance}) == 3


def test_after_unregister_the_reflex_is_unknown() -> None:
    register_reflex(SWAY)
    task = WalkTask(duration=1.0, reflexes={"sway": 0.1})
    with pytest.raises(ConfigError, match="'sway' is registered already"):
        register_reflex(SWAY)
    unregister_reflex("sway")
    assert "sway" not in REFLEX_GAINS
    with pytest.raises(ConfigError, match=r"unknown reflex 'sway': the reflexes are balance, side_balance, side_step"):
        WalkTask(reflexes={"sway": 0.1})
    with pytest.raises(ConfigError, match="unknown reflex 'sway'"):
        task.run(REFERENCE_GAIT)  # a task made while it was registered cannot walk without it
    with pytest.raises(ConfigError, match="unknown reflex 'sway'"):
        unregister_reflex("sway")


def test_the_gains_are_one_frozen_value_and_the_three_settings_read_and_write_it() -> None:
    task = WalkTask(balance=0.2, side_step=0.4)
    assert isinstance(task.reflexes, ReflexGains) and dict(task.reflexes) == {"balance": 0.2, "side_step": 0.4}
    assert (task.balance, task.side_balance, task.side_step) == (0.2, 0.0, 0.4)
    assert task == WalkTask(reflexes={"side_step": 0.4, "balance": 0.2}) == WalkTask(reflexes=task.reflexes)
    assert hash(task) == hash(WalkTask(reflexes={"side_step": 0.4, "balance": 0.2, "side_balance": 0}))
    assert WalkTask(balance=0.0) == WalkTask() and not WalkTask().reflexes
    assert WalkTask(balance=0.3, reflexes={"balance": 0.2}).balance == 0.3  # the setting names the gain
    assert dataclasses.replace(task, timestep=0.001).reflexes == task.reflexes
    assert dataclasses.replace(task, balance=0.0) == WalkTask(side_step=0.4)
    assert pickle.loads(pickle.dumps(task)) == task and pickle.loads(pickle.dumps(task)).side_step == 0.4
    with pytest.raises(AttributeError):
        task.reflexes = ReflexGains()  # type: ignore[misc]
    with pytest.raises(ConfigError, match="reflexes must be a mapping"):
        WalkTask(reflexes=[("balance", 0.2)])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"key": "not a key"}, "Python identifier"),
        ({"most": 0.0}, "most must be a positive finite gain"),
        ({"acts_on": "knee"}, "acts_on must be one of bend, roll, step"),
        ({"law": 0.3}, "law must be callable"),
        ({"name": ""}, "name must be a non-empty string"),
    ],
)
def test_a_malformed_declaration_is_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        dataclasses.replace(SWAY, **kwargs)
