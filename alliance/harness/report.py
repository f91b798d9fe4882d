"""The report of the paper's experiments: figures 1, 3 and 4, table 2, a summary per arm, and the claims tested.

:func:`write_report` reads the experiments of a records file (see :mod:`alliance.harness.experiments`) and
writes ``report.md`` with its figures (PNG and SVG) into a folder. The same records give the same report,
byte for byte, apart from its ``Date:`` line: every number comes from the records or from deterministic
re-simulations, the bootstrap has a fixed seed, and the figures are written without dates or random ids.
Each experiment's wall time is read from its records' write times: the gaps between consecutive records of
at most :data:`PAUSE_S` are summed, and a longer gap counts as a stop (an experiment run in parts).

Definitions (stated again in the report, before the numbers). For an experiment, ``d*`` is the best final
distance any run of any arm reached (feasible, for the constrained one), and for each run ``d`` is the
distance of its best (feasible) gait; a run that found no feasible gait counts as the robot staying at
the start (the initial distance, 21.63 m).

- A run reaches a **good** gait if ``d <= d* + 2 m`` (within 0.1 m/s of the best speed any run reached).
- A run gets **close** at the first episode after which its best so far is ``<= d* + 1 m``.
- Arms are compared by a two-sided Mann–Whitney U test (``scipy.stats.mannwhitneyu``) of their runs'
  ``d``, with the Vargha–Delaney effect size ``A = P(X < Y) + P(X = Y) / 2`` (the probability that a run
  of the first arm ends nearer), and Holm's correction over each family of tests; medians have 95%
  percentile bootstrap intervals (``scipy.stats.bootstrap``, 2,000 resamples, seed 0).

The claims (the paper's sections 5 and 6), each given a verdict *holds*, *does not hold* or
*inconclusive* by these rules (α = 0.05, ``p`` Holm-adjusted over the claims' three tests; every verdict is
*inconclusive* with fewer than 3 runs in a group it compares):

(a) every AA run reaches a good gait and half of them get close within 500 episodes: holds if both
    are true, does not hold otherwise; inconclusive with fewer than 3 AA runs.
(b) the GA is less reliable than the AA (unconstrained): holds if ``p < α`` and ``A(AA, GA) > 0.5``;
    does not hold if ``p < α`` and ``A < 0.5``, or if the GA reaches a good gait in as many of its runs
    as the AA and ``A <= 0.5``; inconclusive otherwise.
(c) with the energy budget the gap widens: the gap is ``median d(GA) − median d(AA)`` in each
    experiment; holds if the 95% bootstrap interval of ``gap(constrained) − gap(unconstrained)`` lies
    above 0, does not hold if it lies below 0, inconclusive otherwise (the Mann–Whitney test of AA
    against GA in the constrained experiment is reported beside it).
(d) constrained gaits prefer lower frequencies: the periods of every run's best gait (all arms),
    constrained against unconstrained; holds if ``p < α`` and ``A > 0.5`` (constrained periods longer),
    does not hold if ``p < α`` and ``A < 0.5``, inconclusive otherwise.
"""

from __future__ import annotations

import contextlib
import datetime
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from alliance.errors import ConfigError
from alliance.harness.evaluator import COPY_PREFIX
from alliance.harness.experiments import (
    Experiment,
    best_record,
    experiment_record_name,
    load_experiment,
    stored_experiments,
)
from alliance.harness.storage import FINISHED, Record, Storage

__all__ = [
    "ALPHA",
    "CLOSE_MARGIN",
    "GOOD_MARGIN",
    "PAPER_TABLE2",
    "REPORT_FILES",
    "ArmRuns",
    "Claim",
    "ExperimentData",
    "ReportFiles",
    "RunData",
    "claims",
    "holm",
    "load_experiment_data",
    "vargha_delaney",
    "write_report",
]

CLOSE_MARGIN = 1.0  # m over the best final distance any run reached: "close"
GOOD_MARGIN = 2.0  # m over it (0.1 m/s over 20 s): "good"
EARLY = 500  # episodes: "half of them get close within 500 evaluations"
ALPHA = 0.05
MIN_RUNS = 3  # runs per group below which a verdict is "inconclusive"
RECHECK_TIMESTEP = 0.001  # s, the physics step the best gaits are simulated again at
N_BOOTSTRAP = 2000
#: The paper's table 2: average speeds, m/s (measured in another simulator, mostly on straight walks).
PAPER_TABLE2 = (
    ("the paper's AA (Proposed Approach)", 0.93),
    ("Shafii et al", 0.77),
    ("BoldHearts", 0.68),
    ("Wright Eagle", 0.67),
    ("SEU", 1.20),
    ("Bats", 0.43),
)


# -- the data ----------------------------------------------------------------------------------------


@dataclass
class RunData:
    """One run, read from the records."""

    name: str
    arm: str
    seed: int
    status: str
    budget: int
    objectives: np.ndarray  # per episode; inf when failed
    feasible: np.ndarray  # per episode
    curve: np.ndarray  # best feasible distance so far after each episode (the initial distance before any)
    best: Record | None
    records: list[Record] = field(repr=False, default_factory=list)
    recheck: Any = None  # the best gait's WalkOutcome at 1 ms

    @property
    def final(self) -> float:
        return float(self.curve[-1]) if len(self.curve) else math.nan

    @property
    def period(self) -> float:
        return float(self.best.point_array[0]) if self.best is not None else math.nan

    def info(self, key: str, default: Any = math.nan) -> Any:
        return self.best.info.get(key, default) if self.best is not None else default


