"""Every optimizer on standard problems with known optima: quality, feasibility, speed and overhead.

Runs each method of :func:`alliance.minimize` on the problems of ``benchmarks/problems.py`` (a shifted 9-D
sphere, Rastrigin and ellipsoid, the 9-D sphere under a binding and under a tight linear limit, CEC 2006 G01,
G04, G06, G07, G08 and G10) at a budget of 2,000 evaluations with seeds 0..9,
and prints, per problem and method:

- the median and best final objective (the best *feasible* objective of the run; ``inf`` when the run
  found no feasible point) and the median gap ``f - f*`` to the known optimum;
- the share of runs whose result is feasible;
- the evaluations to get within 1% of the optimum: the first evaluation after which the best feasible
  objective satisfies ``|f - f*| <= 0.01 * max(|f*|, 1)`` (so an absolute 0.01 for the sphere and
  Rastrigin, whose optimum is 0); the median over the runs that got there, and how many did;
- the optimizer's own overhead per evaluation: ``(time of minimize() - time inside the objective
  function) / evaluations``, measured inside the worker process that ran the run, both as CPU time of
  the process and as wall time. The objective function is wrapped by a timer, so the time inside it is
  that of the user's function calls alone and the overhead includes the optimizer, the package's
  per-point validation and the best-so-far bookkeeping: what a user pays on top of the objective. CPU
  time is the figure that counts, because on a shared machine the wall time also counts the time the
  process waited for a core; the wall-time figure is printed beside it. BLAS libraries are limited to one
  thread per worker, so that the workers do not compete for the cores with threads of their own.

Runs go to a process pool (``--workers``, default 2), one run per task, so each run's timing is its own.
The Alliance Algorithm's overhead must stay below 0.1 ms per evaluation (issue 2, item 6): the script says
whether the median CPU overhead on every problem is, and at the full budget (2,000 or more, where a run's
fixed set-up cost weighs as little as the issue intends) exits with status 1 if it is not; status 2 if a
run crashed.

Run: ``python benchmarks/optimizers.py`` (the full benchmark, about 25 minutes on 2 cores, most of it
Optuna's TPE); ``--quick`` for a smoke run (budget 200, 2 seeds); ``--write docs/research/benchmarks.md`` to write
the Markdown report (text after the commentary marker of an existing file is kept); ``--raw FILE`` to save
every run as JSON and ``--render FILE...`` to print or write the report from saved runs without running.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import datetime
import json
import math
import os
import platform
import shlex
import statistics
import sys
import time
import traceback
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # before NumPy is imported here or in the forked workers

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

import problems as bench_problems  # noqa: E402  (benchmarks/ is not a package)

#: Method label -> (method of alliance.minimize, options).
METHODS: dict[str, tuple[str, dict[str, Any]]] = {
    "alliance": ("alliance", {}),
    "alliance(batch=4)": ("alliance", {"batch": 4}),
    "alliance-adaptive": ("alliance-adaptive", {}),
    "alliance-adaptive(batch=4)": ("alliance-adaptive", {"batch": 4}),
    "alliance-cma": ("alliance-cma", {}),
    "ga": ("ga", {}),
    "cma": ("cma", {}),
    "optuna": ("optuna", {}),
    "random": ("random", {}),
    "nevergrad:PSO": ("nevergrad:PSO", {}),
    "nevergrad:NGOpt": ("nevergrad:NGOpt", {}),
}
AA_LABELS = ("alliance", "alliance(batch=4)", "alliance-adaptive", "alliance-adaptive(batch=4)")
OVERHEAD_LIMIT_MS = 0.1
COMMENTARY_MARKER = "<!-- commentary: written by hand; kept when the script rewrites this file -->"


@dataclass
class Run:
    """One run's figures (what a worker sends back)."""

    method: str
    problem: str
    seed: int
    budget: int
    evaluations: int = 0
    final: float = math.inf  # best feasible objective at the end (inf: none feasible)
    feasible: bool = False
    first_within: int | None = None  # evaluations to get within 1% of the optimum
    wall_s: float = 0.0
    objective_s: float = 0.0
    cpu_s: float = 0.0
    objective_cpu_s: float = 0.0
    failed: int = 0
    feasible_count: int = 0
    error: str = ""

    @property
    def overhead_ms(self) -> float:
        """CPU time outside the objective per evaluation, ms."""
        return 1000.0 * (self.cpu_s - self.objective_cpu_s) / max(self.evaluations, 1)

    @property
    def wall_overhead_ms(self) -> float:
        """Wall time outside the objective per evaluation, ms."""
        return 1000.0 * (self.wall_s - self.objective_s) / max(self.evaluations, 1)


