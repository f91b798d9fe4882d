"""The named walking problems of ``alliance optimize``: what a search solves, how, and how its gait is checked.

A :class:`ProblemPreset` is everything ``alliance optimize`` needs beyond a seed: the problem (physics, the
episodes each candidate is scored on, the hard limits), the controller's reflex gains, the search (method,
budget, starting gait, the method's options) and the check of its best gait at the end (held-out perturbed
episodes at the task's step and at finer steps, and what the gait must do there to pass). Each setting of the
command line overrides the preset's; the preset fills in the rest.

The built-in presets (:data:`PROBLEMS`):

- ``default``, what ``alliance optimize`` solves with no option: a gait that walks where it faces, on perturbed
  episodes, under the physics that converges. Each candidate is scored on K = 4 episodes of the ``fixed-step``
  perturbation (start, joints, ground, masses, motors and a push of 1 N·s, at the task's 2 ms step), episodes
  of its own drawn from its parameters (``fresh``: :mod:`alliance.walk.robust`), and, if it falls in none of
  them and its walk angle is within 20°, on M = 8 more, and is judged on all 12: it is feasible when it falls in
  none and its walk angle, the mean over the 12 weighted by the paths, is at most 20°. The physics is
  ``converged`` (:data:`alliance.walk.physics.CONVERGED`), the controller has the balance reflex at 0.2 and the
  stepping reflex at 0.8, and CMA-ES starts from the hand-tuned reference gait (the prior knowledge the paper
  allows its initial tribes) with a step size of 0.1 of each parameter's range, for 350 candidates. Its 16 best
  feasible candidates then run on 24 episodes none of them met, and the one of the fewest falls (then the
  fastest) is handed out (:mod:`alliance.walk.finalists`). That gait is run on 100 held-out episodes at 2 ms and on the first 20 of them at 1 and 0.5 ms
  (:mod:`alliance.cli.verdict` says when it passes). The choice and its measurements are in
  docs/research/main-job.md.
- ``paper``: the paper's problem, one unperturbed 20 s episode per candidate under the model's first physics,
  no reflex, the paper's Alliance Algorithm from random tribes, 2,000 candidates, no check at the end: the
  problem ``alliance optimize`` solved before the default problem existed, with the same run names and records.

Example:
    >>> preset = problem_preset("default")
    >>> preset.method, preset.physics, preset.episodes + preset.verify_episodes, preset.max_walk_angle
    ('cma', 'converged', 12, 20.0)
    >>> problem_preset("paper").problem().version == WalkTask().problem().version
    True
"""

from __future__ import annotations

import math
import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from alliance.errors import ConfigError
from alliance.optim.problem import Problem
from alliance.walk._registry import Registry
from alliance.walk.outcome import check_max_walk_angle
from alliance.walk.physics import PHYSICS_PRESETS
from alliance.walk.presets import GAITS
from alliance.walk.reflexes import ReflexGains
from alliance.walk.task import WalkTask

__all__ = ["PROBLEMS", "ProblemPreset", "problem_preset", "register_problem"]


def _frozen(mapping: Mapping[str, Any]) -> Mapping[str, Any]:
    return types.MappingProxyType(dict(mapping))


