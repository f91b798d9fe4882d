"""The registry of named gaits: parameters and reflex gains together, each with a line of provenance.

A named gait (:class:`NamedGait`) is what a user picks by name (``alliance walk --preset stepping``): the 9
gait parameters of :mod:`alliance.walk.gait` and the gains of the reflexes it walks with (a gait found with a
reflex at one gain is a different controller under another, so the two travel together). The numbers
themselves, with what was measured of them, are the constants of :mod:`alliance.walk.gait`
(:data:`~alliance.walk.gait.REFERENCE_GAIT`, ...); this module names them.

The built-in entries, in order:

- ``reference``: the hand-tuned gait, no reflex;
- ``robust``: the open-loop gait of the robust search with a hard fall limit, no reflex;
- ``balanced``: the fastest gait that falls in at most 2-3 of 100 held-out episodes with the balance reflex;
- ``sidestep``: the gait found for the balance and sideways reflexes, with both;
- ``stepping``: the gait of ``sidestep`` with all three reflexes.

A new named gait is one call of :func:`register_gait` (in the module that defines it) and its test.

Example:
    >>> gait = named_gait("stepping")
    >>> gait.params == named_gait("sidestep").params, dict(gait.gains)
    (True, {'balance': 0.2, 'side_balance': 0.4, 'side_step': 0.4})
    >>> gait.gain("side_step"), named_gait("reference").gain("balance")
    (0.4, 0.0)
"""

from __future__ import annotations

import types
from collections.abc import Mapping
from dataclasses import dataclass

from alliance.errors import ConfigError, ProblemError
from alliance.walk._registry import Registry
from alliance.walk.gait import (
    BALANCED_GAIN,
    BALANCED_GAIT,
    REFERENCE_GAIT,
    ROBUST_GAIT,
    SIDESTEP_BALANCE,
    SIDESTEP_GAIT,
    SIDESTEP_SIDE_BALANCE,
    STEPPING_BALANCE,
    STEPPING_SIDE_BALANCE,
    STEPPING_SIDE_STEP,
    check_params,
)
from alliance.walk.reflexes import ReflexGains

__all__ = ["GAITS", "NamedGait", "named_gait", "register_gait", "unregister_gait"]


@dataclass(frozen=True)
class NamedGait:
    """A gait a user picks by name: its 9 parameters and the reflex gains it walks with.

    Args:
        name: The name it is picked by (``"reference"``, ``"stepping"``, ...), non-empty, without spaces.
        params: The 9 gait parameters, in :data:`~alliance.walk.gait.PARAMETER_NAMES` order (checked with
            :func:`~alliance.walk.gait.check_params`); kept as a tuple of floats.
        gains: Reflex key (:data:`~alliance.walk.reflexes.REGISTRY`) -> gain, for the reflexes it walks with; a
            gain of 0 (off) is dropped. Kept as a read-only mapping in the reflexes' order.
        provenance: One line: where the gait came from.

    Raises:
        ConfigError: On a bad name, parameters, an unknown reflex, a gain out of its range, or a provenance that
            is empty or more than one line.

    Example:
        >>> gait = NamedGait("mine", (0.5, 20, 15, 0, 0, 5, 0, 0, 0.2), {"balance": 0.1}, "a test of mine")
        >>> gait.params[1], gait.gain("balance"), gait.gain("side_step")
        (20.0, 0.1, 0.0)
    """

    name: str
    params: tuple[float, ...]
    gains: Mapping[str, float]
    provenance: str

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or self.name != self.name.strip() or " " in self.name:
            raise ConfigError(f"a named gait's name must be a non-empty word, got {self.name!r}")
        try:
            params = tuple(float(v) for v in check_params(self.params))
        except ProblemError as exc:
            raise ConfigError(f"named gait {self.name}: {exc}") from exc
        try:
            gains = ReflexGains(self.gains)
        except ConfigError as exc:
            raise ConfigError(f"named gait {self.name}: {exc}") from exc
        if not isinstance(self.provenance, str) or not self.provenance.strip() or "\n" in self.provenance:
            raise ConfigError(f"named gait {self.name}: provenance must be one line of text, got {self.provenance!r}")
        object.__setattr__(self, "params", params)
        object.__setattr__(self, "gains", types.MappingProxyType(dict(gains)))

    def gain(self, reflex: str) -> float:
        """The gain it walks with for ``reflex`` (a key of :data:`~alliance.walk.reflexes.REGISTRY`); 0.0 where
        it does not walk with that reflex."""
        return self.gains.get(reflex, 0.0)


_GAITS: Registry[NamedGait] = Registry(
    NamedGait,
    lambda gait: gait.name,
    "a gait named {key} is registered already",
    "unknown gait {key}: expected one of {known}",
)
#: The named gaits by name, in registration order (a read-only view: change it with :func:`register_gait`).
GAITS: Mapping[str, NamedGait] = _GAITS.view


def named_gait(name: str) -> NamedGait:
    """The named gait called ``name``.

    Raises:
        ConfigError: If no gait has that name (the message names the known ones).

    Example:
        >>> named_gait("balanced").gains["balance"]
        0.2
    """
    return _GAITS.get(name)


def register_gait(gait: NamedGait) -> NamedGait:
    """Add a named gait to :data:`GAITS`, after the others.

    Returns:
        ``gait``.

    Raises:
        ConfigError: If it is not a :class:`NamedGait` or its name is taken.
    """
    return _GAITS.add(gait)


def unregister_gait(name: str) -> None:
    """Remove the named gait called ``name`` from :data:`GAITS` (for tests).

    Raises:
        ConfigError: If no gait has that name.
    """
    _GAITS.remove(name)


register_gait(
    NamedGait(
        "reference", REFERENCE_GAIT, {}, "hand-tuned to walk the paper's scenario without falling (docs/walking.md)"
    )
)
register_gait(
    NamedGait(
        "robust",
        ROBUST_GAIT,
        {},
        "the adaptive AA's robust search with a hard fall limit, candidate 1853 (docs/research/robustness.md, section (c))",
    )
)
register_gait(
    NamedGait(
        "balanced",
        BALANCED_GAIT,
        {"balance": BALANCED_GAIN},
        "#81 of the adaptive AA's search from CMA-ES's fast gait, with the balance reflex (docs/research/robustness.md, (e), (i))",
    )
)
register_gait(
    NamedGait(
        "sidestep",
        SIDESTEP_GAIT,
        {"balance": SIDESTEP_BALANCE, "side_balance": SIDESTEP_SIDE_BALANCE},
        "#133 of the adaptive AA's search from #478 with the balance and sideways reflexes (docs/research/robustness.md, (k))",
    )
)
register_gait(
    NamedGait(
        "stepping",
        SIDESTEP_GAIT,
        {"balance": STEPPING_BALANCE, "side_balance": STEPPING_SIDE_BALANCE, "side_step": STEPPING_SIDE_STEP},
        "the gait of sidestep with all three reflexes, gains chosen on 800 development episodes (docs/research/robustness.md, (l))",
    )
)
