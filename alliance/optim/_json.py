"""JSON that a user wrote (``--option``, ``--perturb``, ``--arm``, parameters files), read with its numbers bounded.

Python's ``json`` turns a run of digits into an ``int`` of any size, and past 4,300 digits raises a
``ValueError`` that names none of what the user typed; a number far larger than any setting takes is of no use
either. :func:`loads_bounded` refuses, with :class:`~alliance.errors.ConfigError`, any whole number of more than
:data:`MAX_DIGITS` digits, and JSON nested deeper than Python can read, before anything is converted. Floats
are read as Python reads them (``1e400`` is ``inf``): each setting's own check bounds them.
"""

from __future__ import annotations

import json
from typing import Any

from alliance.errors import ConfigError

__all__ = ["MAX_DIGITS", "loads_bounded"]

#: The most digits of a whole number that is read (a seed of 2^64 has 20; every count and size fits in 19).
MAX_DIGITS = 30


def _bounded_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_DIGITS:
        raise ConfigError(f"a whole number of {digits} digits ({text[:12]}...): at most {MAX_DIGITS} are read")
    return int(text)


def loads_bounded(text: str | bytes, what: str) -> Any:
    """Parse JSON text whose whole numbers have at most :data:`MAX_DIGITS` digits.

    Args:
        text: The JSON text.
        what: What it is, for the message (``"--option batch"``).

    Returns:
        The value.

    Raises:
        json.JSONDecodeError: If it is not JSON (the caller's message says what was expected).
        ConfigError: If a whole number is too long, or the value is nested too deeply.

    Example:
        >>> loads_bounded('{"batch": 4}', "--option")
        {'batch': 4}
        >>> loads_bounded("1" * 40, "--option batch")
        Traceback (most recent call last):
        ...
        alliance.errors.ConfigError: --option batch: a whole number of 40 digits (111111111111...): at most 30 are read
    """
    try:
        return json.loads(text, parse_int=_bounded_int)
    except ConfigError as exc:
        raise ConfigError(f"{what}: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{what}: JSON nested too deeply") from None