class TimedFunction:
    """The problem's function, with the wall and CPU time spent inside it summed up."""

    def __init__(self, function: Any) -> None:
        self.function = function
        self.wall = 0.0
        self.cpu = 0.0

    def __call__(self, x: np.ndarray) -> Any:
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            return self.function(x)
        finally:
            self.cpu += time.process_time() - cpu
            self.wall += time.perf_counter() - wall


# -- worker ---------------------------------------------------------------------------------------------
def _warm_up() -> None:
    """Import every library in the worker before any run is timed; end the worker with its driver."""
    from alliance.harness import watch_driver

    watch_driver()
    import cma  # noqa: F401
    import deap  # noqa: F401
    import nevergrad  # noqa: F401
    import optuna  # noqa: F401

    import alliance
    import alliance.optim.cmaes
    import alliance.optim.ga
    import alliance.optim.ng
    import alliance.optim.tpe  # noqa: F401


def run_one(label: str, problem_name: str, seed: int, budget: int, variant: tuple[str, dict] | None = None) -> Run:
    """Run ``label`` on ``problem_name`` once, timing the objective separately from the whole run.

    ``variant`` gives the method and options behind a label that is not in :data:`METHODS`.
    """
    import alliance

    spec = bench_problems.get(problem_name)
    timed = TimedFunction(spec.function)
    problem = spec.problem(timed)
    method, options = variant or METHODS.get(label, (label, {}))
    run = Run(label, problem_name, seed, budget)
    try:
        wall, cpu = time.perf_counter(), time.process_time()
        result = alliance.minimize(problem, method, budget, seed, **options)
        run.cpu_s, run.wall_s = time.process_time() - cpu, time.perf_counter() - wall
    except Exception:
        run.error = traceback.format_exc(limit=6)
        return run
    run.objective_s, run.objective_cpu_s = timed.wall, timed.cpu
    run.evaluations = result.evaluations
    run.final = float(result.history[-1][1]) if result.history else math.inf
    run.feasible = bool(result.feasible)
    run.failed, run.feasible_count = result.failed, result.feasible_count
    for evaluations, best in result.history:
        if spec.within(best):
            run.first_within = int(evaluations)
            break
    return run


# -- summary --------------------------------------------------------------------------------------------
@dataclass
class Row:
    method: str
    runs: int
    crashed: int
    median: float
    best: float
    gap: float
    feasible_share: float
    reached: int
    to_1pct: float | None
    overhead_ms: float
    overhead_max_ms: float
    wall_overhead_ms: float
    seconds_per_run: float


def summarize(runs: list[Run], problem_name: str, method: str) -> Row:
    mine = [r for r in runs if r.problem == problem_name and r.method == method]
    ok = [r for r in mine if not r.error]
    finals = [r.final for r in ok]
    spec = bench_problems.get(problem_name)
    median = statistics.median(finals) if finals else math.nan
    reached = [r.first_within for r in ok if r.first_within is not None]
    return Row(
        method=method,
        runs=len(mine),
        crashed=len(mine) - len(ok),
        median=median,
        best=min(finals) if finals else math.nan,
        gap=median - spec.optimum,
        feasible_share=sum(r.feasible for r in ok) / len(ok) if ok else math.nan,
        reached=len(reached),
        to_1pct=statistics.median(reached) if reached else None,
        overhead_ms=statistics.median(r.overhead_ms for r in ok) if ok else math.nan,
        overhead_max_ms=max((r.overhead_ms for r in ok), default=math.nan),
        wall_overhead_ms=statistics.median(r.wall_overhead_ms for r in ok) if ok else math.nan,
        seconds_per_run=statistics.median(r.wall_s for r in ok) if ok else math.nan,
    )