@dataclass
class ArmRuns:
    name: str
    method: str
    options: dict
    runs: list[RunData]

    def finals(self) -> np.ndarray:
        return np.array([r.final for r in self.runs if len(r.curve)], dtype=float)


@dataclass
class ExperimentData:
    """An experiment's settings and runs, and what is missing from the records."""

    experiment: Experiment
    limit: float | None
    choice: dict | None
    status: str
    arms: list[ArmRuns]
    missing: list[str]
    initial_distance: float

    @property
    def name(self) -> str:
        return self.experiment.name

    def all_runs(self) -> list[RunData]:
        return [r for a in self.arms for r in a.runs]

    def arm(self, name: str) -> ArmRuns | None:
        return next((a for a in self.arms if a.name == name), None)

    def best_final(self) -> float:
        finals = [r.final for r in self.all_runs() if len(r.curve)]
        return min(finals) if finals else math.nan


def load_experiment_data(storage: Storage, name: str) -> ExperimentData | None:
    """The experiment ``name`` from the records (None if it is not there)."""
    info = storage.get_run(experiment_record_name(name))
    if info is None:
        return None
    experiment = load_experiment(info)
    limit = info.settings.get("energy_limit")
    limits = () if limit is None else (float(limit),)
    initial = experiment.task().initial_distance
    arms: list[ArmRuns] = []
    missing: list[str] = []
    for arm in experiment.arms:
        runs = []
        for seed in experiment.seeds:
            run_name = experiment.run_name(arm, seed)
            run = storage.get_run(run_name)
            if run is None:
                missing.append(f"{run_name} (not started)")
                continue
            records = storage.evaluations(run_name)
            if run.status != FINISHED:
                missing.append(f"{run_name} ({len(records)}/{experiment.budget} episodes)")
            objectives = np.array([r.objective if not r.failed else math.inf for r in records], dtype=float)
            feasible = np.array(
                [not r.failed and all(u <= L for u, L in zip(r.resources, limits)) for r in records], dtype=bool
            )
            curve = np.minimum.accumulate(np.where(feasible, objectives, initial)) if len(records) else np.zeros(0)
            curve = np.minimum(curve, initial) if len(records) else curve
            runs.append(
                RunData(
                    run_name,
                    arm.name,
                    seed,
                    run.status,
                    experiment.budget,
                    objectives,
                    feasible,
                    curve,
                    best_record(records, limits),
                    records,
                )
            )
        arms.append(ArmRuns(arm.name, arm.method, dict(arm.options), runs))
    choice = (info.result or {}).get("energy_limit_choice")
    return ExperimentData(
        experiment, None if limit is None else float(limit), choice, info.status, arms, missing, initial
    )


# -- statistics --------------------------------------------------------------------------------------


def vargha_delaney(x: ArrayLike, y: ArrayLike) -> float:
    """``A = P(X < Y) + P(X = Y) / 2``: the probability that a value of ``x`` is smaller (nearer).

    Example:
        >>> vargha_delaney([1, 2], [3, 4]), vargha_delaney([1, 2], [1, 2])
        (1.0, 0.5)
    """
    xs, ys = np.asarray(x, float), np.asarray(y, float)
    if not len(xs) or not len(ys):
        return math.nan
    less = (xs[:, None] < ys[None, :]).sum()
    ties = (xs[:, None] == ys[None, :]).sum()
    return float((less + 0.5 * ties) / (len(xs) * len(ys)))


