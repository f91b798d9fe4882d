"""What an Alliance Algorithm run did, iteration by iteration, read back from its records.

A recorded AA run (``alliance optimize``, ``alliance experiment``, ``research/walk_methods.py``) stores
every point and its evaluation, not the algorithm's state. This replays the run: it builds the optimizer
from the run's stored settings (method, options, seed, budget, bounds and limits), asks it for points and
answers with the recorded evaluations, in order, so nothing is simulated and the replay is exact (each
asked point is checked against the recorded one). Per iteration it prints the evaluations it took, the
box's largest side as a fraction of the range, whether it began with a restart (adaptive AA), the best
objective so far, and, where the records' ``info`` says so (the walking task), the share of its episodes
that fell.

Run: ``python research/aa_trace.py --db alliance-experiments.sqlite --run paper-unconstrained/alliance-adaptive/s1``
(``--every N`` prints every N-th iteration; the summary line always comes). ``--summary`` prints one line
per run instead: its iterations, restarts, median evaluations per iteration, the box side at evaluations
500, 1,000 and 2,000, its best, the evaluations of the iteration that found it, and the share that fell.

Output: the table (with --summary, one line per run) on stdout; nothing is written. The traces the research
record quotes (docs/research/) are of the runs in the records file of alliance experiment.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from alliance import Problem
from alliance.errors import AllianceError
from alliance.harness.storage import SQLiteStorage
from alliance.optim.minimize import make_optimizer

AA_METHODS = ("alliance", "alliance-adaptive")


def _never_called(x: np.ndarray) -> float:
    raise AssertionError("a replay evaluates nothing")


def replay(storage: SQLiteStorage, name: str) -> list[dict[str, Any]]:
    """The iterations of the recorded AA run ``name``, replayed from ``storage``."""
    info = storage.get_run(name)
    if info is None:
        raise SystemExit(f"error: no run named {name!r}; runs: {', '.join(r.name for r in storage.runs()[:10])}")
    s = info.settings
    if s.get("method") not in AA_METHODS:
        raise SystemExit(f"error: run {name!r} is of method {s.get('method')!r}; this traces {', '.join(AA_METHODS)}")
    p = s["problem"]
    problem = Problem(p["bounds"], _never_called, p["resource_limits"], p["names"], name=p["name"], version=p["version"])
    optimizer: Any = make_optimizer(problem, s["method"], s["budget"], s["seed"], **s["options"])
    records = {r.index: r for r in storage.evaluations(name)}
    full = problem.upper - problem.lower
    rows: list[dict[str, Any]] = []
    best, index, restarts = math.inf, 0, 0
    while not optimizer.stop() and index in records:
        points = optimizer.ask()
        if not points:
            break
        if index == 0 or optimizer.iteration != rows[-1]["iteration"]:
            now = getattr(optimizer, "_restarts", 0)
            side = float(np.max(optimizer._side / full))
            rows.append({"iteration": optimizer.iteration, "first": index, "evaluations": 0, "side": side,
                         "restart": now > restarts, "best": best, "fell": 0, "known_falls": 0})
            restarts = now
        evaluations = []
        for point in points:
            record = records.get(index)
            if record is None:
                break
            if not np.allclose(record.point, point, rtol=0, atol=1e-12):
                raise SystemExit(f"error: the replay of {name!r} asks another point at index {index}: "
                                 "the records were not made by this version of the method")
            evaluations.append(record.evaluation)
            index += 1
        if len(evaluations) < len(points):
            break
        optimizer.tell(points, evaluations)
        row = rows[-1]
        for evaluation in evaluations:
            row["evaluations"] += 1
            if problem.feasible(evaluation) and evaluation.objective < best:
                best = evaluation.objective
            fell = evaluation.info.get("fell")
            if fell is not None:
                row["known_falls"] += 1
                row["fell"] += bool(fell)
        row["best"] = best
    return rows


def _side_at(rows: list[dict[str, Any]], evaluation: int) -> float:
    """The box side of the iteration that holds ``evaluation``."""
    return next((r["side"] for r in reversed(rows) if r["first"] <= evaluation), rows[0]["side"])


def _summary(storage: SQLiteStorage, names: list[str]) -> int:
    marks = (500, 1000, 2000)
    print("| run | iterations | restarts (first at evaluation) | median evaluations per iteration | "
          + " | ".join(f"box side at {m}" for m in marks) + " | best | found in evaluations | fell |")
    print("|---|---:|---|---:|" + "---:|" * len(marks) + "---:|---:|---:|")
    for name in names:
        rows = replay(storage, name)
        restarts = [r["first"] for r in rows if r["restart"]]
        best = rows[-1]["best"]
        found = next(r["first"] for r in rows if r["best"] == best)
        known = sum(r["known_falls"] for r in rows)
        fell = f"{sum(r['fell'] for r in rows) / known:.0%}" if known else "–"
        print(f"| {name} | {len(rows)} | {len(restarts)}" + (f" ({restarts[0]})" if restarts else "")
              + f" | {np.median([r['evaluations'] for r in rows]):.0f} | "
              + " | ".join(f"{_side_at(rows, m):.3f}" for m in marks)
              + f" | {best:.4g} | {found}–{found + next(r['evaluations'] for r in rows if r['first'] == found) - 1} | {fell} |")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.rsplit("\n\n", 1)[-1])
    parser.add_argument("--db", required=True, help="a records file")
    parser.add_argument("--run", required=True, action="append", help="a run's name; repeatable")
    parser.add_argument("--every", type=int, default=1, help="print every N-th iteration (default 1)")
    parser.add_argument("--summary", action="store_true", help="one line per run instead of its iterations")
    args = parser.parse_args(argv)
    if args.every < 1:
        parser.error(f"--every must be at least 1, got {args.every}")
    if not Path(args.db).is_file():
        print(f"error: no records file at {args.db}", file=sys.stderr)
        return 2
    try:
        storage = SQLiteStorage(args.db)
    except AllianceError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with storage:
        if args.summary:
            return _summary(storage, args.run)
        for name in args.run:
            rows = replay(storage, name)
            print(f"\n### {name}\n")
            print("| iteration | first evaluation | evaluations | box side (of range) | restart | best so far | fell |")
            print("|---:|---:|---:|---:|---|---:|---:|")
            for k, row in enumerate(rows):
                if k % args.every and not row["restart"] and k != len(rows) - 1:
                    continue
                fell = f"{row['fell'] / row['known_falls']:.0%}" if row["known_falls"] else "–"
                print(f"| {row['iteration']} | {row['first']} | {row['evaluations']} | {row['side']:.4f} | "
                      f"{'yes' if row['restart'] else ''} | {row['best']:.4g} | {fell} |")
            n = sum(r["evaluations"] for r in rows)
            falls = sum(r["fell"] for r in rows)
            known = sum(r["known_falls"] for r in rows)
            print(f"\n{len(rows)} iterations, {n} evaluations, {sum(r['restart'] for r in rows)} restarts"
                  + (f", {falls / known:.0%} of the episodes fell" if known else "") + ".")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
