"""The reference gait of a league robot (K1, T1): the search that found each one the robot descriptions ship.

Two stages of this project's CMA-ES, in-process (the league's model files on this project's MuJoCo, which gives the
server's outcomes on a gait that walks: docs/research/league.md), on a shaped objective, since the paper's objective
(the final distance) rewards a dive forwards as much as a first step:

    J(gait) = mean over the episodes of  d + (10 + 10·(1 − t_fall / 20)  if it fell, else 0)

1. the scenario's own start, 1,000 candidates, from the stepping gait (0.5, 8, 3, 0, 0, 4, 0, 0, 0.1), step size
   0.2 of each range;
2. 4 perturbed starts (:func:`alliance.walk.league.validate.start_offset` of seeds 1000-1003, never held-out
   seeds), two at the server's 5 ms and two at 2.5 ms, 500 candidates from stage 1's best, step size 0.1.

Each stage's best, its outcome on the scenario's start and the seconds it took are printed as one JSON line and,
with ``--write``, added to a JSON file (docs/research/data/league-reference.json).

Run from the repository root, the league's server installed (README)::

    python research/league_reference.py K1 --write docs/research/data/league-reference.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from alliance import Problem, minimize
from alliance.optim.problem import Evaluation
from alliance.walk.gait import PARAMETER_BOUNDS, PARAMETER_NAMES
from alliance.walk.league import LeagueTask
from alliance.walk.league.validate import start_offset

#: The start of stage 1.
STEPPING = [0.5, 8.0, 3.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.1]
#: Stage 2's starts (seeds of :func:`start_offset`) and the physics step of each, s.
TRAINING = ((1000, 0.005), (1001, 0.0025), (1002, 0.005), (1003, 0.0025))


@dataclasses.dataclass(frozen=True)
class Shaped:
    """The shaped objective (module docstring) over ``starts``: (seed or None for the scenario's start, step)."""

    robot: str
    starts: tuple[tuple[int | None, float], ...]

    def __call__(self, x) -> Evaluation:
        base = LeagueTask(self.robot, league="inprocess")
        total, falls, speed = 0.0, 0, 0.0
        for seed, step in self.starts:
            task = base
            if seed is not None:
                dx, dy, dtheta = start_offset(seed)
                task = dataclasses.replace(base, start=(base.start[0] + dx, base.start[1] + dy), heading=dtheta)
            outcome = task.episode(x, step=step).outcome
            total += outcome.distance + (10.0 + 10.0 * (1.0 - outcome.fall_time / 20.0) if outcome.fell else 0.0)
            falls += outcome.fell
            speed += outcome.speed
        n = len(self.starts)
        return Evaluation(total / n, (), info={"falls": falls, "speed": speed / n})


def stage(robot: str, starts, x0, sigma0: float, budget: int, seed: int, workers: int) -> dict:
    problem = Problem(PARAMETER_BOUNDS, Shaped(robot, tuple(starts)), names=PARAMETER_NAMES, name="league-reference")
    began = time.monotonic()
    with ProcessPoolExecutor(workers) as pool:
        result = minimize(problem, "cma", budget, seed, executor=pool, x0=list(x0), sigma0=sigma0)
    outcome = LeagueTask(robot, league="inprocess").run(result.x)
    return {
        "robot": robot,
        "budget": budget,
        "seed": seed,
        "sigma0": sigma0,
        "starts": [list(s) for s in starts],
        "params": dict(zip(PARAMETER_NAMES, map(float, result.x))),
        "objective": float(result.objective),
        "scenario": {"fell": outcome.fell, "speed": outcome.speed, "walk_angle": outcome.walk_angle},
        "seconds": round(time.monotonic() - began, 1),
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="Output: one JSON line per stage on stdout; with --write, both stages in FILE.json by robot "
        "(docs/research/data/league-reference.json).",
    )
    parser.add_argument("robot", choices=("K1", "T1"))
    parser.add_argument("--budgets", nargs=2, type=int, default=(1000, 500), metavar=("B1", "B2"))
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--write", metavar="FILE.json", help="add both stages to this JSON file (by robot)")
    args = parser.parse_args(argv)
    first = stage(args.robot, [(None, 0.005)], STEPPING, 0.2, args.budgets[0], args.seed, args.workers)
    print(json.dumps(first))
    x1 = [first["params"][n] for n in PARAMETER_NAMES]
    second = stage(args.robot, TRAINING, x1, 0.1, args.budgets[1], args.seed, args.workers)
    print(json.dumps(second))
    if args.write:
        path = Path(args.write)
        data = json.loads(path.read_text()) if path.exists() else {}
        data[args.robot] = {"stage1": first, "stage2": second}
        path.write_text(json.dumps(data, indent=2) + "\n")


if __name__ == "__main__":
    main()
