"""The reflex registry: what a reflex declares, the law it runs each control step, and the gains of a controller."""

from __future__ import annotations

import math
import types
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from alliance.errors import ConfigError
from alliance.walk._registry import Registry
from alliance.walk.state import BipedState

__all__ = [
    "OFFSETS",
    "REGISTRY",
    "Reflex",
    "ReflexGains",
    "ReflexLaw",
    "check_gain",
    "check_gain_type",
    "get_reflex",
    "register_reflex",
    "unregister_reflex",
]

#: The gait's inputs a reflex can add its term to (the keyword arguments of :meth:`Gait.step
#: <alliance.walk.gait.Gait.step>`, ``bend_offset`` and so on): the torso bend (both hip pitches), both ankle rolls,
#: and the swing leg's hip roll times its sin ψ.
OFFSETS: tuple[str, ...] = ("bend", "roll", "step")


class ReflexLaw(Protocol):
    """A reflex's control law for one episode, built by :attr:`Reflex.law` from the gain and the control period.

    It is called once per control step, with the state read at the start of the step, before the gait's targets
    are computed; what it returns is added to the gait input its reflex acts on (:attr:`Reflex.acts_on`). It may
    keep state from one step to the next (a moving average, say): a new one is built for every episode.
    """

    def __call__(self, state: BipedState, heading: float) -> float:
        """The reflex's term for this control step, rad.

        Args:
            state: The named views of the biped's state (:class:`~alliance.walk.state.BipedState`).
            heading: The torso's heading, rad, as read at the start of the step.
        """
        ...


@dataclass(frozen=True)
class Reflex:
    """A reflex of the walking controller (beyond the paper): what it is called and how it acts.

    Args:
        key: Its gain's name in :class:`~alliance.walk.WalkTask`'s ``reflexes``, gait files and problem
            versions (``"balance"``): a Python identifier.
        name: What it is called in messages (``"balance reflex"``).
        unit: What one unit of its gain is (``"rad of torso bend per m/s of forward speed"``).
        most: Its largest gain (the smallest is 0: the reflex off), > 0.
        symbol: The gain's symbol in the docs (``"k"``).
        acts_on: The gait input its term is added to, one of :data:`OFFSETS`.
        law: Builds its control law for one episode from ``(gain, control period in s)``, with gain > 0.

    Raises:
        ConfigError: On a malformed declaration.
    """

    key: str
    name: str
    unit: str
    most: float
    symbol: str
    acts_on: str
    law: Callable[[float, float], ReflexLaw]

    def __post_init__(self) -> None:
        if not (isinstance(self.key, str) and self.key.isidentifier()):
            raise ConfigError(f"a reflex's key must be a Python identifier, got {self.key!r}")
        for name in ("name", "unit", "symbol"):
            if not (isinstance(getattr(self, name), str) and getattr(self, name).strip()):
                raise ConfigError(f"reflex {self.key}: {name} must be a non-empty string, got {getattr(self, name)!r}")
        if isinstance(self.most, bool) or not isinstance(self.most, int | float) or not 0.0 < self.most < math.inf:
            raise ConfigError(f"reflex {self.key}: most must be a positive finite gain, got {self.most!r}")
        if self.acts_on not in OFFSETS:
            raise ConfigError(f"reflex {self.key}: acts_on must be one of {', '.join(OFFSETS)}, got {self.acts_on!r}")
        if not callable(self.law):
            raise ConfigError(f"reflex {self.key}: law must be callable (gain, period) -> law, got {self.law!r}")
        object.__setattr__(self, "most", float(self.most))


_REFLEXES: Registry[Reflex] = Registry(
    Reflex,
    lambda reflex: reflex.key,
    "a reflex with the key {key} is registered already",
    "unknown reflex {key}: the reflexes are {known}",
)
#: The registered reflexes by key, in registration order (a read-only view: change it with
#: :func:`register_reflex`).
REGISTRY: Mapping[str, Reflex] = _REFLEXES.view


