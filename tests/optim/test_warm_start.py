"""Warm starts (``x0``): CMA-ES and the adaptive and covariance-adapted AAs begin at a given point, and refuse a bad one."""

import numpy as np
import pytest

from alliance import ConfigError, Problem, make_optimizer, minimize

WARM = ["cma", "alliance-adaptive", "alliance-cma"]
#: The first search scale of each warm method's options.
SCALE = {"cma": "sigma0", "alliance-adaptive": "side0", "alliance-cma": "sigma0"}
SPHERE = Problem([(-5, 5)] * 9, lambda x: float(((x - 3.7) ** 2).sum()))
NEAR = [3.6] * 9  # 0.3 from the optimum; the box's centre is 11 away


def _first_ask(method, **options):
    return np.array(make_optimizer(SPHERE, method, 100, 0, **options).ask())


@pytest.mark.parametrize("method", WARM)
def test_a_warm_start_searches_near_its_point(method):
    points = _first_ask(method, x0=NEAR, **{SCALE[method]: 0.03})  # 0.3 of the range of 10
    # CMA-ES samples a normal law of s.d. 0.3 around x0; the AA's box has half-side 0.15
    reach = 5 * 0.3 if method in ("cma", "alliance-cma") else 0.15 + 1e-12
    assert np.abs(points - 3.6).max() <= reach, "every first point within the scale of x0"
    assert np.abs(points.mean(axis=0) - 3.6).max() < 0.25
    cold = _first_ask(method)
    assert np.abs(cold - 3.6).max() > 2.0, "without x0 the first points spread over the box"


def test_the_adaptive_aa_evaluates_its_starting_point_first():
    points = _first_ask("alliance-adaptive", x0=NEAR, side0=0.1)
    assert points[0].tolist() == NEAR
    assert np.all(np.abs(points[1:] - 3.6) <= 0.5 + 1e-12), "the other tribes in the box of side 0.1 x range"
    result = minimize(SPHERE, "alliance-adaptive", 30, 0, x0=NEAR, side0=0.1)
    assert result.extra["box_side"][0] == pytest.approx(0.1)


@pytest.mark.parametrize("method", WARM)
def test_a_warm_start_near_the_optimum_beats_a_cold_start_and_repeats(method):
    warm = minimize(SPHERE, method, 300, 1, x0=NEAR, **{SCALE[method]: 0.05})
    cold = minimize(SPHERE, method, 300, 1)
    assert warm.objective < 0.1 < cold.objective
    assert minimize(SPHERE, method, 300, 1, x0=NEAR, **{SCALE[method]: 0.05}) == warm
    assert make_optimizer(SPHERE, method, 10, 0, x0=NEAR).configuration()["x0"] == pytest.approx(NEAR)


@pytest.mark.parametrize("restart", ["global", "local"])
def test_an_adaptive_restart_returns_to_the_first_box_not_the_whole_range(restart):
    def plateau(x):
        return float(min(1.0, 50.0 * ((x - 3.9) ** 2).sum()))

    problem = Problem([(-5, 5)] * 3, plateau)
    options = dict(restart_below=0.05, patience=3, contract=0.5, n_tribes=5, restart=restart, shape="fixed")
    warm = minimize(problem, "alliance-adaptive", 2000, 0, x0=[-4.0] * 3, side0=0.1, **options)
    assert warm.extra["restarts"] >= 2
    sides = warm.extra["box_side"]
    assert max(sides) <= 0.1 * 1.2 + 1e-12, "never wider than side0 grown once (after a new search's first iteration)"
    assert sum(abs(v - 0.1) < 1e-12 for v in sides) >= warm.extra["restarts"] + 1, "each restart's box is side0"
    cold = minimize(problem, "alliance-adaptive", 2000, 0, **options)
    assert cold.extra["restarts"] >= 2 and 1.0 in cold.extra["box_side"][1:], "without x0: the whole range"


def test_cma_restarts_from_the_starting_point_too():
    flat = Problem([(-5, 5)] * 4, lambda x: 1.0)  # pycma stops on a flat fitness at once, and restarts
    optimizer = make_optimizer(flat, "cma", 400, 0, x0=[4.0] * 4, sigma0=0.01)
    asked = []
    while not optimizer.stop():
        points = optimizer.ask()
        asked += points
        optimizer.tell(points, [flat.evaluate(p) for p in points])
    assert optimizer.result.extra["restarts"] >= 2
    assert np.abs(np.array(asked) - 4.0).max() < 0.6, "no restart left the neighbourhood of x0"


@pytest.mark.parametrize("method", WARM)
@pytest.mark.parametrize(
    "x0,message",
    [
        ([1.0] * 8, r"x0 must have one value per variable \(9\), got 8"),
        ([1.0] * 8 + [6.0], r"x0 lies outside the bounds: variable 8 is 6, expected within \[-5, 5\]"),
        ([1.0] * 8 + [float("nan")], "x0 must be a list of"),
        ("1,2,3", "x0 must be a list of"),
        ([True] * 9, "x0 must be a list of"),
    ],
)
def test_a_bad_starting_point_is_refused_by_name(method, x0, message):
    with pytest.raises(ConfigError, match=message):
        minimize(SPHERE, method, 10, 0, x0=x0)


def test_side0_needs_x0_and_a_fraction_of_the_range():
    with pytest.raises(ConfigError, match="side0=0.2 sizes the box around x0; give x0 too"):
        minimize(SPHERE, "alliance-adaptive", 10, 0, side0=0.2)
    with pytest.raises(ConfigError, match=r"side0 \(0.01\) must exceed restart_below \(0.02\)"):
        minimize(SPHERE, "alliance-adaptive", 10, 0, x0=NEAR, side0=0.01)
    for bad in (0.0, 1.5, "0.2"):
        with pytest.raises(ConfigError, match="side0 must be a fraction of the range in"):
            minimize(SPHERE, "alliance-adaptive", 10, 0, x0=NEAR, side0=bad)
