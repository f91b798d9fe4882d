"""The adaptive Alliance Algorithm: the paper's when switched off, and what each component does."""

import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from alliance import ConfigError, Problem, minimize
from alliance.optim.adaptive import PAPER, AdaptiveAllianceAlgorithm
from alliance.optim.reference_aa import reference_alliance


def _constrained(x):
    return float(((x - 2.0) ** 2).sum()), [float(x.sum()), float(x[0] - x[1])]


def _tight(x):
    """A sphere around 1 with the linear resource sum(x) <= -12 on [-5, 5]^4: about 2% of the box feasible."""
    return float(((x - 1.0) ** 2).sum()), [float(x.sum())]


CONSTRAINED = Problem([(-5, 5)] * 4, _constrained, resource_limits=(4.0, 0.5))
TIGHT = Problem([(-5, 5)] * 4, _tight, resource_limits=(-12.0,))


def _asked(problem, budget, seed, method="alliance-adaptive", **options):
    """Every point asked, with a streaming run told its oldest point one at a time."""
    from alliance import make_optimizer

    opt = make_optimizer(problem, method, budget, seed, **options)
    asked, outstanding = [], []
    while not opt.stop():
        new = opt.ask()
        asked += new
        outstanding += new
        if not outstanding:
            break
        take = 1 if opt.streaming else len(outstanding)
        done, outstanding = outstanding[:take], outstanding[take:]
        opt.tell(done, [problem.evaluate(p) for p in done])
    return asked, opt


@pytest.mark.parametrize("options", [{}, {"batch": 3}, {"batch": 4, "schedule": "pipeline"}, {"memory": "keep"}])
def test_every_component_off_is_the_papers_algorithm_point_for_point(sphere9, options):
    for problem in (sphere9, CONSTRAINED, TIGHT):
        paper, a = _asked(problem, 700, 3, "alliance", **options)
        off, b = _asked(problem, 700, 3, **PAPER, **options)
        assert len(paper) == len(off) == 700
        assert all(np.array_equal(p, q) for p, q in zip(paper, off))
        assert a.result.x.tolist() == b.result.x.tolist()
        assert a.result.evaluations_per_iteration == b.result.evaluations_per_iteration
    reference = reference_alliance(CONSTRAINED, 400, 5)
    off, _ = _asked(CONSTRAINED, 400, 5, **PAPER)
    assert all(np.array_equal(p, q) for p, q in zip(reference, off)), "and so the readable reference's"


def test_defaults_beat_the_papers_algorithm_on_a_sphere(sphere9):
    paper = [minimize(sphere9, "alliance", 2000, seed).objective for seed in range(3)]
    adaptive = [minimize(sphere9, "alliance-adaptive", 2000, seed).objective for seed in range(3)]
    assert max(adaptive) < min(paper) / 10


def test_the_box_grows_after_successes_and_shrinks_after_failures(sphere9):
    result = minimize(sphere9, "alliance-adaptive", 2000, 0, box="success", grow=1.2, contract=0.8, shape="fixed")
    sides = np.array(result.extra["box_side"])
    ratios = sides[1:] / sides[:-1]
    at_full = sides[:-1] >= 1.0 - 1e-12
    assert np.allclose(ratios[~at_full & (ratios > 1)], 1.2) and np.allclose(ratios[ratios < 1], 0.8)
    assert (ratios > 1).any() and (ratios < 1).any()
    assert sides[-1] < 0.05, "on a sphere the box must close in on the optimum"
    paper = minimize(sphere9, "alliance-adaptive", 600, 0, **PAPER)
    assert np.allclose(np.array(paper.extra["box_side"]), 0.95 ** np.arange(paper.iterations))


def test_the_best_alliance_starts_the_next_iteration_allied_with_its_known_value(sphere9):
    aa = AdaptiveAllianceAlgorithm(sphere9, 1500, 1, carry=True)
    carried = 0
    iteration = 0
    while not aa.stop():
        points = aa.ask()
        state = aa.state
        if state.iteration != iteration:
            iteration = state.iteration
            big = [(a, s) for a, s in zip(state.alliances, state.strengths) if len(a) >= 2]
            if big:  # only the carried alliance can have two members before any step
                ((members, strength),) = big
                assert members == tuple(range(len(members)))
                assert strength == -aa.best[1].objective, "the carried alliance is the best point, not re-evaluated"
                np.testing.assert_allclose(state.tribe_points[list(members)].mean(axis=0), aa.best[0])
                assert frozenset(members) not in state.evaluated_sets
                carried += 1
        aa.tell(points, [sphere9.evaluate(p) for p in points])
    assert carried >= 5


