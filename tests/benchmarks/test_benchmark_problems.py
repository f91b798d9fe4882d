"""The benchmark's problems give their known optimum at their known optimal point, which is feasible, and the
CEC 2006 ones agree with pymoo's definitions."""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import optimizers
import problems

NAMES = list(problems.PROBLEMS)
PYMOO_NAMES = {"g01": "g1", "g04": "g4", "g06": "g6", "g07": "g7", "g08": "g8", "g10": "g10"}


def test_the_issue_s_problems_are_there():
    assert {"sphere9", "rastrigin9", "g01", "g04", "g06"} <= set(NAMES)
    assert len([n for n in NAMES if n.startswith("g")]) >= 4


@pytest.mark.parametrize("name", NAMES)
def test_known_optimum_at_known_point(name):
    spec = problems.get(name)
    x = np.array(spec.optimum_x)
    assert x.shape == (spec.dim,)
    low, high = np.array(spec.bounds).T
    assert np.all(low <= x) and np.all(x <= high), "the optimal point must lie in the box"
    f, g = spec.function(x)
    assert f == pytest.approx(spec.optimum, abs=1e-8 * max(1.0, abs(spec.optimum)))
    assert len(g) == spec.n_constraints
    assert max(g, default=0.0) <= 1e-9, f"the known optimum must be feasible; max g = {max(g)}"


@pytest.mark.parametrize("name", NAMES)
def test_alliance_problem_sees_the_optimum_as_feasible(name):
    spec = problems.get(name)
    problem = spec.problem()
    evaluation = problem.evaluate(np.array(spec.optimum_x))
    assert problem.n_resources == spec.n_constraints
    assert evaluation.objective == pytest.approx(spec.optimum, abs=1e-8 * max(1.0, abs(spec.optimum)))
    if spec.n_constraints == 0 or name in ("g01", "g08"):  # the others sit on active constraints, up to rounding
        assert problem.feasible(evaluation)
    assert spec.within(evaluation.objective)


@pytest.mark.parametrize("name", ["sphere9", "rastrigin9", "ellipsoid9"])
def test_unconstrained_optimum_is_off_centre(name):
    spec = problems.get(name)
    centre = np.array(spec.bounds).mean(axis=1)
    assert not np.allclose(centre, spec.optimum_x)
    assert spec.function(centre)[0] > 1.0
    rng = np.random.default_rng(0)
    for _ in range(100):  # f* is the minimum: no random point is below it
        assert spec.function(rng.uniform(-5.12, 5.12, spec.dim))[0] >= spec.optimum


@pytest.mark.parametrize("name", list(PYMOO_NAMES))
def test_cec2006_formulas_match_pymoo(name):
    pytest.importorskip("pymoo", reason="needs pymoo, of the test and bench extras: pip install -e '.[test]'")
    from pymoo.problems import get_problem

    spec = problems.get(name)
    reference = get_problem(PYMOO_NAMES[name])
    np.testing.assert_allclose(reference.xl, np.array(spec.bounds)[:, 0])
    np.testing.assert_allclose(reference.xu, np.array(spec.bounds)[:, 1])
    assert float(reference.pareto_front()[0, 0]) == pytest.approx(spec.optimum, rel=1e-9, abs=1e-6)
    rng = np.random.default_rng(1)
    points = rng.uniform(reference.xl, reference.xu, (50, spec.dim))
    F, G = reference.evaluate(points, return_values_of=["F", "G"])
    for point, f_ref, g_ref in zip(points, F[:, 0], G):
        f, g = spec.function(point)
        assert f == pytest.approx(f_ref, rel=1e-12, abs=1e-9)
        np.testing.assert_allclose(g, g_ref, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name, share", [("sphere9_limit", 0.5), ("sphere9_tight", 0.012)])
def test_the_linear_limits_bind_and_leave_the_stated_share_feasible(name, share):
    spec = problems.get(name)
    problem = spec.problem()
    unconstrained = np.full(spec.dim, problems.SHIFT)
    assert not problem.feasible(problem.evaluate(unconstrained)), "the limit must cut off the sphere's optimum"
    points = np.random.default_rng(2).uniform(-5.12, 5.12, (20000, spec.dim))
    feasible = np.mean([spec.function(p)[1][0] <= 0 for p in points])
    assert feasible == pytest.approx(share, rel=0.2)
    rng = np.random.default_rng(3)  # f* is the minimum over the feasible set: no feasible point is below it
    for p in points[[spec.function(p)[1][0] <= 0 for p in points]][:200]:
        assert spec.function(p)[0] >= spec.optimum
    for _ in range(50):  # nor any point of the limit's boundary near the optimum
        d = rng.normal(size=spec.dim)
        d -= d.mean()
        boundary = np.array(spec.optimum_x) + 0.3 * d / np.linalg.norm(d)
        assert spec.function(boundary)[0] >= spec.optimum


def test_within_one_percent_rule():
    g04 = problems.get("g04")  # f* = -30665.5: 1% is 306.7
    assert g04.within(g04.optimum + 300) and not g04.within(g04.optimum + 310)
    sphere = problems.get("sphere9")  # f* = 0: an absolute 0.01
    assert sphere.within(0.0099) and not sphere.within(0.011)


def test_one_run_and_its_report():
    run = optimizers.run_one("random", "g04", seed=0, budget=100)
    assert not run.error
    assert run.evaluations == 100
    assert 0.0 < run.objective_s < run.wall_s
    assert run.overhead_ms > 0.0
    assert run.feasible == math.isfinite(run.final)
    meta = {"command": "test", "date": "today", "elapsed_s": 1.0, "workers": 1, "machine": ["- test"]}
    text, _ = optimizers.report([run], meta)
    assert "### g04" in text and "| random |" in text


def test_the_dask_overhead_stand_in_burns_the_cpu_time_it_is_given():
    """The stand-in spends its durations on the CPU, as the kernel counts this process's time (through psutil,
    as the benchmark counts its workers'), not waiting, and says how much it spent."""
    pytest.importorskip(
        "psutil", reason="dask_overhead counts CPU time with psutil, in the bench extra: pip install -e '.[bench]'"
    )
    import dask_overhead

    before = dask_overhead._cpu_of_tree()
    burnt = dask_overhead.spin([40.0, 60.0])
    counted = dask_overhead._cpu_of_tree() - before
    assert burnt >= 0.100
    assert counted >= 0.100 - 0.02, f"the kernel counted {counted:.3f} s of CPU for 0.100 s spun"  # 10 ms ticks
