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

``--method alliance-cma`` runs the ablation of the covariance-adapted AA instead: its defaults, then one
component at a time off (the alliance phase, the active update, learning from the alliances, elitism, the
violation rule, more tribes at each restart, the weighted mean), with Holm's correction over every comparison
of the table (issue 33, item 3).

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
#: Label -> options of "alliance-cma": its defaults, then one component off at a time (``--method alliance-cma``).
CMA_VARIANTS: dict[str, dict[str, Any]] = {
    "defaults": {},
    "alliance phase off (an ES)": {"step_cap": 0},
    "active update off": {"active": False},
    "learn from tribes only": {"learn": "tribes"},
    "elitism off": {"elitist": False},
    "infeasible: hard rule": {"infeasible": "hard"},
    "restarts: as many tribes": {"tribe_growth": 1.0},
    "mean: the winner": {"mean": "winner"},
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


def defaults_text(method: str = "alliance-adaptive") -> str:
    """The method's defaults that differ from the paper's AA, as ``key=value`` text."""
    if method == "alliance-cma":
        from alliance.optim.alliance_cma import CMAAllianceConfig

        cma = CMAAllianceConfig()
        keys = ("replace", "step_cap", "sigma0", "mean", "learn", "active", "infeasible", "tribe_growth")
        return "n_tribes=4 + 3 ln d, step_cap=N, " + ", ".join(f"{k}={getattr(cma, k)!r}" for k in keys[2:])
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
            pool.submit(optimizers.run_one, label, name, seed, args.budget, (args.method, args.variants[label]))
            for label, name, seed in tasks
        ]
        for done, future in enumerate(concurrent.futures.as_completed(futures), 1):
            runs.append(future.result())
            if done % 50 == 0 or done == len(tasks):
                print(f"[{done}/{len(tasks)} {time.perf_counter() - start:6.0f} s]", file=sys.stderr, flush=True)
    return runs


def holm(pvalues: list[float]) -> list[float]:
    """Holm's step-down adjustment of ``pvalues`` (each compared with alpha as they are): the i-th smallest of m
    is multiplied by m - i, kept monotone and at most 1."""
    order = sorted(range(len(pvalues)), key=lambda k: pvalues[k])
    adjusted, running = [1.0] * len(pvalues), 0.0
    for rank, k in enumerate(order):
        running = max(running, min(1.0, (len(pvalues) - rank) * pvalues[k]))
        adjusted[k] = running
    return adjusted


def table(
    runs: list[optimizers.Run],
    problem_names: list[str],
    variants: dict[str, dict[str, Any]],
    corrected: bool = False,
) -> list[str]:
    """The ablation's table; with ``corrected``, the marks use Holm's adjustment over every comparison in it."""
    from scipy.stats import mannwhitneyu

    def finals(label: str, name: str) -> list[float]:
        return [r.final for r in runs if r.method == label and r.problem == name and not r.error]

    labels = [v for v in variants if any(r.method == v for r in runs)]
    lines = [
        "| problem | " + " | ".join(labels) + " |",
        "|---|" + "---:|" * len(labels),
    ]
    tests: dict[tuple[str, str], float] = {}
    for name in problem_names:
        base = finals("defaults", name)
        for label in labels:
            if base and label != "defaults":
                tests[name, label] = float(mannwhitneyu(base, finals(label, name), alternative="two-sided")[1])
    adjusted = dict(zip(tests, holm(list(tests.values())))) if corrected else tests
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
                p, q = tests[name, label], adjusted[name, label]
                a = optimizers._vargha_delaney(base, mine)
                cell += f"<br>A={a:.2f}, p={p:.2g}" + (f", Holm {q:.2g}" if corrected else "")
                cell += " **↑**" if q < 0.05 and a > 0.5 else " **↓**" if q < 0.05 else ""
            cells.append(cell)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    what = "switching that option on" if variants is TRIED else "switching that component off"
    which = f"Holm's adjustment of p over the table's {len(tests)} comparisons" if corrected else "p"
    lines += [
        "",
        "Each cell: the median final gap f − f* over the seeds (feasible runs in brackets); below it, the effect "
        f"of {what}: A is the probability that a run with the defaults ends lower than a run of the variant "
        "(Vargha–Delaney), p the two-sided Mann–Whitney U p-value"
        + (", Holm its adjustment" if corrected else "")
        + f"; **↑**: the defaults are better there ({which} < 0.05), **↓**: the variant is better there.",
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
    parser.add_argument(
        "--method",
        choices=("alliance-adaptive", "alliance-cma"),
        default="alliance-adaptive",
        help="the AA whose components are switched off (default alliance-adaptive)",
    )
    args = parser.parse_args(argv)
    if args.tried and args.method != "alliance-adaptive":
        parser.error("--tried is the adaptive AA's list; leave --method at alliance-adaptive")
    saved = json.loads(args.render.read_text()) if args.render else None
    if saved is not None:  # the runs say which AA they ablate
        args.method = saved["meta"].get("method", "alliance-adaptive")
    args.variants = TRIED if args.tried else CMA_VARIANTS if args.method == "alliance-cma" else VARIANTS
    if args.only:
        wanted = [name.strip() for name in args.only]
        unknown = [name for name in wanted if name not in args.variants]
        if unknown:
            parser.error(f"unknown variant(s) {unknown}; expected some of {list(args.variants)}")
        args.variants = {name: args.variants[name] for name in args.variants if name in wanted}
    args.problems = args.problems.split(",") if args.problems else list(bench_problems.PROBLEMS)
    if saved is not None:
        runs = [optimizers.Run(**r) for r in saved["runs"]]
        meta = saved["meta"]
    else:
        start = time.perf_counter()
        runs = run(args)
        meta = {
            "budget": args.budget,
            "seeds": args.seeds,
            "elapsed_s": time.perf_counter() - start,
            "method": args.method,
        }
        if args.raw:
            args.raw.write_text(json.dumps({"meta": meta, "runs": [asdict(r) for r in runs]}, indent=1))
    names = [n for n in bench_problems.PROBLEMS if any(r.problem == n for r in runs)]
    method = args.method
    who = "Covariance-adapted AA" if method == "alliance-cma" else "Adaptive AA"
    print(
        f"{who} defaults: {defaults_text(method)}. Budget {meta['budget']}, seeds 0..{meta['seeds'] - 1}; "
        f"{meta['elapsed_s'] / 60:.1f} min.\n"
    )
    print("\n".join(table(runs, names, args.variants, corrected=method == "alliance-cma")))
    crashed = [r for r in runs if r.error]
    for r in crashed:
        print(f"crashed: {r.method} {r.problem} seed {r.seed}: {r.error.strip().splitlines()[-1]}", file=sys.stderr)
    return 2 if crashed else 0


if __name__ == "__main__":
    sys.exit(main())