def _num(value: float) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value == 0:
        return "0"
    if abs(value) >= 1e5 or abs(value) < 1e-3:
        return f"{value:.3e}"
    return f"{value:.6g}"


def _gap(value: float) -> str:
    if math.isnan(value):
        return "—"
    if math.isinf(value):
        return "inf"
    return f"{value:.3g}" if abs(value) >= 1e-3 or value == 0 else f"{value:.2e}"


def table(runs: list[Run], problem_name: str, methods: list[str]) -> list[str]:
    spec = bench_problems.get(problem_name)
    lines = [
        f"### {problem_name}: {spec.description}; f* = {spec.optimum:.10g}",
        "",
        "| method | median f | best f | median gap f − f* | feasible | evals to 1% (reached) | overhead ms/eval: CPU (max) | wall | s/run |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for method in methods:
        row = summarize(runs, problem_name, method)
        if row.runs == 0:
            continue
        ok = row.runs - row.crashed
        to = "—" if row.to_1pct is None else f"{row.to_1pct:.0f}"
        crashed = f" ({row.crashed} crashed)" if row.crashed else ""
        lines.append(
            f"| {method}{crashed} | {_num(row.median)} | {_num(row.best)} | {_gap(row.gap)} "
            f"| {100 * row.feasible_share:.0f}% | {to} ({row.reached}/{ok}) "
            f"| {row.overhead_ms:.3f} ({row.overhead_max_ms:.3f}) | {row.wall_overhead_ms:.3f} "
            f"| {row.seconds_per_run:.2f} |"
        )
    return lines


def overhead_check(runs: list[Run], problem_names: list[str]) -> tuple[bool, list[str]]:
    """Whether the AA's median overhead is below the limit on every problem, and the figures."""
    lines, ok = [], True
    for label in AA_LABELS:
        figures = []
        for name in problem_names:
            done = [r for r in runs if r.method == label and r.problem == name and not r.error]
            if not done:
                continue
            median = statistics.median(r.overhead_ms for r in done)
            ok &= median < OVERHEAD_LIMIT_MS
            figures.append(f"{name} {median:.3f}")
        if figures:
            worst = max(float(f.split()[-1]) for f in figures)
            verdict = "below" if worst < OVERHEAD_LIMIT_MS else "NOT below"
            lines.append(
                f"- `{label}`: median CPU overhead per problem, ms/eval: {', '.join(figures)} — "
                f"{verdict} {OVERHEAD_LIMIT_MS} ms on every problem."
            )
    return ok, lines


#: The AAs beyond the paper, each compared with the methods before it (issue 9's and issue 33's targets):
#: label -> (its short name in the table, the labels it is compared with).
COMPARED = {
    "alliance-adaptive": ("adaptive", ("alliance", "ga")),
    "alliance-cma": ("alliance-cma", ("alliance", "alliance-adaptive", "ga")),
}


def aa_check(runs: list[Run], problem_names: list[str], label: str = "alliance-adaptive") -> list[str]:
    """An AA of :data:`COMPARED` against the paper's AA, the paper's GA (and the AAs before it) and CMA-ES,
    problem by problem.

    Each comparison is a two-sided Mann–Whitney U test of the final best feasible objectives (a run without a
    feasible point counts as +inf, the worst), with the Vargha–Delaney A (the probability that a run of the
    AA ends below one of the other method).
    """
    from scipy.stats import mannwhitneyu

    short, compared_with = COMPARED[label]
    others = [m for m in compared_with if any(r.method == m for r in runs)]
    if not any(r.method == label for r in runs) or not others:
        return []
    lines = [
        f"| problem | {short} median gap | "
        + " | ".join(f"{m}: median gap, A, p" for m in others)
        + f" | cma median gap | within 10× of cma | {short} feasible |",
        "|---|---:|" + "---:|" * len(others) + "---:|:---:|---:|",
    ]
    beats = {m: 0 for m in others}
    within, compared, all_feasible, constrained = 0, 0, 0, 0
    for name in problem_names:
        spec = bench_problems.get(name)
        mine = [r.final for r in runs if r.method == label and r.problem == name and not r.error]
        if not mine:
            continue
        gap = statistics.median(mine) - spec.optimum
        cells = []
        for other in others:
            theirs = [r.final for r in runs if r.method == other and r.problem == name and not r.error]
            _, p = mannwhitneyu(mine, theirs, alternative="two-sided")
            a = _vargha_delaney(mine, theirs)
            win = p < 0.05 and a > 0.5
            beats[other] += win
            cells.append(f"{_gap(statistics.median(theirs) - spec.optimum)}, {a:.2f}, {p:.2g}{' ✓' if win else ''}")
        cma = [r.final for r in runs if r.method == "cma" and r.problem == name and not r.error]
        cma_gap = statistics.median(cma) - spec.optimum if cma else math.nan
        ok = bool(cma) and (gap <= 10 * cma_gap or math.isinf(cma_gap))
        within += ok
        compared += bool(cma)
        feasible = sum(r.feasible for r in runs if r.method == label and r.problem == name and not r.error)
        if spec.n_constraints:
            constrained += 1
            all_feasible += feasible == len(mine)
        lines.append(
            f"| {name} | {_gap(gap)} | "
            + " | ".join(cells)
            + f" | {_gap(cma_gap)} | {'yes' if ok else 'no'} | {feasible}/{len(mine)} |"
        )
    total = len([n for n in problem_names if any(r.method == label and r.problem == n for r in runs)])
    lines += [
        "",
        f"A ✓ marks a problem where `{label}` is better with p < 0.05 (two-sided Mann–Whitney U) and A > 0.5.",
        "",
        *(f"- Better than `{m}` on {beats[m]} of {total} problems." for m in others),
        f"- Within 10× of CMA-ES's median gap, or better, on {within} of {compared} problems.",
        f"- Feasible in every run on {all_feasible} of {constrained} constrained problems.",
    ]
    return lines


def _vargha_delaney(a: list[float], b: list[float]) -> float:
    """Vargha–Delaney A: the probability that a value of ``a`` is below one of ``b`` (ties count half)."""
    wins = sum((x < y) + 0.5 * (x == y) for x in a for y in b)
    return wins / (len(a) * len(b))


def machine() -> list[str]:
    import cma
    import deap
    import nevergrad
    import optuna

    import alliance

    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory = "?"
    try:
        kib = int(Path("/proc/meminfo").read_text().split()[1])
        memory = f"{kib / 2**20:.0f} GiB"
    except (OSError, ValueError, IndexError):
        pass
    gpu = "yes" if Path("/dev/nvidia0").exists() else "none"
    versions = ", ".join(
        f"{name} {mod.__version__}"
        for name, mod in (
            ("alliance", alliance),
            ("numpy", np),
            ("cma", cma),
            ("nevergrad", nevergrad),
            ("optuna", optuna),
            ("deap", deap),
        )
    )
    return [
        f"- Machine: {platform.machine()}, {os.cpu_count()} cores ({cpu}), {memory} RAM, GPU: {gpu}; "
        f"{platform.system()} {platform.release()}; shared with other work, so timings are noisy.",
        f"- Python {platform.python_version()}; {versions}.",
    ]


def report(runs: list[Run], meta: dict[str, Any]) -> tuple[str, bool]:
    """The Markdown report of ``runs`` and whether the AA's overhead check passed."""
    problem_names = [p for p in bench_problems.PROBLEMS if any(r.problem == p for r in runs)]
    known = [m for m in METHODS if any(r.method == m for r in runs)]
    methods = known + sorted({r.method for r in runs} - set(known))
    seeds = sorted({r.seed for r in runs})
    per_method_seeds = {m: sorted({r.seed for r in runs if r.method == m}) for m in methods}
    budgets = sorted({r.budget for r in runs})
    lines = [
        "# Benchmarks: every optimizer on standard problems",
        "",
        "Generated by `benchmarks/optimizers.py`; the commentary at the end is written by hand.",
        "",
        f"- Command: `{meta['command']}`",
        f"- Date: {meta['date']}; wall time of the whole benchmark: {meta['elapsed_s'] / 60:.1f} min "
        f"with {meta['workers']} worker processes.",
        *meta["machine"],
        f"- Budget: {', '.join(map(str, budgets))} evaluations; seeds: {_seed_text(seeds)}"
        + "".join(f"; `{m}` seeds {_seed_text(s)}" for m, s in per_method_seeds.items() if s != seeds)
        + ".",
        "",
        "Columns: *median f* and *best f* are the run's final best **feasible** objective (inf when a run found "
        "no feasible point), over the seeds; *median gap* is median f − f*; *feasible* is the share of runs "
        "whose result is feasible; *evals to 1%* is the median, over the runs that got there, of the first "
        "evaluation after which the best feasible objective is within |f − f*| ≤ 0.01·max(|f*|, 1) (an "
        "absolute 0.01 on the sphere and Rastrigin), with how many runs got there; *overhead* is the median "
        "over the runs (and, in brackets, the largest run) of (CPU time of `minimize()` − CPU time inside the "
        "objective function) / evaluations, so it includes the package's per-point validation and "
        "bookkeeping; *wall* is the same median with wall times, which on a shared machine also count the "
        "time a worker waited for a core; *s/run* is the median wall time of one run. The sphere and Rastrigin are shifted so that their optimum is at "
        f"x_i = {bench_problems.SHIFT} in [-5.12, 5.12]^9, not at the centre of the box. Constraints "
        "g_i(x) ≤ 0 are the problem's resources, each limited to 0.",
        "",
    ]
    for name in problem_names:
        lines += [*table(runs, name, methods), ""]
    passed, check = overhead_check(runs, problem_names)
    lines += ["## The Alliance Algorithm's overhead", "", *check, ""]
    for label, title in (
        ("alliance-adaptive", "The adaptive Alliance Algorithm against the paper's AA, the GA and CMA-ES"),
        ("alliance-cma", "The covariance-adapted Alliance Algorithm against the other AAs, the GA and CMA-ES"),
    ):
        comparison = aa_check(runs, problem_names, label)
        if comparison:
            lines += [f"## {title}", "", *comparison, ""]
    crashes = [r for r in runs if r.error]
    if crashes:
        lines += ["## Crashed runs", ""]
        for r in crashes:
            last = r.error.strip().splitlines()[-1]
            lines.append(f"- `{r.method}` on {r.problem}, seed {r.seed}: `{last}`")
        lines.append("")
    return "\n".join(lines), passed


def _seed_text(seeds: list[int]) -> str:
    if seeds and seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}..{seeds[-1]} ({len(seeds)})"
    return ", ".join(map(str, seeds))


