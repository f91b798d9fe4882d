"""The package's optimizers on COCO's ``bbob-constrained`` suite, with COCO's own observer and post-processing.

Every problem of the suite (54 functions: the 9 bbob functions sphere, separable ellipsoid, linear slope,
rotated ellipsoid, discus, bent cigar, different powers, separable and rotated Rastrigin, each with 1, 3,
9, 9+3d/4, 9+3d/2 and 9+9d/2 linear constraints, rounded down; instances 1-15) in the chosen dimensions becomes an
:class:`alliance.Problem` on COCO's box ``[-5, 5]^d`` whose resources are COCO's constraint values with
limits 0 (feasible when every ``g_i(x) <= 0``, COCO's convention), and each method of
:func:`alliance.minimize` runs on it with a budget of ``--budget-multiplier * d`` evaluations (default
1,000 d). One evaluation of our problem is one call of COCO's constraint function and one of its objective,
for every method alike, so COCO counts ``2 * budget`` function plus constraint evaluations per run.

Each (method, problem) run writes COCO's standard data folder through ``cocoex.Observer`` under
``OUT/exdata/<method>/<problem id>/`` and, when it is complete, a small JSON record under
``OUT/done/<method>/``: a run with a record is never repeated, so an interrupted benchmark resumes where it
stopped (an unfinished run's folder is removed and the run is done again, from its seed). Runs go to a
process pool, one run per task, on every core by default, with a progress bar. Runs are ordered instance
by instance, so a benchmark stopped early has every function and dimension for its first instances.

Each run's record also holds its method's whole configuration (every setting, defaults included), and
``--postprocess`` refuses to put together the runs of a method made with different configurations (its
defaults changed between them, in another version of alliance), naming the settings that differ.

Seeds: the run on function f, instance i, dimension d gets the seed ``SeedSequence([seed, f, i, d])``
draws, the same for every method.

Afterwards ``--postprocess`` takes, per dimension, the instances done for every method and function,
runs ``cocopp`` on their data (its ECDF figures, in ``OUT/ppdata``; the single-function, scatter and table
outputs are switched off), copies the ECDF figure of all functions per dimension to
``docs/img/coco-ecdf-<d>D.svg`` and prints the Markdown table of the share of (problem, target) pairs each
method reaches within the budget, by dimension and function group (and over all functions within a tenth
of the budget), with COCO's 51 targets ``10^k`` for
``k`` in ``2, 1.8, ..., -8`` on its quality indicator (best ``f - f_opt`` of a feasible point; an
infeasible point counts with its summed violations added).

Run: ``nice -n 19 python benchmarks/coco.py`` (the full benchmark: every function, instances 1-15,
dimensions 2, 3, 5, 10; see docs/research/coco.md for its wall time), then
``python benchmarks/coco.py --postprocess`` (``--table-only``: the table without the figures, in seconds).
``--instances 1-3`` or ``--dimensions 2,3`` run a part;
``--methods alliance,cma`` some methods; ``--status`` says what is done.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "out" / "coco"
SUITE = "bbob-constrained"
BASE_METHODS = ("alliance", "alliance-adaptive", "alliance-cma", "cma", "ga", "random")
#: bbob-constrained's functions 6(k-1)+1 .. 6k share the k-th objective (with 1, 3, 9, 9+3d/4, 9+3d/2, 9+9d/2
#: constraints); the groups of the table below.
GROUPS = {
    "separable (sphere, ellipsoid, linear slope; f1-f18)": range(1, 19),
    "ill-conditioned (rotated ellipsoid, discus, bent cigar, diff. powers; f19-f42)": range(19, 43),
    "multimodal (separable and rotated Rastrigin; f43-f54)": range(43, 55),
}
TARGETS = 10.0 ** np.linspace(2, -8, 51)
COARSE, FINE = (
    "coarse targets (10^2 to 10^0, 11 of 51), all functions",
    "fine targets (10^-0.2 to 10^-8, 40 of 51), all functions",
)


def available_methods() -> tuple[str, ...]:
    """The methods of :data:`BASE_METHODS` that this checkout's :func:`alliance.minimize` knows."""
    from alliance.optim.minimize import METHODS

    return tuple(m for m in BASE_METHODS if m in METHODS)


def parse_range(text: str) -> list[int]:
    """``"1-3,7"`` -> ``[1, 2, 3, 7]``."""
    values: list[int] = []
    for part in text.split(","):
        if "-" in part:
            lo, hi = part.split("-")
            values.extend(range(int(lo), int(hi) + 1))
        elif part:
            values.append(int(part))
    return values


