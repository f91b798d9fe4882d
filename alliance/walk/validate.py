r"""Validation of a gait on held-out perturbed episodes: how often it falls, how fast it walks, at 2 ms and 1 ms.

:func:`validate` runs one gait on N perturbed episodes (:mod:`alliance.walk.perturb`) drawn from a seed
space that no training problem uses, each at every physics step asked for (by default 2 ms and 1 ms), plus
the unperturbed episode at each step, and summarizes them per physics step in a :class:`ValidationReport`.
It is what ``alliance validate`` prints.

**Held-out seeds.** Episode i (0-based) of validation seed S gets the perturbation seed ::

    seed_i = 2**62 + (w_i >> 2),    (w_0, ..., w_{N−1}) = SeedSequence([VALIDATION_TAG, S]).generate_state(N, uint64)

with :data:`VALIDATION_TAG` = ``0x56414C49`` (the bytes ``"VALI"``). Every held-out seed lies in
[2**62, 2**63) (:data:`HELD_OUT_BASE` and up), so a training problem whose episodes use seeds below 2**62
never meets one of them: the robust problems of :meth:`WalkTask.problem <alliance.walk.WalkTask.problem>`
draw theirs as S·2**16 + j with S < 2**46 (:func:`alliance.walk.robust.episode_seeds`). The words come from a hash of
(tag, S), so the episodes of two validation seeds are unrelated, and ``generate_state`` yields the same
first words whatever N: the first 10 episodes of a 100-episode validation are those of a 10-episode one.

**Physics steps.** The perturbation's ``timesteps`` kind is turned off; instead every held-out episode runs
once at each step of ``timesteps`` (default 2 ms, the task's, and 1 ms) with the same sample (start, joints,
ground, masses, motors, push: a sample does not depend on the step), so that the 1 ms column shows the same
perturbed episodes simulated more finely.

**Statistics**, per physics step, over the N perturbed episodes (z = 1.959964, the 97.5% normal quantile):

- *fall share* p̂ = k / N, where k counts the episodes that fell or failed (a simulator failure, such as a
  diverged simulation, is an episode that did not walk; the failures are also counted apart). Its 95%
  interval is Wilson's score interval::

      (p̂ + z²/2N ± z·sqrt(p̂(1 − p̂)/N + z²/4N²)) / (1 + z²/N)

  (``scipy.stats.binomtest(k, N).proportion_ci(method="wilson")``), which stays inside [0, 1] and is not
  empty at k = 0, unlike the normal approximation.
- *distance*, *speed* and *energy* over the n episodes that did not fail (fallen ones included, with the
  distance where they fell): the mean x̄ with Student's t interval ::

      x̄ ± t_{0.975, n−1} · s / sqrt(n),     s² = Σ (x_i − x̄)² / (n − 1)

  (undefined for n < 2), and the worst episode: the largest distance and energy, the lowest speed. With
  falls the distribution is skewed, so the t interval is approximate: from N = 100 episodes its coverage
  is close to 95% by the central limit theorem.
- *time of falls*: the median and the earliest fall time of the episodes that fell (``None`` when none did).
- *falls by push direction*: with pushes, each episode's push direction relative to the robot's heading when
  the push began (0° forward, 90° to the left), and per quarter (front |a| ≤ 45°, left, back |a| ≥ 135°,
  right) the falls among the episodes pushed that way; and how many falls came after the push began.

**Energy budget.** Given an energy limit J (joules per episode, the limit a gait was optimized within), each
summary also counts the episodes that spent more than J, gives the median energy, and counts as *outside the
budget* every episode that fell, failed or spent more than J, with its share and 95% Wilson interval: what
"does my gait keep walking within my budget?" asks of each episode.

**Walk angle.** Each summary gives the median walk angle of the episodes that did not fail (the mean angle
between where the robot walked and where it faced, per second, weighted by the distance:
:attr:`WalkOutcome.walk_angle <alliance.walk.WalkOutcome.walk_angle>`; 180° for one that walked less than
0.5 m in 20 s); given a limit (degrees, the one a gait was optimized within), it also counts the episodes whose walk
angle is over it.

**Where the episodes run.** Episode i is the point [i] of a one-variable :class:`~alliance.optim.Problem`;
by default the points are evaluated one after another in this process. ``map_episodes(problem, points,
on_result)`` runs them elsewhere: it returns the evaluations in the order of the points and calls
``on_result(index, point, evaluation)`` as each completes (the command line passes one that runs them on the
harness's executors, :func:`alliance.cli.executor.episode_map`). Each episode is deterministic, so the
report does not depend on where, or on how many workers, they ran.

Example:
    >>> from alliance.walk import REFERENCE_GAIT, WalkTask
    >>> report = validate(REFERENCE_GAIT, episodes=2, task=WalkTask(duration=1.0))
    >>> [(s.timestep, s.episodes, s.falls) for s in report.summaries]
    [(0.002, 2, 0), (0.001, 2, 0)]
    >>> report.summary(0.002).unperturbed.speed == WalkTask(duration=1.0).run(REFERENCE_GAIT).speed
    True
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from alliance.errors import ConfigError
from alliance.optim._checks import check_limit
from alliance.optim.problem import Evaluation, Problem
from alliance.walk.gait import PARAMETER_NAMES, check_params
from alliance.walk.outcome import check_max_walk_angle
from alliance.walk.perturb import (
    DEFAULT,
    PUSH_SECTORS,
    Perturbation,
    Push,
    seed_entropy,
)
from alliance.walk.robot import DEFAULT_TIMESTEP
from alliance.walk.task import PROBLEM_VERSION, REFLEXES, WalkTask

__all__ = [
    "DEFAULT_TIMESTEPS",
    "HELD_OUT_BASE",
    "MAX_HELD_OUT",
    "VALIDATION_TAG",
    "EpisodeResult",
    "Estimate",
    "MapEpisodes",
    "TimestepSummary",
    "ValidationReport",
    "check_timesteps",
    "held_out_seeds",
    "plot_validation",
    "serial_map",
    "validate",
]

#: The first seed of the held-out space [2**62, 2**63): training problems keep their seeds below it.
HELD_OUT_BASE = 2**62
#: Mixed into the held-out seeds (the bytes ``"VALI"``), so that they differ from any other use of S.
VALIDATION_TAG = int.from_bytes(b"VALI", "big")
#: The physics steps a gait is validated at, s: the task's 2 ms and the finer 1 ms.
DEFAULT_TIMESTEPS: tuple[float, ...] = (DEFAULT_TIMESTEP, 0.001)

_Z = 1.959963984540054  # the 97.5% quantile of the standard normal distribution


#: The most held-out episodes one validation runs (a million: days on one machine), checked before any is drawn.
MAX_HELD_OUT = 1_000_000


def _check_episodes(episodes: Any) -> int:
    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or not 1 <= episodes <= MAX_HELD_OUT:
        raise ConfigError(
            f"episodes must be a whole number in [1, {MAX_HELD_OUT:,}] (the number of held-out episodes), "
            f"got {episodes!r}"
        )
    return int(episodes)


def held_out_seeds(seed: int, episodes: int) -> tuple[int, ...]:
    """The perturbation seeds of the held-out episodes of validation seed ``seed`` (module docstring).

    Args:
        seed: The validation seed, an int >= 0.
        episodes: How many, at least 1.

    Returns:
        ``episodes`` ints in [:data:`HELD_OUT_BASE`, 2**63); a longer tuple starts with the shorter one.

    Raises:
        ConfigError: On a negative seed or fewer than one episode.

    Example:
        >>> seeds = held_out_seeds(0, 3)
        >>> all(HELD_OUT_BASE <= s < 2**63 for s in seeds), held_out_seeds(0, 2) == seeds[:2]
        (True, True)
    """
    if isinstance(seed, np.random.Generator) or seed is None:
        raise ConfigError(f"held_out_seeds needs the validation seed as an integer >= 0, got {seed!r}")
    seed = seed_entropy(seed)
    words = np.random.SeedSequence([VALIDATION_TAG, seed]).generate_state(_check_episodes(episodes), np.uint64)
    return tuple(HELD_OUT_BASE | (int(w) >> 2) for w in words)


@dataclass(frozen=True)
class EpisodeResult:
    """One episode of a validation.

    Attributes:
        timestep: Its physics step, s.
        seed: Its perturbation seed (held out), or ``None`` for the unperturbed episode.
        distance: Final distance to the target, m (NaN when it failed).
        speed: ``(initial distance − distance) / duration``, m/s, from the perturbed start (NaN when failed).
        energy: Motor energy, J (NaN when failed).
        fell: Whether the robot fell.
        fall_time: When it fell, s, or ``None``.
        error: Why the episode failed (a simulator failure, a worker that died twice), or ``None``.
        push_time: When the episode's push began, s; ``None`` without a push or when the robot fell before it.
        push_direction: The push's direction relative to the robot's heading when it began, degrees in
            (−180, 180]: 0 forward, 90 to the left (:meth:`Push.direction <alliance.walk.perturb.Push.direction>`);
            ``None`` as for ``push_time``.
        walk_direction: The way the torso moved relative to its heading over the episode, degrees in
            (−180, 180]: 0 forwards, 90 sideways to the left (:attr:`WalkOutcome.walk_direction
            <alliance.walk.WalkOutcome.walk_direction>`); it tells which push directions are along the
            gait's way. ``None`` when failed or when the torso did not move.
        walk_angle: The mean absolute angle between where the torso moved and where it faced, degrees in
            [0, 180] (:attr:`WalkOutcome.walk_angle <alliance.walk.WalkOutcome.walk_angle>`); ``None`` when failed.
        trajectory: Torso ``(x, y, heading)`` per control step, shape ``(n + 1, 3)`` (``None`` when failed).
    """

    timestep: float
    seed: int | None
    distance: float = math.nan
    speed: float = math.nan
    energy: float = math.nan
    fell: bool = False
    fall_time: float | None = None
    error: str | None = None
    push_time: float | None = None
    push_direction: float | None = None
    walk_direction: float | None = None
    walk_angle: float | None = None
    trajectory: np.ndarray | None = field(default=None, repr=False, compare=False)

    @property
    def failed(self) -> bool:
        """Whether the episode failed (no outcome)."""
        return self.error is not None

    @property
    def walked(self) -> bool:
        """Whether the episode ended on its feet: neither fell nor failed."""
        return not (self.fell or self.failed)

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-compatible data (without the trajectory; ``None`` for the values of a failure)."""
        if self.failed:
            return {"timestep": self.timestep, "seed": self.seed, "failed": True, "error": self.error}
        return {
            "timestep": self.timestep,
            "seed": self.seed,
            "distance": self.distance,
            "speed": self.speed,
            "energy": self.energy,
            "fell": self.fell,
            "fall_time": self.fall_time,
            "push_time": self.push_time,
            "push_direction": self.push_direction,
            "walk_direction": self.walk_direction,
            "walk_angle": self.walk_angle,
        }


