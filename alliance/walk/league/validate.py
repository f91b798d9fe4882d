r"""Held-out episodes of a gait on a league robot: perturbed starts, through the server and at finer steps in-process.

The league's server takes no model perturbations, but its beam places the robot anywhere in its half, facing any
way: a held-out episode here is the scenario from a start moved by (Δx, Δy) and a heading turned by Δθ, drawn from
the episode's seed (the same seeds as :func:`alliance.walk.validate.held_out_seeds`, none a training seed)::

    r = 0.1 m · √U₁,  φ = 2π·U₂,  (Δx, Δy) = r·(cos φ, sin φ),  Δθ = 10° · (2U₃ − 1)

Each held-out episode runs where the task runs (``auto``/addresses: the league server; ``inprocess``: at 5 ms), and
the first ``finer`` of them also in-process at each finer physics step (the question the paper's results raise:
does a gait found at one step survive another?). Per path and step: how many fell (95% Wilson interval), the mean
speed and energy, the median walk angle; an episode whose simulator failed counts as fallen, with its reason.

Example:
    >>> from alliance.walk.league import LeagueTask
    >>> start_offset(held_out_seeds(0, 1)[0])  # doctest: +ELLIPSIS
    (..., ..., ...)
"""

from __future__ import annotations

import dataclasses
import math
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from alliance.errors import ConfigError, LeagueError
from alliance.optim.problem import Evaluation, Problem
from alliance.walk.league.task import LeagueTask
from alliance.walk.validate import MAX_HELD_OUT, _wilson, held_out_seeds

__all__ = ["FINER_TIMESTEPS", "LeagueValidation", "PathSummary", "league_validate", "start_offset"]

#: The finer physics steps of the in-process runs, s (the server's is 0.005).
FINER_TIMESTEPS = (0.0025, 0.001)
#: The largest start offset, m, and heading offset, degrees, of a held-out episode.
START_RADIUS = 0.1
HEADING_SPREAD = 10.0


def start_offset(seed: int) -> tuple[float, float, float]:
    """The (Δx m, Δy m, Δθ degrees) of the held-out episode of ``seed`` (module docstring)."""
    u1, u2, u3 = np.random.default_rng(seed).random(3)
    r, phi = START_RADIUS * math.sqrt(u1), 2.0 * math.pi * u2
    return (r * math.cos(phi), r * math.sin(phi), HEADING_SPREAD * (2.0 * u3 - 1.0))


@dataclass(frozen=True)
class _Jobs:
    """The evaluation function that runs job ``int(x[0])``: (physics step or ``None`` for the task's path, seed)."""

    task: LeagueTask
    params: tuple[float, ...]
    jobs: tuple[tuple[float | None, int], ...]

    def __call__(self, x: np.ndarray) -> Evaluation:
        step, seed = self.jobs[int(x[0])]
        dx, dy, dtheta = start_offset(seed)
        task = dataclasses.replace(
            self.task,
            start=(min(0.0, self.task.start[0] + dx), self.task.start[1] + dy),
            heading=self.task.heading + dtheta,
            league="inprocess" if step is not None else self.task.league,
        )
        try:
            outcome = task.episode(self.params, step=step).outcome
        except LeagueError as exc:
            return Evaluation.failure(str(exc), 0)
        info = {
            "speed": outcome.speed,
            "energy": outcome.energy,
            "fell": outcome.fell,
            "fall_time": outcome.fall_time,
            "walk_angle": outcome.walk_angle,
        }
        return Evaluation(outcome.distance, (), info=info)


@dataclass(frozen=True)
class PathSummary:
    """The held-out episodes of one path and step.

    Attributes:
        path: ``server``, or ``inprocess``.
        timestep: The physics step, s.
        episodes: How many ran.
        falls: How many fell (a failed episode counts).
        fall_interval: 95% Wilson interval of the fall share.
        failed: How many failed, and ``errors``: their reasons (the first 3).
        speed: Mean speed, m/s; ``energy``: mean energy, J; ``walk_angle``: median walk angle, degrees.
    """

    path: str
    timestep: float
    episodes: int
    falls: int
    fall_interval: tuple[float, float]
    failed: int
    errors: tuple[str, ...]
    speed: float
    energy: float
    walk_angle: float

    def to_dict(self) -> dict[str, Any]:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in dataclasses.asdict(self).items()}


