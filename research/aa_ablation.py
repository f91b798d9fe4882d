"""Ablation of the adaptive Alliance Algorithm: each component switched off in turn, on every problem.

For every problem of ``benchmarks/problems.py`` and seeds 0..9 at a budget of 2,000 evaluations, runs the
adaptive AA with its defaults, then with one component at a time set back to the paper's choice (the
success-adapted box to the 5% shrink, the carried alliance to plain elitism, the learned box shape to the
fixed one, ``replace="none"`` to ``"weakest"``, N = 10 tribes, the violation rule to the hard rule, no
restarts), and
the paper's AA itself (every component off). It prints, per problem and variant, the median final gap
``f - f*`` (a run without a feasible point counts as ``inf``), how many runs ended feasible, and the
effect of switching the component off: the Vargha–Delaney A of the defaults against the variant (the
probability that a run with the defaults ends lower; above 0.5 the component helps) with the two-sided
Mann–Whitney U p-value.

``--tried`` runs instead what was tried and left off: rank weights, sooner restarts, ``memory="keep"``, other
success thresholds and factors, a faster shape, each switched on in turn on top of the defaults.

Run: ``python research/aa_ablation.py`` (about 10 minutes on 2 cores); ``--raw FILE`` saves every run,
``--render FILE`` prints the table from saved runs; ``--seeds``, ``--budget``, ``--problems`` as in
``benchmarks/optimizers.py``.

Output: the Markdown table on stdout, the one the research record quotes for the ablation of the adaptive AA
(docs/research/); --raw FILE keeps every run as JSON, which --render FILE reads back.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import statistics
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

# The ablation runs the optimizer benchmark's runs on its problems: benchmarks/ is not a package, so its folder
# goes on the path (and optimizers sets the BLAS thread limits first).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import optimizers
import problems as bench_problems

from alliance.optim.adaptive import PAPER, AdaptiveConfig

#: Label -> options of "alliance-adaptive" (defaults, one component off at a time, then all off).
VARIANTS: dict[str, dict[str, Any]] = {
    "defaults": {},
    "box: shrink 5%": {"box": "shrink"},
    "carry: elitism only": {"carry": False},
    "shape: fixed": {"shape": "fixed"},
    'replace: "weakest"': {"replace": "weakest"},
    "n_tribes: 10": {"n_tribes": 10},
    "infeasible: hard rule": {"infeasible": "hard"},
    "restarts: none": {"restart_below": None},
    "paper's AA (all off)": dict(PAPER),
}
#: What was tried and left off (``--tried``): each switched on in turn, on top of the defaults.
TRIED: dict[str, dict[str, Any]] = {
    "defaults": {},
    'weights: "rank"': {"weights": "rank"},
    "restarts sooner (5%, 6 iterations)": {"restart_below": 0.05, "patience": 6},
    "restarts sooner still (10%, 4 iterations)": {"restart_below": 0.1, "patience": 4},
    'memory: "keep"': {"memory": "keep"},
    "success 0.02": {"success": 0.02},
    "success 0.10": {"success": 0.10},
    "grow 1.5, contract 0.7": {"grow": 1.5, "contract": 0.7},
    "shape_rate 0.5": {"shape_rate": 0.5},
    'boundary: "clip"': {"boundary": "clip"},
    'restart: "local"': {"restart": "local"},
    'success_base: "feasible"': {"success_base": "feasible"},
    "n_tribes: 5": {"n_tribes": 5},
}


def defaults_text() -> str:
    """The adaptive AA's defaults that differ from the paper's AA, as ``key=value`` text."""
    base = AdaptiveConfig()
    keys = (
        "n_tribes",
        "replace",
        "box",
        "carry",
        "shape",
        "weights",
        "restart_below",
        "patience",
        "tribe_growth",
        "infeasible",
    )
    return ", ".join(f"{k}={getattr(base, k)!r}" for k in keys)


def run(args: argparse.Namespace) -> list[optimizers.Run]:
    tasks = [(label, name, seed) for label in args.variants for name in args.problems for seed in range(args.seeds)]
    runs: list[optimizers.Run] = []
    start = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(args.workers, initializer=optimizers._warm_up) as pool:
        futures = [
            pool.submit(optimizers.run_one, label, name, seed, args.budget, ("alliance-adaptive", args.variants[label]))
            for label, name, seed in tasks
        ]
        for done, future in enumerate(concurrent.futures.as_completed(futures), 1):
            runs.append(future.result())
            if done % 50 == 0 or done == len(tasks):
                print(f"[{done}/{len(tasks)} {time.perf_counter() - start:6.0f} s]", file=sys.stderr, flush=True)
    return runs


def table(runs: list[optimizers.Run], problem_names: list[str], variants: dict[str, dict[str, Any]]) -> list[str]:
    from scipy.stats import mannwhitneyu

    def finals(label: str, name: str) -> list[float]:
        return [r.final for r in runs if r.method == label and r.problem == name and not r.error]

    labels = [v for v in variants if any(r.method == v for r in runs)]
    lines = [
        "| problem | " + " | ".join(labels) + " |",
        "|---|" + "---:|" * len(labels),
    ]
    for name in problem_names:
        spec = bench_problems.get(name)
        base = finals("defaults", name)
        if not base:
            continue
        cells = []
        for label in labels:
            mine = finals(label, name)
            gap = statistics.median(mine) - spec.optimum
            feasible = sum(r.feasible for r in runs if r.method == label and r.problem == name and not r.error)
            cell = optimizers._gap(gap) + (f" ({feasible}/{len(mine)})" if spec.n_constraints else "")
            if label != "defaults":
                _, p = mannwhitneyu(base, mine, alternative="two-sided")
                a = optimizers._vargha_delaney(base, mine)
                cell += f"<br>A={a:.2f}, p={p:.2g}" + (
                    " **↑**" if p < 0.05 and a > 0.5 else " **↓**" if p < 0.05 else ""
                )
            cells.append(cell)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    what = "switching that component off" if variants is VARIANTS else "switching that option on"
    lines += [
        "",
        "Each cell: the median final gap f − f* over the seeds (feasible runs in brackets); below it, the effect "
        f"of {what}: A is the probability that a run with the defaults ends lower than a run of the variant "
        "(Vargha–Delaney), p the two-sided Mann–Whitney U p-value; **↑**: the defaults are better there "
        "(p < 0.05), **↓**: the variant is better there (p < 0.05).",
    ]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.rsplit("\n\n", 1)[-1])
    parser.add_argument("--problems", help=f"comma-separated (default: all of {', '.join(bench_problems.PROBLEMS)})")
    parser.add_argument("--budget", type=int, default=2000)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--raw", type=Path, help="save every run as JSON to FILE")
    parser.add_argument("--render", type=Path, help="print the table from saved runs instead of running")
    parser.add_argument(
        "--tried",
        action="store_true",
        help="run what was tried and left off (each option switched on in turn) instead of the ablation",
    )
    parser.add_argument(
        "--only",
        action="append",
        metavar="NAME",
        help="run only this variant (its name as in the table's header); repeatable",
    )
    args = parser.parse_args(argv)
    args.variants = TRIED if args.tried else VARIANTS
    if args.only:
        wanted = [name.strip() for name in args.only]
        unknown = [name for name in wanted if name not in args.variants]
        if unknown:
            parser.error(f"unknown variant(s) {unknown}; expected some of {list(args.variants)}")
        args.variants = {name: args.variants[name] for name in args.variants if name in wanted}
    args.problems = args.problems.split(",") if args.problems else list(bench_problems.PROBLEMS)
    if args.render:
        saved = json.loads(args.render.read_text())
        runs = [optimizers.Run(**r) for r in saved["runs"]]
        meta = saved["meta"]
    else:
        start = time.perf_counter()
        runs = run(args)
        meta = {"budget": args.budget, "seeds": args.seeds, "elapsed_s": time.perf_counter() - start}
        if args.raw:
            args.raw.write_text(json.dumps({"meta": meta, "runs": [asdict(r) for r in runs]}, indent=1))
    names = [n for n in bench_problems.PROBLEMS if any(r.problem == n for r in runs)]
    print(
        f"Adaptive AA defaults: {defaults_text()}. Budget {meta['budget']}, seeds 0..{meta['seeds'] - 1}; "
        f"{meta['elapsed_s'] / 60:.1f} min.\n"
    )
    print("\n".join(table(runs, names, args.variants)))
    crashed = [r for r in runs if r.error]
    for r in crashed:
        print(f"crashed: {r.method} {r.problem} seed {r.seed}: {r.error.strip().splitlines()[-1]}", file=sys.stderr)
    return 2 if crashed else 0


if __name__ == "__main__":
    sys.exit(main())