def problem_id(function: int, instance: int, dim: int) -> str:
    return f"{SUITE}_f{function:03d}_i{instance:02d}_d{dim:02d}"


def run_seed(seed: int, function: int, instance: int, dim: int) -> int:
    return int(np.random.SeedSequence([seed, function, instance, dim]).generate_state(1)[0])


def done_path(out: Path, method: str, pid: str) -> Path:
    return out / "done" / method / f"{pid}.json"


def run_one(task: tuple) -> dict:
    """Run one method on one problem with COCO's observer; write and return the run's record."""
    out, method, function, instance, dim, budget, seed = task
    import cocoex

    from alliance import Problem, make_optimizer, minimize

    pid = problem_id(function, instance, dim)
    folder = Path(out) / "exdata" / method / pid
    if folder.exists():  # an unfinished run: start it again from its seed
        shutil.rmtree(folder)
    Path(out).mkdir(parents=True, exist_ok=True)
    os.chdir(out)  # cocoex writes under ./exdata/<result_folder>
    cocoex.log_level("warning")
    suite = cocoex.Suite(SUITE, "", f"dimensions:{dim} function_indices:{function} instance_indices:{instance}")
    coco_problem = suite[0]
    observer = cocoex.Observer(SUITE, f"result_folder: {method}/{pid} algorithm_name: {method}")
    coco_problem.observe_with(observer)

    def evaluate(x: np.ndarray) -> tuple[float, np.ndarray]:
        g = coco_problem.constraint(x)
        return float(coco_problem(x)), g

    problem = Problem(
        np.column_stack([coco_problem.lower_bounds, coco_problem.upper_bounds]),
        evaluate,
        resource_limits=[0.0] * coco_problem.number_of_constraints,
        name=pid,
    )
    s = run_seed(seed, function, instance, dim)
    configuration = make_optimizer(problem, method, budget, s).configuration()  # every setting, defaults included
    start = time.perf_counter()
    result = minimize(problem, method=method, budget=budget, seed=s)
    record = {
        "method": method,
        "problem": pid,
        "seed": s,
        "budget": budget,
        "evaluations": result.evaluations,
        "objective": result.objective,
        "feasible": bool(result.feasible),
        "final_target_hit": bool(coco_problem.final_target_hit),
        "seconds": time.perf_counter() - start,
        "configuration": configuration,
    }
    coco_problem.free()
    del observer  # flushes and closes COCO's files
    path = done_path(Path(out), method, pid)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record))
    tmp.replace(path)  # the record appears whole or not at all
    return record


def _worker_init() -> None:
    from alliance.harness import watch_driver

    watch_driver()  # a killed driver leaves no worker running
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    import warnings

    warnings.filterwarnings("ignore")