def write_report(path: Path, text: str) -> None:
    """Write ``text`` to ``path``, keeping what follows the commentary marker in the file already there."""
    kept = f"{COMMENTARY_MARKER}\n\n## What this shows\n\n(to be written from the results)\n"
    if path.exists():
        old = path.read_text()
        if COMMENTARY_MARKER in old:
            kept = old[old.index(COMMENTARY_MARKER) :]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text.rstrip() + "\n\n" + kept)


# -- command line ---------------------------------------------------------------------------------------
def parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--methods",
        help=f"comma-separated labels (default: all of {', '.join(METHODS)}); "
        "any method of alliance.minimize, e.g. nevergrad:DE, works too",
    )
    parser.add_argument("--problems", help=f"comma-separated (default: all of {', '.join(bench_problems.PROBLEMS)})")
    parser.add_argument("--budget", type=int, help="evaluations per run (default 2000)")
    parser.add_argument("--seeds", type=int, help="seeds 0..N-1 (default 10)")
    parser.add_argument(
        "--seeds-for",
        action="append",
        default=[],
        metavar="METHOD=N",
        help="fewer (or more) seeds for one method, e.g. optuna=5; repeatable",
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: budget 200, 2 seeds")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--write", type=Path, metavar="FILE", help="write the Markdown report to FILE")
    parser.add_argument("--raw", type=Path, metavar="FILE", help="save every run as JSON to FILE")
    parser.add_argument(
        "--render",
        type=Path,
        nargs="+",
        metavar="FILE",
        help="report saved runs (from --raw) instead of running; several files are merged",
    )
    args = parser.parse_args(argv)
    args.budget = args.budget or (200 if args.quick else 2000)
    args.seeds = args.seeds or (2 if args.quick else 10)
    args.methods = args.methods.split(",") if args.methods else list(METHODS)
    args.problems = args.problems.split(",") if args.problems else list(bench_problems.PROBLEMS)
    for name in args.problems:
        bench_problems.get(name)
    args.seed_counts = {m: args.seeds for m in args.methods}
    for item in args.seeds_for:
        method, _, count = item.partition("=")
        if method not in args.seed_counts or not count.isdigit():
            parser.error(f"--seeds-for expects METHOD=N with METHOD among {', '.join(args.methods)}, got {item!r}")
        args.seed_counts[method] = int(count)
    return args