def mann_whitney(x: ArrayLike, y: ArrayLike) -> float:
    """Two-sided Mann–Whitney U test's p-value (NaN with fewer than 2 values on a side or all equal)."""
    from scipy.stats import mannwhitneyu

    xs, ys = np.asarray(x, float), np.asarray(y, float)
    if len(xs) < 2 or len(ys) < 2 or np.all(np.concatenate([xs, ys]) == xs[0]):
        return math.nan
    return float(mannwhitneyu(xs, ys, alternative="two-sided").pvalue)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values (NaN stays NaN and is not counted).

    Example:
        >>> [round(p, 3) for p in holm([0.01, 0.04, 0.03])]
        [0.03, 0.06, 0.06]
    """
    p = np.asarray(pvalues, float)
    out = np.full(len(p), math.nan)
    valid = np.flatnonzero(~np.isnan(p))
    m = len(valid)
    running = 0.0
    for rank, i in enumerate(valid[np.argsort(p[valid], kind="stable")]):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return out.tolist()


def _bootstrap(data: Sequence[ArrayLike], statistic: Callable[..., float]) -> tuple[float, float]:
    """95% percentile bootstrap interval, seed 0 (NaN when a sample has fewer than 2 values)."""
    from scipy.stats import bootstrap

    samples = tuple(np.asarray(d, float) for d in data)
    if any(len(s) < 2 for s in samples):
        return math.nan, math.nan
    if all(np.all(s == s[0]) for s in samples):
        value = statistic(*samples)
        return value, value
    kwargs: dict[str, Any] = dict(confidence_level=0.95, n_resamples=N_BOOTSTRAP, method="percentile", vectorized=False)
    try:
        res = bootstrap(samples, statistic, rng=np.random.default_rng(0), **kwargs)
    except TypeError:  # scipy < 1.15 names it random_state
        res = bootstrap(samples, statistic, random_state=np.random.default_rng(0), **kwargs)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def median_ci(values: ArrayLike) -> tuple[float, float]:
    return _bootstrap([values], lambda s: float(np.median(s)))


@dataclass(frozen=True)
class Claim:
    """A claim of the paper with its verdict, the rule applied and the numbers it read."""

    key: str
    text: str
    verdict: str  # "holds", "does not hold" or "inconclusive"
    rule: str
    numbers: str


def _close_at(run: RunData, target: float) -> int | None:
    hits = np.flatnonzero(run.curve <= target + CLOSE_MARGIN + 1e-12)
    return int(hits[0]) + 1 if len(hits) else None


def claims(
    free: ExperimentData | None, bound: ExperimentData | None, aa: str = "alliance", ga: str = "ga"
) -> list[Claim]:
    """The verdicts on the paper's claims (a)-(d) (rules in the module docstring)."""
    a_free = free.arm(aa) if free else None
    g_free = free.arm(ga) if free else None
    a_bound = bound.arm(aa) if bound else None
    g_bound = bound.arm(ga) if bound else None
    # The three tests of the family, Holm-adjusted together.
    raw: dict[str, float] = {}
    if a_free and g_free:
        raw["b"] = mann_whitney(a_free.finals(), g_free.finals())
    if a_bound and g_bound:
        raw["c"] = mann_whitney(a_bound.finals(), g_bound.finals())
    periods_free = [r.period for r in free.all_runs() if r.best is not None] if free else []
    periods_bound = [r.period for r in bound.all_runs() if r.best is not None] if bound else []
    if free and bound:
        raw["d"] = mann_whitney(periods_bound, periods_free)
    tests = _Tests(raw)
    return [
        _claim_a(free, a_free),
        _claim_b(free, a_free, g_free, tests),
        _claim_c(a_free, g_free, a_bound, g_bound, tests),
        _claim_d(periods_free, periods_bound, tests),
    ]


class _Tests:
    """The p-values of the family of tests (claims b, c, d): raw, and Holm-adjusted together."""

    def __init__(self, raw: dict[str, float]) -> None:
        self.raw = raw
        keys = list(raw)
        self.adjusted = dict(zip(keys, holm([raw[k] for k in keys])))

    def fmt_p(self, key: str) -> str:
        """The p-value of the test of claim ``key``, raw and adjusted, for the claim's numbers."""
        raw, adjusted = self.raw.get(key, math.nan), self.adjusted.get(key, math.nan)
        return f"p = {_num(raw, 3)} (Holm-adjusted {_num(adjusted, 3)})"


def _claim_a(free: ExperimentData | None, a_free: ArmRuns | None) -> Claim:
    """Claim (a): every AA run reaches a good gait, and half of them get close early."""
    text = "every AA run reaches a good gait, and half of them get close within 500 episodes"
    rule = (
        f"holds if every AA run ends within {GOOD_MARGIN:g} m of d* and at least half get within "
        f"{CLOSE_MARGIN:g} m of d* by episode {EARLY}; inconclusive with fewer than 3 AA runs"
    )
    if free is None or not a_free or not a_free.runs:
        return Claim("a", text, "inconclusive", rule, "no AA runs in the unconstrained experiment")
    best = free.best_final()
    finals = a_free.finals()
    good = int(np.sum(finals <= best + GOOD_MARGIN + 1e-12))
    early = sum(1 for r in a_free.runs if (c := _close_at(r, best)) is not None and c <= EARLY)
    n = len(a_free.runs)
    if n < MIN_RUNS:
        verdict = "inconclusive"
    else:
        verdict = "holds" if good == n and 2 * early >= n else "does not hold"
    return Claim(
        "a",
        text,
        verdict,
        rule,
        f"d* = {_num(best)} m; {good} of {n} AA runs good; {early} of {n} close by episode {EARLY}",
    )


def _claim_b(free: ExperimentData | None, a_free: ArmRuns | None, g_free: ArmRuns | None, tests: _Tests) -> Claim:
    """Claim (b): the GA is less reliable than the AA (the unconstrained experiment's final distances)."""
    text = "the GA is less reliable than the AA"
    rule = (
        "two-sided Mann–Whitney U of the runs' final distances, AA against GA; holds if p < 0.05 and "
        "A(AA nearer) > 0.5; does not hold if p < 0.05 and A < 0.5, or if the GA has as many good runs as "
        "the AA and A <= 0.5; inconclusive otherwise"
    )
    if free is None or not (a_free and g_free and a_free.runs and g_free.runs):
        return Claim("b", text, "inconclusive", rule, "the unconstrained experiment lacks the AA or the GA")
    best = free.best_final()
    fa, fg = a_free.finals(), g_free.finals()
    A = vargha_delaney(fa, fg)
    share_a = float(np.mean(fa <= best + GOOD_MARGIN + 1e-12))
    share_g = float(np.mean(fg <= best + GOOD_MARGIN + 1e-12))
    p = tests.adjusted.get("b", math.nan)
    if min(len(fa), len(fg)) < MIN_RUNS:
        verdict = "inconclusive"
    elif p < ALPHA and A > 0.5:
        verdict = "holds"
    elif (p < ALPHA and A < 0.5) or (share_g >= share_a and A <= 0.5):
        verdict = "does not hold"
    else:
        verdict = "inconclusive"
    return Claim(
        "b",
        text,
        verdict,
        rule,
        f"median final distance AA {_num(np.median(fa))} m, GA {_num(np.median(fg))} m; "
        f"A = {_num(A)}; {tests.fmt_p('b')}; good runs AA {share_a:.0%}, GA {share_g:.0%}",
    )


