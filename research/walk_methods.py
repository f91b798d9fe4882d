"""Optimizers on the walking task: the paper's AA, the adaptive AA, CMA-ES and the GA, over seeds.

Each run is the paper's scenario (turn and walk from A to B in 20 s) at a budget of episodes, for one method
and one seed, with or without an energy limit. Every run is recorded through the harness's recorded runner,
one SQLite records file per run in ``--records`` (default ``walk-methods/``), so an interrupted comparison
resumes where it stopped, run by run and episode by episode, and a finished run is read back, not simulated
again. Runs go ``--jobs`` at a time (default: one per core), each evaluating its episodes in its own process:
the sequential AA evaluates one episode at a time, so runs side by side are what keeps the cores busy.

It prints, per method: the final distance to the target and the speed ``(21.63 - distance) / 20`` of each
run's best gait (median, interquartile range, each seed), the share of runs whose best gait is within the
energy limit, and the wall time; per run, the first episode whose gait did not fall and how many did not; then each pair of methods compared by a two-sided Mann–Whitney U test of the
final distances, with the Vargha–Delaney A (the probability that a run of the first method ends nearer).

Run: ``python research/walk_methods.py --methods alliance,alliance-adaptive,cma --seeds 10 --budget 3000``
(add ``--energy-limit 900`` for the constrained task; ``--fall-limit 0`` makes a gait that falls infeasible, the
fall a second hard limit); ``--write FILE`` also writes the Markdown.

Output: one records file per run in --records (default walk-methods/, a working folder the repository
ignores), from which a run resumes or is read back; the report on stdout and, with --write FILE, as Markdown.
The research record quotes it for the optimizers on the walking task (docs/research/).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import itertools
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from alliance.harness import watch_driver  # noqa: E402  (after the BLAS thread limits)

DISTANCE = 21.63  # m, from A to B
DURATION = 20.0  # s, one episode
CHECKPOINTS = (500, 1000, 2000)  # episodes at which the best distance so far is also reported
#: Method label -> (method of alliance.minimize, options); the paper's settings for the paper's methods.
METHODS: dict[str, tuple[str, dict[str, Any]]] = {
    "alliance": ("alliance", {}),
    "alliance-adaptive": ("alliance-adaptive", {}),
    "cma": ("cma", {}),
    "ga": ("ga", {}),
    "random": ("random", {}),
}


def run_name(label: str, budget: int, seed: int, energy_limit: float | None, fall_limit: float | None = None) -> str:
    name = f"{label}-b{budget}-s{seed}-" + ("free" if energy_limit is None else f"e{energy_limit:g}")
    return name if fall_limit is None else f"{name}-falls{fall_limit:g}"


def run_one(
    label: str,
    method: str,
    options: dict[str, Any],
    seed: int,
    budget: int,
    energy_limit: float | None,
    records: str,
    fall_limit: float | None = None,
) -> dict[str, Any]:
    """Run (or resume, or read back) one recorded run; its best distance, energy and wall time.

    With ``fall_limit``, the same unperturbed episode with its fall (0 or 1) as a second hard limit.
    """
    from alliance.harness.runner import run_recorded
    from alliance.harness.storage import SQLiteStorage
    from alliance.walk import WalkTask

    name = run_name(label, budget, seed, energy_limit, fall_limit)
    if fall_limit is None:
        problem = WalkTask().problem(energy_limit=energy_limit)
    else:
        problem = WalkTask().problem(energy_limit=energy_limit, episodes=1, perturbation="none", fall_limit=fall_limit)
    start = time.perf_counter()
    with SQLiteStorage(str(Path(records) / f"{name}.sqlite")) as storage:
        outcome = run_recorded(problem, method, budget, seed, options, storage, name)
        upright = [
            r.index
            for r in storage.evaluations(name)
            if not r.evaluation.failed and r.evaluation.info.get("fell") is False
        ]
    result = outcome.result
    checkpoints = {n: float(best) for n, best in result.history if n in CHECKPOINTS}
    return {
        "checkpoints": checkpoints,
        "label": label,
        "seed": seed,
        "distance": float(result.objective),
        "feasible": bool(result.feasible),
        "energy": float(result.info.get("energy", math.nan)),
        "simulated": outcome.simulated,
        "copied": outcome.copied,
        "seconds": time.perf_counter() - start,
        "upright": len(upright),
        "first_upright": upright[0] + 1 if upright else None,
    }


def speed(distance: float) -> float:
    return (DISTANCE - distance) / DURATION


def report(rows: list[dict[str, Any]], args: argparse.Namespace, wall: float) -> str:
    from scipy.stats import mannwhitneyu

    labels = [m for m in args.methods if any(r["label"] == m for r in rows)]
    limit = "none" if args.energy_limit is None else f"{args.energy_limit:g} J"
    if args.fall_limit is not None:
        limit += f"; the fall as a hard limit ({args.fall_limit:g}: a gait that falls is infeasible)"
    lines = [
        f"Walking task, paper's scenario; budget {args.budget} episodes, seeds 0..{args.seeds - 1}, energy limit {limit}.",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores; {args.jobs} runs at a time; "
        f"wall time of this invocation {wall / 60:.1f} min (runs read back from the records cost nothing).",
        "",
        "| method | median speed, m/s | IQR | median distance, m | worst speed | best speed | feasible | per seed (m/s) |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    finals: dict[str, list[float]] = {}
    for label in labels:
        mine = sorted((r for r in rows if r["label"] == label), key=lambda r: r["seed"])
        d = [r["distance"] for r in mine]
        s = [speed(x) for x in d]
        finals[label] = d
        q1, _, q3 = statistics.quantiles(s, n=4) if len(s) > 1 else (s[0], s[0], s[0])
        feasible = sum(r["feasible"] for r in mine)
        lines.append(
            f"| {label} | {statistics.median(s):.3f} | {q1:.3f}–{q3:.3f} | {statistics.median(d):.2f} | "
            f"{min(s):.3f} | {max(s):.3f} | {feasible}/{len(mine)} | {' '.join(f'{x:.3f}' for x in s)} |"
        )
    shown = [c for c in CHECKPOINTS if c < args.budget]
    if shown:
        lines += [
            "",
            "Median speed of the best gait so far (feasible, with a limit) after the first episodes of the same runs:",
            "",
            "| method | " + " | ".join(f"{c} episodes" for c in shown) + f" | {args.budget} episodes |",
            "|---|" + "---:|" * (len(shown) + 1),
        ]
        for label in labels:
            mine = [r for r in rows if r["label"] == label]
            cells = [f"{statistics.median(speed(r['checkpoints'].get(c, DISTANCE)) for r in mine):.3f}" for c in shown]
            lines.append(
                f"| {label} | "
                + " | ".join(cells)
                + f" | {statistics.median(speed(r['distance']) for r in mine):.3f} |"
            )
    lines += [
        "",
        "Episodes whose gait did not fall within the 20 s, per seed: the first one (its number in the run) / how many "
        "in all (– : none):",
        "",
        "| method | " + " | ".join(f"s{k}" for k in range(args.seeds)) + " |",
        "|---|" + "---:|" * args.seeds,
    ]
    for label in labels:
        by_seed = {r["seed"]: r for r in rows if r["label"] == label}
        cells = [
            f"{by_seed[k]['first_upright'] or '–'} / {by_seed[k]['upright']}" if k in by_seed else ""
            for k in range(args.seeds)
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "| comparison | A | p (two-sided Mann–Whitney U) |", "|---|---:|---:|"]
    for a, b in itertools.combinations(labels, 2):
        if len(finals[a]) > 1 and len(finals[b]) > 1:
            _, p = mannwhitneyu(finals[a], finals[b], alternative="two-sided")
            wins = sum((x < y) + 0.5 * (x == y) for x in finals[a] for y in finals[b])
            lines.append(f"| {a} vs {b} | {wins / (len(finals[a]) * len(finals[b])):.2f} | {p:.2g} |")
    lines += ["", "A: the probability that a run of the first method ends nearer the target than one of the second."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.rsplit("\n\n", 1)[-1])
    parser.add_argument(
        "--methods",
        default="alliance,alliance-adaptive,cma",
        help=f"comma-separated, of {', '.join(METHODS)} (default: alliance,alliance-adaptive,cma)",
    )
    parser.add_argument(
        "--arm",
        action="append",
        default=[],
        metavar="LABEL=METHOD[,key=value...]",
        help="another method or variant, e.g. adaptive-norestart=alliance-adaptive,restart_below=None "
        "(values are read as JSON, None as null); repeatable, added to --methods",
    )
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    parser.add_argument("--budget", type=int, default=3000, help="episodes per run (default 3000)")
    parser.add_argument("--energy-limit", type=float, default=None, metavar="J", help="energy limit in joules")
    parser.add_argument(
        "--fall-limit",
        type=float,
        default=None,
        metavar="P",
        help="the episode's fall (0 or 1) as a hard limit P (0: a gait that falls is infeasible)",
    )
    parser.add_argument("--records", type=Path, default=Path("walk-methods"), help="folder of the records files")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="runs at a time (default: cores)")
    parser.add_argument("--write", type=Path, help="also write the Markdown report to FILE")
    args = parser.parse_args(argv)
    args.methods = args.methods.split(",") if args.methods else []
    for arm in args.arm:
        label, _, spec = arm.partition("=")
        method, *pairs = spec.split(",")
        if not label or not method or any("=" not in p for p in pairs):
            parser.error(f"--arm expects LABEL=METHOD[,key=value...], got {arm!r}")
        options = {}
        for pair in pairs:
            key, _, text = pair.partition("=")
            try:
                options[key] = json.loads("null" if text == "None" else text)
            except json.JSONDecodeError:
                options[key] = text
        METHODS[label] = (method, options)
        args.methods.append(label)
    unknown = [m for m in args.methods if m not in METHODS]
    if unknown:
        parser.error(f"unknown method(s) {', '.join(unknown)}; expected some of {', '.join(METHODS)}")
    if args.budget < 1 or args.seeds < 1 or args.jobs < 1:
        parser.error("--budget, --seeds and --jobs must be at least 1")
    args.records.mkdir(parents=True, exist_ok=True)
    tasks = [(label, seed) for label in args.methods for seed in range(args.seeds)]
    rows: list[dict[str, Any]] = []
    start = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(args.jobs, initializer=watch_driver) as pool:
        futures = [
            pool.submit(
                run_one,
                label,
                *METHODS[label],
                seed,
                args.budget,
                args.energy_limit,
                str(args.records),
                args.fall_limit,
            )
            for label, seed in tasks
        ]
        for future in concurrent.futures.as_completed(futures):
            row = future.result()
            rows.append(row)
            energy = f"{row['energy']:.0f} J, " if math.isfinite(row["energy"]) else ""
            print(
                f"[{len(rows)}/{len(tasks)} {time.perf_counter() - start:6.0f} s] {row['label']} seed {row['seed']}: "
                f"{row['distance']:.2f} m, {speed(row['distance']):.3f} m/s, {energy}"
                f"{row['simulated']} episodes simulated"
                + (f", {row['copied']} copied (points asked again)" if row["copied"] else ""),
                file=sys.stderr,
                flush=True,
            )
    text = report(rows, args, time.perf_counter() - start)
    print(text)
    if args.write:
        args.write.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
