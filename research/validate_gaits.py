"""How fragile the deterministic search's gaits are: each seed's best gait through ``alliance validate``.

Reads the best gait of each records file ``DIR/<pattern>`` (by default the CMA-ES walking runs of
``research/walk_methods.py``, ``cma-b1000-s{seed}-free.sqlite`` for seeds 0-9: the best gait of 10
deterministic searches of 1,000 episodes), and the reference gait, and runs each on the same N held-out
perturbed episodes (:func:`alliance.walk.validate.validate`, the ``default`` perturbation unless told,
validation seed 0) at 2 ms and at 1 ms. Writes a Markdown table (gait; unperturbed speed at 2 ms and
1 ms; the way the unperturbed episode at 2 ms walked relative to its heading, 0° forwards, 90° to its left; per step the share of the held-out episodes that fell, with its 95% Wilson interval, and their mean
speed with its 95% t interval; then, with pushes, a table of the falls by the push's direction relative to
the robot) and a JSON file of every report (every episode, no trajectories). A records file that is missing
is named in the table and skipped.

With ``--each-kind`` it also runs every gait under each kind of the perturbation alone, on the same held-out
seeds (a kind's draw depends only on the seed, so each episode gets exactly the start, masses or push it
had under the whole perturbation), and adds a table of the falls per kind.

With ``--gaits FILE.json`` it validates the gaits of that file instead of the records' (the ``--gaits`` output
of ``research/robust_search.py``: label -> an object with the 9 ``params``; several files may be named). With
``--figure FILE.png`` it draws the speed-robustness trade-off: each gait a point, its held-out mean speed (95% t
interval) against the share of its held-out episodes that fell (95% Wilson interval), at 2 ms; ``--with
FILE.json`` adds the gaits of earlier ``--json`` outputs to the figure (validated with the same episodes, they
are not run again).

``--write-gaits FILE.json`` writes the gaits it validates (label -> ``params`` and the reflex gains: ``balance``, ``side_balance``, ``side_step``), so that the best
gaits of records that stay on one machine can be validated on another with ``--gaits FILE.json``.

Run:  nice -n 10 python research/validate_gaits.py --records walk-methods --episodes 100 \\
          --out validate-out/fragility.md --json validate-out/fragility.json \\
          --write-gaits docs/research/data/fragility-gaits.json
      nice -n 10 python research/validate_gaits.py --gaits docs/research/data/robust-gaits.json --episodes 100 \\
          --out validate-out/robust.md --json validate-out/robust.json \\
          --figure docs/img/robust_tradeoff.png --with validate-out/fragility.json

Output: the tables on stdout and, with --out FILE.md, as Markdown; every report with --json FILE.json (a working
file, validate-out/ in the examples, which --with reads back); the gaits with --write-gaits FILE.json; the
figure with --figure FILE.png. The research record keeps the tables and gaits in docs/research/data/
(*-validation*.md, fragility-gaits.json), read in docs/research/robustness.md, and the figure in docs/img/.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

from alliance.cli.executor import episode_map
from alliance.cli.optimize import RUN_NAME_WORDS
from alliance.harness import SQLiteStorage, make_executor
from alliance.walk import REFERENCE_GAIT, ROBUST_GAIT, WalkTask
from alliance.walk.perturb import Perturbation
from alliance.walk.task import REFLEX_GAINS, REFLEXES
from alliance.walk.validate import ValidationReport, validate


def _seeds(text: str) -> list[int]:
    if "-" in text:
        first, last = (int(v) for v in text.split("-"))
        return list(range(first, last + 1))
    return [int(v) for v in text.split(",")]


def best_gait(path: Path) -> tuple[str, tuple[float, ...], float]:
    """The best gait of the (one) run in a records file: its name, parameters and objective (m)."""
    with SQLiteStorage(path) as storage:
        runs = storage.runs()
        if len(runs) != 1:
            raise SystemExit(f"{path}: expected one run, found {len(runs)}")
        info = runs[0]
        if info.result and "x" in info.result:
            return info.name, tuple(float(v) for v in info.result["x"]), float(info.result["objective"])
        # an unfinished run: its best recorded evaluation
        best = min((r for r in storage.evaluations(info.name) if not r.failed), key=lambda r: r.objective)
        return info.name, best.point, best.objective


def _share(summary) -> str:
    low, high = summary["fall_share_interval"]
    did_not = summary["falls"] + summary["failures"]
    return f"{did_not}/{summary['episodes']} [{100 * low:.0f}–{100 * high:.0f}%]"


def _speed(summary) -> str:
    s = summary["speed"]
    if s["mean"] is None:
        return "–"
    if s["low"] is None:
        return f"{s['mean']:.3f}"
    return f"{s['mean']:.3f} [{s['low']:.2f}, {s['high']:.2f}]"


def _unperturbed(summary) -> str:
    u = summary["unperturbed"]
    if u.get("failed"):
        return "failed"
    return f"{u['speed']:.3f}" + (f" (fell {u['fall_time']:g} s)" if u["fell"] else "")


def gaits_file(path: Path) -> list[tuple[str, tuple[float, ...], dict[str, float]]]:
    """The gaits of a JSON file of ``research/robust_search.py --gaits``: (label, parameters, reflex gains), in
    its order; a gait found with a reflex (its row's ``balance``, ``side_balance``, ``side_step``) is validated with
    the same gain. The gains are ``{"balance": k}``, with the other reflexes' too where the row's are nonzero."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SystemExit(f"--gaits {path}: cannot read it as JSON ({exc})") from None
    if not isinstance(data, dict) or not data:
        raise SystemExit(f'--gaits {path}: expected an object of label -> {{"params": [9 numbers], ...}}')
    gaits = []
    for label, row in data.items():
        params = row.get("params") if isinstance(row, dict) else None
        if not isinstance(params, list) or len(params) != 9:
            raise SystemExit(f'--gaits {path}: {label!r} has no list of 9 "params"')
        gains = {}
        for key in REFLEXES:
            gain = row.get(key, 0.0)
            if isinstance(gain, bool) or not isinstance(gain, int | float):
                raise SystemExit(f'--gaits {path}: {label!r} has a "{key}" that is not a number: {gain!r}')
            if gain or key == "balance":
                gains[key] = float(gain)
        gaits.append((str(label), tuple(float(v) for v in params), gains))
    return gaits


def _group(label: str, scenario: dict | None = None) -> str:
    """The figure's legend group of a gait label; the reflexes named are those of the validation's ``scenario``
    (its ``balance``, ``side_balance``, ``side_step``) when given, else those of the run's name (``-balanceK``,
    ``-sidebalanceK``, ``-stepK``)."""
    if label == "reference":
        return "reference (hand-tuned)"
    if "-k" not in label:
        return "deterministic search (CMA-ES, 1 episode)"
    method = label.split("-b")[0]
    method = {"alliance": "paper's AA", "alliance-adaptive": "adaptive AA", "cma": "CMA-ES"}.get(method, method)
    found = re.search(r"-falls([0-9.]+)", label)
    limit = f"fall limit {float(found.group(1)):g}" if found else "unconstrained"
    if scenario is None:
        named = {key: re.search(rf"-{word}([0-9.]+)", label) for key, word in RUN_NAME_WORDS.items()}
        gains = {key: 0.0 if found is None else float(found.group(1)) for key, found in named.items()}
    else:
        gains = {key: float(scenario.get(key) or 0.0) for key in REFLEXES}
    return (
        f"robust {method}, {limit}"
        + "".join(f", {REFLEX_GAINS[key].name} {gain:g}" for key, gain in gains.items() if gain)
        + (", reselected" if "reselected" in label else "")
    )


def figure(rows: list[tuple[str, dict]], path: str, timestep: float = 0.002) -> None:
    """Speed against held-out fall share at ``timestep``, each gait a point with its 95% intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    styles = {"reference (hand-tuned)": ("k", "*", 14), "deterministic search (CMA-ES, 1 episode)": ("0.55", "o", 7)}
    # a colour per search design, none of them the grey of the deterministic search's gaits
    palette = iter(
        [
            "tab:blue",
            "tab:orange",
            "tab:green",
            "tab:red",
            "tab:purple",
            "tab:brown",
            "tab:pink",
            "tab:olive",
            "tab:cyan",
            "navy",
            "darkgoldenrod",
            "teal",
            "crimson",
            "darkviolet",
            "lime",
        ]
    )
    fig, ax = plt.subplots(figsize=(11.0, 5.2))
    ax.axvspan(0.0, 0.02, ymin=0.0, ymax=1.0, color="tab:green", alpha=0.08, lw=0)
    ax.axhline(0.70, color="tab:green", lw=0.8, ls="--")
    ax.text(0.025, 0.705, "issue 13's target: >= 0.70 m/s, <= 2/100 falls", color="tab:green", fontsize=8, va="bottom")
    seen: set[str] = set()
    for label, report in rows:
        summary = next(s for s in report["summaries"] if abs(s["timestep"] - timestep) < 1e-12)
        group = _group(label, report.get("scenario"))
        if group not in styles:
            base = group.replace(", reselected", "")
            if base not in styles:
                styles[base] = (next(palette, "tab:gray"), "s" if "fall limit" in base else "D", 8)
            colour, marker, size = styles[base]
            # a reselected gait: the colour of its search, a hollow marker
            styles[group] = (colour, {"s": "P", "D": "X"}[marker] if "reselected" in group else marker, size)
        colour, marker, size = styles[group]
        share = (summary["falls"] + summary["failures"]) / summary["episodes"]
        low, high = summary["fall_share_interval"]
        speed = summary["speed"]
        yerr = None if speed["low"] is None else [[speed["mean"] - speed["low"]], [speed["high"] - speed["mean"]]]
        ax.errorbar(
            share,
            speed["mean"],
            xerr=[[share - low], [high - share]],
            yerr=yerr,
            fmt=marker,
            color=colour,
            ms=size,
            elinewidth=0.8,
            capsize=2,
            label=None if group in seen else group,
        )
        seen.add(group)
        if tuple(report["params"].values()) == tuple(ROBUST_GAIT):
            ax.annotate(
                "ROBUST_GAIT",
                (share, speed["mean"]),
                xytext=(12, 14),
                textcoords="offset points",
                fontsize=8,
                arrowprops={"arrowstyle": "-", "lw": 0.6},
            )
    ax.set_xlabel(f"share of 100 held-out perturbed episodes that fell, at {timestep * 1000:g} ms (95% Wilson)")
    ax.set_ylabel("held-out mean speed, m/s (95% t interval)")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(0.0, max(0.95, ax.get_ylim()[1]))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.set_title("Speed against robustness: each gait on the same held-out episodes", fontsize=10)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def table(rows: list[tuple[str, dict]], missing: list[str]) -> str:
    """The Markdown table of the reports (as ``to_dict()``), one row per gait."""
    lines = [
        "| gait | unperturbed speed 2 ms / 1 ms, m/s | walks (vs heading) | 2 ms: fell [95%] "
        "| 2 ms: mean speed [95%], m/s | 1 ms: fell [95%] | 1 ms: mean speed [95%], m/s |",
        "|---|---|---:|---|---|---|---|",
    ]
    for label, report in rows:
        by_step = {s["timestep"]: s for s in report["summaries"]}
        coarse, fine = by_step[0.002], by_step[0.001]
        way = coarse["unperturbed"].get("walk_direction")
        lines.append(
            f"| {label} | {_unperturbed(coarse)} / {_unperturbed(fine)} | "
            f"{'–' if way is None else f'{way:+.0f}°'} | {_share(coarse)} | {_speed(coarse)} "
            f"| {_share(fine)} | {_speed(fine)} |"
        )
    for name in missing:
        lines.append(f"| {name} | records file missing | | | | | |")
    return "\n".join(lines)


def push_table(rows: list[tuple[str, dict]]) -> str:
    """The Markdown table of falls by the push's direction relative to the robot, ``falls/episodes pushed that
    way`` at 2 ms and 1 ms, and the falls after the push; empty when no report has pushes."""
    rows = [(label, report) for label, report in rows if all(s.get("falls_by_push") for s in report["summaries"])]
    if not rows:
        return ""
    sectors = list(rows[0][1]["summaries"][0]["falls_by_push"])
    lines = [
        "| gait (2 ms / 1 ms) | falls after the push | "
        + " | ".join(f"pushed {k}: falls/episodes" for k in sectors)
        + " |",
        "|---|---|" + "---|" * len(sectors),
    ]
    for label, report in rows:
        by_step = {s["timestep"]: s for s in report["summaries"]}
        steps = [by_step[h] for h in (0.002, 0.001)]
        after = " / ".join(f"{s['falls_after_push']} of {s['falls']}" for s in steps)
        cells = [
            " / ".join(f"{s['falls_by_push'][k]['falls']}/{s['falls_by_push'][k]['episodes']}" for s in steps)
            for k in sectors
        ]
        lines.append(f"| {label} | {after} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def kind_table(rows: list[tuple[str, dict[str, dict]]], kinds: tuple[str, ...], episodes: int) -> str:
    """The Markdown table of falls per kind alone: ``falls at 2 ms / falls at 1 ms`` of ``episodes``."""
    lines = [
        f"| gait (falls of {episodes}, 2 ms / 1 ms) | " + " | ".join(f"`{k}`" for k in kinds) + " |",
        "|---|" + "---|" * len(kinds),
    ]
    for label, by_kind in rows:
        cells = []
        for kind in kinds:
            by_step = {s["timestep"]: s for s in by_kind[kind]["summaries"]}
            cells.append(" / ".join(str(by_step[h]["falls"] + by_step[h]["failures"]) for h in (0.002, 0.001)))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.rsplit("\n\n", 1)[-1])
    parser.add_argument("--records", default="walk-methods", metavar="DIR", help="folder of the records files")
    parser.add_argument(
        "--pattern",
        default="cma-b1000-s{seed}-free.sqlite",
        help="records file name, {seed} replaced (default: cma-b1000-s{seed}-free.sqlite)",
    )
    parser.add_argument("--seeds", default="0-9", help="search seeds: 0-9, or 0,2,5 (default: 0-9)")
    parser.add_argument("--episodes", type=int, default=100, help="held-out episodes per gait (default: 100)")
    parser.add_argument("--seed", type=int, default=0, help="validation seed (default: 0)")
    parser.add_argument("--perturb", default="default", help="perturbation preset or JSON (default: default)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    parser.add_argument("--no-reference", action="store_true", help="leave the reference gait out")
    parser.add_argument(
        "--each-kind",
        action="store_true",
        help="also run each kind of the perturbation alone, on the same seeds (a second table)",
    )
    parser.add_argument(
        "--gaits",
        nargs="+",
        type=Path,
        metavar="FILE.json",
        help="validate the gaits of these files (robust_search.py --gaits) instead of the records'",
    )
    parser.add_argument("--figure", default=None, metavar="FILE.png", help="draw speed against held-out fall share")
    parser.add_argument(
        "--with",
        dest="also",
        nargs="+",
        type=Path,
        default=[],
        metavar="FILE.json",
        help="add the gaits of earlier --json outputs to the figure",
    )
    parser.add_argument("--out", default=None, metavar="FILE.md", help="write the table here too")
    parser.add_argument("--json", default=None, metavar="FILE.json", help="write every report here")
    parser.add_argument(
        "--write-gaits",
        default=None,
        metavar="FILE.json",
        help="write the gaits validated (label -> params and reflex gains) here, an input of --gaits: the "
        "records' best gaits validated again anywhere, without the records",
    )
    args = parser.parse_args(argv)

    gaits: list[tuple[str, tuple[float, ...], dict[str, float]]] = []
    missing: list[str] = []
    if not args.no_reference:
        gaits.append(("reference", tuple(REFERENCE_GAIT), {"balance": 0.0}))
    for path in args.gaits or ():
        gaits.extend(gaits_file(path))
    for seed in _seeds(args.seeds) if not args.gaits else ():
        path = Path(args.records) / args.pattern.format(seed=seed)
        if not path.exists():
            missing.append(path.name)
            print(f"missing: {path}", file=sys.stderr)
            continue
        name, x, objective = best_gait(path)
        gaits.append((f"{name} (best, {objective:.2f} m left)", x, {"balance": 0.0}))
    if args.write_gaits:
        Path(args.write_gaits).parent.mkdir(parents=True, exist_ok=True)
        rows = {label: {"params": list(x), **gains} for label, x, gains in gaits if label != "reference"}
        Path(args.write_gaits).write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")
    perturbation = Perturbation.parse(args.perturb)
    reports: list[tuple[str, dict]] = []
    start = time.perf_counter()
    with make_executor(workers=args.workers) as executor:
        print(
            f"{len(gaits)} gaits x {args.episodes} held-out episodes x (2 ms + 1 ms), validation seed {args.seed}, "
            f"perturbation {perturbation!r}; {executor.description}",
            file=sys.stderr,
        )
        for label, x, gains in gaits:
            t0 = time.perf_counter()
            report: ValidationReport = validate(
                x, args.episodes, args.seed, perturbation, map_episodes=episode_map(executor), task=WalkTask(**gains)
            )
            data = report.to_dict()
            reports.append((label, data))
            coarse, fine = report.summaries
            print(
                f"{label}: 2 ms {coarse.falls + coarse.failures}/{coarse.episodes} fell, {coarse.speed.mean:.3f} m/s; "
                f"1 ms {fine.falls + fine.failures}/{fine.episodes} fell, {fine.speed.mean:.3f} m/s "
                f"({time.perf_counter() - t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
        kinds = tuple(k for k in perturbation.kinds if k != "timesteps")
        per_kind: list[tuple[str, dict[str, dict]]] = []
        for label, x, gains in gaits if args.each_kind else ():
            by_kind = {}
            for kind in kinds:
                alone = Perturbation(**{kind: getattr(perturbation, kind)})
                by_kind[kind] = validate(
                    x, args.episodes, args.seed, alone, map_episodes=episode_map(executor), task=WalkTask(**gains)
                ).to_dict()
            per_kind.append((label, by_kind))
            print(f"{label}: each kind alone done", file=sys.stderr, flush=True)
    elapsed = time.perf_counter() - start
    text = table(reports, missing)
    pushes = push_table(reports)
    if pushes:
        text += (
            "\n\nFalls by the push's direction relative to the robot when the push began (front, left, back, "
            "right: 90° each):\n\n" + pushes
        )
    if per_kind:
        text += "\n\n" + kind_table(per_kind, kinds, args.episodes)
    print(text)
    print(f"\n{len(gaits)} gaits in {elapsed / 60:.1f} min", file=sys.stderr)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text + "\n", encoding="utf-8")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "command": " ".join(sys.argv),
            "seconds": elapsed,
            "missing": missing,
            "gaits": [{"label": label, **data} for label, data in reports],
            "each_kind": [{"label": label, "kinds": by_kind} for label, by_kind in per_kind],
        }
        Path(args.json).write_text(json.dumps(payload, indent=1) + "\n", encoding="utf-8")
    if args.figure:
        earlier: list[tuple[str, dict]] = []
        labels = {label for label, _ in reports}
        for path in args.also:
            for row in json.loads(path.read_text(encoding="utf-8"))["gaits"]:
                if row["label"] not in labels:  # a gait of this run is drawn from this run's report
                    earlier.append((row["label"], row))
        figure(earlier + reports, args.figure)
        print(f"figure: {args.figure}", file=sys.stderr)


if __name__ == "__main__":
    main()