def _claim_c(
    a_free: ArmRuns | None, g_free: ArmRuns | None, a_bound: ArmRuns | None, g_bound: ArmRuns | None, tests: _Tests
) -> Claim:
    """Claim (c): the gap between the AA and the GA widens with the energy budget."""
    text = "with the energy budget the gap between the AA and the GA widens"
    rule = (
        "gap = median final distance of the GA − that of the AA, in each experiment; holds if the 95% "
        "bootstrap interval of gap(constrained) − gap(unconstrained) lies above 0, does not hold if it lies "
        "below 0, inconclusive otherwise"
    )
    arms = (a_free, g_free, a_bound, g_bound)
    if not all(arm and arm.runs for arm in arms):
        return Claim("c", text, "inconclusive", rule, "both experiments with the AA and the GA are needed")
    samples = [arm.finals() for arm in arms if arm is not None]

    def widening(au: Any, gu: Any, ac: Any, gc: Any) -> float:
        return float((np.median(gc) - np.median(ac)) - (np.median(gu) - np.median(au)))

    delta = widening(*samples)
    low, high = _bootstrap(samples, widening)
    verdict = "holds" if low > 0 else "does not hold" if high < 0 else "inconclusive"
    if min(len(x) for x in samples) < MIN_RUNS:
        verdict = "inconclusive"
    gap_u = float(np.median(samples[1]) - np.median(samples[0]))
    gap_c = float(np.median(samples[3]) - np.median(samples[2]))
    return Claim(
        "c",
        text,
        verdict,
        rule,
        f"gap unconstrained {_num(gap_u)} m, constrained {_num(gap_c)} m; difference {_num(delta)} m, "
        f"95% CI [{_num(low)}, {_num(high)}]; constrained AA against GA: "
        f"A = {_num(vargha_delaney(samples[2], samples[3]))}, {tests.fmt_p('c')}",
    )


def _claim_d(periods_free: list[float], periods_bound: list[float], tests: _Tests) -> Claim:
    """Claim (d): constrained gaits prefer lower frequencies (the periods of every run's best gait)."""
    text = "constrained gaits prefer lower frequencies (longer periods)"
    rule = (
        "two-sided Mann–Whitney U of the period of every run's best gait, constrained against unconstrained; "
        "holds if p < 0.05 and A(constrained longer) > 0.5, does not hold if p < 0.05 and A < 0.5, "
        "inconclusive otherwise"
    )
    if not (periods_free and periods_bound):
        return Claim("d", text, "inconclusive", rule, "both experiments are needed")
    A = 1.0 - vargha_delaney(periods_bound, periods_free)  # the probability that a constrained period is longer
    p = tests.adjusted.get("d", math.nan)
    verdict = "holds" if p < ALPHA and A > 0.5 else "does not hold" if p < ALPHA and A < 0.5 else "inconclusive"
    if min(len(periods_free), len(periods_bound)) < MIN_RUNS:
        verdict = "inconclusive"
    return Claim(
        "d",
        text,
        verdict,
        rule,
        f"median period unconstrained {_num(np.median(periods_free), 3)} s "
        f"({len(periods_free)} runs), constrained {_num(np.median(periods_bound), 3)} s "
        f"({len(periods_bound)} runs); A = {_num(A)}; {tests.fmt_p('d')}",
    )


# -- formatting --------------------------------------------------------------------------------------


def _num(value: Any, digits: int = 2) -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return "–"
    if math.isnan(v):
        return "–"
    if math.isinf(v):
        return "∞" if v > 0 else "−∞"
    text = f"{v:.{digits}f}"
    return "0." + "0" * digits if text in (f"-0.{'0' * digits}",) else text


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


# -- figures -----------------------------------------------------------------------------------------