@dataclass(frozen=True)
class Estimate:
    """A mean with its 95% t interval, and the worst value (see the module docstring).

    Attributes:
        mean: The sample mean (NaN for no values).
        low: Lower end of the 95% interval (NaN for fewer than 2 values).
        high: Upper end of the 95% interval (NaN for fewer than 2 values).
        worst: The worst value (the largest distance or energy, the lowest speed).
        n: Number of values.
    """

    mean: float
    low: float
    high: float
    worst: float
    n: int

    @classmethod
    def of(cls, values: Sequence[float], *, worst: Callable[[Any], Any]) -> Estimate:
        """The estimate of ``values``; ``worst`` is ``max`` or ``min``."""
        x = np.asarray(values, dtype=float)
        n = int(x.size)
        if n == 0:
            return cls(math.nan, math.nan, math.nan, math.nan, 0)
        mean = float(x.mean())
        low = high = math.nan
        if n >= 2:
            from scipy import (
                stats,  # imported here: `import alliance.walk` stays free of scipy
            )

            half = float(stats.t.ppf(0.975, n - 1)) * float(x.std(ddof=1)) / math.sqrt(n)
            low, high = mean - half, mean + half
        return cls(mean, low, high, float(worst(x)), n)

    def to_dict(self) -> dict[str, Any]:
        """As JSON-compatible data (``None`` for an undefined value)."""
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in dataclasses.asdict(self).items()}


