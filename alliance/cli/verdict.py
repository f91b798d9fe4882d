"""The check at the end of ``alliance optimize``: its best gait on held-out episodes, and the verdict.

A search scores its candidates on its own training episodes, and the best of many candidates is the one those
episodes flattered most. So the command ends by running its best gait the way ``alliance validate`` does, on
held-out perturbed episodes it never trained on (validation seed 0: seeds in [2**62, 2**63), where no training
seed lies, :func:`alliance.walk.validate.held_out_seeds`): N episodes at the task's physics step, and the first
n of the same N at each finer step. It prints, per step, how many fell (with the 95% Wilson interval), the mean
speed, the median walk angle and the unperturbed episode; then the verdict:

- **passes** when at the task's step the share of the N that fell or failed is at most the problem's
  ``pass_fall_share``; at each finer step the n are not clearly worse (the 95% Wilson interval of their fall
  share reaches down to ``pass_fall_share``: n = 20 cannot tell 5% from 15%); at every step the unperturbed
  episode walks to the end, with a walk angle limit the median walk angle is within it, and with an energy limit
  the median energy;
- otherwise **does not pass**, with what failed;

and the ``alliance validate`` commands that give the same figures. The figures go into the parameters file
too, under ``"validation"``.
"""

from __future__ import annotations

import math
import shlex
from dataclasses import dataclass
from typing import Any

from alliance.cli.executor import episode_map
from alliance.walk.validate import TimestepSummary, ValidationReport, validate

__all__ = ["GaitCheck", "StepCheck", "check_gait", "print_check"]

#: The validation seed of the check: held-out seeds, the same as ``alliance validate``'s default.
CHECK_SEED = 0


@dataclass(frozen=True)
class StepCheck:
    """The held-out episodes at one physics step.

    Attributes:
        summary: What they gave (:class:`~alliance.walk.validate.TimestepSummary`).
        faults: What fails the check at this step, in words (empty when it passes here).
    """

    summary: TimestepSummary
    faults: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """The figures, for the parameters file."""
        s = self.summary
        base = s.unperturbed
        return {
            "timestep": s.timestep,
            "episodes": s.episodes,
            "fell_or_failed": s.falls + s.failures,
            "fall_share": s.fall_share,
            "fall_share_interval": list(s.fall_share_interval),
            "speed_mean": s.speed.mean,
            "walk_angle_median": None if math.isnan(s.walk_angle_median) else s.walk_angle_median,
            "over_walk_angle": s.over_walk_angle if s.max_walk_angle is not None else None,
            "energy_median": None if math.isnan(s.energy_median) else s.energy_median,
            "over_energy_limit": s.over_energy_limit if s.energy_limit is not None else None,
            "unperturbed_walks": base.walked,
            "unperturbed_speed": None if base.failed else base.speed,
        }


@dataclass(frozen=True)
class GaitCheck:
    """The check of a gait: every physics step, and the commands that reproduce it.

    Attributes:
        steps: One :class:`StepCheck` per physics step, the task's first.
        pass_fall_share: The largest share of held-out episodes that may fall, at every step.
        commands: The ``alliance validate`` commands that give the same figures.
    """

    steps: tuple[StepCheck, ...]
    pass_fall_share: float
    commands: tuple[str, ...]

    @property
    def passes(self) -> bool:
        """Whether no step has a fault."""
        return not any(step.faults for step in self.steps)

    def to_dict(self) -> dict[str, Any]:
        """The check, for the parameters file."""
        return {
            "seed": CHECK_SEED,
            "passes": self.passes,
            "pass_fall_share": self.pass_fall_share,
            "steps": [step.to_dict() for step in self.steps],
            "commands": list(self.commands),
        }


def _faults(s: TimestepSummary, pass_fall_share: float, finer: bool) -> tuple[str, ...]:
    at = f"at {1000 * s.timestep:g} ms"
    faults = []
    share = f"{100 * s.fall_share:.0f}% of {s.episodes} held-out episodes {at}"
    if not finer and s.fall_share > pass_fall_share:
        faults.append(f"falls in {share} (at most {100 * pass_fall_share:g}%)")
    if finer and s.fall_share_interval[0] > pass_fall_share:
        low = 100 * s.fall_share_interval[0]
        faults.append(f"falls in {share} (its 95% interval starts at {low:.1f}%: more than {100 * pass_fall_share:g}%)")
    if not s.unperturbed.walked:
        faults.append(f"does not walk the unperturbed episode {at}")
    if s.energy_limit is not None and not s.energy_median <= s.energy_limit:
        faults.append(f"spends {s.energy_median:.0f} J in the median episode {at} (limit {s.energy_limit:g} J)")
    if s.max_walk_angle is not None and not s.walk_angle_median <= s.max_walk_angle:
        faults.append(
            f"walks {s.walk_angle_median:.0f}° from where it faces {at} (median; limit {s.max_walk_angle:g}°)"
        )
    return tuple(faults)


