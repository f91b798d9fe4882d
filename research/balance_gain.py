"""A reflex's gain: falls and speed of gaits under each gain of the balance, sideways or stepping reflex, on development episodes.

Each gait (``--gaits``: presets such as ``reference`` and ``robust``, or JSON parameters files) runs with each
gain k of ``--gains`` (``WalkTask(balance=k)``, :mod:`alliance.walk.controller`) on the same N perturbed
episodes: those of the robust problem ``WalkTask(balance=k).problem(episodes=N, perturbation=P, seed=S)``, by
default seed 100, whose episode seeds 100·2¹⁶ + j lie apart from the training episodes of seed 0, the selection
episodes of seeds 1-3 and every held-out seed (in [2⁶², 2⁶³), :mod:`alliance.walk.validate`). A gain chosen
here is chosen on development episodes; the gaits are then judged on held-out ones, by ``alliance validate``.

``--reflex side_balance`` sweeps the sideways reflex's gain instead (``WalkTask(side_balance=k_s)``), and
``--reflex side_step`` the stepping reflex's (``WalkTask(side_step=k_p)``); the other reflexes are held at
``--balance K``, ``--side-balance K`` and ``--side-step K`` (default 0).

It prints, per gait and gain: the falls of N with Wilson's 95% interval, the mean speed, the unperturbed speed
(``!`` where the unperturbed episode falls), and the falls against those at the first gain (0 in the examples) by Fisher's exact test
(two-sided). The episodes of each (gait, gain) run on a process pool, one per core, as a robust problem's
episodes do in a search.

Run:  python research/balance_gain.py --gaits reference docs/research/data/robust-gait-81.json \\
          --gains 0,0.1,0.2,0.3,0.4 --episodes 100 --write docs/research/data/balance-gain.md
      python research/balance_gain.py --gaits balanced --reflex side_balance --balance 0.2 --gains 0,0.15,0.3
      python research/balance_gain.py --gaits sidestep --reflex side_step --balance 0.2 --side-balance 0.4 \\
          --gains 0,0.2,0.4
      python research/balance_gain.py --gaits reference --gains 0,0.2 --episodes 100 --perturb push

Output: the table on stdout and, with --write FILE, as Markdown. The research record keeps its tables in
docs/research/data/ (balance-gain*.md, side-balance-gain.md, side-step-gain.md), read in
docs/research/robustness.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from alliance.cli.options import perturbation_spec  # noqa: E402
from alliance.cli.reflexes import add_reflex_arguments, reflex_flag  # noqa: E402
from alliance.errors import AllianceError  # noqa: E402
from alliance.harness import BatchEvaluator, make_executor  # noqa: E402
from alliance.walk.task import REFLEX_GAINS, REFLEXES  # noqa: E402


def _gains(text: str) -> list[float]:
    try:
        gains = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated gains, such as 0,0.1,0.2; got {text!r}") from None
    if len(set(gains)) != len(gains):
        raise argparse.ArgumentTypeError(f"the gains must differ from each other, got {text!r}")
    return gains


def score(
    params: list[float],
    gain: float,
    episodes: int,
    perturbation: str,
    seed: int,
    pool,
    reflex: str = "balance",
    fixed: dict[str, float] | None = None,
) -> dict:
    """Falls, mean speed and the unperturbed speed of one gait under one gain of ``reflex``, on the development
    episodes; the other reflexes' gains are ``fixed`` (keyword arguments of ``WalkTask``; missing: 0)."""
    from alliance.walk import WalkTask

    task = WalkTask(**{**(fixed or {}), reflex: gain})
    problem = task.problem(episodes=episodes, perturbation=perturbation, seed=seed)
    (evaluation,) = BatchEvaluator(problem, pool)([np.array(params)])  # its N episodes go to the workers apart
    if evaluation.failed:
        raise SystemExit(f"the development episodes failed: {evaluation.message}")
    falls = round(float(evaluation.info["fall_share"]) * episodes)
    plain = task.run(params)
    return {
        "gain": gain,
        "falls": falls,
        "speed": float(evaluation.info["speed"]),
        "unperturbed": plain.speed,
        "unperturbed_fell": plain.fell,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.rsplit("\n\n", 1)[-1])
    parser.add_argument(
        "--gaits",
        nargs="+",
        default=["reference"],
        metavar="GAIT",
        help="presets (reference, robust, balanced, sidestep, stepping) or JSON parameters files (default: reference)",
    )
    parser.add_argument(
        "--gains",
        type=_gains,
        default=[0.0, 0.1, 0.2, 0.3],
        metavar="K[,K2,...]",
        help="gains of the reflex, rad per m/s (default: 0,0.1,0.2,0.3)",
    )
    parser.add_argument(
        "--reflex",
        choices=REFLEXES,
        default="balance",
        help="which reflex's gain --gains sets (default: balance, the forward one)",
    )
    add_reflex_arguments(parser, default_help="held fixed while another reflex is swept; default: 0")
    parser.add_argument("--episodes", type=int, default=100, metavar="N", help="development episodes (default: 100)")
    parser.add_argument(
        "--perturb",
        default="default",
        type=perturbation_spec,
        help="perturbation of the episodes: a preset or JSON (default: default)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=100,
        metavar="S",
        help="seed of the development episodes, >= 4 (default: 100; 0 trains, 1-3 select)",
    )
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    parser.add_argument("--write", type=Path, help="also write the Markdown table to FILE")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}")
    if getattr(args, args.reflex) is not None:
        parser.error(
            f"{reflex_flag(args.reflex)} holds the {REFLEX_GAINS[args.reflex].name} fixed while another "
            "reflex is swept; "
            f"with --reflex {args.reflex}, give its gains in --gains"
        )
    fixed = {key: getattr(args, key) for key in REFLEXES if getattr(args, key)}
    if args.seed < 4:
        parser.error(f"--seed must be at least 4 (0 is the training set, 1-3 the selection sets), got {args.seed}")
    from scipy.stats import binomtest, fisher_exact

    from alliance.cli.gaits import gait_from
    from alliance.walk import WalkTask

    try:
        WalkTask(**fixed)
        for gain in args.gains:
            WalkTask(**{**fixed, args.reflex: gain})
        gaits = [(text, gait_from(text, "--gaits")[0]) for text in args.gaits]
    except AllianceError as exc:
        parser.error(str(exc))
    swept = REFLEX_GAINS[args.reflex]
    symbol = swept.symbol
    held = [f"the {REFLEX_GAINS[key].name} at {gain:g}" for key, gain in fixed.items()]
    what = f"{swept.name.capitalize()} gains {symbol}" + (f" (with {' and '.join(held)})" if held else "")
    lines = [
        f"{what} on {args.episodes} development episodes (robust problem seed {args.seed}, "
        f"perturbation `{args.perturb}`), at the task's 2 ms step; machine {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}.",
        "",
        f"| gait | gain {symbol}, rad per m/s | fell [95%] | mean speed, m/s | unperturbed speed, m/s | falls against the first gain: Fisher p |",
        "|---|---:|---|---:|---:|---:|",
    ]
    start = time.perf_counter()
    with make_executor(workers=args.workers) as pool:
        for name, params in gaits:
            base = None
            for gain in args.gains:
                row = score(params, gain, args.episodes, args.perturb, args.seed, pool, args.reflex, fixed)
                n, k = args.episodes, row["falls"]
                low, high = binomtest(k, n).proportion_ci(method="wilson")
                if base is None:
                    base = k
                p = fisher_exact([[k, n - k], [base, n - base]]).pvalue if gain != args.gains[0] else None
                lines.append(
                    f"| {name} | {gain:g} | {k}/{n} [{100 * low:.0f}–{100 * high:.0f}%] | {row['speed']:.3f} | "
                    f"{row['unperturbed']:.3f}{' !' if row['unperturbed_fell'] else ''} | "
                    f"{'–' if p is None else f'{p:.2g}'} |"
                )
                print(
                    f"{name} {args.reflex}={gain:g}: {k}/{n} fell, {row['speed']:.3f} m/s "
                    f"({time.perf_counter() - start:.0f} s)",
                    file=sys.stderr,
                    flush=True,
                )
    lines += [
        "",
        f"The first gain of each gait is the baseline of its Fisher tests; `!`: the unperturbed episode "
        f"falls. Wall time {(time.perf_counter() - start) / 60:.1f} min.",
    ]
    text = "\n".join(lines)
    print(text)
    if args.write:
        args.write.parent.mkdir(parents=True, exist_ok=True)
        args.write.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
