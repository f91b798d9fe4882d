r"""The finalists: the search's best few gaits, run again on episodes none of them met, and the one to hand out.

A robust search keeps the candidate with the best mean over its own K + M episodes, among those that fell in
none. With 12 episodes a gait that falls in one of 6 passes them a tenth of the time (:math:`(5/6)^{12}`), and
the search meets hundreds of candidates: the one it ranks first is, more often than not, one of the lucky ones
(the winner's curse). The finalists are the best :math:`k` feasible candidates by the search's own ranking;
each is run on the same :math:`n` perturbed episodes, drawn for this stage alone (validation seed
:data:`FINALIST_SEED`, which shares no episode with the training ones, the seeds below :math:`2^{62}`, nor with
the check at the end, seed 0), and the one handed out is, in order:

1. within the limits on them (its median walk angle and, with an energy limit, its mean energy),
2. of the fewest falls,
3. of the highest mean speed,
4. the better by the search's own ranking.

Every finalist meets the same episodes (common random numbers), so their falls compare gait against gait, not
luck against luck. The stage is a deterministic function of the finalists: a resumed run chooses the same one.

Example:
    >>> from alliance.walk import REFERENCE_GAIT, WalkTask
    >>> slow = list(REFERENCE_GAIT); slow[2] = 5.0  # a shorter forward stride
    >>> choice = choose_finalist([(0, REFERENCE_GAIT, 12.0), (1, slow, 13.0)], episodes=2,
    ...                          task=WalkTask(duration=1.0))
    >>> [f.index for f in choice.finalists], choice.chosen.index in (0, 1)
    ([0, 1], True)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from alliance.errors import ConfigError
from alliance.walk.perturb import DEFAULT, Perturbation
from alliance.walk.task import WalkTask
from alliance.walk.validate import MAX_HELD_OUT, MapEpisodes, validate

__all__ = ["FINALIST_SEED", "Finalist", "FinalistChoice", "choose_finalist"]

#: The validation seed of the finalists' episodes (the check at the end of ``alliance optimize`` uses seed 0).
FINALIST_SEED = 1


@dataclass(frozen=True)
class Finalist:
    """One finalist on the finalists' episodes.

    Attributes:
        index: Its index in the search's records.
        params: Its 9 gait parameters.
        objective: Its objective in the search (the mean distance to B over its own episodes, m).
        falls: Episodes of the finalists' it fell in.
        episodes: How many it ran.
        speed: Its mean speed over them, m/s.
        walk_angle: Its median walk angle over them, degrees.
        energy: Its mean energy over them, J.
        within: Whether that walk angle and energy are within the problem's limits.
    """

    index: int
    params: tuple[float, ...]
    objective: float
    falls: int
    episodes: int
    speed: float
    walk_angle: float
    energy: float
    within: bool

    def to_dict(self) -> dict[str, Any]:
        """The finalist as JSON-ready data (its parameters aside)."""
        return {
            "index": self.index,
            "objective": self.objective,
            "falls": self.falls,
            "episodes": self.episodes,
            "speed": self.speed,
            "walk_angle": self.walk_angle,
            "energy": self.energy,
            "within": self.within,
        }


@dataclass(frozen=True)
class FinalistChoice:
    """The finalists, in the search's order, and the one chosen.

    Attributes:
        finalists: Every finalist, the search's best first.
        chosen: The one to hand out.
        seed: The validation seed of their episodes.
    """

    finalists: tuple[Finalist, ...]
    chosen: Finalist
    seed: int

    @property
    def first(self) -> Finalist:
        """The search's own best."""
        return self.finalists[0]

    def to_dict(self) -> dict[str, Any]:
        """The choice as JSON-ready data, for the output file."""
        return {
            "seed": self.seed,
            "episodes": self.chosen.episodes,
            "chosen": self.chosen.index,
            "finalists": [f.to_dict() for f in self.finalists],
        }


def choose_finalist(
    candidates: Sequence[tuple[int, Any, float]],
    episodes: int,
    *,
    task: WalkTask,
    perturbation: Perturbation | str = DEFAULT,
    max_walk_angle: float | None = None,
    energy_limit: float | None = None,
    map_episodes: MapEpisodes | None = None,
    on_finalist: Callable[[Finalist], None] | None = None,
) -> FinalistChoice:
    """Run each candidate on the same ``episodes`` fresh perturbed episodes and choose one (module docstring).

    Args:
        candidates: ``(index, params, objective)`` of each finalist, the search's best first.
        episodes: n, the episodes each runs, 1 to :data:`~alliance.walk.validate.MAX_HELD_OUT`.
        task: The scenario the search optimized on (its reflex gains and physics; its step is the episodes').
        perturbation: The perturbation of the episodes (a preset name, JSON or a
            :class:`~alliance.walk.Perturbation`; its physics-step kind is turned off).
        max_walk_angle: The problem's walk angle limit, degrees, or ``None``.
        energy_limit: The problem's energy limit, J, or ``None``.
        map_episodes: How the episodes run (:func:`alliance.cli.executor.episode_map`; default: in this process).
        on_finalist: Called with each finalist once it has run.

    Returns:
        The :class:`FinalistChoice`.

    Raises:
        ConfigError: With no candidate, or a number of episodes out of range.
    """
    if not candidates:
        raise ConfigError("choose_finalist needs at least one candidate")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= MAX_HELD_OUT:
        raise ConfigError(f"finalist episodes must be a whole number in [1, {MAX_HELD_OUT:,}], got {episodes!r}")
    finalists = []
    for index, params, objective in candidates:
        report = validate(
            params,
            episodes=episodes,
            seed=FINALIST_SEED,
            perturbation=perturbation,
            timesteps=(task.timestep,),
            task=task,
            energy_limit=energy_limit,
            max_walk_angle=max_walk_angle,
            map_episodes=map_episodes,
        )
        summary = report.summary(task.timestep)
        speed = summary.speed.mean if summary.speed.n else -math.inf
        angle = 180.0 if math.isnan(summary.walk_angle_median) else summary.walk_angle_median
        energy = summary.energy.mean if summary.energy.n else math.inf
        within = (max_walk_angle is None or angle <= max_walk_angle) and (
            energy_limit is None or energy <= energy_limit
        )
        finalist = Finalist(
            int(index),
            tuple(float(v) for v in params),
            float(objective),
            int(summary.falls + summary.failures),
            episodes,
            float(speed),
            float(angle),
            float(energy),
            bool(within),
        )
        finalists.append(finalist)
        if on_finalist is not None:
            on_finalist(finalist)
    order = sorted(
        range(len(finalists)), key=lambda i: (not finalists[i].within, finalists[i].falls, -finalists[i].speed, i)
    )
    return FinalistChoice(tuple(finalists), finalists[order[0]], FINALIST_SEED)
