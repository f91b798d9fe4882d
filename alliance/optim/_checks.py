"""Checks of settings that several optimizers and the command line share, each written once."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from alliance.errors import ConfigError

__all__ = ["check_batch", "check_budget", "check_integer", "check_limit", "check_number", "check_start", "is_number"]


def is_number(value: Any) -> bool:
    """Whether a value is a real number: an int or float (NumPy's included), not a bool or a string."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def check_number(value: Any, name: str, what: str = "a number") -> float:
    """A number given where one is expected: ``True`` and ``"1.5"`` are refused, not read as 1 and 1.5.

    Args:
        value: The value to check.
        name: How the caller names it in the message.
        what: What is expected, in words (``"a number of joules"``).

    Returns:
        The value as a float.

    Raises:
        ConfigError: If it is a bool, a string, or anything else that is not a real number.
    """
    if not is_number(value):
        raise ConfigError(f"{name} must be {what}, got {type(value).__name__} {value!r}")
    return float(value)


def check_setting(name: str, value: Any, ok: Any, expected: str) -> None:
    """A configuration's number: finite, not a bool, and ``ok(value)``; else a ConfigError naming ``expected``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or not ok(value):
        raise ConfigError(f"{name} must be {expected}, got {value!r}")


def check_start(
    x0: Any, lower: np.ndarray | None = None, upper: np.ndarray | None = None, name: str = "x0"
) -> np.ndarray:
    """A starting point: finite numbers, and, given the bounds, one per variable within them.

    Args:
        x0: The point, in the problem's units (a list, a tuple or an array).
        lower: The problem's lower bounds; ``None`` (with ``upper``) checks the numbers only, for a setting
            made before the problem is known.
        upper: The problem's upper bounds.
        name: How the caller names it in the message.

    Returns:
        The point as a new float array.

    Raises:
        ConfigError: If it is not a flat sequence of real numbers (``len(lower)`` of them), or lies outside
            the bounds.
    """
    values = list(x0) if isinstance(x0, list | tuple | np.ndarray) else None
    if values is None or not all(is_number(v) and math.isfinite(v) for v in values):
        count = "" if lower is None else f"{len(lower)} "
        raise ConfigError(f"{name} must be a list of {count}finite numbers, one per variable, got {x0!r}")
    if lower is None or upper is None:
        return np.array(values, dtype=float)
    if len(values) != len(lower):
        raise ConfigError(f"{name} must have one value per variable ({len(lower)}), got {len(values)}: {x0!r}")
    point = np.array(values, dtype=float)
    outside = [i for i in range(len(point)) if not lower[i] <= point[i] <= upper[i]]
    if outside:
        i = outside[0]
        raise ConfigError(
            f"{name} lies outside the bounds: variable {i} is {point[i]:g}, expected within [{lower[i]:g}, {upper[i]:g}]"
            + (f" ({len(outside)} variables outside)" if len(outside) > 1 else "")
        )
    return point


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
        ConfigError: If it is not a number (a bool or a string is not), or not positive and finite.
    """
    value = check_number(limit, name, f"a number of {unit}")
    if not (value > 0 and math.isfinite(value)):
        raise ConfigError(f"{name} must be a positive number of {unit}, got {limit!r}")
    return value