def test_rank_weights_lean_towards_the_strongest_member():
    problem = Problem([(-5, 5)] * 2, lambda x: float(((x - 4) ** 2).sum()))
    aa = AdaptiveAllianceAlgorithm(problem, 300, 0, weights="rank")
    while not aa.stop():
        points = aa.ask()
        before = aa.state
        aa.tell(points, [problem.evaluate(p) for p in points])
        state = aa.state
        for members in state.evaluated_sets[len(before.evaluated_sets) :]:
            if len(members) == 2 and state.iteration == before.iteration:
                a, b = sorted(members)
                sa, sb = (-problem.evaluate(state.tribe_points[t]).objective for t in (a, b))
                strong, weak = (a, b) if sa >= sb else (b, a)
                w = np.log(2.5) - np.log([1, 2])
                w /= w.sum()
                expected = w[0] * state.tribe_points[strong] + w[1] * state.tribe_points[weak]
                assert any(np.allclose(expected, p) for p in points)
                return
    pytest.fail("no two-member alliance was evaluated")


def test_a_collapsed_box_on_a_plateau_restarts_over_the_whole_range_with_more_tribes():
    def plateau(x):
        """Flat but for a narrow well that uniform samples rarely find."""
        return float(min(1.0, 50.0 * ((x - 3.9) ** 2).sum()))

    problem = Problem([(-5, 5)] * 3, plateau)
    options = dict(restart_below=0.05, patience=3, contract=0.5, n_tribes=5, tribe_growth=2.0)
    result = minimize(problem, "alliance-adaptive", 3000, 0, **options)
    assert result.extra["restarts"] >= 2
    assert 1.0 in result.extra["box_side"][1:], "a restart samples the whole range again"
    assert max(result.evaluations_per_iteration) > 30, "iterations with more tribes cost more"
    for seed in range(3):  # with the default restart rule, a search that keeps improving does not restart
        sphere = Problem([(-5, 5)] * 9, lambda x: float(((x - 1) ** 2).sum()))
        assert minimize(sphere, "alliance-adaptive", 2000, seed).extra["restarts"] == 0


def test_a_local_restart_widens_the_box_around_the_best_point_and_keeps_the_tribes():
    def plateau(x):
        return float(min(1.0, 50.0 * ((x - 3.9) ** 2).sum()))

    problem = Problem([(-5, 5)] * 3, plateau)
    options = dict(restart_below=0.05, patience=3, contract=0.5, n_tribes=5, tribe_growth=2.0, restart="local")
    result = minimize(problem, "alliance-adaptive", 3000, 0, **options)
    assert result.extra["restarts"] >= 2
    assert 1.0 in result.extra["box_side"][1:], "the box regains the whole range's size"
    global_ = minimize(problem, "alliance-adaptive", 3000, 0, **{**options, "restart": "global"})
    assert max(global_.evaluations_per_iteration) > max(result.evaluations_per_iteration), (
        "the tribes are not multiplied"
    )

    # after a local restart the run's best point is carried: the new iteration's tribes include it
    aa = AdaptiveAllianceAlgorithm(problem, 3000, 0, **options)
    restarts_seen, carried = 0, 0
    while not aa.stop():
        points = aa.ask()
        if not points:
            break
        aa.tell(points, [problem.evaluate(p) for p in points])
        if aa._restarts > restarts_seen:
            restarts_seen = aa._restarts
            best_before = aa.result.x
            carried += any(np.array_equal(best_before, t) for t in aa.state.tribe_points)
    assert restarts_seen >= 2 and carried == restarts_seen, "every local restart keeps the best point"


def test_infeasible_tribes_travel_to_a_small_feasible_region():
    found = [minimize(TIGHT, "alliance-adaptive", 800, seed, infeasible="violation").feasible for seed in range(6)]
    assert all(found)
    result = minimize(TIGHT, "alliance-adaptive", 800, 0, infeasible="violation")
    assert result.resources[0] <= -12.0


