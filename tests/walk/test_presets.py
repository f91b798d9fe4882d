"""The registry of named gaits: the built-in presets' parameters and gains, lookups, registration."""

from __future__ import annotations

import types

import pytest

from alliance.errors import ConfigError
from alliance.walk import (
    BALANCED_GAIN,
    BALANCED_GAIT,
    GAITS,
    REFERENCE_GAIT,
    ROBUST_GAIT,
    SIDESTEP_GAIT,
    NamedGait,
    WalkTask,
    named_gait,
    register_gait,
    unregister_gait,
)

#: Every built-in preset as the CLI's three tables held it before the registry: parameters, then the balance,
#: sideways and stepping gains (0: the preset does not walk with that reflex).
BUILT_IN = {
    "reference": (REFERENCE_GAIT, 0.0, 0.0, 0.0),
    "robust": (ROBUST_GAIT, 0.0, 0.0, 0.0),
    "balanced": (BALANCED_GAIT, 0.2, 0.0, 0.0),
    "sidestep": (SIDESTEP_GAIT, 0.2, 0.2, 0.0),
    "stepping": (SIDESTEP_GAIT, 0.2, 0.4, 0.4),
}


def test_the_built_in_presets_in_order() -> None:
    assert tuple(GAITS)[: len(BUILT_IN)] == tuple(BUILT_IN)
    assert BALANCED_GAIN == 0.2


@pytest.mark.parametrize("name", list(BUILT_IN))
def test_a_preset_holds_its_parameters_and_only_the_gains_it_walks_with(name: str) -> None:
    params, balance, side_balance, side_step = BUILT_IN[name]
    gait = named_gait(name)
    assert gait is GAITS[name] and gait.name == name
    assert gait.params == params and all(type(v) is float for v in gait.params)
    gains = {"balance": balance, "side_balance": side_balance, "side_step": side_step}
    assert {key: gait.gain(key) for key in gains} == gains
    expected = {key: gain for key, gain in gains.items() if gain}
    assert dict(gait.gains) == expected
    assert isinstance(gait.gains, types.MappingProxyType)
    assert gait.provenance.strip() and "\n" not in gait.provenance
    task = WalkTask(reflexes=gait.gains)  # a task walks with a preset's gains as they are
    assert (task.balance, task.side_balance, task.side_step) == (balance, side_balance, side_step)


def test_presets_are_read_only() -> None:
    with pytest.raises(TypeError):
        GAITS["mine"] = named_gait("reference")  # type: ignore[index]
    with pytest.raises(TypeError):
        named_gait("balanced").gains["balance"] = 0.3  # type: ignore[index]
    with pytest.raises(AttributeError):
        named_gait("balanced").params = REFERENCE_GAIT  # type: ignore[misc]


def test_an_unknown_name_says_which_names_there_are() -> None:
    with pytest.raises(ConfigError, match="unknown gait 'fastest'.*reference, robust, balanced, sidestep, stepping"):
        named_gait("fastest")


def test_a_gait_registered_in_a_test_is_usable_and_gone_after_unregister() -> None:
    mine = NamedGait("mine", (0.5, 20, 15, 0, 0, 5, 0, 0, 0.2), {"side_step": 0.3, "balance": 0.0}, "made up in a test")
    assert register_gait(mine) is mine
    try:
        assert named_gait("mine") is mine and tuple(GAITS)[-1] == "mine"
        assert mine.params == (0.5, 20.0, 15.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.2)
        assert dict(mine.gains) == {"side_step": 0.3} and mine.gain("balance") == 0.0
        with pytest.raises(ConfigError, match="'mine' is registered already"):
            register_gait(NamedGait("mine", REFERENCE_GAIT, {}, "again"))
    finally:
        unregister_gait("mine")
    assert "mine" not in GAITS
    with pytest.raises(ConfigError, match="unknown gait 'mine'"):
        named_gait("mine")
    with pytest.raises(ConfigError, match="unknown gait 'mine'"):
        unregister_gait("mine")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"params": (0.5,) * 8}, "expected 9 gait parameters"),
        ({"params": (2.0, *REFERENCE_GAIT[1:])}, "period must be in"),
        ({"gains": {"wobble": 0.1}}, "unknown reflex 'wobble'"),
        ({"gains": {"balance": 3.0}}, r"bad: balance must be a gain in \[0, 2\] rad per m/s \(0: no balance reflex\)"),
        ({"gains": {"side_step": -0.1}}, "side_step must be a gain in"),
        ({"gains": {"balance": True}}, "must be a number"),
        ({"gains": [("balance", 0.1)]}, "must be a mapping"),
        ({"provenance": "two\nlines"}, "one line"),
        ({"provenance": ""}, "one line"),
        ({"name": ""}, "non-empty word"),
    ],
)
def test_a_malformed_named_gait_is_refused(kwargs: dict, match: str) -> None:
    settings = {"name": "bad", "params": REFERENCE_GAIT, "gains": {}, "provenance": "a test"} | kwargs
    with pytest.raises(ConfigError, match=match):
        NamedGait(**settings)