def run_all(args: argparse.Namespace, meta: dict[str, Any]) -> list[Run]:
    # The fast methods first: the runs done so far are saved as they come (--raw), so an interrupted
    # benchmark still has every method but the slowest.
    slow = {"optuna": 3, "nevergrad:NGOpt": 2, "nevergrad:PSO": 1}
    tasks = [
        (label, name, seed, args.budget)
        for label in sorted(args.methods, key=lambda m: slow.get(m, 0))
        for seed in range(args.seed_counts[label])
        for name in args.problems
    ]
    runs: list[Run] = []
    start = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(args.workers, initializer=_warm_up) as pool:
        futures = {pool.submit(run_one, *task): task for task in tasks}
        for done, future in enumerate(concurrent.futures.as_completed(futures), 1):
            run = future.result()
            runs.append(run)
            status = "CRASHED" if run.error else f"f={run.final:.6g} overhead {run.overhead_ms:.3f} ms/eval"
            print(
                f"[{done}/{len(tasks)} {time.perf_counter() - start:7.0f} s] {run.method} {run.problem} "
                f"seed {run.seed}: {status}",
                file=sys.stderr,
                flush=True,
            )
            if args.raw:
                save_raw(args.raw, meta, runs, time.perf_counter() - start)
    return runs


def save_raw(path: Path, meta: dict[str, Any], runs: list[Run], elapsed_s: float) -> None:
    """Save ``runs`` as JSON, with the run's description (rewritten after every run)."""
    saved = {"meta": {**meta, "elapsed_s": elapsed_s}, "runs": [asdict(r) for r in runs]}
    path.write_text(json.dumps(saved, indent=1))


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    if args.render:
        runs, metas = [], []
        for path in args.render:
            saved = json.loads(path.read_text())
            runs += [Run(**r) for r in saved["runs"]]
            metas.append(saved["meta"])
        meta = dict(metas[0])
        if len(metas) > 1:
            meta["command"] = "`; `".join(m["command"] for m in metas)
            meta["elapsed_s"] = sum(m["elapsed_s"] for m in metas)
    else:
        start = time.perf_counter()
        meta = {
            "command": "python benchmarks/optimizers.py"
            + "".join(f" {shlex.quote(a)}" for a in (sys.argv[1:] if argv is None else argv)),
            "date": datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
            "elapsed_s": 0.0,
            "workers": args.workers,
            "machine": machine(),
        }
        runs = run_all(args, meta)
        meta["elapsed_s"] = time.perf_counter() - start
        if args.raw:
            save_raw(args.raw, meta, runs, meta["elapsed_s"])
    text, passed = report(runs, meta)
    print(text)
    if args.write:
        write_report(args.write, text)
        print(f"\nwrote {args.write}", file=sys.stderr)
    crashed = any(r.error for r in runs)
    if not passed and min(r.budget for r in runs) < 2000:
        print(
            f"note: the AA's overhead is above {OVERHEAD_LIMIT_MS} ms/eval at this small budget, where the "
            "fixed set-up cost of a run weighs more; the limit applies at the full budget",
            file=sys.stderr,
        )
    elif not passed:
        print(f"FAIL: the Alliance Algorithm's overhead is not below {OVERHEAD_LIMIT_MS} ms/eval", file=sys.stderr)
        return 1
    if crashed:
        print("FAIL: some runs crashed (see the report)", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
