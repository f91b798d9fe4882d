"""Small problems shared by the optimizer tests."""

import numpy as np
import pytest

from alliance import Problem

SHIFT = 1.3


def shifted_sphere(x: np.ndarray) -> float:
    return float(((x - SHIFT) ** 2).sum())


def easy_constrained(x: np.ndarray) -> tuple[float, list[float]]:
    """Sphere around 2, with one resource: sum(x) <= 4 on [-5, 5]^d (about half the box is feasible)."""
    return float(((x - 2.0) ** 2).sum()), [float(x.sum())]


@pytest.fixture
def sphere9():
    return Problem([(-5.0, 5.0)] * 9, shifted_sphere, name="sphere")


@pytest.fixture
def easy_constrained4():
    return Problem([(-5.0, 5.0)] * 4, easy_constrained, resource_limits=(4.0,), name="easy")
