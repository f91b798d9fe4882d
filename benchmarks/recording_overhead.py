"""What recording costs: milliseconds per SQLite record against the time of one evaluation.

Issue 4's target: recording costs under 2% of evaluation time on the walking task, whose episode takes
about 0.1-0.2 s. This prints

1. the time of :meth:`SQLiteStorage.record` (one committed transaction, WAL, ``synchronous=NORMAL``) and,
   for comparison, with ``synchronous=FULL`` and in memory;
2. that time as a share of a 0.1 s evaluation, and of one evaluation of the walking task when
   :mod:`alliance.walk` provides a problem;
3. what a process pool costs to start with the ``spawn`` and ``forkserver`` methods (paid once per run,
   and again after a worker dies).

Run: ``python benchmarks/recording_overhead.py [--records 2000] [--dir FOLDER]``. The records file goes
in ``--dir`` (default: the current folder, a real disk, rather than a RAM-backed /tmp).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from typing import Any

import numpy as np

from alliance import Evaluation
from alliance.harness import InMemoryStorage, SQLiteStorage, make_executor
from alliance.harness._testing import shifted_sphere

DIM = 24  # about the size of a gait parameter vector


def _evaluations(n: int, seed: int = 0) -> list[tuple[np.ndarray, Evaluation]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        point = rng.uniform(-1, 1, DIM)
        info = {
            "distance": float(rng.uniform(0, 3)),
            "energy": [float(v) for v in rng.uniform(0, 5, 12)],
            "fell": False,
        }
        out.append((point, Evaluation(float(rng.normal()), (float(rng.uniform(0, 60)),), info=info, seconds=0.1)))
    return out


def time_records(storage, n: int) -> list[float]:
    """Seconds per :meth:`record` call, each its own transaction."""
    storage.open_run("bench", {"method": "aa", "seed": 0, "budget": n})
    times = []
    for index, (point, evaluation) in enumerate(_evaluations(n)):
        start = time.perf_counter()
        storage.record("bench", index, point, evaluation, worker="host:1")
        times.append(time.perf_counter() - start)
    return times


def _summary(label: str, times: list[float]) -> float:
    ms = [1000 * t for t in times]
    median, p95 = statistics.median(ms), float(np.percentile(ms, 95))
    print(f"  {label:<34} median {median:7.3f} ms   p95 {p95:7.3f} ms   mean {statistics.fmean(ms):7.3f} ms")
    return statistics.fmean(ms)


def row_building(n: int) -> tuple[float, float]:
    """Milliseconds to encode one record's point and resources: the codec's fast path for a list of
    finite floats, and the general encoder on the same values.

    The fast path writes the same text as the general encoder (``tests/harness/storage/test_codec.py``);
    this says what it saves, to decide whether it stays.
    """
    from alliance.harness.storage import _codec

    rows = [(tuple(point.tolist()), evaluation.resources) for point, evaluation in _evaluations(n)]

    def fast() -> None:
        for point, resources in rows:
            _codec.floats_json(point, "point"), _codec.floats_json(resources, "resources")

    def general() -> None:
        for point, resources in rows:
            _codec.dumps(point, "point"), _codec.dumps(resources, "resources")

    def best_of(work: Any) -> float:
        times = []
        for _ in range(5):
            start = time.perf_counter()
            work()
            times.append(time.perf_counter() - start)
        return 1000 * min(times) / n

    return best_of(fast), best_of(general)


def walking_problem():
    """The walking task's problem, if :mod:`alliance.walk` offers one (else None)."""
    try:
        import alliance.walk as walk
    except Exception:
        return None
    task = getattr(walk, "WalkTask", None)
    if task is not None:
        try:
            return task().problem()
        except Exception:
            pass
    for name in ("walking_problem", "make_problem", "problem"):
        factory = getattr(walk, name, None)
        if callable(factory):
            try:
                return factory()
            except Exception:
                return None
    return None


def pool_startup(method: str, workers: int = 2) -> float:
    """Seconds from creating a pool to the first evaluation back from every worker (imports included)."""
    start = time.perf_counter()
    with make_executor(workers=workers, start_method=method) as executor:
        futures = [executor.submit(shifted_sphere, np.zeros(3)) for _ in range(workers)]
        for future in futures:
            future.result()
        return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=2000)
    parser.add_argument("--dir", default=".", help="folder for the temporary records file (default: here)")
    args = parser.parse_args()

    print(f"Recording {args.records} evaluations of a {DIM}-parameter point (one transaction each):")
    with tempfile.TemporaryDirectory(dir=args.dir) as folder:
        with SQLiteStorage(os.path.join(folder, "normal.db")) as storage:
            normal = _summary("SQLite, WAL, synchronous=NORMAL", time_records(storage, args.records))
        with SQLiteStorage(os.path.join(folder, "full.db")) as storage:
            storage._connection().execute("PRAGMA synchronous = FULL")
            full = _summary("SQLite, WAL, synchronous=FULL", time_records(storage, args.records))
    _summary("in memory", time_records(InMemoryStorage(), args.records))
    fast, general = row_building(args.records)
    print(
        f"  encoding a record's point and resources: {fast:.3f} ms with the codec's fast path, "
        f"{general:.3f} ms with the general JSON encoder"
    )

    print("\nRecording as a share of evaluation time (default storage, synchronous=NORMAL):")
    for seconds in (0.1, 0.2):
        print(
            f"  {seconds:.1f} s evaluation: {normal / (10 * seconds):.3f}% (FULL: {full / (10 * seconds):.3f}%); target < 2%"
        )
    print(
        "  (with N workers the main process records N evaluations per evaluation time: busy "
        f"{normal / 100:.2%} x N of a 0.1 s evaluation, in parallel with the workers)"
    )
    problem = walking_problem()
    if problem is None:
        print("  walking task: alliance.walk provides no problem yet; not measured")
    else:
        import alliance.walk as walk

        rng = np.random.default_rng(0)
        samples = {"random points (many fall early)": [rng.uniform(problem.lower, problem.upper) for _ in range(10)]}
        reference = getattr(walk, "REFERENCE_GAIT", None)
        if reference is not None:
            samples["reference gait (a whole episode)"] = [np.asarray(reference, dtype=float)] * 3
        for label, points in samples.items():
            times = []
            for point in points:
                start = time.perf_counter()
                problem.evaluate(point)
                times.append(time.perf_counter() - start)
            episode = statistics.median(times)
            print(f"  walking task, {label}: {1000 * episode:.1f} ms median; recording {normal / (10 * episode):.3f}%")

    print("\nProcess pool start, 2 workers, until each returned one evaluation (imports of alliance included):")
    for method in ("spawn", "forkserver", "spawn", "forkserver"):
        print(f"  {method:<10} {pool_startup(method):.2f} s")


if __name__ == "__main__":
    main()
