"""What a Dask local cluster costs per evaluation on this machine, against the process pool.

A CPU-bound stand-in for short episodes (it spins until its thread has used the given CPU time, so that
contention lengthens its wall time as it does a simulation's) runs as a stream: ``--tasks`` durations
drawn from a lognormal of median ``--median-ms`` (sigma 0.8), at most ``--in-flight`` submissions at a
time, each new one submitted as soon as one finishes, on

- a 2-worker process pool (``make_executor(workers=2)``), the *baseline*;
- a Dask local cluster of 2 workers as this package uses it (``make_executor(dask="local:2")``: each
  submission sent to an evaluation actor on a worker, see ``alliance.harness.dask_actors``);
- the same cluster used the plain way, each submission a Dask task (``client.submit``), for comparison:
  what the package did before the actors;

first one duration per submission, then several (``--per-task``). Printed for each: the wall time, the
throughput relative to the pool's (run in this same process), and the CPU time spent per duration outside
the durations themselves, summed over this process and every process it started (client, scheduler,
nannies, workers).

Run: ``python benchmarks/dask_overhead.py [--tasks 400] [--median-ms 6] [--in-flight 4]`` (about 30 s).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections import deque

import numpy as np
import psutil

from alliance.harness import make_executor
from alliance.harness.evaluator import _wait_any  # how the harness waits, for either kind of future


def spin(durations_ms: list[float]) -> float:
    """Burn each duration of this thread's CPU time in turn; return the CPU seconds burnt. Runs on a worker."""
    start = time.thread_time()
    for ms in durations_ms:
        end = time.thread_time() + ms / 1000.0
        while time.thread_time() < end:
            pass
    return time.thread_time() - start


def _cpu_of_tree() -> float:
    """CPU seconds (user + system) of this process and every process it started, alive now."""
    me = psutil.Process()
    total = 0.0
    for proc in [me, *me.children(recursive=True)]:
        try:
            times = proc.cpu_times()
        except psutil.NoSuchProcess:  # pragma: no cover - a process that just ended
            continue
        total += times.user + times.system
    return total


def stream(executor, durations: list[float], in_flight: int, per_task: int) -> dict:
    """Run the durations through the executor, ``per_task`` per task, ``in_flight`` tasks at a time."""
    tasks = deque(durations[i : i + per_task] for i in range(0, len(durations), per_task))
    running: list = []
    burnt = 0.0
    cpu0, start = _cpu_of_tree(), time.perf_counter()
    while tasks or running:
        while tasks and len(running) < in_flight:
            running.append(executor.submit(spin, tasks.popleft()))
        for future in _wait_any(running):
            running.remove(future)
            burnt += future.result()
    wall = time.perf_counter() - start
    overhead = _cpu_of_tree() - cpu0 - burnt
    return {"wall": wall, "overhead_ms": 1000 * overhead / len(durations)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=int, default=400, help="durations in the stream (default: 400)")
    parser.add_argument("--median-ms", type=float, default=6.0, help="median duration, ms (default: 6)")
    parser.add_argument("--in-flight", type=int, default=4, help="submissions in flight (default: 4)")
    parser.add_argument(
        "--per-task", default="1,4,16", help="durations per submission to try on Dask (default: 1,4,16)"
    )
    args = parser.parse_args()

    rng = np.random.default_rng(0)
    durations = [float(d) for d in args.median_ms * rng.lognormal(0.0, 0.8, size=args.tasks)]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.platform()}")
    print(
        f"{args.tasks} durations, median {args.median_ms:g} ms, mean {np.mean(durations):.1f} ms, "
        f"sum {sum(durations) / 1000:.2f} s; {args.in_flight} submissions in flight\n"
    )
    baseline = None
    per_task = [int(n) for n in args.per_task.split(",")]
    for label, where in (("process pool, 2 workers", {"workers": 2}), ("Dask local:2", {"dask": "local:2"})):
        with make_executor(**where) as executor:
            ways = [(label, executor)]
            if executor.kind == "dask":
                ways.append(("Dask local:2, as tasks", _Tasks(executor.client)))
            for name, submitter in ways:
                stream(submitter, durations[:40], args.in_flight, 1)  # warm up: workers started, code loaded
                for n in per_task if executor.kind == "dask" else [1]:
                    out = stream(submitter, durations, args.in_flight, n)
                    baseline = baseline or out["wall"]
                    print(
                        f"  {name:24} {n:2} per submission: {out['wall']:6.2f} s, throughput "
                        f"{baseline / out['wall']:.2f} of the pool's, {out['overhead_ms']:.2f} ms of CPU per "
                        "duration besides the duration itself",
                        flush=True,
                    )


class _Tasks:
    """Submits to a Dask client directly: one scheduler task per submission."""

    def __init__(self, client) -> None:
        self.client = client

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)


if __name__ == "__main__":
    main()
