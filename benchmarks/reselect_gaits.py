"""Pick a robust search's gait on fresh episodes: its top candidates re-scored on a selection set.

A robust search scores every candidate on the same K training episodes (common random numbers), so with a
small K it ends on gaits that survive *those* episodes: with K = 8, a gait that falls in 40% of all episodes
survives 8 given ones with probability 0.6⁸ ≈ 1.7%, and among 2,000 candidates some do. This benchmark is
the usual remedy, a selection set apart from training and test:

- **candidates**: the ``--top`` N distinct candidates of each run's records (``DIR/LABEL.sqlite``), ordered by
  training fall share, then training objective (the most robust first, then the fastest);
- **selection**: each is scored on M fresh episodes, the robust problem of the same perturbation with
  ``seed=--seed`` (default 1, so seeds 65,536 + j, which neither the training episodes of seed 0 nor the
  held-out validation seeds, in [2⁶², 2⁶³), meet); the selected gait is the one with the lowest selection fall
  share, ties broken by the lowest mean final distance;
- **test**: the selected gaits go to ``benchmarks/validate_gaits.py --gaits OUT.json`` for 100 held-out
  episodes, the only figures to quote for them.

Run:  python benchmarks/reselect_gaits.py --gaits docs/data/robust-gaits.json --records robust-search \\
          --top 30 --episodes 16 --out docs/data/robust-reselection.md --write docs/data/robust-reselected.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from alliance.harness import BatchEvaluator, SQLiteStorage, make_executor
from alliance.walk import WalkTask


def candidates(path: Path, run: str, top: int) -> list[dict[str, Any]]:
    """The ``top`` distinct candidates of run ``run`` in a records file, most robust then fastest first."""
    if not path.exists():
        raise SystemExit(f"{path}: no such records file")
    with SQLiteStorage(path) as storage:
        records = [r for r in storage.evaluations(run) if not r.evaluation.failed]
    records.sort(key=lambda r: (r.evaluation.info["fall_share"], r.evaluation.objective, r.index))
    out, seen = [], set()
    for r in records:
        if r.point in seen:
            continue
        seen.add(r.point)
        info = r.evaluation.info
        out.append({"idx": r.index, "params": list(r.point), "train_distance": float(r.evaluation.objective),
                    "train_fall_share": float(info["fall_share"]), "train_speed": float(info["speed"])})
        if len(out) == top:
            break
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gaits", type=Path, nargs="+", required=True, metavar="FILE.json",
                        help="robust_search.py --gaits outputs: the runs (label -> row with perturbation)")
    parser.add_argument("--records", type=Path, default=Path("robust-search"), help="folder of the records files")
    parser.add_argument("--top", type=int, default=30, help="candidates per run (default 30)")
    parser.add_argument("--episodes", type=int, default=16, help="M, selection episodes per candidate (default 16)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the selection episodes (default 1; training is 0)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    parser.add_argument("--out", type=Path, help="write the Markdown table here too")
    parser.add_argument("--write", type=Path, help="write each run's selected gait to FILE.json (validate_gaits --gaits)")
    args = parser.parse_args()
    if args.top < 1 or args.episodes < 1 or args.seed < 1:
        parser.error("--top and --episodes must be at least 1, and --seed at least 1 (seed 0 is the training set)")
    runs: dict[str, Any] = {}
    for path in args.gaits:
        runs.update(json.loads(path.read_text(encoding="utf-8")))
    lines = [
        f"Selection: the {args.top} best distinct candidates of each run (training fall share, then training "
        f"distance), each on {args.episodes} fresh episodes (robust problem seed {args.seed}); machine "
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}.",
        "",
        "| run | candidates | selected: evaluation | training: falls, speed m/s | selection: falls, speed m/s "
        "| selection falls of all candidates: min / median / max |",
        "|---|---:|---:|---|---|---|",
    ]
    selected: dict[str, Any] = {}
    start = time.perf_counter()
    with make_executor(workers=args.workers) as pool:
        for label, row in runs.items():
            pool_rows = candidates(args.records / f"{label}.sqlite", label, args.top)
            problem = WalkTask().problem(episodes=args.episodes, perturbation=row.get("perturbation", "default"),
                                         seed=args.seed)
            evaluations = BatchEvaluator(problem, pool)([np.array(c["params"]) for c in pool_rows])
            for cand, ev in zip(pool_rows, evaluations):
                failed = ev.failed
                cand["sel_distance"] = float("inf") if failed else float(ev.objective)
                cand["sel_fall_share"] = 1.0 if failed else float(ev.info["fall_share"])
                cand["sel_speed"] = 0.0 if failed else float(ev.info["speed"])
            best = min(pool_rows, key=lambda c: (c["sel_fall_share"], c["sel_distance"], c["idx"]))
            shares = sorted(c["sel_fall_share"] for c in pool_rows)
            m = args.episodes
            lines.append(
                f"| {label} | {len(pool_rows)} | {best['idx']} | {round(best['train_fall_share'] * row['episodes'])}"
                f"/{row['episodes']}, {best['train_speed']:.3f} | {round(best['sel_fall_share'] * m)}/{m}, "
                f"{best['sel_speed']:.3f} | {round(shares[0] * m)} / {round(float(np.median(shares)) * m)} / "
                f"{round(shares[-1] * m)} of {m} |")
            selected[f"{label} (reselected #{best['idx']})"] = {**best, "run": label, "method": row.get("method"),
                                                               "fall_limit": row.get("fall_limit")}
            print(f"{label}: #{best['idx']} selection falls {best['sel_fall_share']:.3f}, "
                  f"{best['sel_speed']:.3f} m/s ({time.perf_counter() - start:.0f} s)", file=sys.stderr, flush=True)
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n", encoding="utf-8")
    if args.write:
        args.write.parent.mkdir(parents=True, exist_ok=True)
        args.write.write_text(json.dumps(selected, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
