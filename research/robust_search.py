"""Robust gait searches: CMA-ES and the Alliance Algorithms on K perturbed episodes per candidate.

Each run searches the paper's scenario as a robust problem (:mod:`alliance.walk.robust`): every candidate is
scored on the same K perturbed episodes (default 8, the ``default`` perturbation: start, heading, joints,
friction, masses, motor gains, a push, and a 2 ms or 1 ms step), by the mean final distance; with a fall limit
the share of the K episodes that fall is a hard limit. Every run is recorded, one SQLite file per run in
``--records`` (default ``robust-search/``), so an interrupted search resumes episode by episode and a
finished run is read back, not simulated again; runs go ``--jobs`` at a time.

It prints, per run, the best gait's training figures (mean distance, mean speed and fall share over the K
training episodes, whether it meets the limit) and writes every run's best gait to ``--gaits`` (JSON: label ->
the 9 parameters and the run's figures), the input of the held-out validation
(``python research/validate_gaits.py`` or ``alliance validate --params-file``).

Run: ``python research/robust_search.py --methods cma,alliance,alliance-adaptive --fall-limits none,0.1
--budget 2000 --episodes 8 --write docs/research/data/robust-search.md --gaits docs/research/data/robust-gaits.json``

A warm start, ``--start-from GAIT`` (a preset such as ``robust``, or a parameters file), starts CMA-ES and the
adaptive AA at that gait (option ``x0``), with ``--start-side S`` their first search scale: CMA-ES's ``sigma0``
and the adaptive AA's ``side0``, a fraction of each parameter's range (default 0.2). The paper's AA has no
warm start and is refused with one.

``--perturb`` sets the training episodes' perturbation, a preset or JSON (training on harder episodes
than the held-out ones: ``'{"start_position": true, ..., "push": 1.5}'``); ``reselect_gaits.py --perturb``
then selects on the held-out kind.

``--balance K`` turns on the balance reflex of the walking controller (``WalkTask(balance=K)``, rad of torso
bend per m/s of forward speed, :mod:`alliance.walk.controller`; beyond the paper), in the run names as
``-balanceK``; the gaits it finds are validated with the same gain (their ``balance`` in ``--gaits``).
``--side-balance K`` does the same for the sideways reflex (``WalkTask(side_balance=K)``, rad of ankle roll per
m/s of change in sideways speed), ``-sidebalanceK`` in the run names and ``side_balance`` in ``--gaits``, and
``--side-step K`` for the stepping reflex (``WalkTask(side_step=K)``, rad of the swing leg's hip roll per m/s of
change in sideways speed), ``-stepK`` and ``side_step``.

``--option KEY=VALUE`` passes an option to the methods (in the run names). ``--fork-from FILE.sqlite`` runs a
variant of a recorded run at the cost of what differs: every point the variant asks that the recorded run
evaluated is served that evaluation (the episodes are deterministic; ``research/fork_runs.py``), so the
records are those of a fresh run. The recorded run may have a larger budget, finished or not: with the same
options and a smaller ``--budget``, the fork is the shorter run, served from the longer one's records (entirely
for the AAs, whose points do not depend on the budget).

Output: one records file per run in --records (default robust-search/, a working folder the repository
ignores), from which a run resumes or is read back; the report on stdout and, with --write FILE.md, as Markdown;
each run's best gait with --gaits FILE.json. The research record keeps the reports and gaits in
docs/research/data/ (*-search.md, *-gaits.json), read in docs/research/robustness.md.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from alliance.cli.optimize import RUN_NAME_WORDS, parse_options, perturbation_word  # noqa: E402
from alliance.cli.options import perturbation_spec  # noqa: E402
from alliance.cli.reflexes import add_reflex_arguments, reflex_flag  # noqa: E402
from alliance.errors import AllianceError  # noqa: E402
from alliance.harness import watch_driver  # noqa: E402  (after the BLAS thread limits)
from alliance.walk.task import REFLEX_GAINS, REFLEXES  # noqa: E402

METHODS = ("cma", "alliance", "alliance-adaptive")
#: The option of each method that sets the first search scale of a warm start.
START_SCALE = {"cma": "sigma0", "alliance-adaptive": "side0"}
DURATION = 20.0  # s, one episode


def run_name(
    method: str,
    budget: int,
    seed: int,
    episodes: int,
    perturb: str,
    fall_limit: float | None,
    start: tuple[str, float] | None = None,
    options: dict[str, Any] | None = None,
    verify: int = 0,
    gains: dict[str, float] | None = None,
) -> str:
    limit = ("free" if fall_limit is None else f"falls{fall_limit:g}") + (f"-verify{verify}" if verify else "")
    warm = "" if start is None else f"-from{start[0]}-side{start[1]:g}"
    more = "".join(f"-{k}{v}" for k, v in sorted((options or {}).items()))
    reflex = "".join(f"-{RUN_NAME_WORDS[key]}{gain:g}" for key, gain in (gains or {}).items() if gain)
    return f"{method}-b{budget}-s{seed}-k{episodes}-{perturbation_word(perturb)}-{limit}{warm}{more}{reflex}"


def run_one(
    method: str,
    seed: int,
    budget: int,
    episodes: int,
    perturb: str,
    fall_limit: float | None,
    records: str,
    warm: tuple[str, float, list[float]] | None = None,
    extra: dict[str, Any] | None = None,
    fork_from: str | None = None,
    verify: int = 0,
    gains: dict[str, float] | None = None,
) -> dict[str, Any]:
    """Run (or resume, or read back) one recorded robust search; its best gait and training figures.

    ``warm`` is a warm start: the gait's word (for the run's name), the first search scale, the gait;
    ``extra`` more options of the method; ``verify`` the verification episodes of a candidate within the
    fall limit on its K (:mod:`alliance.walk.robust`); ``gains`` the walking controller's reflex gains (keyword
    arguments of ``WalkTask``: ``balance``, ``side_balance``, ``side_step``; missing or 0: none). With ``fork_from``, a records file holding a run of the same method,
    budget and seed, every point that run evaluated is served its evaluation (``fork_runs.py``).
    """
    from alliance.harness.runner import run_recorded
    from alliance.harness.storage import SQLiteStorage
    from alliance.walk import WalkTask

    name = run_name(
        method, budget, seed, episodes, perturb, fall_limit, None if warm is None else warm[:2], extra, verify, gains
    )
    options: dict[str, Any] = {} if warm is None else {"x0": warm[2], START_SCALE[method]: warm[1]}
    options.update(extra or {})
    gains = {key: float(gain) for key, gain in (gains or {}).items()}
    problem = WalkTask(**gains).problem(
        episodes=episodes, perturbation=perturb, fall_limit=fall_limit, verify_episodes=verify
    )
    start = time.perf_counter()

    def progress(index: int, point: Any, evaluation: Any) -> None:
        if (index + 1) % 100 == 0:
            print(
                f"  {name}: {index + 1}/{budget} candidates, {time.perf_counter() - start:.0f} s",
                file=sys.stderr,
                flush=True,
            )

    with SQLiteStorage(str(Path(records) / f"{name}.sqlite")) as storage:
        if fork_from is None:
            outcome = run_recorded(problem, method, budget, seed, options, storage, name, on_result=progress)
        else:
            from fork_runs import fork

            with SQLiteStorage(fork_from) as source:
                found = [
                    r.name
                    for r in source.runs()
                    if (r.settings["method"], r.settings["seed"]) == (method, seed) and r.settings["budget"] >= budget
                ]
                if len(found) != 1:
                    raise SystemExit(
                        f"error: --fork-from {fork_from}: expected one run of {method}, seed {seed}, "
                        f"a budget of at least {budget} in it, found {len(found)}"
                    )
                outcome, _ = fork(source, found[0], problem, options, storage, name, budget)
        scored = [r.evaluation for r in storage.evaluations(name)[:budget]] if verify else []
    verified = [e for e in scored if e.info.get("verified")]
    result = outcome.result
    info = dict(result.info)
    return {
        "label": name,
        "method": method,
        "seed": seed,
        "fall_limit": fall_limit,
        "episodes": episodes,
        "perturbation": perturb,
        "balance": gains.get("balance", 0.0),
        **{key: gain for key, gain in gains.items() if gain and key != "balance"},
        "params": [float(v) for v in result.x],
        "distance": float(result.objective),
        "feasible": bool(result.feasible),
        "speed": float(info.get("speed", math.nan)),
        "fall_share": float(info.get("fall_share", math.nan)),
        "energy": float(info.get("energy", math.nan)),
        "scored_on": len(info.get("episodes", ())) or episodes,
        "verified": len(verified),
        "confirmed": sum(problem.feasible(e) for e in verified),
        "simulated": outcome.simulated,
        "seconds": time.perf_counter() - start,
    }


def report(rows: list[dict[str, Any]], args: argparse.Namespace, wall: float) -> str:
    lines = [
        f"Robust searches on the paper's scenario: K = {args.episodes} episodes per candidate, perturbation "
        f"`{args.perturb}`, training episode seeds 0..{args.episodes - 1}, a budget of {args.budget} candidates "
        f"({args.budget * args.episodes} episodes) per run.",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; {min(args.jobs, len(rows))} runs "
        f"at a time; wall time of this invocation {wall / 60:.1f} min (runs read back from the records cost nothing).",
        *(
            [
                f"Warm start: every run starts at the gait `{args.start_from}`, with a first search scale of "
                f"{args.start_side:g} of each parameter's range (CMA-ES's sigma0, the adaptive AA's side0)."
            ]
            if args.start_from
            else []
        ),
        *([f"Options of the methods: {', '.join(args.option)}."] if args.option else []),
        *(
            f"{reflex.name.capitalize()}: on, gain {getattr(args, key):g} {reflex.unit} (`WalkTask({key}=...)`, "
            "beyond the paper)."
            for key, reflex in REFLEX_GAINS.items()
            if getattr(args, key)
        ),
        *(
            [
                f"Verification: a candidate within the fall limit on its {args.episodes} episodes is scored on "
                f"{args.verify_episodes} more (seeds {args.episodes}..{args.episodes + args.verify_episodes - 1}) and judged "
                "on all of them."
            ]
            if args.verify_episodes
            else []
        ),
        *(
            [f"Forked from the recorded run in `{args.fork_from}` (its evaluations served where the points agree)."]
            if args.fork_from
            else []
        ),
        "",
        "| method | fall limit | search seed | mean distance, m | mean speed, m/s | training falls | meets limit | mean energy, J |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in sorted(rows, key=lambda r: (r["fall_limit"] is not None, r["fall_limit"] or 0, r["method"], r["seed"])):
        limit = "none" if r["fall_limit"] is None else f"{r['fall_limit']:g}"
        lines.append(
            f"| {r['method']} | {limit} | {r['seed']} | {r['distance']:.2f} | {r['speed']:.3f} | "
            f"{round(r['fall_share'] * r['scored_on'])}/{r['scored_on']} | {'yes' if r['feasible'] else 'no'} | "
            f"{r['energy']:.0f} |"
        )
    scored = "the K training episodes" + (
        " (and the verification episodes of a candidate within the limit)" if args.verify_episodes else ""
    )
    if args.verify_episodes:
        lines += [
            "",
            "Verification, per run: of the candidates within the limit on their K episodes (verified), how "
            "many stay within it on all K + M (confirmed):",
            "",
            "| method | fall limit | search seed | verified | confirmed |",
            "|---|---:|---:|---:|---:|",
        ]
        lines += [
            f"| {r['method']} | {r['fall_limit']:g} | {r['seed']} | {r['verified']} | {r['confirmed']} |"
            for r in sorted(rows, key=lambda r: (r["fall_limit"], r["method"], r["seed"]))
        ]
    lines += ["", f"Training figures are over {scored}; held-out figures come from `alliance validate`."]
    return "\n".join(lines)


def _limits(text: str) -> list[float | None]:
    out: list[float | None] = []
    for item in text.split(","):
        out.append(None if item.strip().lower() == "none" else float(item))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.rsplit("\n\n", 1)[-1])
    parser.add_argument(
        "--methods", default=",".join(METHODS), help=f"comma-separated methods (default: {','.join(METHODS)})"
    )
    parser.add_argument(
        "--fall-limits",
        default="none,0.1",
        help="comma-separated fall limits, none for unconstrained (default: none,0.1)",
    )
    parser.add_argument("--seeds", type=int, default=1, help="how many search seeds, from --first-seed on (default 1)")
    parser.add_argument("--first-seed", type=int, default=0, metavar="S", help="the first search seed (default 0)")
    parser.add_argument("--budget", type=int, default=2000, help="candidates per run (default 2000)")
    parser.add_argument("--episodes", type=int, default=8, help="K, perturbed episodes per candidate (default 8)")
    parser.add_argument(
        "--verify-episodes",
        type=int,
        default=0,
        metavar="M",
        help="score a candidate within the fall limit on its K episodes on M more, judged on all (default 0)",
    )
    parser.add_argument(
        "--perturb",
        default="default",
        type=perturbation_spec,
        help='perturbation of the training episodes: a preset name or JSON, such as \'{"push": 1.5, '
        '"friction": true}\' (in the run names as p and a digest; default: default)',
    )
    add_reflex_arguments(
        parser, default=0.0, default_help="default 0: none, the paper's open-loop gait; in the run names"
    )
    parser.add_argument("--records", type=Path, default=Path("robust-search"), help="folder of the records files")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="runs at a time (default: cores)")
    parser.add_argument(
        "--start-from",
        metavar="GAIT",
        help="warm start at a gait: a preset (reference, robust, balanced) or a JSON parameters file (cma and alliance-adaptive)",
    )
    parser.add_argument(
        "--start-side",
        type=float,
        default=0.2,
        metavar="S",
        help="with --start-from: the first search scale, a fraction of each range in (0, 1] (default 0.2)",
    )
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option of the methods, e.g. --option restart=local (values are JSON); in the run names",
    )
    parser.add_argument(
        "--fork-from",
        metavar="FILE.sqlite",
        help="a records file holding a run of the same method "
        "and seed, with a budget at least --budget, whose evaluations serve every point asked again (one run only)",
    )
    parser.add_argument("--write", type=Path, help="also write the Markdown report to FILE")
    parser.add_argument("--gaits", type=Path, help="write each run's best gait and figures to FILE.json")
    args = parser.parse_args(argv)
    try:
        limits = _limits(args.fall_limits)
    except ValueError:
        parser.error(f"--fall-limits expects numbers in [0, 1] or none, comma-separated; got {args.fall_limits!r}")
    methods = args.methods.split(",")
    if args.budget < 1 or args.seeds < 1 or args.jobs < 1 or args.episodes < 1:
        parser.error("--budget, --seeds, --episodes and --jobs must be at least 1")
    if args.verify_episodes < 0 or (args.verify_episodes and None in limits):
        parser.error(
            f"--verify-episodes must be at least 0, and needs a fall limit on every run; got "
            f"{args.verify_episodes} with --fall-limits {args.fall_limits}"
        )
    if args.first_seed < 0:
        parser.error(f"--first-seed must be at least 0, got {args.first_seed}")
    from alliance.walk import WalkTask

    for key in REFLEXES:
        try:
            WalkTask(**{key: getattr(args, key)})
        except AllianceError as exc:
            parser.error(f"{reflex_flag(key)}: {exc}")
    gains = {key: getattr(args, key) for key in REFLEXES}
    warm = None
    if args.start_from is not None:
        from alliance.cli.gaits import gait_from

        cold = [m for m in methods if m not in START_SCALE]
        if cold:
            parser.error(f"--start-from: {', '.join(cold)} has no warm start; use {', '.join(START_SCALE)}")
        if not 0 < args.start_side <= 1:
            parser.error(f"--start-side must be a fraction of the range in (0, 1], got {args.start_side:g}")
        try:
            params, word = gait_from(args.start_from)
        except AllianceError as exc:
            parser.error(str(exc))
        warm = (word, args.start_side, params)
    try:
        extra = parse_options(args.option)
    except AllianceError as exc:
        parser.error(str(exc))
    if args.fork_from and (len(methods) != 1 or args.seeds != 1 or len(limits) != 1):
        parser.error("--fork-from forks one run: give one method, one fall limit and --seeds 1")
    args.records.mkdir(parents=True, exist_ok=True)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    tasks = [(m, s, limit) for limit in limits for m in methods for s in seeds]
    rows: list[dict[str, Any]] = []
    start = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(args.jobs, initializer=watch_driver) as pool:
        futures = [
            pool.submit(
                run_one,
                m,
                s,
                args.budget,
                args.episodes,
                args.perturb,
                limit,
                str(args.records),
                warm,
                extra,
                args.fork_from,
                args.verify_episodes,
                gains,
            )
            for m, s, limit in tasks
        ]
        for future in concurrent.futures.as_completed(futures):
            row = future.result()
            rows.append(row)
            print(
                f"[{len(rows)}/{len(tasks)} {time.perf_counter() - start:6.0f} s] {row['label']}: "
                f"{row['distance']:.2f} m, {row['speed']:.3f} m/s, falls {row['fall_share']:.3f}, "
                f"{row['simulated']} candidates simulated",
                file=sys.stderr,
                flush=True,
            )
    text = report(rows, args, time.perf_counter() - start)
    print(text)
    if args.write:
        args.write.parent.mkdir(parents=True, exist_ok=True)
        args.write.write_text(text + "\n")
    if args.gaits:
        args.gaits.parent.mkdir(parents=True, exist_ok=True)
        args.gaits.write_text(json.dumps({r["label"]: r for r in rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
