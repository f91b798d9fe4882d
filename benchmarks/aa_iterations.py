"""Evaluations per iteration of the paper's Alliance Algorithm, for each replacement mode and memory.

The paper says an iteration with N = 10 tribes "fluctuates around 60" evaluations. This prints, for a
smooth 9-D problem (``f = sum (x_i - 1.3)^2 + 0.1 sum sin x_i`` on ``[-5, 5]^9``), seeds 0..4 and 3,000
evaluations each, the mean, the 10th-90th percentile and the range of the evaluations per iteration (the
last, cut by the budget, left out), as the Markdown table of docs/research/alliance-algorithm.md.

Run: ``python benchmarks/aa_iterations.py`` (about 20 s).
"""

from __future__ import annotations

import numpy as np

from alliance import Problem, minimize


def main() -> None:
    problem = Problem([(-5, 5)] * 9, lambda x: float(((x - 1.3) ** 2).sum() + 0.1 * np.sin(x).sum()))
    print("| replace | memory | evaluations per iteration, mean | 10th–90th percentile | range |")
    print("|---|---|---:|---:|---:|")
    for replace in ("weakest", "none", "all"):
        for memory in ("reset", "keep"):
            counts: list[int] = []
            for seed in range(5):
                result = minimize(problem, "alliance", 3000, seed, replace=replace, memory=memory)
                counts += list(result.evaluations_per_iteration[:-1])
            low, high = np.percentile(counts, [10, 90])
            print(
                f"| `{replace}` | `{memory}` | {np.mean(counts):.1f} | {low:.0f}–{high:.0f} | {min(counts)}–{max(counts)} |"
            )


if __name__ == "__main__":
    main()