@contextlib.contextmanager
def _deterministic_figures() -> Any:
    """Figures without dates or random ids (SVG ids are salted, dates taken from SOURCE_DATE_EPOCH)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    previous = os.environ.get("SOURCE_DATE_EPOCH")
    os.environ["SOURCE_DATE_EPOCH"] = "0"
    try:
        with matplotlib.rc_context({"svg.hashsalt": "alliance-report", "svg.fonttype": "path", "path.simplify": True}):
            yield
    finally:
        if previous is None:
            os.environ.pop("SOURCE_DATE_EPOCH", None)
        else:
            os.environ["SOURCE_DATE_EPOCH"] = previous


def _save(fig: Any, folder: Path, stem: str, written: list[str]) -> None:
    import matplotlib.pyplot as plt

    for ext in ("png", "svg"):
        path = folder / f"{stem}.{ext}"
        fig.savefig(path, dpi=110, metadata={"Date": None} if ext == "svg" else None)
        written.append(path.name)
    plt.close(fig)


_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#7f7f7f", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22")


def _colors(arms: Sequence[str]) -> dict[str, str]:
    return {a: _COLORS[i % len(_COLORS)] for i, a in enumerate(arms)}


def _figure1(data: ExperimentData, folder: Path, stem: str, written: list[str]) -> dict[str, Any]:
    """Each arm's best gait on the field (the render module's figure 1); returns the outcomes."""
    from alliance.walk.render import plot_trajectory

    task = data.experiment.task()
    colors = _colors([a.name for a in data.arms])
    outcomes = []
    for arm in data.arms:
        runs = [(r, r.best) for r in arm.runs if r.best is not None]
        if not runs:
            continue
        run, best = min(runs, key=lambda pair: (pair[0].final, pair[0].seed))
        outcomes.append((f"{arm.name} (seed {run.seed})", task.run(best.point_array), colors[arm.name]))
    if not outcomes:
        return {}
    main_label, main, main_color = min(outcomes, key=lambda o: o[1].distance)
    title = f"{data.name}: each arm's best gait (thick: the nearest to B)" + (
        f" (limit {data.limit:g} J)" if data.limit else ""
    )
    others = [(lab, o, c) for lab, o, c in outcomes if lab != main_label]
    for ext in ("png", "svg"):
        plot_trajectory(
            task,
            main,
            folder / f"{stem}.{ext}",
            title=title,
            label=main_label,
            color=main_color,
            others=[(lab, o) for lab, o, _ in others],
            other_colors=[c for _, _, c in others],
        )
        written.append(f"{stem}.{ext}")
    return {lab: o for lab, o, _ in outcomes}


def _curves(data: ExperimentData, folder: Path, stem: str, written: list[str]) -> None:
    import matplotlib.pyplot as plt

    colors = _colors([a.name for a in data.arms])
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for arm in data.arms:
        curves = [r.curve for r in arm.runs if len(r.curve)]
        if not curves:
            continue
        for c in curves:
            ax.plot(np.arange(1, len(c) + 1), c, color=colors[arm.name], lw=0.6, alpha=0.35)
        n = min(len(c) for c in curves)
        stack = np.vstack([c[:n] for c in curves])
        q25, med, q75 = np.percentile(stack, [25, 50, 75], axis=0)
        x = np.arange(1, n + 1)
        ax.fill_between(x, q25, q75, color=colors[arm.name], alpha=0.18, lw=0)
        ax.plot(x, med, color=colors[arm.name], lw=2.2, label=f"{arm.name} (median of {len(curves)})")
    ax.set_xlabel("cumulative episodes")
    ax.set_ylabel("best " + ("feasible " if data.limit else "") + "distance to B so far (m)")
    ax.set_title(f"{data.name}: best so far, every run (thin), median and interquartile band (thick)")
    ax.title.set_fontsize(9)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, folder, stem, written)


def _energy_speed(data: ExperimentData, folder: Path, stem: str, written: list[str]) -> None:
    import matplotlib.pyplot as plt

    colors = _colors([a.name for a in data.arms])
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for arm in data.arms:
        speeds, energies = [], []
        for r in arm.runs:
            for rec in r.records:
                info = rec.info or {}
                if not rec.failed and not info.get("fell", True) and "speed" in info:
                    speeds.append(info["speed"])
                    energies.append(info["energy"])
        ax.scatter(
            speeds, energies, s=4, color=colors[arm.name], alpha=0.25, lw=0, rasterized=True, label=f"{arm.name}"
        )
        bests = [(r.info("speed"), r.info("energy")) for r in arm.runs if r.best is not None]
        if bests:
            bx, by = zip(*bests)
            ax.scatter(bx, by, s=40, color=colors[arm.name], edgecolor="black", lw=0.8, zorder=3)
    if data.limit:
        ax.axhline(data.limit, color="black", ls="--", lw=1, label=f"energy limit {data.limit:g} J")
    ax.set_xlabel("average speed (m/s)")
    ax.set_ylabel("energy of the episode (J)")
    ax.set_title(f"{data.name}: every gait that did not fall; each run's best outlined", fontsize=9)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, markerscale=2)
    fig.tight_layout()
    _save(fig, folder, stem, written)


def _periods(
    free: ExperimentData | None, bound: ExperimentData | None, folder: Path, stem: str, written: list[str]
) -> None:
    import matplotlib.pyplot as plt

    names: list[str] = []
    for data in (free, bound):
        for arm in data.arms if data else ():
            if arm.name not in names:
                names.append(arm.name)
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for offset, data, marker, label in ((-0.15, free, "o", "unconstrained"), (0.15, bound, "s", "constrained")):
        if data is None:
            continue
        xs, ys = [], []
        for i, name in enumerate(names):
            named = data.arm(name)
            for j, r in enumerate(named.runs if named else ()):
                if r.best is not None:
                    xs.append(i + offset + 0.02 * ((j % 5) - 2))
                    ys.append(r.period)
        ax.scatter(xs, ys, marker=marker, s=28, label=label, alpha=0.8)
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel("gait period of the run's best gait (s)")
    ax.set_title("gait period of each run's best gait, unconstrained against constrained", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, folder, stem, written)


# -- the report --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote, and what was missing from the records."""

    markdown: Path
    figures: tuple[str, ...]
    missing: tuple[str, ...]


def _recheck(data: ExperimentData) -> None:
    from alliance.walk import WalkTask

    task = WalkTask(duration=data.experiment.duration, timestep=RECHECK_TIMESTEP)
    for run in data.all_runs():
        if run.best is not None:
            run.recheck = task.run(run.best.point_array)


