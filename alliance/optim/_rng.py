"""Seeds and random streams.

Every stochastic object takes ``seed: int | numpy.random.Generator | None`` and converts it once with
:func:`as_generator`. Some peer libraries draw from process-global generators (DEAP from :mod:`random`,
pycma from :mod:`numpy.random`); :class:`IsolatedGlobalRNG` gives each optimizer its own saved copy of those
global states, swapped in only while that library runs, so that no global seeding leaks to the caller and
two optimizers in one process do not disturb each other.
"""

from __future__ import annotations

import random

import numpy as np

from alliance.errors import ConfigError

__all__ = ["IsolatedGlobalRNG", "as_generator", "fresh_seed", "seed_int"]

Seed = int | np.random.Generator | None


def as_generator(seed: Seed) -> np.random.Generator:
    """Return a NumPy generator for ``seed`` (an int, a generator used as is, or None for fresh entropy)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None:
        return np.random.default_rng()
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, a numpy Generator or None, got {seed!r}")
    return np.random.default_rng(int(seed))


def fresh_seed() -> int:
    """A seed drawn from the operating system's entropy (that of a fresh ``SeedSequence``), for a run asked
    for fresh entropy that records which seed it got, so that it can be repeated."""
    entropy = np.random.SeedSequence().entropy
    # NumPy types the entropy as that of any SeedSequence; one made without entropy draws a single int
    if not isinstance(entropy, int):
        raise TypeError(f"expected a fresh SeedSequence to draw an int entropy, got {type(entropy).__name__}")
    return entropy


def seed_int(rng: np.random.Generator) -> int:
    """A 32-bit integer seed drawn from ``rng``, for libraries that take an int seed."""
    return int(rng.integers(2**31 - 1))


class IsolatedGlobalRNG:
    """A private copy of the global :mod:`random` and :mod:`numpy.random` states.

    Args:
        seed: Integer seed for both private states.

    Example:
        >>> iso = IsolatedGlobalRNG(3)
        >>> with iso:
        ...     a = random.random()
        >>> with IsolatedGlobalRNG(3):
        ...     b = random.random()
        >>> a == b
        True
    """

    def __init__(self, seed: int) -> None:
        outer_py, outer_np = random.getstate(), np.random.get_state()
        random.seed(seed)
        np.random.seed(seed % 2**32)
        self._py, self._np = random.getstate(), np.random.get_state()
        random.setstate(outer_py)
        np.random.set_state(outer_np)
        self._outer: tuple | None = None

    def __enter__(self) -> IsolatedGlobalRNG:
        self._outer = (random.getstate(), np.random.get_state())
        random.setstate(self._py)
        np.random.set_state(self._np)
        return self

    def __exit__(self, *exc: object) -> None:
        self._py, self._np = random.getstate(), np.random.get_state()
        assert self._outer is not None
        random.setstate(self._outer[0])
        np.random.set_state(self._outer[1])
        self._outer = None
