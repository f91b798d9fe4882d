r"""The reflexes of the walking controller (beyond the paper), as data: one module per reflex, one registry.

A reflex reads the biped's state once per control step and adds a term to one input of the gait
(:mod:`alliance.walk.gait`): the torso bend, both ankle rolls, or the swing leg's hip roll. Each is declared
by a :class:`Reflex` (its key, name, the unit and largest value of its gain, its symbol, the input it acts on,
and its control law), registered in :data:`REGISTRY`; a task walks with the reflexes its ``reflexes`` gains turn
on (:class:`ReflexGains`, ``WalkTask(reflexes={"balance": 0.2})``), composed each control step by
:class:`~alliance.walk.controller.WalkController`. With every gain 0 the controller is the paper's.

The built-in reflexes, in order (the formulas are in their modules):

- ``balance`` (:mod:`~alliance.walk.reflexes.balance`): b^fb = −k·v on the torso bend, v the forward speed;
- ``side_balance`` (:mod:`~alliance.walk.reflexes.sideways`): r^fb = −k_s·(u − ū) on both ankle rolls, u the
  sideways speed and ū its moving average;
- ``side_step`` (:mod:`~alliance.walk.reflexes.stepping`): p^fb = k_p·(u − ū) on the swing leg's hip roll.

A new reflex is one module that declares it and calls :func:`register_reflex`, and its test: the task, its
version tag, gait files and the controller read the registry.

Example:
    >>> list(REGISTRY)
    ['balance', 'side_balance', 'side_step']
    >>> REGISTRY["side_step"].name, REGISTRY["side_step"].most
    ('stepping reflex', 1.0)
"""

from alliance.walk.reflexes._registry import (
    OFFSETS,
    REGISTRY,
    Reflex,
    ReflexGains,
    ReflexLaw,
    check_gain,
    check_gain_type,
    get_reflex,
    register_reflex,
    unregister_reflex,
)
from alliance.walk.reflexes.balance import BALANCE, MAX_BALANCE, balance_bend
from alliance.walk.reflexes.sideways import (
    MAX_SIDE_BALANCE,
    SIDE_BALANCE,
    SIDE_TIME_CONSTANT,
    SidewaysAverage,
)
from alliance.walk.reflexes.stepping import MAX_SIDE_STEP, SIDE_STEP

__all__ = [
    "BALANCE",
    "MAX_BALANCE",
    "MAX_SIDE_BALANCE",
    "MAX_SIDE_STEP",
    "OFFSETS",
    "REGISTRY",
    "SIDE_BALANCE",
    "SIDE_STEP",
    "SIDE_TIME_CONSTANT",
    "Reflex",
    "ReflexGains",
    "ReflexLaw",
    "SidewaysAverage",
    "balance_bend",
    "check_gain",
    "check_gain_type",
    "get_reflex",
    "register_reflex",
    "unregister_reflex",
]
