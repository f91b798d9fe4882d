"""A variant of an experiment's recorded runs, at the cost of what it does differently.

An experiment's arm, run again with other options (``alliance experiment ... --arm NAME=METHOD,key=value``),
re-simulates every episode. But a variant usually asks the very points the recorded run asked until the
moment its option first matters (for a restart rule, the first restart), and an episode is a deterministic
function of its point. This forks each recorded run: the variant is run through the recorded runner
(:func:`alliance.harness.runner.run_recorded`) into a records file of its own, and every point it asks that
the source run evaluated is served that evaluation instead of being simulated (failed evaluations, which may
be a worker's rather than the point's, are simulated again). The fork's records and result are the ones a
fresh run of the variant gives, episode for episode, since nothing but the simulation is skipped; resume
works as for any run (the same command continues).

It then compares, over the seeds, the fork's final distances with the source arm's and with every other arm
of the experiment: medians, the Vargha–Delaney A (the probability that a fork's run ends nearer B than the
other arm's) and the two-sided Mann–Whitney U p-value.

Run: ``python research/fork_runs.py --db alliance-experiments.sqlite --experiment paper-unconstrained
--arm alliance-adaptive --option restart=local --as adaptive-local --out forks.sqlite``
(``--seeds 0-4`` for some of them).

Output: the forks' records in --out, a records file of their own (never the experiment's), from which a fork
resumes; the comparison on stdout, which the research record quotes (docs/research/).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from alliance import Problem
from alliance.cli.optimize import parse_options
from alliance.errors import AllianceError
from alliance.harness.experiments import best_record, parse_seeds
from alliance.harness.report import load_experiment_data, mann_whitney, vargha_delaney
from alliance.harness.runner import RunOutcome, run_recorded
from alliance.harness.storage import FINISHED, SQLiteStorage, Storage


class Reuse:
    """A problem's function that serves the recorded evaluation of a point asked again, else evaluates it."""

    def __init__(self, problem: Problem, records: Any) -> None:
        self.problem = problem
        self.known = {np.asarray(r.point, float).tobytes(): r.evaluation for r in records if not r.evaluation.failed}
        self.reused = self.simulated = 0

    def __call__(self, x: np.ndarray) -> Any:
        evaluation = self.known.get(np.asarray(x, float).tobytes())
        if evaluation is not None:
            self.reused += 1
            return evaluation
        self.simulated += 1
        return self.problem.evaluate(x)


def fork(
    source: Storage,
    run: str,
    problem: Problem,
    options: Mapping[str, Any],
    target: Storage,
    name: str,
    budget: int | None = None,
) -> tuple[RunOutcome, Reuse]:
    """Run the recorded run ``run`` of ``source`` again with ``options`` added, as run ``name`` of ``target``.

    Args:
        source: The records holding ``run``.
        run: The source run's name.
        problem: The problem the source run was recorded on (its name and version are checked).
        options: Options of the run's method that replace or add to the source run's.
        target: Where the fork is recorded.
        name: The fork's run name.
        budget: The fork's budget; ``None``, the source run's. With a smaller one and no options, the fork is
            the run of that budget, served from a longer run's records (finished or not) wherever the points
            agree: everywhere for a method whose points do not depend on its budget, such as the AAs.

    Returns:
        The fork's outcome, and the function that counts what it reused and what it simulated (in this call:
        a resumed fork serves its own records first).

    Raises:
        SystemExit: If the run does not exist or was recorded on another problem.
    """
    info = source.get_run(run)
    if info is None:
        raise SystemExit(f"error: no run named {run!r} in the source records")
    s = info.settings
    if (s["problem"]["name"], s["problem"]["version"]) != (problem.name, problem.version):
        raise SystemExit(
            f"error: run {run!r} was recorded on problem {s['problem']['name']!r} version {s['problem']['version']!r}, "
            f"not on {problem.name!r} version {problem.version!r}"
        )
    reuse = Reuse(problem, source.evaluations(run))
    served = Problem(
        problem.bounds,
        reuse,
        problem.resource_limits,
        problem.names,
        name=problem.name,
        version=problem.version,
        engine=problem.engine,
    )
    outcome = run_recorded(
        served,
        s["method"],
        s["budget"] if budget is None else budget,
        s["seed"],
        {**s["options"], **options},
        target,
        name,
    )
    return outcome, reuse


