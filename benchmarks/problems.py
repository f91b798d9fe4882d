"""Standard test problems with known optima, for ``benchmarks/optimizers.py`` and ``research/aa_ablation.py``.

Each problem is a :class:`BenchmarkProblem`: the box, an evaluate function ``x -> (f, g)`` on one point,
the known optimum ``f*`` and a point ``x*`` that attains it. Constraints are inequalities ``g_i(x) <= 0``;
they become the resources of an :class:`alliance.Problem` with every limit at ``0.0``.

Unconstrained, 9 variables in ``[-5.12, 5.12]``, shifted off-centre so that methods that sample the
centre of the box first gain nothing (the optimum is at ``x*_i = SHIFT = 1.2345`` for every ``i``):

- ``sphere9``:    ``f(x) = sum z_i^2``,                               ``z = x - SHIFT``, ``f* = 0``;
- ``rastrigin9``: ``f(x) = 10 n + sum (z_i^2 - 10 cos(2 pi z_i))``, ``z = x - SHIFT``, ``f* = 0``;
- ``ellipsoid9``: ``f(x) = sum 10^(4 (i-1)/(n-1)) z_i^2`` (condition number 1e4), ``f* = 0``.

The shifted sphere with one linear resource ``r(x) = sum x_i`` (the AA's own kind of problem, a hard limit):

- ``sphere9_limit``: ``r(x) <= 0``, which cuts off the unconstrained optimum (half the box is feasible);
  the optimum is the projection of ``x*`` on the limit, ``x_i = 0``, ``f* = 9 SHIFT^2``;
- ``sphere9_tight``: ``r(x) <= -20``, which leaves about 1.2% of the box feasible; ``x_i = -20/9``,
  ``f* = 9 (SHIFT + 20/9)^2``.

Constrained, from the CEC 2006 special session (Liang et al., *Problem definitions and evaluation criteria
for the CEC 2006 special session on constrained real-parameter optimization*, 2006), inequality
constraints only. The formulas are written here for one point (pymoo's vectorised versions cost about
40 us per single-point call); ``tests/benchmarks/test_benchmark_problems.py`` checks them against pymoo's
``G1``, ``G4``, ``G6``, ``G7``, ``G8`` and ``G10`` at random points.

- ``g01``: 13 variables,  9 linear constraints,            ``f* = -15``;
- ``g04``:  5 variables,  6 nonlinear constraints,         ``f* = -30665.538671783``;
- ``g06``:  2 variables,  2 nonlinear constraints,         ``f* = -6961.813875580`` (a tiny feasible region);
- ``g07``: 10 variables,  3 linear + 5 nonlinear,          ``f* = 24.306209068``;
- ``g08``:  2 variables,  2 nonlinear constraints,         ``f* = -0.095825041418`` (multimodal; the box
  starts at 1e-5 rather than 0, as pymoo's, to keep clear of the objective's pole at ``x_1 = 0``);
- ``g10``:  8 variables,  3 linear + 3 nonlinear,          ``f* = 7049.248020529`` (about 0.001% feasible).

The known optimal points of G04, G06 and G07 lie on active nonlinear constraints and are given to about
12 digits, so there ``max g_i(x*)`` is ``0`` only up to rounding (below ``1e-9``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

import alliance

__all__ = ["PROBLEMS", "SHIFT", "BenchmarkProblem", "get"]

SHIFT = 1.2345  # location of the sphere's and Rastrigin's optimum in every coordinate
DIM = 9  # dimension of the sphere and Rastrigin problems (the paper's gait has 9 parameters)


@dataclass(frozen=True)
class BenchmarkProblem:
    """A test problem with a known optimum.

    Attributes:
        name: Short name (``"sphere9"``, ``"g01"``, ...).
        bounds: ``(d, 2)`` box.
        function: ``x -> (objective, constraint values)``; feasible iff every constraint value ``<= 0``.
        n_constraints: Number of inequality constraints (``0`` when unconstrained).
        optimum: Known optimal objective ``f*``.
        optimum_x: A point where ``f(x*) = f*``.
        description: One line for the table.
    """

    name: str
    bounds: tuple[tuple[float, float], ...]
    function: Callable[[np.ndarray], tuple[float, tuple[float, ...]]]
    n_constraints: int
    optimum: float
    optimum_x: tuple[float, ...]
    description: str

    @property
    def dim(self) -> int:
        """Number of variables."""
        return len(self.bounds)

    def problem(
        self, function: Callable[[np.ndarray], tuple[float, tuple[float, ...]]] | None = None
    ) -> alliance.Problem:
        """The :class:`alliance.Problem`: the objective, and the constraint values as resources limited to 0.

        Args:
            function: Stand-in for :attr:`function` with the same results (e.g. one that times it).
        """
        function = function or self.function
        if self.n_constraints == 0:
            return alliance.Problem(self.bounds, _objective_only(function), name=self.name)
        return alliance.Problem(self.bounds, function, resource_limits=(0.0,) * self.n_constraints, name=self.name)

    def within(self, value: float, rel: float = 0.01) -> bool:
        """Whether ``value`` is within ``rel`` of the optimum: ``|f - f*| <= rel * max(|f*|, 1)``."""
        return abs(value - self.optimum) <= rel * max(abs(self.optimum), 1.0)


class _objective_only:
    """``x -> f`` from ``x -> (f, ())``; a class so that it pickles."""

    def __init__(self, function: Callable[[np.ndarray], tuple[float, tuple[float, ...]]]) -> None:
        self.function = function

    def __call__(self, x: np.ndarray) -> float:
        return self.function(x)[0]


# -- unconstrained ------------------------------------------------------------------------------------
def sphere(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """Shifted sphere, ``sum (x_i - SHIFT)^2``."""
    z = x - SHIFT
    return float(z @ z), ()


def rastrigin(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """Shifted Rastrigin, ``10 n + sum (z_i^2 - 10 cos(2 pi z_i))`` with ``z = x - SHIFT``."""
    z = x - SHIFT
    return float(10.0 * z.size + z @ z - 10.0 * np.cos(2.0 * math.pi * z).sum()), ()


def ellipsoid(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """Shifted ellipsoid of condition 1e4, ``sum 10^(4 (i-1)/(n-1)) (x_i - SHIFT)^2``."""
    z = x - SHIFT
    return float(_ELLIPSOID_WEIGHTS[: z.size] @ (z * z)), ()


_ELLIPSOID_WEIGHTS = 10.0 ** (4.0 * np.arange(DIM) / (DIM - 1))


def sphere_limit(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """The shifted sphere, and the linear resource ``sum x_i - 0`` (limit 0)."""
    z = x - SHIFT
    return float(z @ z), (float(x.sum()),)


def sphere_tight(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """The shifted sphere, and the linear resource ``sum x_i + 20`` (limit 0: ``sum x_i <= -20``)."""
    z = x - SHIFT
    return float(z @ z), (float(x.sum()) + TIGHT,)


TIGHT = 20.0  # sphere9_tight: sum x_i <= -TIGHT


# -- CEC 2006 ---------------------------------------------------------------------------------------------
def g01(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """CEC 2006 G01 (13 variables, 9 linear inequality constraints)."""
    x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11, x12, x13 = x.tolist()
    f = (
        5.0 * (x1 + x2 + x3 + x4)
        - 5.0 * (x1 * x1 + x2 * x2 + x3 * x3 + x4 * x4)
        - (x5 + x6 + x7 + x8 + x9 + x10 + x11 + x12 + x13)
    )
    g = (
        2 * x1 + 2 * x2 + x10 + x11 - 10,
        2 * x1 + 2 * x3 + x10 + x12 - 10,
        2 * x2 + 2 * x3 + x11 + x12 - 10,
        -8 * x1 + x10,
        -8 * x2 + x11,
        -8 * x3 + x12,
        -2 * x4 - x5 + x10,
        -2 * x6 - x7 + x11,
        -2 * x8 - x9 + x12,
    )
    return f, g


def g04(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """CEC 2006 G04 (5 variables, 6 nonlinear inequality constraints)."""
    x1, x2, x3, x4, x5 = x.tolist()
    f = 5.3578547 * x3 * x3 + 0.8356891 * x1 * x5 + 37.293239 * x1 - 40792.141
    u = 85.334407 + 0.0056858 * x2 * x5 + 0.0006262 * x1 * x4 - 0.0022053 * x3 * x5
    v = 80.51249 + 0.0071317 * x2 * x5 + 0.0029955 * x1 * x2 + 0.0021813 * x3 * x3
    w = 9.300961 + 0.0047026 * x3 * x5 + 0.0012547 * x1 * x3 + 0.0019085 * x3 * x4
    return f, (-u, u - 92.0, 90.0 - v, v - 110.0, 20.0 - w, w - 25.0)


def g06(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """CEC 2006 G06 (2 variables, 2 nonlinear inequality constraints)."""
    x1, x2 = x.tolist()
    f = (x1 - 10.0) ** 3 + (x2 - 20.0) ** 3
    return f, (-((x1 - 5.0) ** 2) - (x2 - 5.0) ** 2 + 100.0, (x1 - 6.0) ** 2 + (x2 - 5.0) ** 2 - 82.81)


def g07(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """CEC 2006 G07 (10 variables, 3 linear and 5 nonlinear inequality constraints)."""
    x1, x2, x3, x4, x5, x6, x7, x8, x9, x10 = x.tolist()
    f = (
        x1 * x1
        + x2 * x2
        + x1 * x2
        - 14 * x1
        - 16 * x2
        + (x3 - 10) ** 2
        + 4 * (x4 - 5) ** 2
        + (x5 - 3) ** 2
        + 2 * (x6 - 1) ** 2
        + 5 * x7 * x7
        + 7 * (x8 - 11) ** 2
        + 2 * (x9 - 10) ** 2
        + (x10 - 7) ** 2
        + 45
    )
    g = (
        4 * x1 + 5 * x2 - 3 * x7 + 9 * x8 - 105,
        10 * x1 - 8 * x2 - 17 * x7 + 2 * x8,
        -8 * x1 + 2 * x2 + 5 * x9 - 2 * x10 - 12,
        3 * (x1 - 2) ** 2 + 4 * (x2 - 3) ** 2 + 2 * x3 * x3 - 7 * x4 - 120,
        5 * x1 * x1 + 8 * x2 + (x3 - 6) ** 2 - 2 * x4 - 40,
        x1 * x1 + 2 * (x2 - 2) ** 2 - 2 * x1 * x2 + 14 * x5 - 6 * x6,
        0.5 * (x1 - 8) ** 2 + 2 * (x2 - 4) ** 2 + 3 * x5 * x5 - x6 - 30,
        -3 * x1 + 6 * x2 + 12 * (x9 - 8) ** 2 - 7 * x10,
    )
    return f, g


def g08(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """CEC 2006 G08 (2 variables, 2 nonlinear inequality constraints)."""
    x1, x2 = x.tolist()
    f = -(math.sin(2 * math.pi * x1) ** 3) * math.sin(2 * math.pi * x2) / (x1**3 * (x1 + x2))
    return f, (x1 * x1 - x2 + 1.0, 1.0 - x1 + (x2 - 4.0) ** 2)


def g10(x: np.ndarray) -> tuple[float, tuple[float, ...]]:
    """CEC 2006 G10 (8 variables, 3 linear and 3 nonlinear inequality constraints)."""
    x1, x2, x3, x4, x5, x6, x7, x8 = x.tolist()
    return x1 + x2 + x3, (
        -1.0 + 0.0025 * (x4 + x6),
        -1.0 + 0.0025 * (x5 + x7 - x4),
        -1.0 + 0.01 * (x8 - x5),
        -x1 * x6 + 833.33252 * x4 + 100.0 * x1 - 83333.333,
        -x2 * x7 + 1250.0 * x5 + x2 * x4 - 1250.0 * x4,
        -x3 * x8 + 1250000.0 + x3 * x5 - 2500.0 * x5,
    )


_G06_X2 = 5.0 - math.sqrt(100.0 - (14.095 - 5.0) ** 2)  # on the first constraint's circle

PROBLEMS: dict[str, BenchmarkProblem] = {
    p.name: p
    for p in (
        BenchmarkProblem(
            "sphere9",
            ((-5.12, 5.12),) * DIM,
            sphere,
            0,
            0.0,
            (SHIFT,) * DIM,
            f"sphere, 9-D, optimum at x_i = {SHIFT}",
        ),
        BenchmarkProblem(
            "rastrigin9",
            ((-5.12, 5.12),) * DIM,
            rastrigin,
            0,
            0.0,
            (SHIFT,) * DIM,
            f"Rastrigin, 9-D, optimum at x_i = {SHIFT}",
        ),
        BenchmarkProblem(
            "ellipsoid9",
            ((-5.12, 5.12),) * DIM,
            ellipsoid,
            0,
            0.0,
            (SHIFT,) * DIM,
            f"ellipsoid of condition 1e4, 9-D, optimum at x_i = {SHIFT}",
        ),
        BenchmarkProblem(
            "sphere9_limit",
            ((-5.12, 5.12),) * DIM,
            sphere_limit,
            1,
            DIM * SHIFT**2,
            (0.0,) * DIM,
            "sphere, 9-D, with the linear limit sum x_i <= 0 (binding; half the box feasible)",
        ),
        BenchmarkProblem(
            "sphere9_tight",
            ((-5.12, 5.12),) * DIM,
            sphere_tight,
            1,
            DIM * (SHIFT + TIGHT / DIM) ** 2,
            (-TIGHT / DIM,) * DIM,
            "sphere, 9-D, with the linear limit sum x_i <= -20 (binding; 1.2% of the box feasible)",
        ),
        BenchmarkProblem(
            "g01",
            ((0.0, 1.0),) * 9 + ((0.0, 100.0),) * 3 + ((0.0, 1.0),),
            g01,
            9,
            -15.0,
            (1.0,) * 9 + (3.0,) * 3 + (1.0,),
            "CEC 2006 G01, 13-D, 9 linear constraints",
        ),
        BenchmarkProblem(
            "g04",
            ((78.0, 102.0), (33.0, 45.0), (27.0, 45.0), (27.0, 45.0), (27.0, 45.0)),
            g04,
            6,
            -30665.538671783,
            (78.0, 33.0, 29.9952560256815985, 45.0, 36.7758129057882073),
            "CEC 2006 G04, 5-D, 6 nonlinear constraints",
        ),
        BenchmarkProblem(
            "g06",
            ((13.0, 100.0), (0.0, 100.0)),
            g06,
            2,
            -6961.813875580,
            (14.095, _G06_X2),
            "CEC 2006 G06, 2-D, 2 nonlinear constraints",
        ),
        BenchmarkProblem(
            "g07",
            ((-10.0, 10.0),) * 10,
            g07,
            8,
            24.306209068,
            (
                2.171997834812,
                2.363679362798,
                8.773925117415,
                5.095984215855,
                0.990655966387,
                1.430578427576,
                1.321647038816,
                9.828728107011,
                8.280094195305,
                8.375923511901,
            ),
            "CEC 2006 G07, 10-D, 3 linear + 5 nonlinear constraints",
        ),
        BenchmarkProblem(
            "g08",
            ((1e-5, 10.0), (1e-5, 10.0)),
            g08,
            2,
            -0.0958250414180359,
            (1.22797135260752599, 4.24537336612274885),
            "CEC 2006 G08, 2-D, 2 nonlinear constraints",
        ),
        BenchmarkProblem(
            "g10",
            ((100.0, 10000.0),) + ((1000.0, 10000.0),) * 2 + ((10.0, 1000.0),) * 5,
            g10,
            6,
            7049.24802052867,
            (
                579.306685017979589,
                1359.97067807935605,
                5109.97065743133317,
                182.01769963061534,
                295.601173702746792,
                217.982300369384632,
                286.41652592786852,
                395.601173702746735,
            ),
            "CEC 2006 G10, 8-D, 3 linear + 3 nonlinear constraints",
        ),
    )
}


def get(name: str) -> BenchmarkProblem:
    """The benchmark problem ``name`` (one of :data:`PROBLEMS`)."""
    try:
        return PROBLEMS[name]
    except KeyError:
        raise KeyError(f"unknown benchmark problem {name!r}; expected one of: {', '.join(PROBLEMS)}") from None