def check_gait(
    params: Any,
    *,
    task: Any,
    perturbation: Any,
    held_out: int,
    finer_held_out: int,
    finer_timesteps: tuple[float, ...],
    pass_fall_share: float,
    max_walk_angle: float | None,
    energy_limit: float | None,
    executor: Any,
    params_file: str,
) -> GaitCheck:
    """Run a gait on held-out episodes at the task's step and at the finer steps, and judge it.

    Args:
        params: The 9 gait parameters.
        task: The :class:`~alliance.walk.WalkTask` it was optimized on (reflex gains and physics).
        perturbation: The perturbation of the held-out episodes.
        held_out: N, the held-out episodes at the task's step (>= 1).
        finer_held_out: n, how many of them run at each finer step (0: none).
        finer_timesteps: The finer physics steps, s.
        pass_fall_share: The largest share of episodes that may fall, at every step.
        max_walk_angle: The problem's walk angle limit, degrees, or ``None``.
        energy_limit: The problem's energy limit, J, or ``None``.
        executor: Where the episodes run (:func:`alliance.cli.executor.command_executor`).
        params_file: The parameters file, for the commands that reproduce the check.

    Returns:
        The :class:`GaitCheck`.
    """
    limits = dict(energy_limit=energy_limit, max_walk_angle=max_walk_angle)
    runs: list[tuple[int, tuple[float, ...]]] = [(held_out, (task.timestep,))]
    if finer_held_out and finer_timesteps:
        runs.append((finer_held_out, tuple(finer_timesteps)))
    steps: list[StepCheck] = []
    commands = []
    flags = "".join(f" --{name.replace('_', '-')} {value:g}" for name, value in limits.items() if value is not None)
    if perturbation != "default":
        flags += f" --perturb {shlex.quote(str(perturbation))}"
    for n, timesteps in runs:
        report: ValidationReport = validate(
            params,
            n,
            CHECK_SEED,
            perturbation,
            timesteps=timesteps,
            task=task,
            energy_limit=energy_limit,
            max_walk_angle=max_walk_angle,
            map_episodes=episode_map(executor),
        )
        steps += [
            StepCheck(s, _faults(s, pass_fall_share, finer=s.timestep != task.timestep)) for s in report.summaries
        ]
        commands.append(
            f"alliance validate --params-file {shlex.quote(params_file)} --held-out {n} "
            f"--timesteps {' '.join(f'{h:g}' for h in timesteps)}{flags}"
        )
    return GaitCheck(tuple(steps), pass_fall_share, tuple(commands))


def print_check(check: GaitCheck) -> None:
    """Print the check under the result: a line per physics step, the verdict, the commands."""
    print(f"validation on held-out perturbed episodes it never trained on (seed {CHECK_SEED}):")
    for step in check.steps:
        s = step.summary
        low, high = s.fall_share_interval
        base = s.unperturbed
        unperturbed = (
            f"failed ({base.error})"
            if base.failed
            else f"fell at {base.fall_time:g} s"
            if base.fell
            else f"walks at {base.speed:.3f} m/s"
        )
        angle = "" if math.isnan(s.walk_angle_median) else f", walk angle {s.walk_angle_median:.1f}° (median)"
        if s.max_walk_angle is not None:
            angle += f", {s.over_walk_angle} over {s.max_walk_angle:g}°"
        if s.energy_limit is not None:
            angle += f", energy {s.energy_median:.0f} J (median), {s.over_energy_limit} over {s.energy_limit:g} J"
        speed = "" if s.speed.mean is None or math.isnan(s.speed.mean) else f", mean speed {s.speed.mean:.3f} m/s"
        print(
            f"  {1000 * s.timestep:g} ms, {s.episodes} episodes: fell in {s.falls + s.failures} "
            f"({100 * s.fall_share:.0f}%, 95% [{100 * low:.0f}%, {100 * high:.0f}%]){speed}{angle}; "
            f"unperturbed: {unperturbed}"
        )
    if check.passes:
        first = check.steps[0].summary
        print(
            f"verdict: passes: it falls in at most {100 * check.pass_fall_share:g}% of the held-out episodes at "
            f"{1000 * first.timestep:g} ms"
            + (", and not clearly more at the finer steps" if len(check.steps) > 1 else "")
            + "; it walks the unperturbed episode at every step"
            + (", within the walk angle limit" if first.max_walk_angle is not None else "")
            + (", within the energy limit" if first.energy_limit is not None else "")
        )
    else:
        faults = [fault for step in check.steps for fault in step.faults]
        print("verdict: does not pass: " + "; ".join(faults))
        print("  a larger --budget, or more --episodes and --verify-episodes, may find a gait that does")
    for i, command in enumerate(check.commands):
        print(("reproduce it:  " if i == 0 else "               ") + command)
