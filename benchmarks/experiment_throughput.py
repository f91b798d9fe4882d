"""Throughput of ``alliance experiment`` on 1 and 2 (or more) workers: does running runs side by side keep them busy?

A reduced experiment (``--arms``, ``--seeds``, ``--budget``) is run from scratch once per worker count, into a
fresh records file each time, and the wall time and episodes per second are printed with the speed-up over
the first count. ``--task walk`` simulates the walking task (``--duration`` seconds per episode), and then
measures the machine's ceiling: how much faster the largest worker count of bare processes runs episodes
than one process does (no harness: the most any scheduling can reach). ``--task sleep`` replaces every
episode by a fixed ``--sleep`` seconds of waiting, which measures the driver's scheduling alone, unaffected
by how busy the machine's cores are. The records of every worker count are checked to be the same.

Run: ``python benchmarks/experiment_throughput.py --workers 1,2 --task walk --duration 4 --budget 40 --seeds 2``
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def sleepy_episode(x, seconds: float = 0.05) -> float:
    """A stand-in episode of a fixed duration; its objective depends on the point only."""
    time.sleep(seconds)
    return float(sum((v - 0.3) ** 2 for v in x))


class Sleepy:
    def __init__(self, seconds: float) -> None:
        self.seconds = seconds

    def __call__(self, x) -> float:
        return sleepy_episode(x, self.seconds)


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from alliance import Problem
    from alliance.harness import SQLiteStorage, make_executor
    from alliance.harness.experiments import PAPER_UNCONSTRAINED, run_experiment
    from alliance.walk import PARAMETER_BOUNDS

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", default="1,2")
    parser.add_argument("--task", choices=("walk", "sleep"), default="walk")
    parser.add_argument("--duration", type=float, default=4.0, help="seconds per episode (walk)")
    parser.add_argument("--sleep", type=float, default=0.05, help="seconds per episode (sleep)")
    parser.add_argument("--budget", type=int, default=40)
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--arms", default="alliance,ga,cma,random")
    args = parser.parse_args(argv)
    experiment = PAPER_UNCONSTRAINED.changed(
        budget=args.budget, seeds=range(args.seeds), only=args.arms.split(","), duration=args.duration
    )
    problem = None
    if args.task == "sleep":
        problem = Problem(PARAMETER_BOUNDS, Sleepy(args.sleep), name="sleep")
    episodes = args.budget * len(experiment.jobs())
    print(
        f"{args.task}: {len(experiment.arms)} arms x {args.seeds} seeds x {args.budget} episodes = {episodes} "
        + (f"episodes of {args.duration:g} s" if args.task == "walk" else f"waits of {args.sleep:g} s")
        + f"; {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}"
    )
    first = None
    snapshots = []
    for workers in (int(w) for w in args.workers.split(",")):
        own0 = resource.getrusage(resource.RUSAGE_SELF)
        kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        with (
            tempfile.TemporaryDirectory() as folder,
            SQLiteStorage(Path(folder) / "runs.sqlite") as storage,
            make_executor(workers=workers) as executor,
        ):
            start = time.perf_counter()
            run_experiment(experiment, storage, executor, problem=problem)
            wall = time.perf_counter() - start
            snapshots.append(
                {r.name: [(e.index, e.objective) for e in storage.evaluations(r.name)] for r in storage.runs()}
            )
        own1 = resource.getrusage(resource.RUSAGE_SELF)
        kids1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the workers, reaped when the pool shut down
        driver = (own1.ru_utime + own1.ru_stime) - (own0.ru_utime + own0.ru_stime)
        pool = (kids1.ru_utime + kids1.ru_stime) - (kids0.ru_utime + kids0.ru_stime)
        first = first or wall
        print(
            f"{workers} workers: {wall:.1f} s, {episodes / wall:.2f} episodes/s, speed-up {first / wall:.2f}x; "
            f"CPU per episode: driver {1000 * driver / episodes:.1f} ms, workers {1000 * pool / episodes:.1f} ms "
            f"(load average {os.getloadavg()[0]:.1f})",
            flush=True,
        )
    if args.task == "walk":
        from robust_throughput import machine_ceiling  # benchmarks/ is on the path (above)

        most = max(int(w) for w in args.workers.split(","))
        if most > 1:
            print(
                f"the machine's ceiling: {most} processes run {8 * most} bare reference episodes of {args.duration:g} s "
                f"{machine_ceiling(most, 8 * most, args.duration):.2f}x as fast as one process does",
                flush=True,
            )
    same = all(s == snapshots[0] for s in snapshots)
    print("records identical across worker counts" if same else "RECORDS DIFFER across worker counts")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