def _wilson(k: int, n: int) -> tuple[float, float]:
    from scipy import stats

    interval = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return float(interval.low), float(interval.high)


@dataclass(frozen=True)
class TimestepSummary:
    """What the held-out episodes at one physics step gave (formulas in the module docstring).

    Attributes:
        timestep: The physics step, s.
        episodes: Number of perturbed episodes N.
        falls: Episodes that fell.
        failures: Episodes that failed (no outcome: a simulator failure).
        fall_share: ``(falls + failures) / N``: the share that did not walk to the end.
        fall_share_interval: Its 95% Wilson interval ``(low, high)``.
        distance: Final distance to the target, m, over the episodes that did not fail.
        speed: Speed, m/s, over the episodes that did not fail.
        energy: Energy, J, over the episodes that did not fail.
        fall_time_median: Median time of the falls, s (``None`` when none fell).
        fall_time_min: Earliest fall, s (``None`` when none fell).
        unperturbed: The unperturbed episode at this physics step.
        falls_after_push: Falls that came after the episode's push began.
        falls_by_push: For each quarter of the push's direction relative to the robot (:data:`PUSH_SECTORS
            <alliance.walk.perturb.PUSH_SECTORS>`: front, left, back, right), ``(falls, episodes)`` over the
            episodes whose push came; empty without pushes. It says which way a gait is weak.
        energy_median: Median energy, J, over the episodes that did not fail (NaN when all failed).
        energy_limit: The energy limit, J per episode, or ``None`` (no limit).
        over_energy_limit: Episodes (not failed) that spent more than the energy limit (0 without one).
        outside_budget: Episodes that fell, failed or spent more than the energy limit (without a limit: the
            falls and failures).
        outside_budget_share: ``outside_budget / N``.
        outside_budget_interval: Its 95% Wilson interval ``(low, high)``.
        walk_angle_median: Median walk angle, degrees, over the episodes that did not fail (NaN when all failed).
        max_walk_angle: The limit on the walk angle, degrees, or ``None`` (no limit).
        over_walk_angle: Episodes (not failed) whose walk angle is over the limit (0 without one).
    """

    timestep: float
    episodes: int
    falls: int
    failures: int
    fall_share: float
    fall_share_interval: tuple[float, float]
    distance: Estimate
    speed: Estimate
    energy: Estimate
    fall_time_median: float | None
    fall_time_min: float | None
    unperturbed: EpisodeResult
    falls_after_push: int = 0
    falls_by_push: Mapping[str, tuple[int, int]] = field(default_factory=dict)
    energy_median: float = math.nan
    energy_limit: float | None = None
    over_energy_limit: int = 0
    outside_budget: int = 0
    outside_budget_share: float = 0.0
    outside_budget_interval: tuple[float, float] = (0.0, 1.0)
    walk_angle_median: float = math.nan
    max_walk_angle: float | None = None
    over_walk_angle: int = 0

    @classmethod
    def of(
        cls,
        timestep: float,
        results: Sequence[EpisodeResult],
        unperturbed: EpisodeResult,
        energy_limit: float | None = None,
        max_walk_angle: float | None = None,
    ) -> TimestepSummary:
        """Summarize the perturbed ``results`` of one physics step (``energy_limit``: J per episode, or ``None``;
        ``max_walk_angle``: degrees, or ``None``)."""
        n = len(results)
        done = [r for r in results if not r.failed]
        falls = sum(r.fell for r in done)
        failures = n - len(done)
        fall_times = [r.fall_time for r in done if r.fell and r.fall_time is not None]
        pushed = [(r, r.push_direction) for r in done if r.push_direction is not None]
        by_push: dict[str, tuple[int, int]] = {}
        if pushed:
            for sector in PUSH_SECTORS:
                group = [r for r, direction in pushed if Push.sector(direction) == sector]
                by_push[sector] = (sum(r.fell for r in group), len(group))
        over = [r for r in done if energy_limit is not None and r.energy > energy_limit]
        outside = falls + failures + sum(not r.fell for r in over)
        angles = [r.walk_angle for r in done if r.walk_angle is not None]
        return cls(
            timestep=timestep,
            episodes=n,
            falls=falls,
            failures=failures,
            fall_share=(falls + failures) / n,
            fall_share_interval=_wilson(falls + failures, n),
            distance=Estimate.of([r.distance for r in done], worst=np.max),
            speed=Estimate.of([r.speed for r in done], worst=np.min),
            energy=Estimate.of([r.energy for r in done], worst=np.max),
            fall_time_median=float(np.median(fall_times)) if fall_times else None,
            fall_time_min=float(min(fall_times)) if fall_times else None,
            unperturbed=unperturbed,
            falls_after_push=sum(r.fell for r, _ in pushed),
            falls_by_push=by_push,
            energy_median=float(np.median([r.energy for r in done])) if done else math.nan,
            energy_limit=energy_limit,
            over_energy_limit=len(over),
            outside_budget=outside,
            outside_budget_share=outside / n,
            outside_budget_interval=_wilson(outside, n),
            walk_angle_median=float(np.median(angles)) if angles else math.nan,
            max_walk_angle=max_walk_angle,
            over_walk_angle=0 if max_walk_angle is None else sum(a > max_walk_angle for a in angles),
        )

    def to_dict(self) -> dict[str, Any]:
        """As JSON-compatible data (the energy budget's counts only with an energy limit, the count over the walk
        angle limit only with one)."""
        data = {
            "timestep": self.timestep,
            "episodes": self.episodes,
            "falls": self.falls,
            "failures": self.failures,
            "fall_share": self.fall_share,
            "fall_share_interval": list(self.fall_share_interval),
            "distance": self.distance.to_dict(),
            "speed": self.speed.to_dict(),
            "energy": self.energy.to_dict(),
            "fall_time_median": self.fall_time_median,
            "fall_time_min": self.fall_time_min,
            "unperturbed": self.unperturbed.to_dict(),
            "falls_after_push": self.falls_after_push,
            "falls_by_push": {k: {"falls": f, "episodes": n} for k, (f, n) in self.falls_by_push.items()},
            "walk_angle_median": None if math.isnan(self.walk_angle_median) else self.walk_angle_median,
        }
        if self.energy_limit is not None:
            data.update(
                energy_limit=self.energy_limit,
                energy_median=None if math.isnan(self.energy_median) else self.energy_median,
                over_energy_limit=self.over_energy_limit,
                outside_budget=self.outside_budget,
                outside_budget_share=self.outside_budget_share,
                outside_budget_interval=list(self.outside_budget_interval),
            )
        if self.max_walk_angle is not None:
            data.update(max_walk_angle=self.max_walk_angle, over_walk_angle=self.over_walk_angle)
        return data