def _summary(data: ExperimentData) -> list[str]:
    best = data.best_final()
    rows = []
    for arm in data.arms:
        finals = arm.finals()
        if not len(finals):
            rows.append([arm.name] + ["–"] * 12)
            continue
        q25, med, q75 = np.percentile(finals, [25, 50, 75])
        low, high = median_ci(finals)
        speeds = [r.info("speed") for r in arm.runs if r.best is not None]
        energies = [r.info("energy") for r in arm.runs if r.best is not None]
        episodes = sum(len(r.records) for r in arm.runs)
        feasible = sum(int(r.feasible.sum()) for r in arm.runs)
        fell = sum(1 for r in arm.runs if r.best is not None and r.info("fell", False))
        n_best = sum(1 for r in arm.runs if r.best is not None)
        close = [_close_at(r, best) for r in arm.runs]
        reached = [c for c in close if c is not None]
        simulated = [rec for r in arm.runs for rec in r.records if not rec.worker.startswith(COPY_PREFIX)]
        seconds = sum(rec.seconds for rec in simulated)  # a copied episode (worker "copy of I") took no time
        rechecked = [r.recheck for r in arm.runs if r.recheck is not None]
        walks = sum(1 for o in rechecked if not o.fell)
        recheck = (
            f"{walks}/{len(rechecked)} walk, median {_num(np.median([o.distance for o in rechecked]))} m"
            if rechecked
            else "–"
        )
        rows.append(
            [
                arm.name,
                f"{len(finals)}",
                f"{_num(med)} [{_num(low)}, {_num(high)}]",
                f"{_num(q25)}–{_num(q75)}",
                _num(finals.min()),
                _num(finals.max()),
                _num(np.median(speeds), 3) if speeds else "–",
                _num(np.median(energies), 1) if energies else "–",
                f"{feasible / episodes:.0%}" if episodes else "–",
                f"{fell}/{n_best}",
                (
                    f"{_num(np.median(reached), 0)} ({len(reached)}/{len(close)} runs)"
                    if reached
                    else f"never (0/{len(close)})"
                ),
                _num(len(simulated) / seconds, 1) if seconds > 0 else "–",
                recheck,
            ]
        )
    header = [
        "arm",
        "runs",
        "final distance, median [95% CI] (m)",
        "IQR (m)",
        "best (m)",
        "worst (m)",
        "speed, median (m/s)",
        "energy, median (J)",
        "feasible episodes",
        "best gaits that fall",
        f"episodes to within {CLOSE_MARGIN:g} m of d*, median",
        "episodes simulated per worker-second",
        "best gait at a 1 ms step",
    ]
    return _table(header, rows)


def _comparisons(data: ExperimentData, reference: str = "alliance") -> list[str]:
    ref = data.arm(reference)
    if ref is None or not ref.runs:
        return [f"(no {reference} arm to compare with)"]
    others = [a for a in data.arms if a.name != reference and a.runs]
    raw = [mann_whitney(ref.finals(), a.finals()) for a in others]
    adjusted = holm(raw)
    rows = [
        [f"{reference} vs {a.name}", _num(vargha_delaney(ref.finals(), a.finals())), _num(p, 4), _num(q, 4)]
        for a, p, q in zip(others, raw, adjusted)
    ]
    return _table(["comparison", f"A ({reference} nearer)", "p (Mann–Whitney U, two-sided)", "p (Holm)"], rows)


def _runs_table(data: ExperimentData) -> list[str]:
    rows = []
    for r in data.all_runs():
        o = r.recheck
        rows.append(
            [
                r.name,
                f"{len(r.records)}/{r.budget}",
                _num(r.final),
                _num(r.info("speed"), 3),
                _num(r.info("energy"), 1),
                "yes" if r.info("fell", False) else "no",
                _num(r.period, 3),
                "–" if o is None else _num(o.distance),
                "–" if o is None else ("yes" if o.fell else "no"),
            ]
        )
    return _table(
        [
            "run",
            "episodes",
            "final distance (m)",
            "speed (m/s)",
            "energy (J)",
            "best gait falls",
            "period (s)",
            "at 1 ms: distance (m)",
            "at 1 ms: falls",
        ],
        rows,
    )


#: A gap between two records longer than this (s) is a stop of the experiment, not running time.
PAUSE_S = 300.0


def running_time(written: Sequence[float], pause: float = PAUSE_S) -> tuple[float, float, int]:
    """The wall time an experiment ran, from its records' write times (Unix s).

    Returns:
        ``(running, span, stops)``: the sum of the gaps between consecutive records that are at most
        ``pause`` long, the time from the first record to the last, and the number of longer gaps.
    """
    times = np.sort(np.asarray(written, dtype=float))
    gaps = np.diff(times)
    return (
        float(gaps[gaps <= pause].sum()),
        float(times[-1] - times[0]) if len(times) else 0.0,
        int((gaps > pause).sum()),
    )


def _duration(seconds: float) -> str:
    if seconds >= 3600:
        return f"{seconds / 3600:.1f} h"
    if seconds >= 60:
        return f"{seconds / 60:.1f} min"
    return f"{seconds:.0f} s"