def register_reflex(reflex: Reflex) -> Reflex:
    """Add a reflex to :data:`REGISTRY`, after the others (a reflex's module calls it once, at import).

    A task that walks with it names it in the worker processes too, so register it in a module the workers
    import (the built-in reflexes are registered by importing :mod:`alliance.walk.reflexes`).

    Returns:
        ``reflex``.

    Raises:
        ConfigError: If it is not a :class:`Reflex` or its key is taken.
    """
    return _REFLEXES.add(reflex)


def unregister_reflex(key: str) -> None:
    """Remove the reflex ``key`` from :data:`REGISTRY` (for tests); tasks that walk with it can no longer run.

    Raises:
        ConfigError: If no reflex has that key.
    """
    _REFLEXES.remove(key)


def get_reflex(key: str) -> Reflex:
    """The registered reflex ``key``.

    Raises:
        ConfigError: If no reflex has that key (the message names the registered ones).
    """
    return _REFLEXES.get(key)


def check_gain_type(key: str, value: Any) -> None:
    """Refuse a gain that is not a number (a bool is not one), as :class:`~alliance.walk.WalkTask` words it."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(f"{key} must be a number, got {type(value).__name__} {value!r}")


def check_gain(reflex: Reflex, value: Any) -> float:
    """The gain of ``reflex`` as a float, checked to be a number in [0, ``reflex.most``].

    Raises:
        ConfigError: If it is not a number or out of its range.
    """
    check_gain_type(reflex.key, value)
    gain = float(value)
    if not (math.isfinite(gain) and 0.0 <= gain <= reflex.most):
        raise ConfigError(
            f"{reflex.key} must be a gain in [0, {reflex.most:g}] rad per m/s (0: no {reflex.name}), got {value!r}"
        )
    return gain


class ReflexGains(Mapping[str, float]):
    """The reflex gains of a walking controller: reflex key -> gain, frozen and hashable.

    Only the reflexes that are on (gain > 0) are kept, in :data:`REGISTRY` order, so two settings that walk the
    same are equal; reading a reflex that is off with :meth:`gain` gives 0.0.

    Args:
        gains: Reflex key -> gain, each key registered, each gain a number in [0, the reflex's ``most``].

    Raises:
        ConfigError: On an unknown reflex or a bad gain.

    Example:
        >>> gains = ReflexGains({"side_balance": 0.4, "balance": 0.2, "side_step": 0})
        >>> dict(gains), gains.gain("side_step")
        ({'balance': 0.2, 'side_balance': 0.4}, 0.0)
        >>> gains == ReflexGains({"balance": 0.2, "side_balance": 0.4}) and not ReflexGains()
        True
    """

    __slots__ = ("_gains",)

    def __init__(self, gains: Mapping[str, Any] | None = None) -> None:
        gains = {} if gains is None else gains
        if not isinstance(gains, Mapping):
            raise ConfigError(f"reflex gains must be a mapping reflex -> gain, got {gains!r}")
        for key in gains:
            get_reflex(key)
        checked = {key: check_gain(reflex, gains[key]) for key, reflex in REGISTRY.items() if key in gains}
        self._gains: Mapping[str, float] = types.MappingProxyType({k: g for k, g in checked.items() if g})

    def gain(self, key: str) -> float:
        """The gain of reflex ``key``; 0.0 when it is off (or not a reflex)."""
        return self._gains.get(key, 0.0)

    def __getitem__(self, key: str) -> float:
        return self._gains[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._gains)

    def __len__(self) -> int:
        return len(self._gains)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, Mapping):
            return dict(self._gains) == dict(other)
        return NotImplemented

    def __hash__(self) -> int:
        return hash(tuple(self._gains.items()))

    def __repr__(self) -> str:
        return f"ReflexGains({dict(self._gains)!r})"

    def __reduce__(self) -> tuple[type[ReflexGains], tuple[dict[str, float]]]:
        # rebuilt (and checked) from the plain gains: a worker process registers its reflexes at import
        return (ReflexGains, (dict(self._gains),))