def tasks(args: argparse.Namespace) -> list[tuple]:
    """Every (method, problem) run asked for, instance by instance, then dimension, function and method."""
    out = str(args.out)
    return [
        (out, m, f, i, d, args.budget_multiplier * d, args.seed)
        for i in args.instances
        for d in args.dimensions
        for f in args.functions
        for m in args.methods
    ]


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    todo = [t for t in tasks(args) if not done_path(args.out, t[1], problem_id(*t[2:5])).exists()]
    total = len(tasks(args))
    print(
        f"{total - len(todo)} of {total} runs already done; {len(todo)} to run on {args.workers} worker(s)",
        file=sys.stderr,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    # longest runs first within an instance keeps the pool busy to the end
    start = time.perf_counter()
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(args.workers, initializer=_worker_init, maxtasksperchild=200) as pool:
        for _record in tqdm(pool.imap_unordered(run_one, todo), total=len(todo), unit="run", smoothing=0.05):
            pass
    print(f"wall time {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


def status(args: argparse.Namespace) -> int:
    """Print, per method, the runs done and the median wall seconds of one run in each dimension."""
    print(
        "| method | runs done | run time, s (sum) | "
        + " | ".join(f"median s/run, {d}-D" for d in args.dimensions)
        + " |"
    )
    print("|---|---:|---:|" + "---:|" * len(args.dimensions))
    for m in args.methods:
        records = [json.loads(p.read_text()) for p in sorted((args.out / "done" / m).glob("*.json"))]
        by_dim: dict[int, list[float]] = {}
        for r in records:
            by_dim.setdefault(int(r["problem"][-2:]), []).append(r["seconds"])
        cells = [f"{np.median(by_dim[d]):.2f} ({len(by_dim[d])})" if d in by_dim else "–" for d in args.dimensions]
        print(f"| `{m}` | {len(records)} | {sum(r['seconds'] for r in records):.0f} | " + " | ".join(cells) + " |")
    return 0


# -- post-processing ---------------------------------------------------------------------------------------
def complete_instances(args: argparse.Namespace) -> dict[int, list[int]]:
    """Per dimension, the instances whose runs are done for every method and function asked for."""
    done = {
        d: [
            i
            for i in args.instances
            if all(done_path(args.out, m, problem_id(f, i, d)).exists() for m in args.methods for f in args.functions)
        ]
        for d in args.dimensions
    }
    return {d: i for d, i in done.items() if i}


def mixed_configurations(args: argparse.Namespace, instances: dict[int, list[int]]) -> str:
    """What is wrong when a method's runs were made with different configurations (its defaults changed
    between runs: another version of alliance); empty when each method's runs agree.

    A run recorded before configurations were kept cannot be checked; their number is printed. A setting
    added to a method later (:attr:`~alliance.optim.base.Optimizer.added_settings`) that a run's configuration
    lacks is read as the value that reproduces the method as it was before. Runs are compared within each
    dimension: a default may depend on it (``alliance-cma``'s number of tribes, CMA-ES's population).
    """
    from alliance.optim.minimize import optimizer_class

    problems: list[str] = []
    for m in args.methods:
        added = dict(getattr(optimizer_class(m), "added_settings", {}))
        unknown = 0
        for d, insts in instances.items():
            seen: dict[str, list[str]] = {}
            for i in insts:
                for f in args.functions:
                    pid = problem_id(f, i, d)
                    configuration = json.loads(done_path(args.out, m, pid).read_text()).get("configuration")
                    if configuration is None:
                        unknown += 1
                    else:
                        configuration = {**added, **configuration}
                        seen.setdefault(json.dumps(configuration, sort_keys=True), []).append(pid)
            if len(seen) > 1:
                variants = [json.loads(k) for k in seen]
                keys = sorted({k for v in variants for k in v if len({json.dumps(w.get(k)) for w in variants}) > 1})
                counts = ", ".join(f"{len(p)} runs (e.g. {p[0]})" for p in seen.values())
                problems.append(
                    f"{m}: its runs in {d}-D were made with {len(seen)} configurations ({counts}), differing in "
                    f"{', '.join(keys)}: its defaults changed between runs; remove the runs of the old "
                    f"configuration from {args.out / 'done' / m} and {args.out / 'exdata' / m} and run again"
                )
        if unknown:
            print(
                f"{m}: {unknown} runs were recorded before their configuration was kept; they are not checked",
                file=sys.stderr,
            )
    return "; ".join(problems)


def gather(args: argparse.Namespace, instances: dict[int, list[int]]) -> list[Path]:
    """Hard links to the data of the complete runs, one folder per method, for cocopp to read."""
    root = args.out / "ppinput"
    if root.exists():
        shutil.rmtree(root)
    folders = []
    for m in args.methods:
        for d, insts in instances.items():
            for i in insts:
                for f in args.functions:
                    pid = problem_id(f, i, d)
                    shutil.copytree(args.out / "exdata" / m / pid, root / m / pid, copy_function=os.link)
        folders.append(root / m)
    return folders


def solved_shares(folders: list[Path], fractions: tuple[float, ...] = (1.0,), budget_multiplier: int = 1000) -> dict:
    """Share of (run, target) pairs reached within a fraction of the budget.

    Returns ``{fraction: {method: {(dim, group): (share, n)}}}``. Read from COCO's data through
    ``cocopp.load``: a target is reached when the run's quality indicator went below it at an evaluation
    count (COCO's cost: function plus constraint evaluations, two per point) within ``fraction`` of the
    run's budget.
    """
    import cocopp

    shares: dict = {fr: {} for fr in fractions}
    for folder in folders:
        cells: dict = {fr: {} for fr in fractions}
        for ds in cocopp.load(str(folder)):
            evals = np.array([np.asarray(e, dtype=float) for e in ds.detEvals(list(TARGETS))])  # targets x runs
            for fr in fractions:
                budget = fr * 2 * budget_multiplier * ds.dim  # one f and one g evaluation per point
                hit = np.isfinite(evals) & (evals <= budget)
                parts = [(name, group, hit) for name, group in [("all", range(1, 55)), *GROUPS.items()]]
                parts += [(COARSE, range(1, 55), hit[TARGETS >= 1]), (FINE, range(1, 55), hit[TARGETS < 1])]
                for name, group, part in parts:
                    if ds.funcId in group:
                        cell = cells[fr].setdefault((ds.dim, name), [0, 0])
                        cell[0] += int(part.sum())
                        cell[1] += part.size
        for fr in fractions:
            shares[fr][folder.name] = {k: (v[0] / v[1], v[1]) for k, v in cells[fr].items() if v[1]}
    return shares


def table(shares: dict, instances: dict[int, list[int]], groups: bool = True) -> str:
    methods = list(shares)
    lines = []
    for name in ["all", *GROUPS, COARSE, FINE] if groups else ["all"]:
        lines.append(f"\n**{'all functions (f1-f54)' if name == 'all' else name}**\n")
        lines.append("| dimension | instances | " + " | ".join(f"`{m}`" for m in methods) + " |")
        lines.append("|---|---|" + "---:|" * len(methods))
        for d, insts in instances.items():
            row = []
            for m in methods:
                share = shares[m].get((d, name))
                row.append("–" if share is None else f"{share[0]:.1%}")
            span = (
                f"{insts[0]}-{insts[-1]}"
                if insts == list(range(insts[0], insts[-1] + 1))
                else ",".join(map(str, insts))
            )
            lines.append(f"| {d} | {span} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def postprocess(args: argparse.Namespace) -> int:
    """cocopp's ECDFs over the runs complete for every method, the figures to docs/img, and the table."""
    import warnings

    warnings.filterwarnings("ignore")  # cocopp looks for its online archives and warns without a network
    import cocopp

    instances = complete_instances(args)
    if not instances:
        print("no dimension has an instance done for every method and function yet", file=sys.stderr)
        return 1
    print(f"instances done for every method and function, by dimension: {instances}", file=sys.stderr)
    mixed = mixed_configurations(args, instances)
    if mixed:
        print(f"error: {mixed}", file=sys.stderr)
        return 2
    folders = gather(args, instances)
    if args.table_only:
        return _print_tables(args, folders, instances)
    settings = cocopp.genericsettings
    settings.isConv = settings.isRldOnSingleFcts = settings.isScatter = settings.isTab = False
    pp = args.out / "ppdata"
    if pp.exists():
        shutil.rmtree(pp)
    cocopp.main(["-o", str(pp), *map(str, folders)])
    img = ROOT / "docs" / "img"
    for d in instances:
        for path in sorted(pp.rglob(f"pprldmany_{d:02d}D_noiselessall.svg")):
            target = img / f"coco-ecdf-{d}D.svg"
            shutil.copyfile(path, target)
            print(f"copied {path.relative_to(args.out)} -> {target.relative_to(ROOT)}", file=sys.stderr)
    return _print_tables(args, folders, instances)


def _print_tables(args: argparse.Namespace, folders: list[Path], instances: dict[int, list[int]]) -> int:
    shares = solved_shares(folders, (1.0, 0.1), args.budget_multiplier)
    print(f"### Within the budget, {args.budget_multiplier}·d evaluations\n")
    print(table(shares[1.0], instances))
    print(f"\n### Within a tenth of the budget, {args.budget_multiplier // 10}·d evaluations\n")
    print(table(shares[0.1], instances, groups=False))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--methods", default=None, help="comma-separated; default: " + ",".join(BASE_METHODS) + " (those that exist)"
    )
    parser.add_argument("--dimensions", default="2,3,5,10")
    parser.add_argument("--functions", default="1-54")
    parser.add_argument("--instances", default="1-15")
    parser.add_argument(
        "--budget-multiplier", type=int, default=1000, help="budget = this times the dimension (default 1000)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: every core)")
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT.relative_to(ROOT)})"
    )
    parser.add_argument("--status", action="store_true", help="say what is done and stop")
    parser.add_argument("--postprocess", action="store_true", help="run cocopp and print the table; no runs")
    parser.add_argument(
        "--table-only", action="store_true", help="with --postprocess: the table only, without cocopp's figures"
    )
    args = parser.parse_args(argv)
    args.methods = args.methods.split(",") if args.methods else list(available_methods())
    args.dimensions = parse_range(args.dimensions)
    args.functions = parse_range(args.functions)
    args.instances = parse_range(args.instances)
    args.out = args.out.resolve()
    if args.status:
        return status(args)
    if args.postprocess:
        return postprocess(args)
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
