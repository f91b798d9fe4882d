"""Pick a robust search's gait on fresh episodes: its top candidates re-scored on a selection set.

A robust search scores every candidate on the same K training episodes (common random numbers), so with a
small K it ends on gaits that survive *those* episodes: with K = 8, a gait that falls in 40% of all episodes
survives 8 given ones with probability 0.6⁸ ≈ 1.7%, and among 2,000 candidates some do. This tool is
the usual remedy, a selection set apart from training and test:

- **candidates**: the ``--top`` N distinct candidates of each run's records (``DIR/LABEL.sqlite``), ordered by
  training fall share, then training objective (the most robust first, then the fastest);
- **selection**: each is scored on M fresh episodes, the robust problem of the same perturbation with
  ``seed=--seed`` (default 1, so seeds 65,536 + j, which neither the training episodes of seed 0 nor the
  held-out validation seeds, in [2⁶², 2⁶³), meet); the selected gait is the one with the lowest selection fall
  share, ties broken by the lowest mean final distance;
- **stages** (``--episodes 32,64 --keep 10``): a selection in stages, a race. Stage i scores the candidates
  still in it on its own fresh episodes (seed ``--seed`` + i, each stage's set disjoint from the others'), the
  figures add up over the stages, and after each stage but the last only the ``--keep`` best go on, so the
  finalists are scored on 96 episodes at the cost of 32 for the rest;
- **the pick**: by default the lowest selection fall share, ties by the lowest mean final distance; with
  ``--max-falls P``, the nearest to B (the fastest) of those whose selection fall share is at most P, and the
  lowest fall share only if none is (the same order decides who goes on after each stage). ``--pool`` races the
  candidates of all runs together for one pick instead of one per run;
- **controller**: each run's own reflex gains (its row's ``balance``, ``side_balance``, ``side_step``);
  ``--side-balance K`` selects every run's candidates with the sideways reflex at gain K instead (a gait trained
  without it, judged with it), and the selected gaits are written with that gain; ``--side-step K`` likewise for
  the stepping reflex;
- **test**: the selected gaits go to ``research/validate_gaits.py --gaits OUT.json`` for 100 held-out
  episodes, the only figures to quote for them.

Run:  python research/reselect_gaits.py --gaits docs/research/data/robust-gaits.json --records robust-search \\
          --top 30 --episodes 16 --out docs/research/data/robust-reselection.md \\
          --write docs/research/data/robust-reselected.json

Output: the table on stdout and, with --out FILE.md, as Markdown; each pick's gait with --write FILE.json. The
research record keeps both in docs/research/data/ (*-reselection.md, *-reselected.json), read in
docs/research/robustness.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from alliance.cli.options import perturbation_spec
from alliance.cli.reflexes import add_reflex_arguments, reflex_flag
from alliance.errors import AllianceError
from alliance.harness import BatchEvaluator, SQLiteStorage, make_executor
from alliance.walk import WalkTask
from alliance.walk.task import REFLEXES

#: The reflexes whose gain the selection may set for every run (``--side-balance``, ``--side-step``).
OVERRIDES = ("side_balance", "side_step")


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
        out.append(
            {
                "run": run,
                "idx": r.index,
                "params": list(r.point),
                "train_distance": float(r.evaluation.objective),
                "train_fall_share": float(info["fall_share"]),
                "train_speed": float(info["speed"]),
                "train_episodes": len(info["episodes"]),
            }
        )  # K, or K + M for a verified candidate
        if len(out) == top:
            break
    return out


def rank(max_falls: float | None) -> Callable[[dict[str, Any]], tuple]:
    """The order of a race: what goes on after a stage, and the pick (the first) after the last."""

    def key(c: dict[str, Any]) -> tuple:
        share, distance = c["sel_fall_share"], c["sel_distance"]
        if max_falls is None:
            return (share, distance, c["run"], c["idx"])
        if share <= max_falls:
            return (0, distance, 0.0, c["run"], c["idx"])
        return (1, share, distance, c["run"], c["idx"])

    return key


def race(
    rows: list[dict[str, Any]],
    stages: list[int],
    keep: int,
    seed: int,
    perturbation: str,
    pool: Any,
    max_falls: float | None,
    gains: dict[str, float] | None = None,
) -> list[dict[str, Any]]:
    """Score ``rows`` stage by stage, the best ``keep`` going on; the finalists, best first.

    Stage i is the robust problem of ``perturbation`` on ``stages[i]`` episodes with seed ``seed + i``, for the
    walking controller with the reflex gains ``gains`` (``{"balance": k, "side_balance": k_s, "side_step": k_p}``: the runs' own;
    none: no reflex). Each
    candidate gets ``sel_episodes``, ``sel_falls`` and ``sel_stage_falls`` (per stage), and the means over its
    episodes so far ``sel_fall_share``, ``sel_distance`` and ``sel_speed``; a failed evaluation counts every
    episode of its stage as a fall at an infinite distance.
    """
    alive = list(rows)
    for c in alive:
        c.update(sel_episodes=0, sel_falls=0, sel_stage_falls=[], _distance=0.0, _speed=0.0)
    for i, m in enumerate(stages):
        problem = WalkTask(**(gains or {})).problem(episodes=m, perturbation=perturbation, seed=seed + i)
        evaluations = BatchEvaluator(problem, pool)([np.array(c["params"]) for c in alive])
        for c, ev in zip(alive, evaluations):
            falls = m if ev.failed else round(float(ev.info["fall_share"]) * m)
            c["sel_episodes"] += m
            c["sel_falls"] += falls
            c["sel_stage_falls"].append(falls)
            c["_distance"] += m * (float("inf") if ev.failed else float(ev.objective))
            c["_speed"] += m * (0.0 if ev.failed else float(ev.info["speed"]))
            c["sel_fall_share"] = c["sel_falls"] / c["sel_episodes"]
            c["sel_distance"] = c["_distance"] / c["sel_episodes"]
            c["sel_speed"] = c["_speed"] / c["sel_episodes"]
        alive.sort(key=rank(max_falls))
        if i < len(stages) - 1:
            alive = alive[:keep]
    for c in rows:
        del c["_distance"], c["_speed"]
    return alive


def stage_sizes(text: str) -> list[int]:
    """``--episodes``: one number, or stage sizes separated by commas; each at least 1."""
    try:
        sizes = [int(item) for item in text.split(",")]
    except ValueError:
        sizes = []
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(
            f"expected episodes per stage, whole numbers of at least 1 separated by "
            f"commas (e.g. 32 or 32,64), got {text!r}"
        )
    return sizes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.rsplit("\n\n", 1)[-1])
    parser.add_argument(
        "--gaits",
        type=Path,
        nargs="+",
        required=True,
        metavar="FILE.json",
        help="robust_search.py --gaits outputs: the runs (label -> row with perturbation)",
    )
    parser.add_argument("--records", type=Path, default=Path("robust-search"), help="folder of the records files")
    parser.add_argument("--top", type=int, default=30, help="candidates per run (default 30)")
    parser.add_argument(
        "--episodes",
        type=stage_sizes,
        default=[16],
        metavar="M[,M2,...]",
        help="selection episodes per candidate (default 16); several, comma-separated, for stages",
    )
    parser.add_argument(
        "--keep", type=int, default=10, help="with stages: candidates that go on after each stage (default 10)"
    )
    parser.add_argument(
        "--max-falls",
        type=float,
        default=None,
        metavar="P",
        help="pick the fastest candidate whose selection fall share is at most P (default: the fewest falls)",
    )
    parser.add_argument(
        "--perturb",
        metavar="P",
        type=perturbation_spec,
        help="perturbation of the selection episodes, a preset or JSON "
        "(default: each run's training perturbation; give the held-out one for runs trained on another)",
    )
    parser.add_argument("--pool", action="store_true", help="race all runs' candidates together for one pick")
    parser.add_argument(
        "--seed", type=int, default=1, help="seed of the (first stage's) selection episodes (default 1; training is 0)"
    )
    add_reflex_arguments(
        parser,
        default_help="select with it at this gain, whatever the runs trained with; default: each run's own",
        keys=OVERRIDES,
    )
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    parser.add_argument("--out", type=Path, help="write the Markdown table here too")
    parser.add_argument(
        "--write", type=Path, help="write each run's selected gait to FILE.json (validate_gaits --gaits)"
    )
    args = parser.parse_args(argv)
    if args.top < 1 or args.keep < 1 or args.seed < 1:
        parser.error("--top and --keep must be at least 1, and --seed at least 1 (seed 0 is the training set)")
    if args.max_falls is not None and not 0 <= args.max_falls <= 1:
        parser.error(f"--max-falls is a share of episodes in [0, 1], got {args.max_falls:g}")
    override = {key: getattr(args, key) for key in OVERRIDES if getattr(args, key) is not None}
    for key, gain in override.items():
        try:
            WalkTask(**{key: gain})
        except AllianceError as exc:
            parser.error(f"{reflex_flag(key)}: {exc}")
    runs: dict[str, Any] = {}
    for path in args.gaits:
        runs.update(json.loads(path.read_text(encoding="utf-8")))
    if override:
        runs = {label: {**row, **override} for label, row in runs.items()}
    stages, total = args.episodes, sum(args.episodes)
    perturbations = (
        {args.perturb} if args.perturb is not None else {row.get("perturbation", "default") for row in runs.values()}
    )
    if args.pool and len(perturbations) > 1:
        parser.error(f"--pool races runs of one perturbation; these have {', '.join(sorted(perturbations))}")
    gains = {tuple(float(row.get(k, 0.0)) for k in REFLEXES) for row in runs.values()}
    if args.pool and len(gains) > 1:
        parser.error(
            f"--pool races runs of one set of reflex gains ({', '.join(REFLEXES)}); these have "
            + ", ".join("/".join(f"{g:g}" for g in pair) for pair in sorted(gains))
        )
    staged = ""
    if len(stages) > 1:
        staged = (
            " Stages: "
            + ", then ".join(f"{m} episodes (seed {args.seed + i})" for i, m in enumerate(stages))
            + f"; the best {args.keep} go on after each stage but the last."
        )
    rule = (
        "the fewest falls, then the nearest to B"
        if args.max_falls is None
        else f"the nearest to B with a selection fall share of at most {args.max_falls:g}, else the fewest falls"
    )
    lines = [
        f"Selection: the {args.top} best distinct candidates of each run (training fall share, then training "
        f"distance), each on {stages[0]} fresh episodes (robust problem seed {args.seed}"
        + ("" if args.perturb is None else f", perturbation `{args.perturb}`")
        + "); machine "
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}.{staged}"
        + (f" Pick: {rule}." if len(stages) > 1 or args.max_falls is not None or args.pool else "")
        + (" All runs' candidates race together." if args.pool else ""),
        "",
        "| run | candidates | selected: evaluation | training: falls, speed m/s | selection: falls, speed m/s "
        "| selection falls of all candidates: min / median / max |",
        "|---|---:|---:|---|---|---|",
    ]
    groups = {"all runs": list(runs)} if args.pool else {label: [label] for label in runs}
    selected: dict[str, Any] = {}
    finalists: list[dict[str, Any]] = []
    start = time.perf_counter()
    with make_executor(workers=args.workers) as pool:
        for name, labels in groups.items():
            rows = [c for label in labels for c in candidates(args.records / f"{label}.sqlite", label, args.top)]
            first = runs[labels[0]]
            perturbation = args.perturb if args.perturb is not None else first.get("perturbation", "default")
            final = race(
                rows,
                stages,
                args.keep,
                args.seed,
                perturbation,
                pool,
                args.max_falls,
                {k: float(first.get(k, 0.0)) for k in REFLEXES},
            )
            best = final[0]
            row = runs[best["run"]]
            first_falls = sorted(c["sel_stage_falls"][0] for c in rows)
            m = stages[0]
            lines.append(
                f"| {name} | {len(rows)} | {best['idx']} | {round(best['train_fall_share'] * best['train_episodes'])}"
                f"/{best['train_episodes']}, {best['train_speed']:.3f} | {best['sel_falls']}/{best['sel_episodes']}, "
                f"{best['sel_speed']:.3f} | {first_falls[0]} / {round(float(np.median(first_falls)))} / "
                f"{first_falls[-1]} of {m} |"
            )
            selected[f"{best['run']} (reselected #{best['idx']})"] = {
                **best,
                "method": row.get("method"),
                "fall_limit": row.get("fall_limit"),
                "balance": float(row.get("balance", 0.0)),
                **{key: float(row[key]) for key in OVERRIDES if row.get(key)},
            }
            finalists += final if len(stages) > 1 else []
            print(
                f"{name}: {best['run']} #{best['idx']} selection falls {best['sel_falls']}/{best['sel_episodes']}, "
                f"{best['sel_speed']:.3f} m/s ({time.perf_counter() - start:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    if finalists:
        lines += [
            "",
            f"Finalists (scored on all {total} selection episodes), in the order of the pick within each race:",
            "",
            "| run | evaluation | training: falls, speed m/s | falls per stage | selection: falls, mean speed m/s |",
            "|---|---:|---|---|---|",
        ]
        for c in finalists:
            k = c["train_episodes"]
            lines.append(
                f"| {c['run']} | {c['idx']} | {round(c['train_fall_share'] * k)}/{k}, {c['train_speed']:.3f} | "
                + ", ".join(f"{f}/{m}" for f, m in zip(c["sel_stage_falls"], stages))
                + f" | {c['sel_falls']}/{c['sel_episodes']}, {c['sel_speed']:.3f} |"
            )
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