@dataclass(frozen=True)
class ValidationReport:
    """The result of :func:`validate`.

    Attributes:
        params: The 9 gait parameters.
        perturbation: The perturbation of the episodes (its ``timesteps`` kind off).
        seed: The validation seed actually used.
        timesteps: The physics steps, s, in the order of :attr:`summaries`.
        task: The scenario (its physics step replaced by each of :attr:`timesteps`).
        summaries: One :class:`TimestepSummary` per physics step.
        results: Every perturbed episode, those of the first physics step first, each step in the order of
            :attr:`seeds`.
        seeds: The held-out perturbation seeds (:func:`held_out_seeds`).
        energy_limit: The energy limit, J per episode, the summaries count episodes over; ``None``: none.
        max_walk_angle: The limit on the walk angle, degrees, the summaries count episodes over; ``None``: none.
    """

    params: tuple[float, ...]
    perturbation: Perturbation
    seed: int
    timesteps: tuple[float, ...]
    task: WalkTask
    summaries: tuple[TimestepSummary, ...]
    results: tuple[EpisodeResult, ...] = field(repr=False)
    seeds: tuple[int, ...] = field(repr=False)
    energy_limit: float | None = None
    max_walk_angle: float | None = None

    @property
    def episodes(self) -> int:
        """Number of held-out episodes (at each physics step)."""
        return len(self.seeds)

    def summary(self, timestep: float) -> TimestepSummary:
        """The summary at ``timestep`` s.

        Raises:
            ConfigError: If the validation did not run at that physics step.
        """
        for summary in self.summaries:
            if math.isclose(summary.timestep, timestep, rel_tol=1e-9):
                return summary
        raise ConfigError(f"no validation at a {timestep!r} s physics step; the steps were {list(self.timesteps)}")

    def results_at(self, timestep: float) -> tuple[EpisodeResult, ...]:
        """The perturbed episodes at ``timestep`` s, in the order of :attr:`seeds`."""
        step = self.summary(timestep).timestep
        return tuple(r for r in self.results if r.timestep == step)

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-compatible data: settings, summaries, every episode (without trajectories); the
        energy limit and the walk angle limit only when there is one."""
        limit = {} if self.energy_limit is None else {"energy_limit": self.energy_limit}
        if self.max_walk_angle is not None:
            limit["max_walk_angle"] = self.max_walk_angle
        return {
            "version": PROBLEM_VERSION,
            "params": dict(zip(PARAMETER_NAMES, self.params)),
            "perturbation": self.perturbation.to_dict(),
            "seed": self.seed,
            "episodes": self.episodes,
            **limit,
            "timesteps": list(self.timesteps),
            "scenario": {
                "start": list(self.task.start),
                "heading": self.task.heading,
                "target": list(self.task.target),
                "duration": self.task.duration,
                **{key: getattr(self.task, key) for key in REFLEXES},
            },
            "summaries": [s.to_dict() for s in self.summaries],
            "results": [r.to_dict() for r in self.results],
        }


@dataclass(frozen=True)
class _Episodes:
    """The evaluation function that runs job ``int(x[0])``: ``(timestep, seed)``, seed ``None`` unperturbed.

    Picklable (settings only); each worker process builds and caches its own models.
    """

    task: WalkTask
    params: tuple[float, ...]
    perturbation: Perturbation
    jobs: tuple[tuple[float, int | None], ...]

    def __call__(self, x: np.ndarray) -> Evaluation:
        timestep, seed = self.jobs[int(x[0])]
        task = dataclasses.replace(self.task, timestep=timestep)
        if seed is None:
            outcome = task.run(self.params)
        else:
            outcome = task.episode(self.params, self.perturbation, seed)
        push = None if outcome.perturbation is None else outcome.perturbation.push
        push_time = push_direction = None
        if push is not None:
            tick = push.control_step
            if tick < len(outcome.trajectory) - 1:  # it began before the episode ended
                push_time, push_direction = push.time, push.direction(float(outcome.trajectory[tick, 2]))
        result = EpisodeResult(
            timestep,
            seed,
            outcome.distance,
            outcome.speed,
            outcome.energy,
            outcome.fell,
            outcome.fall_time,
            push_time=push_time,
            push_direction=push_direction,
            walk_direction=outcome.walk_direction,
            walk_angle=outcome.walk_angle,
            trajectory=outcome.trajectory,
        )
        return Evaluation(outcome.distance, (), info={"result": result})


def _result(job: tuple[float, int | None], evaluation: Evaluation) -> EpisodeResult:
    if evaluation.failed:
        return EpisodeResult(job[0], job[1], error=evaluation.message or "failed")
    return evaluation.info["result"]


def _check_timesteps(timesteps: Any, task: WalkTask) -> tuple[float, ...]:
    if isinstance(timesteps, int | float) and not isinstance(timesteps, bool):
        timesteps = (timesteps,)
    try:
        steps = tuple(float(h) for h in timesteps)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"timesteps must be physics steps in s, such as (0.002, 0.001), got {timesteps!r}") from exc
    if not steps:
        raise ConfigError("timesteps must name at least one physics step, s (such as (0.002, 0.001))")
    if len(set(steps)) != len(steps):
        raise ConfigError(f"timesteps must be distinct, got {list(steps)}")
    for h in steps:
        dataclasses.replace(task, timestep=h)  # the robot refuses a bad step (ConfigError)
    return steps


#: How :func:`validate` runs its episodes: ``map_episodes(problem, points, on_result) -> evaluations``, the
#: evaluations in the order of ``points``, ``on_result(index, point, evaluation)`` called as each completes.
MapEpisodes = Callable[[Problem, Sequence[np.ndarray], Callable[[int, np.ndarray, Evaluation], None]], list[Evaluation]]


def serial_map(
    problem: Problem, points: Sequence[np.ndarray], on_result: Callable[[int, np.ndarray, Evaluation], None]
) -> list[Evaluation]:
    """The default ``map_episodes`` of :func:`validate`: each point evaluated in turn, in this process."""
    evaluations = []
    for index, point in enumerate(points):
        evaluation = problem.evaluate(point)
        on_result(index, point, evaluation)
        evaluations.append(evaluation)
    return evaluations


def validate(
    params: Any,
    episodes: int = 100,
    seed: int | np.random.Generator | None = 0,
    perturbation: Perturbation | str | Mapping[str, Any] = DEFAULT,
    *,
    timesteps: Sequence[float] = DEFAULT_TIMESTEPS,
    task: WalkTask | None = None,
    energy_limit: float | None = None,
    max_walk_angle: float | None = None,
    map_episodes: MapEpisodes | None = None,
    on_episode: Callable[[EpisodeResult], None] | None = None,
) -> ValidationReport:
    """Run a gait on held-out perturbed episodes at each physics step and summarize them.

    Args:
        params: The 9 gait parameters.
        episodes: Number N of held-out perturbed episodes, at least 1 (each run at every physics step).
        seed: The validation seed: an int >= 0 (the seeds of the episodes are derived from it, see
            :func:`held_out_seeds`), a ``numpy.random.Generator`` (one int is drawn) or ``None`` (fresh
            entropy); the report keeps the int used.
        perturbation: A :class:`~alliance.walk.Perturbation`, a preset name or JSON
            (:meth:`Perturbation.parse <alliance.walk.Perturbation.parse>`); its ``timesteps`` kind is
            turned off (the physics steps are ``timesteps``).
        timesteps: The physics steps, s, each episode runs at (default 2 ms and 1 ms).
        task: The scenario (default: the paper's, ``WalkTask()``); its own physics step is replaced.
        energy_limit: Joules one episode may spend (the module docstring's energy budget), or ``None``.
        max_walk_angle: Degrees in (0, 180] an episode's walk angle may reach (the summaries count the episodes
            over it), or ``None``.
        map_episodes: How the episodes run (:data:`MapEpisodes`; default :func:`serial_map`, in this
            process); for example :func:`alliance.cli.executor.episode_map` of a process pool.
        on_episode: Called with each :class:`EpisodeResult` as it completes (completion order), for
            progress displays; the unperturbed episodes included.

    Returns:
        The :class:`ValidationReport`; the same arguments give the same report, wherever the episodes ran.

    Raises:
        ProblemError: On bad gait parameters.
        ConfigError: On a bad number of episodes, seed, perturbation, physics step, task, energy limit, walk
            angle limit or ``map_episodes``.

    Example:
        >>> from alliance.walk import REFERENCE_GAIT, WalkTask
        >>> report = validate(REFERENCE_GAIT, episodes=2, seed=1, task=WalkTask(duration=1.0),
        ...                   timesteps=(0.002,), energy_limit=1.0)
        >>> s = report.summary(0.002)
        >>> s.falls, s.fall_share, s.speed.n, s.over_energy_limit, s.outside_budget
        (0, 0.0, 2, 2, 2)
    """
    x = tuple(check_params(params).tolist())
    n = _check_episodes(episodes)
    used_seed = seed_entropy(seed)
    perturbation = dataclasses.replace(Perturbation.parse(perturbation), timesteps=None)
    if task is None:
        task = WalkTask()
    if not isinstance(task, WalkTask):
        raise ConfigError(f"task must be an alliance.walk.WalkTask, got {type(task).__name__}")
    steps = _check_timesteps(timesteps, task)
    if energy_limit is not None:
        energy_limit = check_limit(energy_limit, "energy_limit", "joules")
    if max_walk_angle is not None:
        max_walk_angle = check_max_walk_angle(max_walk_angle, "max_walk_angle")
    if map_episodes is None:
        map_episodes = serial_map
    if not callable(map_episodes):
        raise ConfigError(
            f"map_episodes must be a function (problem, points, on_result) -> evaluations, got {map_episodes!r}"
        )
    seeds = held_out_seeds(used_seed, n)
    jobs = tuple((h, None) for h in steps) + tuple((h, s) for h in steps for s in seeds)
    problem = Problem(
        [(0.0, float(len(jobs)))], _Episodes(task, x, perturbation, jobs), name="validate", version=PROBLEM_VERSION
    )

    def report(index: int, point: np.ndarray, evaluation: Evaluation) -> None:
        if on_episode is not None:
            on_episode(_result(jobs[index], evaluation))

    evaluations = map_episodes(problem, [np.array([float(i)]) for i in range(len(jobs))], report)
    results = [_result(job, e) for job, e in zip(jobs, evaluations)]
    unperturbed, perturbed = results[: len(steps)], results[len(steps) :]
    summaries = tuple(
        TimestepSummary.of(h, perturbed[i * n : (i + 1) * n], unperturbed[i], energy_limit, max_walk_angle)
        for i, h in enumerate(steps)
    )
    return ValidationReport(
        x, perturbation, used_seed, steps, task, summaries, tuple(perturbed), seeds, energy_limit, max_walk_angle
    )


def plot_validation(report: ValidationReport, path: str | os.PathLike, *, title: str | None = None) -> str:
    """Overlay every trajectory of a validation on the field, one panel per physics step.

    Episodes that walked to the end are blue, those that fell red with a cross where they fell; the
    unperturbed episode is black.

    Args:
        report: What :func:`validate` returned.
        path: Image file to write (.png, .pdf, .svg).
        title: Optional title over the panels.

    Returns:
        The path written, as a string.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from alliance.walk.render import draw_field, draw_heading_ticks

    k = len(report.summaries)
    fig, axes = plt.subplots(1, k, figsize=(6.4 * k, 5.0), squeeze=False)
    for ax, summary in zip(axes[0], report.summaries):
        draw_field(ax, report.task)
        for r in report.results_at(summary.timestep):
            if r.trajectory is None:
                continue
            color = "#c0392b" if r.fell else "#2e6fb5"
            ax.plot(r.trajectory[:, 0], r.trajectory[:, 1], color=color, lw=0.7, alpha=0.35)
            if r.fell:
                ax.plot(r.trajectory[-1, 0], r.trajectory[-1, 1], "x", color=color, ms=5, alpha=0.7)
        base = summary.unperturbed
        if base.trajectory is not None:
            ax.plot(base.trajectory[:, 0], base.trajectory[:, 1], color="black", lw=1.8, label="unperturbed")
            draw_heading_ticks(ax, base.trajectory)  # where the unperturbed robot faced, every second
        ax.plot([], [], color="#2e6fb5", lw=1, label="walked")
        ax.plot([], [], color="#c0392b", lw=1, label="fell")
        ax.legend(loc="center right", fontsize=8)
        failed = f", {summary.failures} failed" if summary.failures else ""
        ax.set_title(
            f"{summary.timestep * 1000:g} ms: {summary.falls}/{summary.episodes} fell{failed}, "
            f"{summary.speed.mean:.2f} m/s mean",
            fontsize=11,
        )
    axes[0][0].set_ylabel("y (m)")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=110)
    plt.close(fig)
    return os.fspath(path)


def check_timesteps(timesteps: Sequence[float], task: WalkTask) -> tuple[float, ...]:
    """The physics steps of a validation, checked (each a valid step of ``task``, at least one, distinct).

    Raises:
        ConfigError: If they are not.
    """
    return _check_timesteps(timesteps, task)
