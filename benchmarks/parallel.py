"""Parallel evaluation on the walking task: throughput with 1 and 2 workers, Dask, recording cost, quality.

Issue 4, item 4. Three parts, each optional (``--parts``):

``throughput``
    For AA with batch k = 1, 2, 4 and for the GA, one run of ``--budget`` evaluations of the paper's
    walking task (20 s episodes, no energy limit, seed ``--seed``) on a process pool of 1 worker and of 2
    workers, recorded in an SQLite file. The same seed asks for the same points whatever the workers, so
    both runs do exactly the same simulations and only the wall time differs. Reported: wall time,
    evaluations/s, the speedup 2-vs-1, the mean batch size the optimizer asked for, and a *batch-bound
    ceiling*: the speedup two perfect workers could reach given the batches and the measured length of
    each episode (each batch list-scheduled on 2 workers in the order submitted; a batch must finish
    before the optimizer asks for the next one). AA with k = 1 has a ceiling of 1: it asks for one point
    at a time.
``dask``
    The 2-worker runs of AA k = 4 and of the GA again on a Dask local cluster (``local:2``), against the
    process pool.
``quality``
    The best distance after ``--quality-budget`` evaluations for AA k = 1, 2, 4 and the GA over
    ``--seeds`` seeds (2-worker process pool, not timed).

Recording cost is measured in every timed run: the time spent in ``SQLiteStorage.record`` (one committed
transaction per evaluation, WAL, ``synchronous=NORMAL``) as a share of the evaluation time (the sum of
the episodes' wall times) and of the run's wall time.

Pools are warmed before timing (every worker has imported ``alliance`` and built its MuJoCo model), so the
timed part is the optimization alone; the start-up time of each executor is reported separately.

Run (about 15-20 min on 2 cores; nothing else should be running)::

    python benchmarks/parallel.py --budget 400 --quality-budget 300 --seeds 10 --json parallel.json

The GA runs with its default settings (population 60; only the individuals changed by crossover or
mutation are evaluated, so a generation is a batch of about 35-40 points); ``--ga-reevaluate`` evaluates
all 60 of each generation, as the paper does.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from alliance.harness import BatchEvaluator, SQLiteStorage, make_executor
from alliance.harness.runner import run_settings
from alliance.optim.base import drive
from alliance.optim.minimize import make_optimizer


def configs(ga_reevaluate: bool) -> list[tuple[str, str, dict[str, Any]]]:
    ga = {"reevaluate": True} if ga_reevaluate else {}
    return [
        ("AA k=1", "alliance", {"batch": 1}),
        ("AA k=2", "alliance", {"batch": 2}),
        ("AA k=4", "alliance", {"batch": 4}),
        ("AA k=2 pipeline", "alliance", {"batch": 2, "schedule": "pipeline"}),
        ("AA k=4 pipeline", "alliance", {"batch": 4, "schedule": "pipeline"}),
        ("GA", "ga", ga),
    ]


class TimedStorage(SQLiteStorage):
    """An SQLite storage that adds up the time spent recording."""

    def __init__(self, path: Any) -> None:
        super().__init__(path)
        self.record_seconds = 0.0
        self.records = 0

    def record(self, *args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return super().record(*args, **kwargs)
        finally:
            self.record_seconds += time.perf_counter() - start
            self.records += 1


class EvaluationLog:
    """Wraps a BatchEvaluator, batch by batch or streaming: remembers, for every point, how many points
    had been handed back to the optimizer when it was started (what it had to wait for), and how many
    points were outstanding then.

    A streaming optimizer is handed back one point per ``collect`` (the others wait in a buffer): it
    proposes the same points whatever the grouping, and this way each point's ``after`` is the fewest
    results it really needed, not the number that happened to arrive together.
    """

    def __init__(self, evaluator: BatchEvaluator) -> None:
        self.evaluator = evaluator
        self.after: list[int] = []
        self.sizes: list[int] = []  # points per start() / batch
        self.outstanding: list[int] = []  # points outstanding just after each start
        self.collected = 0
        self._buffer: list[tuple[Any, Any]] = []

    def __call__(self, points: Any) -> Any:
        self.start(points)
        evaluations = []
        while len(evaluations) < len(points):
            evaluations.extend(self.collect()[1])
        return evaluations

    def start(self, points: Any) -> None:
        self.after.extend([self.collected] * len(points))
        self.sizes.append(len(points))
        self.evaluator.start(points)
        self.outstanding.append(self.evaluator.outstanding + len(self._buffer))

    def collect(self) -> Any:
        if not self._buffer:
            self._buffer = list(zip(*self.evaluator.collect()))
        point, evaluation = self._buffer.pop(0)
        self.collected += 1
        return [point], [evaluation]


def _warm(problem: Any, point: Any, pause: float) -> float:
    """Run on a worker before timing: imports, builds the model, and holds the worker a moment."""
    problem.evaluate(point)
    time.sleep(pause)
    return os.getpid()


def warm_up(executor: Any, problem: Any, workers: int) -> float:
    """Make every worker start and build its model; return the seconds it took."""
    start = time.perf_counter()
    point = (problem.lower + problem.upper) / 2
    futures = [executor.submit(_warm, problem, point, 0.5) for _ in range(2 * workers)]
    pids = {f.result() for f in futures}
    if len(pids) < workers:  # pragma: no cover - scheduling luck
        print(f"    (warm-up reached {len(pids)} of {workers} workers)")
    return time.perf_counter() - start


def dependency_ceiling(after: list[int], seconds: list[float], workers: int = 2) -> float:
    """Speedup of ``workers`` ideal workers over one, given each evaluation's time and what it waited for.

    Point ``i`` cannot start before the first ``after[i]`` points have been handed back to the optimizer
    (which happens in order: point ``j`` is handed back when points ``0..j`` are all done); points are
    list-scheduled in order on the first free worker, at no cost.
    """
    free = [0.0] * workers
    handed: list[float] = []  # handed[j]: when points 0..j are all done
    for i, s in enumerate(seconds):
        ready = handed[after[i] - 1] if after[i] > 0 else 0.0
        k = int(np.argmin(free))
        free[k] = max(ready, free[k]) + s
        handed.append(max(handed[-1] if handed else 0.0, free[k]))
    makespan = handed[-1] if handed else 0.0
    return sum(seconds) / makespan if makespan > 0 else 1.0


def timed_run(problem: Any, method: str, options: dict, budget: int, seed: int, where: dict, folder: Path, label: str) -> dict:
    """One timed, recorded run; returns its measurements."""
    db = folder / f"{label.replace(' ', '_').replace('=', '')}-{'_'.join(f'{k}{v}' for k, v in where.items())}.sqlite"
    for suffix in ("", "-wal", "-shm"):
        Path(str(db) + suffix).unlink(missing_ok=True)
    start = time.perf_counter()
    with make_executor(**where) as executor:
        startup = time.perf_counter() - start
        warm = warm_up(executor, problem, executor.workers)
        storage = TimedStorage(db)
        try:
            name = "bench"
            optimizer = make_optimizer(problem, method, budget, seed, **options)
            storage.open_run(name, run_settings(problem, method, budget, seed, options))
            log = EvaluationLog(BatchEvaluator(problem, executor, storage=storage, run_name=name))
            t0 = time.perf_counter()
            result = drive(optimizer, log)
            wall = time.perf_counter() - t0
            recs = storage.evaluations(name)
            record_seconds = storage.record_seconds
        finally:
            storage.close()
    seconds = [r.seconds for r in recs]
    eval_seconds = sum(seconds)
    return {
        "label": label,
        "executor": executor.description,
        "where": where,
        "evaluations": len(recs),
        "wall_s": wall,
        "startup_s": startup,
        "warm_s": warm,
        "eval_per_s": len(recs) / wall,
        "eval_seconds_sum": eval_seconds,
        "eval_seconds_mean": eval_seconds / len(recs),
        "eval_seconds_min": min(seconds),
        "eval_seconds_max": max(seconds),
        "record_seconds": record_seconds,
        "record_ms_mean": 1000 * record_seconds / len(recs),
        "record_share_of_eval": record_seconds / eval_seconds,
        "record_share_of_wall": record_seconds / wall,
        "batches": len(log.sizes),
        "batch_mean": statistics.fmean(log.sizes),
        "outstanding_mean": statistics.fmean(log.outstanding),
        "sizes": log.sizes,
        "after": log.after,
        "seconds": seconds,
        "best": result.objective,
        "x": [float(v) for v in result.x],
    }


def throughput(problem: Any, budget: int, seed: int, folder: Path, ga_reevaluate: bool) -> list[dict]:
    rows = []
    for label, method, options in configs(ga_reevaluate):
        one = timed_run(problem, method, options, budget, seed, {"workers": 1}, folder, label)
        two = timed_run(problem, method, options, budget, seed, {"workers": 2}, folder, label)
        assert one["x"] == two["x"] and one["best"] == two["best"], f"{label}: 1 and 2 workers differ"
        ceiling = dependency_ceiling(one["after"], one["seconds"])
        row = {"label": label, "one": one, "two": two, "speedup": two["eval_per_s"] / one["eval_per_s"], "ceiling": ceiling}
        rows.append(row)
        print(
            f"  {label:15} 1 worker {one['wall_s']:6.1f} s ({one['eval_per_s']:5.2f} eval/s) | 2 workers "
            f"{two['wall_s']:6.1f} s ({two['eval_per_s']:5.2f} eval/s) | speedup {row['speedup']:.2f} "
            f"(ceiling {ceiling:.2f}) | outstanding {one['outstanding_mean']:.1f} | "
            f"episode {one['eval_seconds_mean'] * 1000:.0f} ms mean | best {one['best']:.3f} m",
            flush=True,
        )
    return rows


def dask_vs_pool(problem: Any, budget: int, seed: int, folder: Path, ga_reevaluate: bool, pool_rows: list[dict]) -> list[dict]:
    rows = []
    by_label = {r["label"]: r for r in pool_rows}
    for label, method, options in configs(ga_reevaluate):
        if label not in ("AA k=4", "GA"):
            continue
        dask = timed_run(problem, method, options, budget, seed, {"dask": "local:2"}, folder, label)
        pool = by_label[label]["two"] if label in by_label else timed_run(
            problem, method, options, budget, seed, {"workers": 2}, folder, label
        )
        assert dask["x"] == pool["x"], f"{label}: Dask and the pool differ"
        ratio = dask["eval_per_s"] / pool["eval_per_s"]
        rows.append({"label": label, "dask": dask, "pool": pool, "ratio": ratio})
        print(
            f"  {label:7} pool {pool['wall_s']:6.1f} s ({pool['eval_per_s']:5.2f} eval/s) | Dask local:2 "
            f"{dask['wall_s']:6.1f} s ({dask['eval_per_s']:5.2f} eval/s) | Dask/pool throughput {ratio:.3f} | "
            f"start-up: pool {pool['startup_s'] + pool['warm_s']:.1f} s, Dask {dask['startup_s'] + dask['warm_s']:.1f} s",
            flush=True,
        )
    return rows


def quality(problem: Any, budget: int, seeds: int, ga_reevaluate: bool) -> list[dict]:
    rows = []
    with make_executor(workers=2) as executor:
        for label, method, options in configs(ga_reevaluate):
            bests = []
            start = time.perf_counter()
            for seed in range(seeds):
                optimizer = make_optimizer(problem, method, budget, seed, **options)
                bests.append(float(drive(optimizer, BatchEvaluator(problem, executor)).objective))
            row = {
                "label": label,
                "bests": bests,
                "mean": statistics.fmean(bests),
                "sd": statistics.stdev(bests) if len(bests) > 1 else 0.0,
                "median": statistics.median(bests),
                "min": min(bests),
                "max": max(bests),
                "wall_s": time.perf_counter() - start,
            }
            rows.append(row)
            print(
                f"  {label:7} best distance after {budget}: mean {row['mean']:.3f} m (sd {row['sd']:.3f}), median "
                f"{row['median']:.3f}, min {row['min']:.3f}, max {row['max']:.3f} ({row['wall_s']:.0f} s)",
                flush=True,
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--budget", type=int, default=400, help="evaluations of each timed run (default: 400)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the timed runs (default: 0)")
    parser.add_argument("--quality-budget", type=int, default=300, help="evaluations of each quality run (default: 300)")
    parser.add_argument("--seeds", type=int, default=10, help="seeds of the quality part (default: 10)")
    parser.add_argument("--duration", type=float, default=20.0, help="episode length, s (default: the paper's 20)")
    parser.add_argument("--parts", default="throughput,dask,quality", help="comma-separated parts to run")
    parser.add_argument("--ga-reevaluate", action="store_true", help="GA evaluates all 60 of each generation")
    parser.add_argument("--dir", default=None, help="folder of the records files (default: a temporary one here)")
    parser.add_argument("--json", default=None, help="write every measurement to this file")
    args = parser.parse_args()

    from alliance.walk import WalkTask

    problem = WalkTask(duration=args.duration).problem()
    parts = {p.strip() for p in args.parts.split(",") if p.strip()}
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} "
          f"{platform.python_version()}, {platform.platform()}")
    print(f"walking task: {args.duration:g} s episodes, no energy limit")
    out: dict[str, Any] = {"args": vars(args), "machine": {"arch": platform.machine(), "cores": os.cpu_count(),
                                                          "platform": platform.platform()}}
    with tempfile.TemporaryDirectory(dir=args.dir or ".", prefix="parallel-bench-") as tmp:
        folder = Path(tmp)
        if "throughput" in parts:
            print(f"\nthroughput: {args.budget} evaluations, seed {args.seed}, process pool of 1 and of 2 workers")
            out["throughput"] = throughput(problem, args.budget, args.seed, folder, args.ga_reevaluate)
            records = [run for row in out["throughput"] for run in (row["one"], row["two"])]
            share = sum(r["record_seconds"] for r in records) / sum(r["eval_seconds_sum"] for r in records)
            ms = 1000 * sum(r["record_seconds"] for r in records) / sum(r["evaluations"] for r in records)
            print(f"  recording: {ms:.2f} ms per evaluation on average, {100 * share:.2f}% of evaluation time "
                  f"(worst run {100 * max(r['record_share_of_eval'] for r in records):.2f}%)")
            out["recording"] = {"ms_per_record": ms, "share_of_eval": share}
        if "dask" in parts:
            print(f"\nDask local:2 against the 2-worker process pool ({args.budget} evaluations, seed {args.seed})")
            out["dask"] = dask_vs_pool(problem, args.budget, args.seed, folder, args.ga_reevaluate,
                                       out.get("throughput", []))
        if "quality" in parts:
            print(f"\nquality: best distance after {args.quality_budget} evaluations, seeds 0-{args.seeds - 1}")
            out["quality"] = quality(problem, args.quality_budget, args.seeds, args.ga_reevaluate)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