@dataclass(frozen=True)
class ProblemPreset:
    """A named walking problem with the search that solves it and the check of the gait it finds.

    Attributes:
        name: The name ``alliance optimize --problem`` picks it by.
        summary: One line: what it is for.
        method: The method of :func:`alliance.minimize`.
        budget: Candidates to evaluate, >= 1.
        options: Method -> that method's options under this preset (``{"cma": {"sigma0": 0.1}}``); a method
            without an entry gets none.
        start_from: A named gait (:data:`~alliance.walk.presets.GAITS`) the search starts at, or ``None``; it
            applies to the methods that take a starting point.
        physics: A physics preset's name (:data:`~alliance.walk.physics.PHYSICS_PRESETS`).
        gains: The controller's reflex gains (a gain of 0 is dropped).
        energy_limit: Joules an episode may spend (robust problems: the mean episode), or ``None``.
        max_walk_angle: Degrees in (0, 180] the walk angle may reach, or ``None``.
        episodes: K, the perturbed episodes each candidate is scored on (1 and no perturbation: the paper's).
        perturbation: The perturbation preset of the K episodes, or ``None`` (the paper's single episode).
        objective: ``mean``, ``cvar`` or ``worst`` of the K final distances.
        fall_limit: The largest share of the episodes that may fall, in [0, 1], or ``None``.
        verify_episodes: M, the episodes more for a candidate within the limits on its K.
        fresh_episodes: Each candidate meets episodes of its own (:mod:`alliance.walk.robust`), not the same K + M.
        finalists: k, how many of the search's best feasible candidates run again, on ``finalist_episodes``
            episodes none of them met, before one is handed out (:mod:`alliance.walk.finalists`; 0: the search's
            best, as it is).
        finalist_episodes: n, the episodes each finalist runs.
        held_out: Held-out perturbed episodes its best gait is run on at the task's step (0: no check).
        finer_held_out: How many of them also run at each of ``finer_timesteps`` (at most all of them; with a
            check asked for, ``alliance optimize --validate N``, even where ``held_out`` is 0).
        finer_timesteps: The finer physics steps of the check, s.
        pass_fall_share: The largest share of held-out episodes the gait may fall in at the task's step, to pass
            (at a finer step: the share its 95% interval must reach down to).

    Raises:
        ConfigError: On a bad name, an unknown physics or starting gait, a bad count, limit or share.
    """

    name: str
    summary: str
    method: str
    budget: int
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    start_from: str | None = None
    physics: str = "default"
    gains: Mapping[str, float] = field(default_factory=dict)
    energy_limit: float | None = None
    max_walk_angle: float | None = None
    episodes: int = 1
    perturbation: str | None = None
    objective: str = "mean"
    fall_limit: float | None = None
    verify_episodes: int = 0
    fresh_episodes: bool = False
    finalists: int = 0
    finalist_episodes: int = 16
    held_out: int = 0
    finer_held_out: int = 0
    finer_timesteps: tuple[float, ...] = ()
    pass_fall_share: float = 0.05

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or not self.name.isidentifier():
            raise ConfigError(f"a problem preset's name must be a word, got {self.name!r}")
        if not isinstance(self.summary, str) or not self.summary.strip() or "\n" in self.summary:
            raise ConfigError(f"problem preset {self.name}: the summary must be one line")
        if self.physics not in PHYSICS_PRESETS:
            raise ConfigError(
                f"problem preset {self.name}: physics must be one of {', '.join(PHYSICS_PRESETS)}, got {self.physics!r}"
            )
        if self.start_from is not None and self.start_from not in GAITS:
            raise ConfigError(
                f"problem preset {self.name}: start_from must be a named gait ({', '.join(GAITS)}), "
                f"got {self.start_from!r}"
            )
        for label in ("budget", "episodes"):
            _check_count(self, label, least=1)
        for label in ("verify_episodes", "held_out", "finer_held_out", "finalists"):
            _check_count(self, label, least=0)
        _check_count(self, "finalist_episodes", least=1)
        steps = tuple(float(h) for h in self.finer_timesteps)
        if any(not (math.isfinite(h) and h > 0) for h in steps):
            raise ConfigError(f"problem preset {self.name}: finer_timesteps must be positive seconds, got {steps}")
        if not 0.0 <= self.pass_fall_share <= 1.0:
            raise ConfigError(f"problem preset {self.name}: pass_fall_share must be in [0, 1]")
        if self.max_walk_angle is not None:
            object.__setattr__(self, "max_walk_angle", check_max_walk_angle(self.max_walk_angle, "max_walk_angle"))
        object.__setattr__(self, "finer_timesteps", steps)
        object.__setattr__(self, "gains", _frozen(ReflexGains(self.gains)))
        object.__setattr__(self, "options", _frozen({m: _frozen(o) for m, o in self.options.items()}))
        self.problem(duration=1.0)  # every remaining setting checked by the task itself

    def method_options(self, method: str) -> dict[str, Any]:
        """The options this preset gives ``method`` (none for a method it does not name)."""
        return dict(self.options.get(method, {}))

    def task(self, duration: float | None = None) -> WalkTask:
        """The walking task of this preset: its physics and reflex gains (``duration``: another episode length)."""
        task = WalkTask(reflexes=dict(self.gains), physics=self.physics)
        return (
            task if duration is None else WalkTask(duration=duration, reflexes=dict(self.gains), physics=self.physics)
        )

    def problem(self, duration: float | None = None) -> Problem:
        """The preset's problem (:meth:`WalkTask.problem <alliance.walk.WalkTask.problem>`)."""
        return self.task(duration).problem(
            energy_limit=self.energy_limit,
            episodes=self.episodes,
            perturbation=self.perturbation,
            objective=self.objective,
            fall_limit=self.fall_limit,
            verify_episodes=self.verify_episodes,
            max_walk_angle=self.max_walk_angle,
            fresh=self.fresh_episodes,
        )


def _check_count(preset: ProblemPreset, label: str, least: int) -> None:
    value = getattr(preset, label)
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ConfigError(f"problem preset {preset.name}: {label} must be a whole number >= {least}, got {value!r}")


_REGISTRY: Registry[ProblemPreset] = Registry(
    ProblemPreset,
    lambda preset: preset.name,
    "a problem named {key} is registered already",
    "unknown problem {key}: expected one of {known}",
)
#: The named problems, by name, in the order they were registered (read-only).
PROBLEMS: Mapping[str, ProblemPreset] = _REGISTRY.view


def register_problem(preset: ProblemPreset) -> ProblemPreset:
    """Add a named problem to :data:`PROBLEMS` (``alliance optimize --problem NAME`` then picks it).

    Raises:
        ConfigError: If a preset of that name exists.
    """
    return _REGISTRY.add(preset)


def problem_preset(name: str) -> ProblemPreset:
    """The named problem ``name``.

    Raises:
        ConfigError: On an unknown name (the message lists the known ones).
    """
    return _REGISTRY.get(name)


register_problem(
    ProblemPreset(
        "default",
        "a gait that walks where it faces, on perturbed episodes, under the converged physics, checked at the end",
        method="cma",
        budget=350,
        options={"cma": {"sigma0": 0.1}, "alliance-adaptive": {"side0": 0.2}},
        start_from="reference",
        physics="converged",
        gains={"balance": 0.2, "side_step": 0.8},
        max_walk_angle=20.0,
        episodes=4,
        perturbation="fixed-step",
        fall_limit=0.0,
        verify_episodes=8,
        fresh_episodes=True,
        finalists=16,
        finalist_episodes=24,
        held_out=100,
        finer_held_out=20,
        finer_timesteps=(0.001, 0.0005),
    )
)
register_problem(
    ProblemPreset(
        "paper",
        "the paper's problem: one unperturbed episode per candidate, the paper's AA, no check at the end",
        method="alliance",
        budget=2000,
        finer_held_out=20,
        finer_timesteps=(0.001, 0.0005),
    )
)
