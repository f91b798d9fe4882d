"""Checks of settings that several optimizers and the command line share, each written once."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from alliance.errors import ConfigError

__all__ = ["check_batch", "check_budget", "check_integer", "check_limit"]


def check_budget(budget: Any, name: str = "budget") -> int:
    """A budget: a positive whole number of evaluations.

    Args:
        budget: The value to check.
        name: How the caller names it in the message (``"--budget"`` on the command line).

    Returns:
        The budget as an ``int``.

    Raises:
        ConfigError: If it is not a whole number >= 1.
    """
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer) or budget <= 0:
        raise ConfigError(f"{name} must be a positive whole number of evaluations, got {budget!r}")
    return int(budget)


def check_batch(batch: Any, name: str = "batch") -> int:
    """A batch size: points asked at once, an integer >= 1.

    Args:
        batch: The value to check.
        name: How the caller names it in the message.

    Returns:
        The batch size.

    Raises:
        ConfigError: If it is not an integer >= 1.
    """
    return check_integer(batch, name, 1)


def check_integer(value: Any, name: str, minimum: int) -> int:
    """An integer setting (not a bool) of at least ``minimum``.

    Args:
        value: The value to check.
        name: How the caller names it in the message.
        minimum: The smallest value allowed.

    Returns:
        The value as an ``int``.

    Raises:
        ConfigError: If it is not an integer >= ``minimum``.
    """
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_limit(limit: Any, name: str, unit: str) -> float:
    """A resource limit: a positive, finite number.

    Args:
        limit: The value to check.
        name: How the caller names it (``"energy_limit"``, ``"--energy-limit"``).
        unit: Its unit, in words (``"joules"``).

    Returns:
        The limit as a float.

    Raises:
        ConfigError: If it is not a number, or not positive and finite.
    """
    try:
        value = float(limit)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a number of {unit}, got {limit!r}") from exc
    if not (value > 0 and math.isfinite(value)):
        raise ConfigError(f"{name} must be a positive number of {unit}, got {limit!r}")
    return value
