"""How fast can this robot walk? A short CMA-ES search on the walking task (issue 3, item 10).

Minimizes the final distance to B on the paper's scenario (unconstrained) with pycma, in the 9 parameters
scaled to [0, 1], evaluating each generation in a process pool. Then rechecks the best gaits at a finer
physics step (1 ms) and prints the best speed, whether it fell, its energy, its parameters and the
energies of the 10 best gaits. Every evaluation is written to ``--out`` (JSON).

Run:  python research/walk_search.py --budget 3000 --workers 2 --seed 1 --out walk_search.json

Output: every evaluation, the 10 best and their recheck at 1 ms to --out (JSON, default walk_search.json in the
current folder), the input of research/walk_timestep.py; the table on stdout, which the research record quotes
(docs/research/).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

import cma
import numpy as np

from alliance.harness import watch_driver
from alliance.walk import PARAMETER_BOUNDS, PARAMETER_NAMES, PROBLEM_VERSION, REFERENCE_GAIT, WalkTask

LOW = np.array([b[0] for b in PARAMETER_BOUNDS])
HIGH = np.array([b[1] for b in PARAMETER_BOUNDS])


def _run(args) -> dict:
    params, timestep = args
    o = WalkTask(timestep=timestep).run(params)
    return {
        "params": list(params),
        "distance": o.distance,
        "speed": o.speed,
        "energy": o.energy,
        "fell": o.fell,
        "fall_time": o.fall_time,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.rsplit("\n\n", 1)[-1])
    parser.add_argument("--budget", type=int, default=3000, help="episodes")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--popsize", type=int, default=16)
    parser.add_argument("--sigma", type=float, default=0.2, help="initial step size, in units of each range")
    parser.add_argument("--start", choices=("reference", "random"), default="reference")
    parser.add_argument("--out", default="walk_search.json")
    args = parser.parse_args(argv)

    task = WalkTask()
    rng = np.random.default_rng(args.seed)
    x0 = (np.array(REFERENCE_GAIT) - LOW) / (HIGH - LOW) if args.start == "reference" else rng.random(9)
    es = cma.CMAEvolutionStrategy(
        x0, args.sigma, {"bounds": [0, 1], "popsize": args.popsize, "seed": args.seed, "verbose": -9}
    )
    records: list[dict] = []
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers, initializer=watch_driver) as pool:
        while len(records) < args.budget and not es.stop():
            xs = es.ask()
            params = [tuple((LOW + (HIGH - LOW) * np.clip(x, 0, 1)).tolist()) for x in xs]
            results = list(pool.map(_run, [(p, task.timestep) for p in params]))
            es.tell(xs, [r["distance"] for r in results])
            records.extend(results)
            best = min(records, key=lambda r: r["distance"])
            print(
                f"{len(records):5d} evaluations, {time.perf_counter() - start:6.0f} s: best {best['speed']:.3f} m/s "
                f"({best['energy']:.0f} J, fell={best['fell']})",
                flush=True,
            )
        wall = time.perf_counter() - start
        ranked = sorted(records, key=lambda r: r["distance"])
        top = ranked[:10]
        finer = list(pool.map(_run, [(tuple(r["params"]), 0.001) for r in top]))
    fell_rate = float(np.mean([r["fell"] for r in records]))
    print(
        f"\nmachine: {os.cpu_count()} CPUs ({platform.machine()}), {args.workers} workers; "
        f"{len(records)} episodes in {wall:.0f} s; {fell_rate:.0%} of them fell; problem {PROBLEM_VERSION}"
    )
    print("rank  speed  m/s   energy J   fell | at 1 ms: speed   energy  fell | params " + " ".join(PARAMETER_NAMES))
    for i, (r, f) in enumerate(zip(top, finer)):
        print(
            f"{i + 1:4d}  {r['speed']:9.3f}  {r['energy']:9.1f}  {r['fell']!s:5s} | "
            f"{f['speed']:14.3f}  {f['energy']:7.1f}  {f['fell']!s:5s} | " + " ".join(f"{v:.3g}" for v in r["params"])
        )
    with open(args.out, "w", encoding="utf-8") as handle:
        json.dump(
            {
                "version": PROBLEM_VERSION,
                "args": vars(args),
                "wall_s": wall,
                "evaluations": records,
                "top10": top,
                "top10_at_1ms": finer,
                "best": {"params": dict(zip(PARAMETER_NAMES, top[0]["params"])), **top[0]},
            },
            handle,
            indent=1,
        )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