def test_clipped_tribes_reach_an_optimum_on_the_bounds():
    """min sum(x) on [0, 1]^5: its optimum, x = 0, is a corner, which the shifted box never reaches."""
    corner = Problem([(0, 1)] * 5, lambda x: float(x.sum()))
    shift = [minimize(corner, "alliance-adaptive", 1000, seed) for seed in range(3)]
    clip = [minimize(corner, "alliance-adaptive", 1000, seed, boundary="clip") for seed in range(3)]
    assert all(r.objective == 0.0 for r in clip), [r.objective for r in clip]
    assert all(r.objective > 0.05 for r in shift)
    asked, _ = _asked(corner, 300, 1, boundary="clip")
    on_bound = np.mean([np.any(p == 0.0) for p in asked[50:]])
    assert on_bound > 0.5, "tribes drawn beyond the bound are moved onto it"
    assert all(np.all((p >= 0) & (p <= 1)) for p in asked), "and never beyond it"


def test_successes_counted_among_feasible_evaluations_keep_a_box_across_a_limit_larger(sphere9):
    """``success_base="feasible"``: without limits nothing changes; across one, the box contracts less."""
    assert minimize(sphere9, "alliance-adaptive", 600, 0, success_base="feasible") == minimize(
        sphere9, "alliance-adaptive", 600, 0
    )
    sides = {}
    for base in ("all", "feasible"):
        result = minimize(TIGHT, "alliance-adaptive", 1500, 0, success_base=base)
        assert result.feasible
        sides[base] = result.extra["box_side"]
    first = next(i for i, (a, f) in enumerate(zip(sides["all"], sides["feasible"])) if a != f)
    assert sides["feasible"][first] > sides["all"][first], "the same iteration, judged on its feasible share"


def test_bad_options_are_refused(sphere9):
    for options, fragment in [
        ({"box": "grow"}, "box must be one of"),
        ({"grow": 0.9}, "grow must be a number > 1"),
        ({"contract": 1.0}, "contract must be a number in \\(0, 1\\)"),
        ({"success": 0}, "success must be a share"),
        ({"weights": "median"}, "weights must be one of"),
        ({"restart_below": 2.0}, "restart_below must be a fraction"),
        ({"max_tribes": 3}, "max_tribes must be an integer >= n_tribes"),
        ({"infeasible": "soft"}, "infeasible must be one of"),
        ({"carry": 1}, "carry must be True or False"),
        ({"boundary": "reflect"}, "boundary must be one of"),
        ({"restart": "bipop"}, "restart must be one of"),
        ({"success_base": "upright"}, "success_base must be one of"),
        ({"tribes": 5}, "unknown adaptive Alliance Algorithm option"),
    ]:
        with pytest.raises(ConfigError, match=fragment):
            minimize(sphere9, "alliance-adaptive", 10, 0, **options)


_KERNEL_RUN = """
import json
import numpy as np
from alliance import Problem, minimize
problem = Problem([(-5, 5)] * 9, lambda x: float(((x - 1.3) ** 2).sum() + 0.1 * np.abs(x).sum()))
runs = [minimize(problem, method, 600, seed=3, **options) for method, options in
        [("alliance-adaptive", {}), ("alliance-adaptive", {"weights": "rank"}), ("alliance", {}), ("ga", {}),
         ("random", {})]]
ellipsoid = Problem([(-5, 5)] * 6, lambda x: float(sum(10 ** (i / 2) * v * v for i, v in enumerate(x))))
runs += [minimize(ellipsoid, "alliance-cma", 1500, seed=seed) for seed in (0, 1)]
print(json.dumps([[r.x.tolist(), r.objective] for r in runs]))
"""


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="OpenBLAS's x86-64 kernels")
def test_a_run_does_not_depend_on_the_blas_kernel_the_cpu_picks():
    """The same seed gives the same run whichever kernels OpenBLAS picked for the CPU (here its SSE3 one, which
    every x86-64 CPU runs, against the one it picked), for the AAs, the GA and random search: the adaptive
    AA's rank weights once went through ``@``, and differed; the covariance-adapted AA's decomposition of C
    through LAPACK did too."""

    def run(**env):
        return subprocess.run(
            [sys.executable, "-c", _KERNEL_RUN],
            env={**os.environ, **env},
            capture_output=True,
            text=True,
            timeout=120,
            check=True,
        ).stdout

    assert run(OPENBLAS_CORETYPE="Prescott") == run()
