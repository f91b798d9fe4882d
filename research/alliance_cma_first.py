"""A first look at the covariance-adapted AA (``alliance-cma``): its variants beside CMA-ES and the adaptive AA.

Four classic test functions in 5-D on [-5, 5]^5, budget 1,000·d, seeds 0–4: the median best objective of each
method and variant, and its evaluations per iteration. A first look, not a comparison with a significance test
(that is benchmarks/optimizers.py's and benchmarks/coco.py's, over 10 seeds); it chose the defaults.

    python research/alliance_cma_first.py > docs/research/data/alliance-cma-first.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from alliance import Problem, minimize
from alliance.optim.alliance_cma import default_tribes


def sphere(x: np.ndarray) -> float:
    return float(((x - 1.2) ** 2).sum())


def ellipsoid(x: np.ndarray) -> float:
    return float(sum(10 ** (6 * i / (len(x) - 1)) * v * v for i, v in enumerate(x)))


def rosenbrock(x: np.ndarray) -> float:
    return float((100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2).sum())


def rastrigin(x: np.ndarray) -> float:
    return float(10 * len(x) + (x * x - 10 * np.cos(2 * np.pi * x)).sum())


#: (label, method, options); ``steps`` is the cap on token passes per iteration as a multiple of the tribes, N.
ARMS = [
    ("CMA-ES (pycma)", "cma", {}),
    ("adaptive AA", "alliance-adaptive", {}),
    ("alliance-cma (defaults: active, N steps)", "alliance-cma", {}),
    ("alliance-cma, N/2 steps", "alliance-cma", {"steps": 0.5}),
    ("alliance-cma, the paper's 50 N² steps", "alliance-cma", {"steps": "paper"}),
    ("alliance-cma, alliance phase off (an ES)", "alliance-cma", {"step_cap": 0, "learn": "tribes", "elitist": False}),
    ("alliance-cma, active update off", "alliance-cma", {"active": False}),
    ("alliance-cma, mean = the winner", "alliance-cma", {"mean": "winner"}),
    ("alliance-cma, learnt from tribes only", "alliance-cma", {"learn": "tribes"}),
]


def table(dim: int = 5, seeds: int = 5) -> None:
    functions = [sphere, ellipsoid, rosenbrock, rastrigin]
    print(f"| method | {' | '.join(f.__name__ for f in functions)} |")
    print("|---|" + "---:|" * len(functions))
    for label, method, options in ARMS:
        cells = []
        for function in functions:
            problem = Problem([(-5, 5)] * dim, function, name=function.__name__)
            values, per_iteration = [], []
            for seed in range(seeds):
                opts = dict(options)
                if "steps" in opts:
                    tribes = default_tribes(dim)
                    steps = opts.pop("steps")
                    opts["step_cap"] = 50 * tribes**2 if steps == "paper" else max(1, int(steps * tribes))
                result = minimize(problem, method, 1000 * dim, seed, **opts)
                values.append(result.objective)
                if result.evaluations_per_iteration:
                    per_iteration.append(float(np.mean(result.evaluations_per_iteration)))
            cell = f"{np.median(values):.1e}"
            if per_iteration:
                cell += f" ({np.mean(per_iteration):.0f}/it)"
            cells.append(cell)
        print(f"| {label} | {' | '.join(cells)} |", flush=True)


def caps(seeds: int = 6) -> None:
    """The cap on token passes at the project's budget: 2,000 evaluations on problems of benchmarks/problems.py."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import problems as bench_problems  # benchmarks/ is not a package

    settings = [("N (default)", {}), ("5", {"step_cap": 5}), ("2", {"step_cap": 2}), ("0 (an ES)", {"step_cap": 0})]
    print("| problem | " + " | ".join(f"step_cap {label}" for label, _ in settings) + " |")
    print("|---|" + "---:|" * len(settings))
    for name in ("ellipsoid9", "rastrigin9", "g01", "g07", "sphere9_tight"):
        problem = bench_problems.get(name).problem()
        cells = []
        for _, options in settings:
            values = [minimize(problem, "alliance-cma", 2000, seed, **options).objective for seed in range(seeds)]
            cells.append(f"{np.median(values):.3g}")
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


def main(argv: list[str] | None = None) -> None:
    """The command line: ``--dim`` and ``--seeds``."""
    parser = argparse.ArgumentParser(
        description="alliance-cma and its variants beside CMA-ES and the adaptive AA on four test functions.",
        epilog="Output: a markdown table on stdout, kept in docs/research/data/alliance-cma-first.md and "
        "docs/research/alliance-algorithm.md (--caps: in docs/research/alliance-algorithm.md).",
    )
    parser.add_argument("--dim", type=int, default=5, help="dimension (default 5)")
    parser.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 (default 5; 6 with --caps)")
    parser.add_argument(
        "--caps", action="store_true", help="the step cap at 2,000 evaluations on 5 of the benchmark's problems"
    )
    args = parser.parse_args(argv)
    if args.caps:
        caps(args.seeds if args.seeds != 5 else 6)
    else:
        table(args.dim, args.seeds)


if __name__ == "__main__":
    main()
