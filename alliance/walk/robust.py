r"""Robust walking problems: each candidate gait scored over the same K perturbed episodes.

A robust problem (:meth:`WalkTask.problem <alliance.walk.WalkTask.problem>` with ``episodes``,
``perturbation``, ``objective`` or ``fall_limit``) evaluates a gait x on K episodes, episode j perturbed by the
sample of seed s_j (:meth:`Perturbation.sample <alliance.walk.Perturbation.sample>`), with

    s_j = seed · 2¹⁶ + j,        j = 0, …, K − 1,  K ≤ 2¹⁶,  0 ≤ seed < 2⁴⁶

so every candidate of a search meets the same K episodes (common random numbers): the problem stays a
deterministic function of x, and a resumed run is served exactly what it recorded. These training seeds lie in
[0, 2⁶²); held-out validation (:mod:`alliance.walk.validate`) draws its seeds from outside that range.

With d_j the final distance to the target of episode j, e_j its energy, f_j ∈ {0, 1} whether it fell, and a_j
its walk angle over the path P_j its torso walked (:attr:`WalkOutcome.walk_angle
<alliance.walk.WalkOutcome.walk_angle>` and ``walk_path``):

- **objective** ``"mean"``: (1/K) Σ_j d_j; ``"worst"``: max_j d_j; ``"cvar"``: the conditional value at risk
  at level α (``cvar_level``, default 0.25) of the distance, the mean of its worst ⌈α·K⌉ values
  (α = 1 is the mean, α → 0 the worst);
- **resources**, in this order, each only when its limit is given: the mean energy (1/K) Σ_j e_j ≤
  ``energy_limit`` J, the share of falls (1/K) Σ_j f_j ≤ ``fall_limit`` (a hard limit, as the energy is;
  the Alliance Algorithm treats it natively), and the walk angle over the episodes, their mean weighted by the
  path each walked, Σ_j P_j·a_j / Σ_j P_j ≤ ``max_walk_angle`` degrees (180 when no episode moved): the
  windows of all K episodes pooled as one walk, each episode's own weighted by its distance, so that an
  episode that fell at once weighs what it walked, not a K-th of the mean (an episode that did not walk
  counts its short path at 180°);
- **info**: ``speed`` (the mean speed), ``energy`` (the mean energy), ``joint_energy`` (the mean per joint),
  ``fall_share``, ``fell`` (whether any episode fell), ``fall_time`` (the earliest fall, s, or ``None``) and
  ``episodes``, one entry per episode: ``seed``, ``distance``, ``speed``, ``energy``, ``fell``, ``fall_time``;
  with ``max_walk_angle``, also ``walk_angle`` (over the episodes) and each episode's ``walk_angle`` and
  ``walk_path``.

An episode that diverges makes the candidate's evaluation failed, with the episode and its seed in the message.

**Episodes of its own** (``fresh=True``). Common episodes are what a search fits: over hundreds of candidates
it finds gaits that survive the particular K + M pushes, and fall on others
(docs/research/main-job.md: gaits that fall in none of 20 common episodes fall in a fifth of held-out ones).
With ``fresh``, each candidate meets episodes of its own, drawn from its parameters' bits::

    s_j(x) = w_j >> 2,    (w_0, …, w_{K+M−1}) = SeedSequence([FRESH_TAG, seed, b_0, …, b_8]).generate_state(K + M, uint64)

where b_i are the IEEE 754 bits of x_i as 64-bit unsigned integers and :data:`FRESH_TAG` = ``0x46524553``
("FRES"). The problem stays a deterministic function of x (the same x meets the same episodes, so a resumed run
is served exactly what it recorded), the seeds stay in [0, 2⁶²), below the held-out ones, but no two candidates
share their episodes, so a gait is feasible only by surviving pushes it was not selected on.

**Verification episodes.** A fall share judged on K = 16 episodes cannot tell a gait that falls in 5% of
them from one that never falls (0.95¹⁶ ≈ 0.44), so a search under a fall limit keeps candidates that fall
held out. With ``verify_episodes`` M > 0, a candidate that is within every limit on its K episodes is scored
on M more, episodes K, …, K + M − 1 of the same seeds (common to every candidate again), and its objective,
mean energy and fall share are those of all K + M; a candidate outside a limit on the K episodes is not
verified (it is infeasible either way: a verification can only confirm a feasible candidate or reject it).
The evaluation stays a deterministic function of x, and the extra episodes are spent only where a limit
is met, which late in a search is where the candidates that matter are. ``info["verified"]`` says whether the
candidate got them.

**Pieces.** The K episodes are independent, so the evaluation function is *divisible*: it has ``n_pieces``
(= K), ``piece(x, j)`` (episode j, run anywhere, returning a small dict), ``more_pieces(x, pieces)`` (M after
the K pieces of a candidate within the limits, else 0) and ``join(x, pieces)`` (the evaluation from the K or
K + M dicts, in the driver). Calling it runs the K pieces, then the M more when ``more_pieces`` asks for
them, then ``join``, so the harness's :class:`~alliance.harness.BatchEvaluator`, which sends the pieces to the
workers separately and joins them, gives the same evaluation bit for bit.

Example:
    >>> from alliance.walk import REFERENCE_GAIT, WalkTask
    >>> from alliance.walk.perturb import START
    >>> problem = WalkTask(duration=1.0).problem(episodes=2, perturbation=START, objective="worst", fall_limit=0.5)
    >>> problem.resource_limits
    (0.5,)
    >>> evaluation = problem.evaluate(REFERENCE_GAIT)
    >>> evaluation.objective == max(e["distance"] for e in evaluation.info["episodes"])
    True
    >>> evaluation.resources, len(evaluation.info["episodes"])
    ((0.0,), 2)
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from alliance.errors import ConfigError
from alliance.optim._checks import check_limit
from alliance.optim.problem import Evaluation
from alliance.walk.outcome import NOT_WALKED, SimulationDiverged, check_max_walk_angle, walk_angle_tag
from alliance.walk.perturb import DEFAULT, Perturbation
from alliance.walk.robot import JOINT_NAMES

__all__ = [
    "FRESH_TAG",
    "MAX_EPISODES",
    "OBJECTIVES",
    "SEED_STRIDE",
    "RobustWalkEvaluator",
    "candidate_seeds",
    "episode_seeds",
    "walk_angle_over",
]

#: The robust objectives over the K episodes' final distances.
OBJECTIVES = ("mean", "cvar", "worst")
#: The most episodes one candidate is scored on (the stride of the training seeds).
MAX_EPISODES = 2**16
#: Episode j of a problem with seed S is drawn with seed ``S * SEED_STRIDE + j``.
SEED_STRIDE = 2**16
_MAX_SEED = 2**46  # so that every training seed is below 2**62
#: The first word of the seed sequence of a candidate's own episodes (``fresh``), the bytes ``"FRES"``.
FRESH_TAG = 0x46524553


def episode_seeds(seed: int, episodes: int) -> tuple[int, ...]:
    """The perturbation seeds of the K training episodes of a robust problem with ``seed``.

    Example:
        >>> episode_seeds(0, 3), episode_seeds(1, 2)
        ((0, 1, 2), (65536, 65537))
    """
    return tuple(seed * SEED_STRIDE + j for j in range(episodes))


def candidate_seeds(seed: int, x: Sequence[float], episodes: int) -> tuple[int, ...]:
    """The perturbation seeds of candidate x's own episodes (``fresh``; the formula in the module docstring).

    Example:
        >>> a = candidate_seeds(0, [0.5] * 9, 3)
        >>> a == candidate_seeds(0, [0.5] * 9, 3), a[:2] == candidate_seeds(0, [0.5] * 9, 2)
        (True, True)
        >>> a == candidate_seeds(0, [0.5] * 8 + [0.25], 3), all(s < 2**62 for s in a)
        (False, True)
    """
    bits = np.asarray(x, dtype=np.float64).view(np.uint64).tolist()
    words = np.random.SeedSequence([FRESH_TAG, seed, *bits]).generate_state(episodes, np.uint64)
    return tuple(int(w) >> 2 for w in words)


def walk_angle_over(episodes: Sequence[dict[str, Any]]) -> float:
    """The walk angle over episodes, each a dict with its ``walk_angle`` and ``walk_path``: their mean weighted
    by the path, Σ_j P_j·a_j / Σ_j P_j, degrees; 180 (:data:`~alliance.walk.outcome.NOT_WALKED`) when none moved.

    Example:
        >>> walk_angle_over([{"walk_angle": 10.0, "walk_path": 9.0}, {"walk_angle": 180.0, "walk_path": 1.0}])
        27.0
    """
    path = sum(float(e["walk_path"]) for e in episodes)
    if not path > 0.0:
        return NOT_WALKED
    return sum(float(e["walk_angle"]) * float(e["walk_path"]) for e in episodes) / path


def _check_count(value: Any, name: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not low <= value <= high:
        raise ConfigError(f"{name} must be a whole number in [{low}, {high}], got {value!r}")
    return int(value)


def _check_share(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigError(f"{name} must be a number in [0, 1], got {value!r}")
    share = float(value)
    if not 0.0 <= share <= 1.0:  # NaN fails too
        raise ConfigError(f"{name} must be a number in [0, 1] (a share of episodes), got {value!r}")
    return share


@dataclass(frozen=True)
class RobustWalkEvaluator:
    """The divisible, picklable evaluation function of a robust walking problem (see the module doc).

    Args:
        task: The scenario (:class:`~alliance.walk.WalkTask`).
        episodes: K, the episodes per candidate, 1 to :data:`MAX_EPISODES`.
        perturbation: What each episode perturbs (:class:`~alliance.walk.Perturbation`, a preset name or
            JSON, see :meth:`Perturbation.parse <alliance.walk.Perturbation.parse>`).
        seed: Seed of the K episodes, 0 ≤ seed < 2⁴⁶.
        objective: ``"mean"``, ``"cvar"`` or ``"worst"`` of the final distances.
        cvar_level: α of ``"cvar"``, in (0, 1].
        energy_limit: The limit on the mean energy, J, or ``None``.
        fall_limit: The limit on the share of episodes that fall, in [0, 1], or ``None``.
        verify_episodes: M, the episodes more for a candidate within the limits on its K (0: none); needs a
            limit, and K + M ≤ :data:`MAX_EPISODES`.
        max_walk_angle: The limit on the walk angle over the episodes, degrees in (0, 180], or ``None``.
        fresh: Each candidate meets episodes of its own, drawn from its parameters (module docstring), instead
            of the K + M common to every candidate.

    Raises:
        ConfigError: On a setting out of its range.
    """

    task: Any
    episodes: int = 8
    perturbation: Perturbation = DEFAULT
    seed: int = 0
    objective: str = "mean"
    cvar_level: float = 0.25
    energy_limit: float | None = None
    fall_limit: float | None = None
    verify_episodes: int = 0
    max_walk_angle: float | None = None
    fresh: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "episodes", _check_count(self.episodes, "episodes", 1, MAX_EPISODES))
        object.__setattr__(self, "seed", _check_count(self.seed, "seed", 0, _MAX_SEED - 1))
        object.__setattr__(self, "perturbation", Perturbation.parse(self.perturbation))
        if self.objective not in OBJECTIVES:
            raise ConfigError(f"objective must be one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        level = _check_share(self.cvar_level, "cvar_level")
        if level == 0.0:
            raise ConfigError("cvar_level must be in (0, 1]: the share of the worst episodes averaged; got 0")
        object.__setattr__(self, "cvar_level", level)
        if self.energy_limit is not None:
            object.__setattr__(self, "energy_limit", check_limit(self.energy_limit, "energy_limit", "joules"))
        if self.fall_limit is not None:
            object.__setattr__(self, "fall_limit", _check_share(self.fall_limit, "fall_limit"))
        if self.max_walk_angle is not None:
            object.__setattr__(self, "max_walk_angle", check_max_walk_angle(self.max_walk_angle))
        verify = _check_count(self.verify_episodes, "verify_episodes", 0, MAX_EPISODES - self.episodes)
        if verify and not self.resource_limits:
            raise ConfigError(
                f"verify_episodes={verify} needs a fall_limit or an energy_limit (or a max_walk_angle): only a "
                "candidate within the limits on its training episodes is verified on more"
            )
        object.__setattr__(self, "verify_episodes", verify)
        if not isinstance(self.fresh, bool):
            raise ConfigError(f"fresh must be True or False, got {self.fresh!r}")

    @property
    def resource_limits(self) -> tuple[float, ...]:
        """The limits of the resources, in order: mean energy, share of falls, walk angle (each when given)."""
        return tuple(v for v in (self.energy_limit, self.fall_limit, self.max_walk_angle) if v is not None)

    @property
    def seeds(self) -> tuple[int, ...]:
        """The perturbation seeds of the K episodes, then of the M verification episodes, common to every
        candidate (with ``fresh``, those of a candidate are :meth:`seeds_of` it)."""
        return episode_seeds(self.seed, self.episodes + self.verify_episodes)

    def seeds_of(self, x: Sequence[float]) -> tuple[int, ...]:
        """The perturbation seeds of candidate x's K + M episodes."""
        if self.fresh:
            return candidate_seeds(self.seed, x, self.episodes + self.verify_episodes)
        return self.seeds

    @property
    def n_pieces(self) -> int:
        """The number of pieces of one evaluation: the K episodes."""
        return self.episodes

    @property
    def version_tag(self) -> str:
        """What this makes of the problem's version string: everything that changes a candidate's evaluation."""
        perturbation = json.dumps(self.perturbation.to_dict(), sort_keys=True, separators=(",", ":"))
        objective = f"cvar@{self.cvar_level:g}" if self.objective == "cvar" else self.objective
        tag = f"/robust:episodes={self.episodes};seed={self.seed};perturbation={perturbation};objective={objective}"
        if self.fall_limit is not None:
            tag += ";falls"
        if self.verify_episodes:
            tag += f";verify={self.verify_episodes}"
        if self.fresh:
            tag += ";fresh"
        if self.max_walk_angle is not None:
            tag += walk_angle_tag(self.max_walk_angle)
        return tag

    def piece(self, x: Sequence[float], j: int) -> dict[str, Any]:
        """Simulate episode j of candidate x (on any worker): its results as a small dict."""
        seed = self.seeds_of(x)[j]
        try:
            outcome = self.task.episode(x, self.perturbation, seed)
        except SimulationDiverged as exc:
            return {"seed": seed, "diverged": str(exc)}
        piece = {
            "seed": seed,
            "distance": outcome.distance,
            "speed": outcome.speed,
            "energy": outcome.energy,
            "joint_energy": list(outcome.joint_energy),
            "fell": outcome.fell,
            "fall_time": outcome.fall_time,
        }
        if self.max_walk_angle is not None:  # only then: the records of a problem without it stay as they were
            piece.update(walk_angle=outcome.walk_angle, walk_path=outcome.walk_path)
        return piece

    def more_pieces(self, x: Sequence[float], pieces: Sequence[dict[str, Any]]) -> int:
        """How many episodes candidate x needs after ``pieces``: M after K within the limits, else 0."""
        if not self.verify_episodes or len(pieces) != self.episodes or any("diverged" in p for p in pieces):
            return 0
        return self.verify_episodes if self._within_limits(pieces) else 0

    def _within_limits(self, pieces: Sequence[dict[str, Any]]) -> bool:
        resources = self._consumption(pieces)[2]
        return all(v <= limit for v, limit in zip(resources, self.resource_limits, strict=True))

    def _consumption(self, pieces: Sequence[dict[str, Any]]) -> tuple[float, float, list[float]]:
        """The mean energy, the share of falls, and the resources (those of them that have a limit)."""
        energy = float(np.mean([p["energy"] for p in pieces]))
        fall_share = sum(bool(p["fell"]) for p in pieces) / len(pieces)
        resources = [
            v for v, limit in ((energy, self.energy_limit), (fall_share, self.fall_limit)) if limit is not None
        ]
        if self.max_walk_angle is not None:
            resources.append(walk_angle_over(pieces))
        return energy, fall_share, resources

    def join(self, x: Sequence[float], pieces: Sequence[dict[str, Any]]) -> Evaluation:
        """The evaluation of candidate x from its K (or K + M) episodes' pieces, in episode order."""
        n_resources = len(self.resource_limits)
        for j, piece in enumerate(pieces):
            if "diverged" in piece:
                return Evaluation.failure(
                    f"simulation diverged in episode {j} (seed {piece['seed']}): {piece['diverged']}", n_resources
                )
        verified = len(pieces) == self.episodes + self.verify_episodes > self.episodes
        if len(pieces) != self.episodes and not (verified and self._within_limits(pieces[: self.episodes])):
            expected = f"{self.episodes}" + (
                f" (or {len(self.seeds)} when within the limits)" if self.verify_episodes else ""
            )
            raise ConfigError(f"expected the results of {expected} episodes, got {len(pieces)}")
        distances = np.array([p["distance"] for p in pieces])
        falls = [bool(p["fell"]) for p in pieces]
        if self.objective == "mean":
            objective = float(distances.mean())
        elif self.objective == "worst":
            objective = float(distances.max())
        else:
            worst = math.ceil(self.cvar_level * len(pieces) - 1e-9)
            objective = float(np.sort(distances)[-worst:].mean())
        energy, fall_share, resources = self._consumption(pieces)
        fall_times = [p["fall_time"] for p in pieces if p["fell"]]
        joint_energy = np.mean([p["joint_energy"] for p in pieces], axis=0)
        info = {
            "speed": float(np.mean([p["speed"] for p in pieces])),
            "energy": energy,
            "joint_energy": dict(zip(JOINT_NAMES, joint_energy.tolist())),
            "fall_share": fall_share,
            "fell": any(falls),
            "fall_time": min(fall_times) if fall_times else None,
            "episodes": [{k: v for k, v in p.items() if k != "joint_energy"} for p in pieces],
        }
        if self.verify_episodes:
            info["verified"] = verified
        if self.max_walk_angle is not None:
            info["walk_angle"] = resources[-1]
        return Evaluation(objective, tuple(resources), info=info)

    def __call__(self, x: Sequence[float]) -> Evaluation:
        pieces = [self.piece(x, j) for j in range(self.episodes)]
        more = self.more_pieces(x, pieces)
        pieces += [self.piece(x, j) for j in range(self.episodes, self.episodes + more)]
        return self.join(x, pieces)