@dataclass(frozen=True)
class LeagueValidation:
    """What :func:`league_validate` found: the task, the gait, the seed, one summary per path and step."""

    task: LeagueTask
    params: tuple[float, ...]
    seed: int
    summaries: tuple[PathSummary, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot": self.task.robot,
            "league": self.task.league,
            "version": self.task.version,
            "params": list(self.params),
            "seed": self.seed,
            "summaries": [s.to_dict() for s in self.summaries],
        }


def _summary(path: str, timestep: float, evaluations: Sequence[Evaluation]) -> PathSummary:
    ok = [e for e in evaluations if not e.failed]
    falls = sum(1 for e in ok if e.info["fell"]) + (len(evaluations) - len(ok))
    n = len(evaluations)

    def mean(key: str) -> float:
        return float(np.mean([e.info[key] for e in ok])) if ok else math.nan

    return PathSummary(
        path=path,
        timestep=timestep,
        episodes=n,
        falls=falls,
        fall_interval=_wilson(falls, n),
        failed=n - len(ok),
        errors=tuple(e.message or "failed" for e in evaluations if e.failed)[:3],
        speed=mean("speed"),
        energy=mean("energy"),
        walk_angle=float(statistics.median(e.info["walk_angle"] for e in ok)) if ok else math.nan,
    )


def league_validate(
    task: LeagueTask,
    params: Sequence[float],
    held_out: int,
    seed: int,
    *,
    finer: int = 20,
    timesteps: Sequence[float] = FINER_TIMESTEPS,
    map_episodes: Callable[[Problem, Sequence[np.ndarray], Any], list[Evaluation]] | None = None,
    on_result: Callable[[int, np.ndarray, Evaluation], None] | None = None,
) -> LeagueValidation:
    """Run ``params`` on ``held_out`` episodes where ``task`` runs and the first ``finer`` at each of ``timesteps``
    in-process (module docstring).

    Args:
        map_episodes: ``(problem, points, on_result) -> evaluations`` (:func:`alliance.cli.executor.episode_map`);
            default: one after the other in this process.

    Raises:
        ConfigError: On a bad count or step.
    """
    if isinstance(held_out, bool) or not 1 <= held_out <= MAX_HELD_OUT:
        raise ConfigError(f"--held-out must be a whole number in [1, {MAX_HELD_OUT:,}], got {held_out}")
    finer = max(0, min(int(finer), held_out))
    for h in timesteps:
        n = round(0.02 / h)
        if not (h > 0 and n >= 1 and abs(n * h - 0.02) < 1e-9):
            raise ConfigError(f"a finer physics step must divide the 20 ms cycle, got {h:g} s")
    seeds = held_out_seeds(seed, held_out)
    jobs: list[tuple[float | None, int]] = [(None, s) for s in seeds]
    jobs += [(float(h), s) for h in timesteps for s in seeds[:finer]]
    params = tuple(float(v) for v in params)
    problem = Problem([(0.0, float(len(jobs)))], _Jobs(task, params, tuple(jobs)), name="league-validate")
    points = [np.array([float(i)]) for i in range(len(jobs))]
    done = on_result or (lambda i, x, e: None)
    if map_episodes is None:
        evaluations = []
        for i, x in enumerate(points):
            evaluations.append(problem.function(x))
            done(i, x, evaluations[-1])
    else:
        evaluations = map_episodes(problem, points, done)
    path = "inprocess" if task.league == "inprocess" else "server"
    summaries = [_summary(path, 0.005, evaluations[:held_out])]
    for k, h in enumerate(timesteps):
        start = held_out + k * finer
        if finer:
            summaries.append(_summary("inprocess", float(h), evaluations[start : start + finer]))
    return LeagueValidation(task, params, seed, tuple(summaries))
