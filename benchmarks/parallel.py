"""Parallel evaluation on the walking task: throughput with 1 and 2 workers, Dask, recording cost, quality.

Issue 4, item 4. Three parts, each optional (``--parts``):

``throughput``
    For each configuration (AA with k = 1; AA with k = 2 and 4 on the batch and on the pipeline schedule;
    the GA evaluating only changed individuals, and evaluating all 60 of each generation, as the paper),
    one run of ``--budget`` evaluations of the paper's walking task (20 s episodes, no energy limit, seed
    ``--seed``) on a process pool of 1 worker and of 2 workers, recorded in an SQLite file. The same seed
    asks for the same points whatever the workers, so both runs do exactly the same simulations and only
    the wall time differs (the script checks that the results are identical). Reported: wall time,
    evaluations/s, the speedup 2-vs-1, the mean number of points outstanding, and a *dependency-bound
    ceiling*: the speedup two perfect, free workers could reach given what each point had to wait for
    (the number of results the optimizer had been given when it asked for the point) and the measured
    length of each episode, points list-scheduled in order.
``dask``
    The 2-worker runs of AA k = 4 (pipeline) and of both GAs again on a Dask local cluster
    (``local:2``), against the process pool.
``quality``
    The best distance after ``--quality-budget`` evaluations for every configuration over ``--seeds``
    seeds (2-worker process pool, not timed).

Recording cost is measured in every timed run: the time spent in ``SQLiteStorage.record`` (one committed
transaction per evaluation, WAL, ``synchronous=NORMAL``) as a share of the evaluation time (the sum of
the episodes' wall times) and of the run's wall time.

Pools are warmed before timing (every worker has imported ``alliance`` and built its MuJoCo model), so the
timed part is the optimization alone; the start-up time of each executor is reported separately.

Run (nothing else should be running; ``--only`` picks configurations by label)::

    python benchmarks/parallel.py --budget 2000 --parts throughput,dask --json parallel.json
    python benchmarks/parallel.py --parts quality --quality-budget 1000 --seeds 10 --json quality.json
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

CONFIGS: list[tuple[str, str, dict[str, Any]]] = [
    ("AA k=1", "alliance", {"batch": 1}),
    ("AA k=2 batch", "alliance", {"batch": 2}),
    ("AA k=4 batch", "alliance", {"batch": 4}),
    ("AA k=2 pipeline", "alliance", {"batch": 2, "schedule": "pipeline"}),
    ("AA k=4 pipeline", "alliance", {"batch": 4, "schedule": "pipeline"}),
    ("AA k=8 pipeline", "alliance", {"batch": 8, "schedule": "pipeline"}),
    ("GA", "ga", {}),
    ("GA 60", "ga", {"reevaluate": True}),
]
DASK_CONFIGS = ("AA k=4 pipeline", "GA", "GA 60")


def configs(only: str | None) -> list[tuple[str, str, dict[str, Any]]]:
    """The configurations to measure: all, or those whose labels are listed (comma-separated)."""
    if not only:
        return list(CONFIGS)
    wanted = [label.strip() for label in only.split(",") if label.strip()]
    known = {label for label, _, _ in CONFIGS}
    unknown = [label for label in wanted if label not in known]
    if unknown:
        raise SystemExit(f"unknown configuration(s) {unknown}; known: {sorted(known)}")
    return [c for c in CONFIGS if c[0] in wanted]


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


def _evaluate_many(problem: Any, points: list) -> float:
    """Run on a worker: evaluate ``points`` one after the other; return the seconds it took."""
    start = time.perf_counter()
    for point in points:
        problem.evaluate(np.asarray(point))
    return time.perf_counter() - start


def machine_speedup(problem: Any, points: list, chunk: int = 25) -> dict:
    """What 2 workers give over 1 on this machine for these episodes when nothing waits for anything.

    The points are evaluated in chunks of ``chunk`` (so that no round trip or record is paid per point),
    on a warmed pool of 1 and of 2 workers, the two alternated three times; the best of each is kept.
    This is the ceiling the machine itself sets (cores shared with other tenants, a common memory bus,
    turbo frequencies), against which the optimizers' speedups are read.
    """
    chunks = [points[i : i + chunk] for i in range(0, len(points), chunk)]
    walls: dict[int, list[float]] = {1: [], 2: []}
    pools = {w: make_executor(workers=w) for w in (1, 2)}
    try:
        for w, executor in pools.items():
            warm_up(executor, problem, w)
        for _ in range(3):
            for w, executor in pools.items():
                start = time.perf_counter()
                for future in [executor.submit(_evaluate_many, problem, c) for c in chunks]:
                    future.result()
                walls[w].append(time.perf_counter() - start)
    finally:
        for executor in pools.values():
            executor.shutdown()
    one, two = min(walls[1]), min(walls[2])
    return {"points": len(points), "one_s": one, "two_s": two, "speedup": one / two, "walls": walls}


def timed_run(
    problem: Any, method: str, options: dict, budget: int, seed: int, where: dict, folder: Path, label: str
) -> dict:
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
        "points": [list(r.point) for r in recs],
    }


def throughput(problem: Any, budget: int, seed: int, folder: Path, only: str | None, repeats: int) -> list[dict]:
    """1 against 2 workers for each configuration; with ``repeats`` > 1 the two alternate and the fastest
    run of each is kept (this machine's speed varies by up to 20% from minute to minute)."""
    rows = []
    for label, method, options in configs(only):
        runs: dict[int, list[dict]] = {1: [], 2: []}
        for _ in range(repeats):
            for workers in (1, 2):
                runs[workers].append(
                    timed_run(problem, method, options, budget, seed, {"workers": workers}, folder, label)
                )
        one = min(runs[1], key=lambda r: r["wall_s"])
        two = min(runs[2], key=lambda r: r["wall_s"])
        assert all(r["x"] == one["x"] and r["best"] == one["best"] for r in runs[1] + runs[2]), f"{label}: runs differ"
        ceiling = dependency_ceiling(one["after"], one["seconds"])
        row = {
            "label": label,
            "one": one,
            "two": two,
            "speedup": two["eval_per_s"] / one["eval_per_s"],
            "ceiling": ceiling,
            "walls": {w: [r["wall_s"] for r in rs] for w, rs in runs.items()},
        }
        rows.append(row)
        spread = (
            ""
            if repeats == 1
            else (
                f" | runs 1w {'/'.join(f'{w:.1f}' for w in row['walls'][1])} s, 2w {'/'.join(f'{w:.1f}' for w in row['walls'][2])} s"
            )
        )
        print(
            f"  {label:15} 1 worker {one['wall_s']:6.1f} s ({one['eval_per_s']:5.2f} eval/s) | 2 workers "
            f"{two['wall_s']:6.1f} s ({two['eval_per_s']:5.2f} eval/s) | speedup {row['speedup']:.2f} "
            f"(ceiling {ceiling:.2f}) | outstanding {one['outstanding_mean']:.1f} | "
            f"episode {one['eval_seconds_mean'] * 1000:.0f} ms mean | best {one['best']:.3f} m{spread}",
            flush=True,
        )
    return rows


def dask_vs_pool(problem: Any, budget: int, seed: int, folder: Path, only: str | None, repeats: int) -> list[dict]:
    """Dask ``local:2`` against the 2-worker pool, alternated ``repeats`` times, the fastest of each kept."""
    rows = []
    for label, method, options in configs(only):
        if label not in DASK_CONFIGS:
            continue
        runs: dict[str, list[dict]] = {"pool": [], "dask": []}
        for _ in range(repeats):
            runs["pool"].append(timed_run(problem, method, options, budget, seed, {"workers": 2}, folder, label))
            runs["dask"].append(timed_run(problem, method, options, budget, seed, {"dask": "local:2"}, folder, label))
        pool = min(runs["pool"], key=lambda r: r["wall_s"])
        dask = min(runs["dask"], key=lambda r: r["wall_s"])
        assert all(r["x"] == pool["x"] for r in runs["dask"]), f"{label}: Dask and the pool differ"
        ratio = dask["eval_per_s"] / pool["eval_per_s"]
        rows.append(
            {
                "label": label,
                "dask": dask,
                "pool": pool,
                "ratio": ratio,
                "walls": {k: [r["wall_s"] for r in v] for k, v in runs.items()},
            }
        )
        print(
            f"  {label:15} pool {pool['wall_s']:6.1f} s ({pool['eval_per_s']:5.2f} eval/s) | Dask local:2 "
            f"{dask['wall_s']:6.1f} s ({dask['eval_per_s']:5.2f} eval/s) | Dask/pool throughput {ratio:.3f} | "
            f"start-up: pool {pool['startup_s'] + pool['warm_s']:.1f} s, Dask {dask['startup_s'] + dask['warm_s']:.1f} s",
            flush=True,
        )
    return rows


def quality(problem: Any, budget: int, seeds: int, only: str | None) -> list[dict]:
    rows = []
    with make_executor(workers=2) as executor:
        for label, method, options in configs(only):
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
    parser.add_argument(
        "--quality-budget", type=int, default=300, help="evaluations of each quality run (default: 300)"
    )
    parser.add_argument("--seeds", type=int, default=10, help="seeds of the quality part (default: 10)")
    parser.add_argument("--duration", type=float, default=20.0, help="episode length, s (default: the paper's 20)")
    parser.add_argument("--parts", default="throughput,dask,quality", help="comma-separated parts to run")
    parser.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="alternate 1- and 2-worker runs this many times, keep the fastest (default: 1)",
    )
    parser.add_argument(
        "--only", default=None, help=f"comma-separated configurations (default: all of {[c[0] for c in CONFIGS]})"
    )
    parser.add_argument("--dir", default=None, help="folder of the records files (default: a temporary one here)")
    parser.add_argument("--json", default=None, help="write every measurement to this file")
    args = parser.parse_args()

    from alliance.walk import WalkTask

    problem = WalkTask(duration=args.duration).problem()
    parts = {p.strip() for p in args.parts.split(",") if p.strip()}
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} "
        f"{platform.python_version()}, {platform.platform()}"
    )
    print(f"walking task: {args.duration:g} s episodes, no energy limit")
    out: dict[str, Any] = {
        "args": vars(args),
        "machine": {"arch": platform.machine(), "cores": os.cpu_count(), "platform": platform.platform()},
    }
    with tempfile.TemporaryDirectory(dir=args.dir or ".", prefix="parallel-bench-") as tmp:
        folder = Path(tmp)
        if "throughput" in parts:
            print(f"\nthroughput: {args.budget} evaluations, seed {args.seed}, process pool of 1 and of 2 workers")
            out["throughput"] = throughput(problem, args.budget, args.seed, folder, args.only, args.repeats)
            records = [run for row in out["throughput"] for run in (row["one"], row["two"])]
            share = sum(r["record_seconds"] for r in records) / sum(r["eval_seconds_sum"] for r in records)
            ms = 1000 * sum(r["record_seconds"] for r in records) / sum(r["evaluations"] for r in records)
            print(
                f"  recording: {ms:.2f} ms per evaluation on average, {100 * share:.2f}% of evaluation time "
                f"(worst run {100 * max(r['record_share_of_eval'] for r in records):.2f}%)"
            )
            out["recording"] = {"ms_per_record": ms, "share_of_eval": share}
            for row in out["throughput"]:
                if row["label"] == "AA k=4 pipeline":
                    print(
                        "\nthe machine's own 2-vs-1 speedup for the episodes of AA k=4 pipeline, evaluated in chunks:"
                    )
                    base = machine_speedup(problem, row["one"]["points"])
                    out["machine"] = base
                    print(
                        f"  1 worker {base['one_s']:.1f} s, 2 workers {base['two_s']:.1f} s: speedup {base['speedup']:.2f}"
                    )
        if "dask" in parts:
            print(f"\nDask local:2 against the 2-worker process pool ({args.budget} evaluations, seed {args.seed})")
            out["dask"] = dask_vs_pool(problem, args.budget, args.seed, folder, args.only, args.repeats)
        if "quality" in parts:
            print(f"\nquality: best distance after {args.quality_budget} evaluations, seeds 0-{args.seeds - 1}")
            out["quality"] = quality(problem, args.quality_budget, args.seeds, args.only)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