def final_distance(storage: Storage, name: str, limits: Any, initial: float) -> float:
    """A run's final distance as the report defines it: its best feasible objective, the initial distance if
    it has none (:attr:`alliance.harness.report.RunData.final`)."""
    best = best_record(storage.evaluations(name), limits)
    return initial if best is None else min(initial, float(best.objective))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.rsplit("\n\n", 1)[-1])
    parser.add_argument("--db", required=True, help="the experiment's records file")
    parser.add_argument("--experiment", required=True, help="the experiment's name (e.g. paper-unconstrained)")
    parser.add_argument("--arm", required=True, help="the arm whose runs are forked")
    parser.add_argument(
        "--option", action="append", default=[], metavar="KEY=VALUE", help="an option of the arm's method; repeatable"
    )
    parser.add_argument("--as", dest="label", required=True, help="the fork's arm name in the output records")
    parser.add_argument("--out", required=True, help="records file for the forks (not the experiment's)")
    parser.add_argument("--seeds", default=None, help="seeds to fork (default: the experiment's), e.g. 0-4 or 0,3")
    args = parser.parse_args(argv)
    if not Path(args.db).is_file():
        print(f"error: no records file at {args.db}", file=sys.stderr)
        return 2
    if Path(args.out).resolve() == Path(args.db).resolve():
        print(
            "error: --out must be another file than --db: the experiment's records stay as the experiment made them",
            file=sys.stderr,
        )
        return 2
    try:
        options = parse_options(args.option)
        with SQLiteStorage(args.db) as source, SQLiteStorage(args.out) as target:
            data = load_experiment_data(source, args.experiment)
            if data is None:
                print(f"error: no experiment {args.experiment!r} in {args.db}", file=sys.stderr)
                return 2
            experiment = data.experiment
            if data.arm(args.arm) is None:
                print(
                    f"error: experiment {args.experiment!r} has no arm {args.arm!r}; arms: "
                    f"{', '.join(a.name for a in data.arms)}",
                    file=sys.stderr,
                )
                return 2
            seeds = parse_seeds(args.seeds) if args.seeds else experiment.seeds
            problem = experiment.problem(data.limit)
            finals: dict[str, list[float]] = {args.label: []}
            for arm in data.arms:
                finals[arm.name] = [r.final for r in arm.runs if r.seed in seeds and r.status == FINISHED]
            source_final = {r.seed: r.final for r in data.arm(args.arm).runs}
            for seed in seeds:
                start = time.perf_counter()
                name = f"{args.experiment}/{args.label}/s{seed}"
                outcome, reuse = fork(source, experiment.run_name(args.arm, seed), problem, options, target, name)
                final = final_distance(target, name, problem.resource_limits, data.initial_distance)
                finals[args.label].append(final)
                print(
                    f"{name}: {final:.3f} m left ({args.arm}: {source_final.get(seed, math.nan):.3f}), "
                    f"{reuse.reused} evaluations reused, {reuse.simulated} simulated, {outcome.replayed} served "
                    f"from the fork's own records, "
                    f"{time.perf_counter() - start:.0f} s",
                    flush=True,
                )
    except (AllianceError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    mine = finals[args.label]
    print(
        f"\n{args.label} = {args.arm} with {options}, seeds {', '.join(map(str, seeds))}; final distance to B of "
        f"each run's best feasible gait, m (the initial distance, {data.initial_distance:.2f} m, if none)\n"
    )
    print("| arm | runs | median | IQR | A (the fork nearer) | p (Mann–Whitney U, two-sided) |")
    print("|---|---:|---:|---|---:|---:|")
    for arm, values in finals.items():
        if not values:
            continue
        q1, q3 = np.percentile(values, [25, 75])
        compare = (
            "" if arm == args.label else f" {vargha_delaney(mine, values):.2f} | {mann_whitney(mine, values):.3g} |"
        )
        print(f"| {arm} | {len(values)} | {np.median(values):.2f} | {q1:.2f}–{q3:.2f} |" + (compare or " – | – |"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
