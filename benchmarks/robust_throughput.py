"""Throughput of a robust search on 1 and 2 workers: do a candidate's K episodes keep every worker busy?

The paper's Alliance Algorithm asks for one candidate at a time, so a robust search would leave all workers
but one idle if a candidate's K episodes ran together. The harness sends them to the workers as K separate
pieces and joins them in the driver (:mod:`alliance.harness.evaluator`). This runs the same recorded search
(the paper's AA, K perturbed episodes per candidate, ``--budget`` candidates) from scratch once per worker
count, into a fresh SQLite records file each time, and prints the wall time, the speed-up over the first
count, and the share of the wall time spent recording (the storage's ``record`` calls, timed in the driver)
against the episodes' own time. The results of every worker count are checked to be the same.

Run on a quiet machine: ``python benchmarks/robust_throughput.py --workers 1,2 --episodes 8 --budget 24``
(candidates from a box around the reference gait, ``--around-reference 0.1``, so that they walk as they do in a
search under way; ``--around-reference 0`` searches the whole box, whose first candidates fall within a second)
(targets: 2 workers at least 1.8× faster than 1; recording under 2% of the evaluation time). It ends with the
baseline of the same session: how much faster 2 processes run bare episodes (no harness, no optimizer) than
one, the most any scheduling can reach on the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


class TimedStorage:
    """A storage whose ``record`` calls are timed (everything else passes through)."""

    def __init__(self, storage) -> None:
        self._storage = storage
        self.record_seconds = 0.0
        self.evaluation_seconds = 0.0

    def record(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self._storage.record(*args, **kwargs)
        finally:
            self.record_seconds += time.perf_counter() - start
            self.evaluation_seconds += args[3].seconds

    def __getattr__(self, name):
        return getattr(self._storage, name)


def _bare_episodes(n: int, duration: float) -> int:
    from alliance.walk import REFERENCE_GAIT, WalkTask

    task = WalkTask(duration=duration)
    for _ in range(n):
        task.run(REFERENCE_GAIT)
    return n


def machine_ceiling(workers: int, episodes: int, duration: float) -> float:
    """How much faster ``workers`` processes run ``episodes`` bare episodes (no harness) than one process does:
    the most any scheduling can reach on this machine."""
    from concurrent.futures import ProcessPoolExecutor

    from alliance.harness import watch_driver

    with ProcessPoolExecutor(workers, initializer=watch_driver) as pool:
        list(pool.map(_bare_episodes, [1] * workers, [duration] * workers))  # started and warm
        start = time.perf_counter()
        list(pool.map(_bare_episodes, [episodes], [duration]))
        one = time.perf_counter() - start
        start = time.perf_counter()
        list(pool.map(_bare_episodes, [episodes // workers] * workers, [duration] * workers))
        return one / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", default="1,2", help="comma-separated worker counts (default 1,2)")
    parser.add_argument("--episodes", type=int, default=8, help="K, episodes per candidate (default 8)")
    parser.add_argument("--budget", type=int, default=24, help="candidates per search (default 24)")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds of one episode (default 20)")
    parser.add_argument("--method", default="alliance", help="the optimizer (default: the paper's AA)")
    parser.add_argument("--perturb", default="default", help="perturbation preset (default: default)")
    parser.add_argument(
        "--around-reference",
        type=float,
        default=0.1,
        metavar="SHARE",
        help="search a box of +/- SHARE of each range around the reference gait, so that the "
        "candidates walk as in a search under way (default 0.1; 0: the whole box, whose "
        "first candidates fall at once)",
    )
    args = parser.parse_args(argv)

    from alliance.harness import SQLiteStorage, make_executor
    from alliance.harness.runner import run_recorded
    from alliance.walk import WalkTask

    problem = WalkTask(duration=args.duration).problem(episodes=args.episodes, perturbation=args.perturb)
    if args.around_reference:
        # A search in progress spends its time on gaits that walk (a gait that falls at once costs little):
        # a box of +/- that share of each range around the reference gait gives the AA such candidates from
        # its first iteration, as a long search has after its first few hundred.
        import numpy as np

        from alliance import Problem
        from alliance.walk import REFERENCE_GAIT

        span = problem.upper - problem.lower
        half = args.around_reference * span
        centre = np.array(REFERENCE_GAIT)
        bounds = np.column_stack([np.maximum(problem.lower, centre - half), np.minimum(problem.upper, centre + half)])
        problem = Problem(
            bounds,
            problem.function,
            problem.resource_limits,
            problem.names,
            name=problem.name,
            version=problem.version + f"/around-reference={args.around_reference:g}",
            engine=problem.engine,
        )
    counts = [int(c) for c in args.workers.split(",")]
    print(
        f"{args.method} on the robust walking problem: K = {args.episodes} episodes of {args.duration:g} s per "
        f"candidate, perturbation {args.perturb}, {args.budget} candidates"
        f"{f' around the reference gait (+/- {args.around_reference:g} of each range)' if args.around_reference else ''}"
        f"; machine {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}"
    )
    print(f"{'workers':>8} {'wall s':>8} {'episodes/s':>11} {'speed-up':>9} {'recording':>10}")
    first = None
    results = []
    with tempfile.TemporaryDirectory() as folder:
        for workers in counts:
            with make_executor(workers=workers) as executor:
                executor.submit(sum, [1]).result()  # the workers are up before the clock starts
                with SQLiteStorage(Path(folder) / f"w{workers}.sqlite") as raw:
                    storage = TimedStorage(raw)
                    start = time.perf_counter()
                    outcome = run_recorded(problem, args.method, args.budget, 0, {}, storage, "r", executor=executor)
                    wall = time.perf_counter() - start
            results.append(outcome.result)
            first = first or wall
            share = storage.record_seconds / max(storage.evaluation_seconds, 1e-12)
            print(
                f"{workers:>8} {wall:>8.1f} {args.budget * args.episodes / wall:>11.2f} {first / wall:>8.2f}x "
                f"{100 * share:>9.2f}%",
                flush=True,
            )
    for workers in counts[1:]:
        print(
            f"the machine's ceiling: {workers} processes run {8 * workers} bare reference episodes "
            f"{machine_ceiling(workers, 8 * workers, args.duration):.2f}x as fast as one process does"
        )
    same = all(r == results[0] for r in results)
    print(f"same result with every worker count: {same}")
    print("recording: the driver's time in storage.record against the episodes' own time (summed over pieces)")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