def _settings(data: ExperimentData) -> list[str]:
    e = data.experiment
    lines = [
        f"### `{e.name}`",
        "",
        f"{e.description}.",
        "",
        f"- status: {data.status}; {len(e.arms)} arms × {len(e.seeds)} seeds ({', '.join(map(str, e.seeds))}), "
        f"{e.budget} episodes per run of {e.duration:g} s simulated",
        "- arms: " + "; ".join(f"`{a.name}` = {a.method}" + (f" {a.options}" if a.options else "") for a in data.arms),
    ]
    if data.limit is None:
        lines.append("- energy limit: none")
    elif data.choice:
        c = data.choice
        lines.append(
            f"- energy limit: **{data.limit:g} J**, chosen by the rule: {c['rule']}; it read the best gaits of "
            f"`{c['source']}` (median energy {_num(c['median_best_energy'], 1)} J over "
            f"{len(c['best_energies'])} runs) and the reference gait ({_num(c['reference_energy'], 1)} J); "
            f"it binds for {c['binds_for']}"
        )
    else:
        lines.append(f"- energy limit: **{data.limit:g} J** (given)")
    written = [rec.written for r in data.all_runs() for rec in r.records]
    if written:
        active, span, pauses = running_time(written)
        worker = sum(rec.seconds for r in data.all_runs() for rec in r.records)
        lines.append(
            f"- time: **{_duration(active)} of wall time while running** (its records were written over "
            f"{_duration(span)}, in {pauses + 1} part{'s' if pauses else ''}: gaps of more than "
            f"{PAUSE_S / 60:g} min between two records are counted as stops); the episodes took "
            f"{_duration(worker)} of worker time"
        )
    if data.missing:
        lines.append(
            f"- **unfinished**: {len(data.missing)} runs: "
            + ", ".join(data.missing[:10])
            + (" ..." if len(data.missing) > 10 else "")
        )
    return lines


def _table2(free: ExperimentData | None, bound: ExperimentData | None) -> list[str]:
    rows = []
    for data in (free, bound):
        if data is None:
            continue
        for arm in data.arms:
            speeds = [r.info("speed") for r in arm.runs if r.best is not None]
            if speeds:
                rows.append(
                    [
                        f"ours: {arm.name} ({'constrained' if data.limit else 'unconstrained'})",
                        _num(max(speeds)),
                        _num(np.median(speeds)),
                    ]
                )
    rows += [[f"paper: {team}", _num(speed), ""] for team, speed in PAPER_TABLE2]
    return _table(["gait", "speed of the best gait (m/s)", "median over runs (m/s)"], rows)


def write_report(
    storage: Storage,
    folder: str | os.PathLike[str],
    *,
    unconstrained: str = "paper-unconstrained",
    constrained: str = "paper-constrained",
    recheck: bool = True,
    source: str = "the records",
    warn: Callable[[str], None] = lambda message: None,
    date: str | None = None,
) -> ReportFiles:
    """Write ``report.md`` and its figures into ``folder``.

    Args:
        storage: The records.
        folder: Where to write (created if needed; the report's files in it are replaced).
        unconstrained: The unconstrained experiment's name in the records.
        constrained: The constrained experiment's name.
        recheck: Re-simulate every run's best gait at a 1 ms physics step (the summary's last column).
        source: How to name the records in the report (the file's name).
        warn: Called with a one-line message for each experiment that is missing or unfinished.
        date: The date line's text (default: now, UTC).

    Returns:
        The :class:`ReportFiles`.

    Raises:
        ConfigError: If neither experiment is in the records, or none of their runs recorded an episode
            (nothing is written).
    """
    free = load_experiment_data(storage, unconstrained)
    bound = load_experiment_data(storage, constrained)
    if free is None and bound is None:
        known = [info.name.split(":", 1)[1] for info in stored_experiments(storage)]
        raise ConfigError(
            f"{source} holds neither {unconstrained!r} nor {constrained!r} (experiments there: "
            f"{', '.join(known) or 'none'}); run `alliance experiment {unconstrained}` first, or name them with "
            "--unconstrained/--constrained"
        )
    present = [d for d in (free, bound) if d is not None]
    if not any(len(run.objectives) for data in present for run in data.all_runs()):
        names = " and ".join(repr(n) for n, d in ((unconstrained, free), (constrained, bound)) if d is not None)
        raise ConfigError(
            f"nothing to report: {names} in {source} {'has' if len(present) == 1 else 'have'} no recorded episode "
            f"(stopped before the first); run `alliance experiment {unconstrained if free else constrained}` again "
            "to resume it, then report"
        )
    missing = _missing_parts(((unconstrained, free), (constrained, bound)), source, warn)
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    if recheck:
        for data in present:
            _recheck(data)
    written = _draw_figures(free, bound, present, out)
    verdicts = claims(free, bound)
    when = date if date is not None else datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    md = _report_opening(source, when, present, missing) + _claims_section(verdicts)
    for data in present:
        md += _experiment_section(data, data is free, written, recheck)
    md += _closing_sections(free, bound)
    path = out / "report.md"
    path.write_text("\n".join(md))
    return ReportFiles(path, tuple(written), tuple(missing))


def _missing_parts(
    experiments: Sequence[tuple[str, ExperimentData | None]], source: str, warn: Callable[[str], None]
) -> list[str]:
    """What the records lack of each ``(name, data)``, one phrase each for the report; ``warn`` is told each too."""
    missing: list[str] = []
    for name, data in experiments:
        if data is None:
            missing.append(f"{name}: not in the records")
            warn(f"{name!r} is not in {source}: its parts of the report are left out")
        elif data.missing:
            missing.append(f"{name}: {len(data.missing)} runs unfinished")
            warn(
                f"{name!r} is unfinished in {source}: {len(data.missing)} runs missing or unfinished "
                f"(first: {data.missing[0]}); the report draws what exists"
            )
    return missing


#: Every file :func:`write_report` can write into its folder (which of them depends on the experiments present).
REPORT_FILES: tuple[str, ...] = (
    "report.md",
    *(
        f"{stem}.{ext}"
        for stem in (
            "figure1-unconstrained",
            "figure3-unconstrained",
            "energy-speed-unconstrained",
            "figure1-constrained",
            "figure4-constrained",
            "energy-speed-constrained",
            "gait-periods",
        )
        for ext in ("png", "svg")
    ),
)


def _draw_figures(
    free: ExperimentData | None, bound: ExperimentData | None, present: list[ExperimentData], out: Path
) -> list[str]:
    """Draw every figure of the report into ``out``; return the names of the files written, in order."""
    written: list[str] = []
    with _deterministic_figures():
        for data in present:
            tag = "unconstrained" if data is free else "constrained"
            number = 3 if data is free else 4
            _figure1(data, out, f"figure1-{tag}", written)
            _curves(data, out, f"figure{number}-{tag}", written)
            _energy_speed(data, out, f"energy-speed-{tag}", written)
        _periods(free, bound, out, "gait-periods", written)
    return written


def _report_opening(source: str, when: str, present: list[ExperimentData], missing: list[str]) -> list[str]:
    """The report's lines up to its claims: title, date, the experiments' settings, what is missing, definitions."""
    md: list[str] = [
        "# The paper's experiments, reproduced: report",
        "",
        f"Written by `alliance report` from `{Path(source).name}`. The same records give the same report, byte for "
        "byte, apart from the date line.",
        "",
        f"Date: {when}",
        "",
        "## Experiments",
        "",
    ]
    for data in present:
        md += [*_settings(data), ""]
    if missing:
        md += ["**Missing from the records:** " + "; ".join(missing) + ".", ""]
    md += [
        "## Definitions",
        "",
        "For an experiment, *d\\** is the best final distance to B any run of any arm reached (feasible, when there "
        "is an energy limit), and a run's *final distance* is that of its best (feasible) gait; a run without a "
        "feasible gait counts as staying at A (the initial distance).",
        "",
        f"- **good**: a run whose final distance is within {GOOD_MARGIN:g} m of d\\* (0.1 m/s of the best speed);",
        f"- **close**: a run is close from the first episode after which its best so far is within {CLOSE_MARGIN:g} m of d\\*;",
        "- arms are compared with a two-sided Mann–Whitney U test (scipy.stats) and the Vargha–Delaney A (the "
        "probability that a run of the first arm ends nearer; 0.5 is no difference), with Holm's correction over "
        "each family of tests; the intervals are 95% percentile bootstrap intervals (2,000 resamples, seed 0).",
        "",
    ]
    return md


def _claims_section(verdicts: list[Claim]) -> list[str]:
    """The report's lines on the paper's claims, one verdict each."""
    md = ["## The paper's claims", ""]
    for c in verdicts:
        md += [
            f"**({c.key}) {c.text}: {c.verdict.upper()}.**",
            "",
            f"- rule: {c.rule};",
            f"- numbers: {c.numbers}.",
            "",
        ]
    return md


def _experiment_section(data: ExperimentData, unconstrained: bool, written: list[str], recheck: bool) -> list[str]:
    """The report's lines on one experiment: its figures, summary, comparisons and runs."""
    tag = "unconstrained" if unconstrained else "constrained"
    number = 3 if unconstrained else 4
    md = [f"## `{data.name}`", ""]
    if f"figure1-{tag}.png" in written:
        md += ["Figure 1: each arm's best gait on the field, A → B.", "", f"![figure 1, {tag}](figure1-{tag}.png)", ""]
    md += [
        f"Figure {number}: best {'feasible ' if data.limit else ''}distance so far against cumulative episodes.",
        "",
        f"![figure {number}](figure{number}-{tag}.png)",
        "",
        "Energy against speed of every gait that did not fall.",
        "",
        f"![energy against speed](energy-speed-{tag}.png)",
        "",
        "Summary per arm:",
        "",
    ]
    md += [*_summary(data), ""]
    if not recheck:
        md += ["(the 1 ms re-simulation was skipped: `--no-recheck`)", ""]
    md += ["Comparisons with the paper's AA (final distances):", "", *_comparisons(data), ""]
    md += ["Every run:", "", *_runs_table(data), ""]
    return md


def _closing_sections(free: ExperimentData | None, bound: ExperimentData | None) -> list[str]:
    """The report's last lines: the gait periods, and Table 2 next to the paper's speeds."""
    md = ["## Gait periods", "", "![gait periods](gait-periods.png)", "", "## Table 2: speeds next to the paper's", ""]
    md += [*_table2(free, bound), ""]
    md += [
        "The paper's speeds were measured in the RoboCup 3D simulator (SimSpark), the teams' mostly on straight "
        "walks; ours are in MuJoCo with our NAO-scale model and motor model, on the paper's scenario (turn, then "
        "walk from A to B in 20 s): speed = (21.63 m − final distance) / 20 s.",
        "",
    ]
    return md
