"""Where the walking task's physics converges: gaits re-simulated at finer steps and under other MuJoCo settings.

Each gait (``--gaits``: ``presets`` for the reference gait and every named gait of
:data:`alliance.walk.presets.GAITS`, one preset's name, ``stand`` (the reference gait with ema 0, whose commands
stay 0: it stands still, and a motor that chatters shows in its energy), a gait file of label -> ``{"params":
[...], "balance": ...}`` such as docs/research/data/fragility-gaits.json, or a parameters file such as
``alliance optimize`` writes, or this tool's JSON output, for its gaits again) runs the paper's unperturbed
episode, ``WalkTask(timestep=T, reflexes=gains).run(params)`` with the gait's reflex gains, under each physics
setting at each physics step T. An episode gives: walks or falls (and when), the distance to B, the speed, the
motor energy, the walk direction relative to the heading (``WalkOutcome.walk_direction``) and its CPU seconds
(``time.process_time``, this process only, so that other work on the machine's cores counts less; the ratio to
today's setting is what to read).

A **setting** is today's model (integrator ``implicitfast``, pyramidal friction cone, Newton solver with 20
iterations and tolerance 1e-8, MuJoCo's default contact softness solref (0.02, 1) and solimp (0.9, 0.95, 0.001),
the position loop's motor commands held over the control step) with some of these changed, written
``KEY=VALUE,KEY=VALUE`` (``today``: none changed), optionally with its steps after an ``@`` in ms
(``cone=elliptic@2,1``). The keys:

- ``integrator``: ``euler``, ``implicit``, ``implicitfast`` or ``rk4``;
- ``cone``: ``pyramidal`` or ``elliptic``;
- ``iterations``, ``tolerance``, ``ls_iterations``: the constraint solver's (``MjModel.opt``);
- ``noslip``: MuJoCo's noslip iterations (0: off);
- ``timeconst``, ``dampratio``: the contacts' solref, s and 1, set on every geom (floor, feet and every part
  that can touch the floor, so each contact has them);
- ``dmin``, ``dmax``, ``width``: the contacts' solimp, likewise;
- ``motor``: ``control`` (today: the position loop's speed commands K·(q* − q), computed at the start of each
  20 ms control step, are held over its physics steps) or ``physics`` (K·(q* − q) recomputed before every
  physics step from the joint angles of that step, the gait's targets q* still once per control step).

An episode runs on ``WalkTask(physics=...)`` with the setting's integrator, cone, iterations and tolerance
(:class:`alliance.walk.Physics`, the model :func:`alliance.walk.robot.build_model` caches per step and physics);
the tool sets the rest of the setting on that model for its own episodes only, and puts every value back after
each; ``motor=physics`` runs the position loop in MuJoCo's control callback (``mujoco.set_mjcb_control``),
whose Python call per step is part of its cost. No problem, record or version string of the package is involved (with the package's own setting,
``--physics converged``, the converged setting's episodes are those here: tested).

A setting **agrees** with the reference (``--reference``, by default the finest: 0.25 ms, elliptic cone, 100
iterations, tolerance 1e-10) on a gait when both walk or both fall and their speeds differ by at most
``--tolerance`` (0.05 m/s). A gait is **determinate** when ``--jitter`` copies of it (4), each parameter p made
p·(1 + 10⁻⁶·u) with u uniform in [−1, 1], all agree with it at the reference: a gait whose walk or fall turns on
the sixth digit of its parameters has no outcome that finer physics converges to, and its agreement says nothing
of a setting. Per setting and step it reports how many gaits agree (of all, and of the determinate ones), the
walks where the reference falls and the falls where it walks, the speed differences (over the determinate
gaits), the energy difference (Σ|E − E_ref| / Σ E_ref over the gaits that walk in both), the agreement with the
same setting at its finest step measured, and the cost: CPU seconds per 20 s of simulated time (the episodes'
CPU time over their simulated time, falls included), and its ratio to today's setting at 2 ms.

Run:  python research/physics_convergence.py --gaits presets stand docs/research/data/fragility-gaits.json \\
          best-{0..9}.json --json docs/research/data/physics-convergence.json --write tables.md
      python research/physics_convergence.py --gaits reference --duration 1 --settings cone=elliptic@2

Output: the tables on stdout (per gait and step under today's setting, with the reference; per setting and
step: agreement and cost) and, with --write FILE, as Markdown; with --json FILE, every episode and the
summaries, written after each setting (with --resume, the episodes already in FILE are not run again). The
research record keeps them in docs/research/physics-convergence.md and docs/research/data/physics-convergence.json.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import platform
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from alliance.cli.gaits import gait_gains
from alliance.errors import AllianceError
from alliance.walk import GAITS, PARAMETER_BOUNDS, PARAMETER_NAMES, REFERENCE_GAIT, WalkTask, check_params, named_gait
from alliance.walk.controller import POSITION_GAIN
from alliance.walk.outcome import SimulationDiverged
from alliance.walk.physics import CONE_NAMES, DEFAULT_PHYSICS, INTEGRATORS, Physics
from alliance.walk.state import BipedState
from alliance.walk.task import PROBLEM_VERSION

_INTEGRATORS = INTEGRATORS
_CONES = CONE_NAMES
_MOTOR_RATES = ("control", "physics")

#: Today's steps, the default grid of the per-gait table, ms.
STEPS_MS = (2.0, 1.0, 0.5, 0.25)
#: The finest setting, which every other is compared with.
REFERENCE = "cone=elliptic,iterations=100,tolerance=1e-10@0.25"
#: The settings measured by default: each axis around today's at 2, 1 and 0.5 ms (RK4, at four model
#: evaluations per step, at 2 and 1 ms), the reference's solver at the coarser steps, the elliptic cone with the
#: other integrators, and the reference's own check at half its step.
SETTINGS = (
    "integrator=euler@2,1,0.5",
    "integrator=implicit@2,1,0.5",
    "integrator=rk4@2,1",
    "cone=elliptic@2,1,0.5",
    "iterations=100,tolerance=1e-10@2,1,0.5",
    "cone=elliptic,iterations=100,tolerance=1e-10@2,1,0.5",
    "cone=elliptic@0.25",
    "integrator=euler,cone=elliptic@2,1",
    "integrator=euler,cone=elliptic,iterations=100,tolerance=1e-10@2,1",
    "integrator=rk4,cone=elliptic@2",
    "noslip=10@2,1",
    "timeconst=0.01@2,1,0.5",
    "timeconst=0.005@2,1,0.5",
    "dmin=0.95,dmax=0.99@2,1,0.5",
    "motor=physics@2,1,0.5,0.25",
    "cone=elliptic,iterations=100,tolerance=1e-10@0.125",
)


@dataclass(frozen=True)
class Setting:
    """The physics of an episode: today's model with some values changed (module docstring).

    Attributes:
        integrator: MuJoCo's integrator, a key of ``_INTEGRATORS``.
        cone: The friction cone, ``pyramidal`` or ``elliptic``.
        iterations: The constraint solver's iterations at most.
        tolerance: The solver's tolerance.
        ls_iterations: The solver's line-search iterations at most.
        noslip: Noslip iterations (0: off).
        timeconst: The contacts' solref time constant, s.
        dampratio: The contacts' solref damping ratio.
        dmin: The contacts' solimp d_min.
        dmax: The contacts' solimp d_max.
        width: The contacts' solimp width, m.
        motor: When the position loop computes the motor commands: ``control`` (each control step) or
            ``physics`` (each physics step).
    """

    integrator: str = DEFAULT_PHYSICS.integrator
    cone: str = DEFAULT_PHYSICS.cone
    iterations: int = DEFAULT_PHYSICS.iterations
    tolerance: float = DEFAULT_PHYSICS.tolerance
    ls_iterations: int = 8
    noslip: int = 0
    timeconst: float = 0.02
    dampratio: float = 1.0
    dmin: float = 0.9
    dmax: float = 0.95
    width: float = 0.001
    motor: str = "control"

    def __post_init__(self) -> None:
        if self.integrator not in _INTEGRATORS:
            raise ValueError(f"integrator must be one of {sorted(_INTEGRATORS)}, got {self.integrator!r}")
        if self.cone not in _CONES:
            raise ValueError(f"cone must be one of {sorted(_CONES)}, got {self.cone!r}")
        if self.motor not in _MOTOR_RATES:
            raise ValueError(f"motor must be one of {list(_MOTOR_RATES)}, got {self.motor!r}")
        for name in ("iterations", "ls_iterations"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.noslip < 0:
            raise ValueError(f"noslip must be at least 0, got {self.noslip}")
        for name in ("tolerance", "timeconst", "dampratio", "width"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not 0 < self.dmin <= self.dmax < 1:
            raise ValueError(f"solimp needs 0 < dmin <= dmax < 1, got dmin={self.dmin}, dmax={self.dmax}")

    @classmethod
    def parse(cls, text: str) -> Setting:
        """The setting of ``today`` or ``KEY=VALUE,...`` (module docstring).

        Raises:
            ValueError: On an unknown key or a bad value.

        Example:
            >>> Setting.parse("cone=elliptic,iterations=50").label
            'cone=elliptic,iterations=50'
            >>> Setting.parse("today") == Setting()
            True
        """
        text = text.strip()
        if text == "today":
            return cls()
        fields = {f.name: f for f in dataclasses.fields(cls)}
        changes: dict[str, Any] = {}
        for item in text.split(","):
            key, sep, value = item.partition("=")
            key = key.strip()
            if not sep or key not in fields:
                raise ValueError(f"expected KEY=VALUE with KEY one of {list(fields)}, got {item!r}")
            kind = type(getattr(cls(), key))
            try:
                changes[key] = kind(value.strip()) if kind is not int else int(value.strip())
            except ValueError:
                raise ValueError(f"{key} must be a {kind.__name__}, got {value!r}") from None
        return cls(**changes)

    @property
    def label(self) -> str:
        """``today``, or the values that differ from today's as ``KEY=VALUE,...`` in the fields' order."""
        today = Setting()
        changed = [
            f"{f.name}={getattr(self, f.name):g}"
            if isinstance(getattr(self, f.name), float)
            else f"{f.name}={getattr(self, f.name)}"
            for f in dataclasses.fields(self)
            if getattr(self, f.name) != getattr(today, f.name)
        ]
        return ",".join(changed) or "today"

    @classmethod
    def of(cls, model: mujoco.MjModel) -> Setting:
        """The setting a compiled model has (the motor loop is the task's, ``control``), from its ``opt`` and the
        solref and solimp of its geoms, which must all be the same.

        Raises:
            ValueError: If its geoms' contact parameters differ, or its integrator or cone is not one of the keys.
        """
        solref, solimp = np.unique(model.geom_solref, axis=0), np.unique(model.geom_solimp, axis=0)
        if len(solref) != 1 or len(solimp) != 1:
            raise ValueError("the model's geoms have different contact parameters")
        integrator = {int(v): k for k, v in _INTEGRATORS.items()}[int(model.opt.integrator)]
        cone = {int(v): k for k, v in _CONES.items()}[int(model.opt.cone)]
        return cls(
            integrator=integrator,
            cone=cone,
            iterations=int(model.opt.iterations),
            tolerance=float(model.opt.tolerance),
            ls_iterations=int(model.opt.ls_iterations),
            noslip=int(model.opt.noslip_iterations),
            timeconst=float(solref[0, 0]),
            dampratio=float(solref[0, 1]),
            dmin=float(solimp[0, 0]),
            dmax=float(solimp[0, 1]),
            width=float(solimp[0, 2]),
        )

    @property
    def physics(self) -> Physics:
        """The package's part of this setting: integrator, cone, iterations and tolerance."""
        return Physics(self.integrator, self.cone, self.iterations, self.tolerance)

    @contextlib.contextmanager
    def applied(self, model: mujoco.MjModel) -> Iterator[None]:
        """Set this setting's physics on ``model`` for the duration of the block, then put every value back.

        The motor loop is not part of the model: :func:`run_episode` runs it.
        """
        opt = model.opt
        saved = (
            int(opt.integrator),
            int(opt.cone),
            int(opt.iterations),
            float(opt.tolerance),
            int(opt.ls_iterations),
            int(opt.noslip_iterations),
            model.geom_solref.copy(),
            model.geom_solimp.copy(),
        )
        try:
            opt.integrator = _INTEGRATORS[self.integrator]
            opt.cone = _CONES[self.cone]
            opt.iterations = self.iterations
            opt.tolerance = self.tolerance
            opt.ls_iterations = self.ls_iterations
            opt.noslip_iterations = self.noslip
            model.geom_solref[:] = (self.timeconst, self.dampratio)
            model.geom_solimp[:, :3] = (self.dmin, self.dmax, self.width)
            yield
        finally:
            (
                opt.integrator,
                opt.cone,
                opt.iterations,
                opt.tolerance,
                opt.ls_iterations,
                opt.noslip_iterations,
                model.geom_solref[:],
                model.geom_solimp[:],
            ) = saved


class PhysicsRateLoop:
    """The position loop run before every physics step, in MuJoCo's control callback.

    The task's controller writes K·(q* − q₀) into ``ctrl`` at the start of each control step, with q₀ the joint
    angles it read; at the first physics step of a control step (``tick`` marks it, from the episode's
    ``on_step``, and the episode's start, at time 0), the callback recovers the gait's targets q* = ctrl/K + q₀,
    and at every model evaluation it writes K·(q* − q) with the angles q of that moment. ``hold=True`` recovers
    the targets and changes nothing: the episode is then today's, bit for bit (tested), which checks the recovery.
    """

    def __init__(self, hold: bool = False) -> None:
        self._hold = hold
        self._new_tick = True
        self._targets = np.empty(0)  # set at the episode's first model evaluation, at time 0
        self._state: BipedState | None = None

    def tick(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """The episode's ``on_step``: the next callback starts a control step."""
        self._new_tick = True

    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        state = self._state
        if state is None or state.data is not data:
            state = self._state = BipedState(model, data)
        angles = state.joint_angles
        if self._new_tick or data.time == 0.0:
            self._targets = data.ctrl / POSITION_GAIN + angles
            self._new_tick = False
            return
        if not self._hold:
            np.subtract(self._targets, angles, out=data.ctrl)
            data.ctrl *= POSITION_GAIN


@dataclass(frozen=True)
class GaitEntry:
    """A gait measured: its label, where it came from, its 9 parameters and its reflex gains (nonzero only)."""

    label: str
    source: str
    params: tuple[float, ...]
    gains: dict[str, float]


def _entry(label: str, source: str, params: Any, gains: dict[str, float]) -> GaitEntry:
    values = tuple(float(v) for v in check_params(params))
    return GaitEntry(label, source, values, {k: float(v) for k, v in gains.items() if v})


def load_gaits(sources: Sequence[str]) -> list[GaitEntry]:
    """The gaits of ``--gaits``: ``presets``, a preset's name, ``stand``, a gait file or a parameters file (module
    docstring).

    Raises:
        AllianceError: On an unknown name, or a file that is not one of the two kinds.
    """
    gaits: list[GaitEntry] = []
    for source in sources:
        if source == "presets":
            gaits += [_entry(name, "preset", g.params, dict(g.gains)) for name, g in GAITS.items()]
            continue
        if source == "stand":
            params = (*REFERENCE_GAIT[:-1], 0.0)
            gaits.append(_entry("stand", "the reference gait with ema 0: its commands stay 0, it stands", params, {}))
            continue
        if source in GAITS:
            gait = named_gait(source)
            gaits.append(_entry(source, "preset", gait.params, dict(gait.gains)))
            continue
        path = Path(source)
        try:
            content = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise AllianceError(
                f"--gaits {source}: not a preset ({', '.join(GAITS)}) nor a JSON file ({exc})"
            ) from None
        if not isinstance(content, dict) or not content:
            raise AllianceError(f"--gaits {source}: expected a JSON object")
        if "gait_list" in content:  # this tool's own output: the same gaits again
            gaits += [_entry(g["label"], g["source"], g["params"], g["gains"]) for g in content["gait_list"]]
            continue
        if "params" in content:  # one gait, as alliance optimize writes it
            given = content["params"]
            values = [given[name] for name in PARAMETER_NAMES] if isinstance(given, dict) else given
            label = str(content.get("run") or path.stem)
            gaits.append(_entry(label, source, values, gait_gains({}, source, content=content)))
            continue
        for label, row in content.items():
            if not isinstance(row, dict) or "params" not in row:
                raise AllianceError(f'--gaits {source}: {label!r} has no "params"')
            gaits.append(_entry(str(label), source, row["params"], gait_gains({}, source, content=row)))
    labels = [g.label for g in gaits]
    duplicates = sorted({label for label in labels if labels.count(label) > 1})
    if duplicates:
        raise AllianceError(f"--gaits: the same label twice: {duplicates}")
    return gaits


def run_episode(gait: GaitEntry, setting: Setting, step_ms: float, duration: float) -> dict[str, Any]:
    """One unperturbed episode of ``gait`` under ``setting`` at a step of ``step_ms``: its outcome and CPU time."""
    task = WalkTask(timestep=step_ms / 1000.0, duration=duration, reflexes=gait.gains, physics=setting.physics)
    loop = PhysicsRateLoop() if setting.motor == "physics" else None
    row: dict[str, Any] = {"gait": gait.label, "setting": setting.label, "step_ms": step_ms, "duration": duration}
    with setting.applied(task.model):
        if loop is not None:
            mujoco.set_mjcb_control(loop)
        start = time.process_time()
        try:
            outcome = task.run(gait.params, on_step=loop.tick if loop is not None else None)
        except SimulationDiverged as exc:
            row.update(diverged=str(exc), cpu_s=round(time.process_time() - start, 4))
            return row
        finally:
            if loop is not None:
                mujoco.set_mjcb_control(None)
        cpu = time.process_time() - start
    row.update(
        diverged=None,
        fell=outcome.fell,
        fall_time=outcome.fall_time,
        distance=outcome.distance,
        speed=outcome.speed,
        energy=outcome.energy,
        walk_direction=outcome.walk_direction,
        sim_time=outcome.sim_time,
        cpu_s=cpu,
    )
    return rounded(row)


#: Decimals kept of an episode's figures: nm and nm/s (a jittered copy's differ in the µm), µJ, 0.01°, 0.1 ms of
#: CPU (the JSON of a full measurement stays a few hundred kB; every table is read from the rounded figures,
#: resumed or not).
_DECIMALS = {"distance": 9, "speed": 9, "energy": 6, "walk_direction": 2, "cpu_s": 4}


def rounded(row: dict[str, Any]) -> dict[str, Any]:
    """An episode's row with its figures rounded to :data:`_DECIMALS`."""
    return {k: round(v, _DECIMALS[k]) if k in _DECIMALS and v is not None else v for k, v in row.items()}


def _dumps(out: dict[str, Any]) -> str:
    """JSON of the output, one item per line in its lists."""
    lines = []
    for key, value in out.items():
        if isinstance(value, list) and value:
            items = ",\n".join(f"  {json.dumps(item)}" for item in value)
            lines.append(f" {json.dumps(key)}: [\n{items}\n ]")
        else:
            lines.append(f" {json.dumps(key)}: {json.dumps(value)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def parse_plan(text: str, default_steps: Sequence[float]) -> tuple[Setting, tuple[float, ...]]:
    """A setting and its steps, ms, from ``SETTING[@STEP,STEP...]``.

    Raises:
        ValueError: On a bad setting or step.

    Example:
        >>> setting, steps = parse_plan("cone=elliptic@2,0.5", (2.0,))
        >>> setting.cone, steps
        ('elliptic', (2.0, 0.5))
    """
    body, sep, steps = text.rpartition("@") if "@" in text else (text, "", "")
    return Setting.parse(body), (_steps(steps) if sep else tuple(default_steps))


def _steps(text: str) -> tuple[float, ...]:
    try:
        steps = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"steps must be comma-separated numbers of ms, got {text!r}") from None
    if not steps or not all(math.isfinite(s) and s > 0 for s in steps):
        raise ValueError(f"steps must be positive numbers of ms, got {text!r}")
    return steps


def _key(row: dict[str, Any]) -> tuple[str, str, float, float]:
    return (row["gait"], row["setting"], float(row["step_ms"]), float(row["duration"]))


def agrees(row: dict[str, Any], ref: dict[str, Any], tolerance: float) -> bool:
    """Whether an episode agrees with the reference's: both walk or both fall, speeds within ``tolerance`` m/s
    (a diverged episode agrees with none)."""
    if row["diverged"] or ref["diverged"]:
        return False
    return row["fell"] == ref["fell"] and abs(row["speed"] - ref["speed"]) <= tolerance


def jittered(gait: GaitEntry, copy: int, scale: float) -> GaitEntry:
    """Copy ``copy`` (1, 2, ...) of a gait with each parameter p made p·(1 + scale·u), u uniform in [−1, 1] drawn
    from seed ``copy`` (the same for every gait), kept within the parameters' bounds.

    Example:
        >>> g = GaitEntry("r", "preset", tuple(REFERENCE_GAIT), {})
        >>> j = jittered(g, 1, 1e-6)
        >>> j.label, max(abs(a / b - 1) for a, b in zip(j.params, g.params) if b) <= 1e-6
        ('r ~1', True)
    """
    u = np.random.default_rng(copy).uniform(-1.0, 1.0, len(gait.params))
    low, high = np.array(PARAMETER_BOUNDS).T
    params = np.clip(np.array(gait.params) * (1.0 + scale * u), low, high)
    source = f"{gait.label}, each parameter p·(1 + {scale:g}·u), u uniform in [-1, 1] from seed {copy}"
    return GaitEntry(f"{gait.label} ~{copy}", source, tuple(float(v) for v in params), dict(gait.gains))


def determinate(
    runs: dict[tuple, dict[str, Any]],
    gait: GaitEntry,
    copies: int,
    reference: tuple[Setting, float],
    duration: float,
    tolerance: float,
) -> bool | None:
    """Whether a gait's outcome is determined at the reference: every jittered copy agrees with the reference's
    episode (``None`` without copies). A gait whose walk or fall turns on the sixth digit of its parameters has
    no outcome any finer physics could converge to."""
    if copies == 0:
        return None
    setting, step = reference
    ref = runs[(gait.label, setting.label, step, duration)]
    return all(
        agrees(runs[(f"{gait.label} ~{j}", setting.label, step, duration)], ref, tolerance)
        for j in range(1, copies + 1)
    )


def summarize(
    runs: dict[tuple, dict[str, Any]],
    gaits: Sequence[GaitEntry],
    plan: Sequence[tuple[Setting, tuple[float, ...]]],
    reference: tuple[Setting, float],
    duration: float,
    tolerance: float,
    copies: int = 0,
) -> list[dict[str, Any]]:
    """Per setting and step: the gaits that agree with the reference (all of them, and those whose outcome is
    determinate), the walks and falls it gets wrong, the speed and energy differences and the cost."""
    ref_setting, ref_step = reference
    refs = {g.label: runs[(g.label, ref_setting.label, ref_step, duration)] for g in gaits}
    fixed = {g.label: determinate(runs, g, copies, reference, duration, tolerance) for g in gaits}
    today = [runs.get((g.label, "today", 2.0, duration)) for g in gaits]
    base = _cost([r for r in today if r is not None]) if all(r is not None for r in today) else None
    summary = []
    for setting, steps in plan:
        finest = min(steps)
        own = [runs[(g.label, setting.label, finest, duration)] for g in gaits]
        for step in steps:
            rows = [runs[(g.label, setting.label, step, duration)] for g in gaits]
            pairs = [(r, refs[g.label], fixed[g.label]) for r, g in zip(rows, gaits)]
            valid = [(r, f, d) for r, f, d in pairs if not (r["diverged"] or f["diverged"])]
            dv = [abs(r["speed"] - f["speed"]) for r, f, d in valid if d is not False]
            both = [(r["energy"], f["energy"]) for r, f, _ in valid if not (r["fell"] or f["fell"])]
            cost = _cost(rows)
            summary.append(
                {
                    "setting": setting.label,
                    "step_ms": step,
                    "gaits": len(gaits),
                    "agree": sum(agrees(r, f, tolerance) for r, f, _ in pairs),
                    "determinate": sum(d is True for d in fixed.values()) if copies else None,
                    "agree_determinate": sum(agrees(r, f, tolerance) for r, f, d in pairs if d) if copies else None,
                    "walks_where_reference_falls": sum(f["fell"] and not r["fell"] for r, f, _ in valid),
                    "falls_where_reference_walks": sum(r["fell"] and not f["fell"] for r, f, _ in valid),
                    "walks": sum(not r["fell"] for r, _, _ in valid),
                    "diverged": sum(bool(r["diverged"]) for r in rows),
                    # over the determinate gaits (all, without copies): the others' speeds say nothing of the step
                    "mean_abs_dspeed": float(np.mean(dv)) if dv else None,
                    "max_abs_dspeed": float(np.max(dv)) if dv else None,
                    # Σ|E − E_ref| / Σ E_ref over the gaits that walk in both: the error of an energy budget's J
                    "rel_denergy": sum(abs(e - f) for e, f in both) / sum(f for _, f in both) if both else None,
                    # the same setting at its finest step here: whether the step has converged for this setting
                    "own_finest_ms": finest if step != finest else None,
                    "agree_own_finest": sum(agrees(r, f, tolerance) for r, f in zip(rows, own))
                    if step != finest
                    else None,
                    "cpu_s_per_episode": cost,
                    "cpu_ratio": cost / base if base else None,
                }
            )
    return summary


def _cost(rows: Sequence[dict[str, Any]]) -> float:
    """CPU seconds per 20 s of simulated time over ``rows`` (a diverged episode counts its time, not its span)."""
    simulated = sum(r["sim_time"] for r in rows if not r["diverged"])
    cpu = sum(r["cpu_s"] for r in rows if not r["diverged"])
    return cpu / simulated * 20.0 if simulated else float("nan")


def _cell(row: dict[str, Any] | None) -> str:
    if row is None:
        return "–"
    if row["diverged"]:
        return "diverged"
    direction = "–" if row["walk_direction"] is None else f"{row['walk_direction']:+.0f}°"
    text = f"{row['speed']:.3f} m/s, {row['energy']:.0f} J, {direction}"
    return f"**falls {row['fall_time']:g} s** ({text})" if row["fell"] else text


def gait_table(
    runs: dict[tuple, dict[str, Any]],
    gaits: Sequence[GaitEntry],
    steps: Sequence[float],
    reference: tuple[Setting, float],
    duration: float,
    tolerance: float,
    copies: int = 0,
) -> str:
    """Markdown: per gait, today's setting at each step and the reference (speed, energy, walk direction), and
    how many of its jittered copies agree with the reference."""
    ref_setting, ref_step = reference
    head = [f"today, {s:g} ms" for s in steps] + [f"reference ({ref_setting.label}, {ref_step:g} ms)"]
    if copies:
        head.append("jittered copies that agree")
    lines = ["| gait | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    for g in gaits:
        cells = [_cell(runs.get((g.label, "today", s, duration))) for s in steps]
        ref = runs[(g.label, ref_setting.label, ref_step, duration)]
        cells.append(_cell(ref))
        if copies:
            copy_rows = [runs[(f"{g.label} ~{j}", ref_setting.label, ref_step, duration)] for j in range(1, copies + 1)]
            agree = sum(agrees(r, ref, tolerance) for r in copy_rows)
            cells.append(f"{agree}/{copies}" if agree == copies else f"**{agree}/{copies}**")
        lines.append(f"| {g.label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def setting_table(summary: Sequence[dict[str, Any]], tolerance: float) -> str:
    """Markdown: per setting and step, the agreement with the reference and the cost."""
    determinate = summary[0]["determinate"] if summary else None
    lines = [
        f"| setting | step | agree (same walk/fall, speed within {tolerance:g} m/s) |"
        + (f" agree, of the {determinate} determinate |" if determinate is not None else "")
        + " walks where the reference falls | falls where it walks | mean abs Δspeed, m/s | max abs Δspeed, m/s |"
        " abs Δenergy (Σ over the gaits that walk in both) | agree with its own finest step |"
        " CPU s per 20 s episode | × today at 2 ms |",
        "|---|---|---|" + ("---|" if determinate is not None else "") + "---|---|---|---|---|---|---|---|",
    ]
    for s in summary:
        n = s["gaits"]
        mean = "–" if s["mean_abs_dspeed"] is None else f"{s['mean_abs_dspeed']:.3f}"
        most = "–" if s["max_abs_dspeed"] is None else f"{s['max_abs_dspeed']:.3f}"
        energy = "–" if s["rel_denergy"] is None else f"{100 * s['rel_denergy']:.1f}%"
        ratio = "–" if s["cpu_ratio"] is None else f"{s['cpu_ratio']:.2f}"
        diverged = f" ({s['diverged']} diverged)" if s["diverged"] else ""
        own = "–" if s["own_finest_ms"] is None else f"{s['agree_own_finest']}/{n} (at {s['own_finest_ms']:g} ms)"
        fixed = f" {s['agree_determinate']}/{s['determinate']} |" if determinate is not None else ""
        lines.append(
            f"| {s['setting']} | {s['step_ms']:g} ms | {s['agree']}/{n}{diverged} |{fixed} "
            f"{s['walks_where_reference_falls']} | {s['falls_where_reference_walks']} | {mean} | {most} | {energy} | "
            f"{own} | {s['cpu_s_per_episode']:.2f} | {ratio} |"
        )
    return "\n".join(lines)


def machine() -> str:
    """The machine, in words: cores, architecture, MuJoCo version (MuJoCo runs on the CPU)."""
    return f"{os.cpu_count()}-core {platform.machine()}, no GPU used, MuJoCo {mujoco.__version__}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.rsplit("\n\n", 1)[-1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--gaits",
        nargs="+",
        default=["presets"],
        metavar="GAIT",
        help="presets (the reference and every named gait), a preset's name, stand, a gait file (label -> "
        '{"params": ...}), a parameters file of alliance optimize or this tool\'s --json (default: presets)',
    )
    parser.add_argument(
        "--steps",
        default=",".join(f"{s:g}" for s in STEPS_MS),
        help="physics steps of today's setting, ms (default: 2,1,0.5,0.25)",
    )
    parser.add_argument(
        "--reference", default=REFERENCE, help=f"the setting compared with, SETTING@STEP (default: {REFERENCE})"
    )
    parser.add_argument(
        "--settings",
        nargs="*",
        default=list(SETTINGS),
        metavar="SETTING[@STEPS]",
        help="the settings to measure, each KEY=VALUE,... with its steps in ms after @ (default: --setting-steps); "
        "default: each axis around today's (see SETTINGS in the source)",
    )
    parser.add_argument(
        "--setting-steps", default="2,1,0.5", help="steps of a setting without @, ms (default: 2,1,0.5)"
    )
    parser.add_argument("--duration", type=float, default=20.0, help="episode, s (default: 20, the paper's)")
    parser.add_argument(
        "--tolerance", type=float, default=0.05, help="speed difference that agrees, m/s (default: 0.05)"
    )
    parser.add_argument(
        "--jitter",
        type=int,
        default=4,
        metavar="N",
        help="copies of each gait, its parameters jittered by --jitter-scale, run at the reference: a gait is "
        "determinate when all agree with it (default: 4; 0: none)",
    )
    parser.add_argument(
        "--jitter-scale", type=float, default=1e-6, help="relative jitter of the parameters (default: 1e-6)"
    )
    parser.add_argument("--json", metavar="FILE", help="write every episode and the summaries as JSON")
    parser.add_argument("--resume", action="store_true", help="with --json: keep the episodes FILE holds already")
    parser.add_argument("--write", metavar="FILE.md", help="write the tables as Markdown")
    args = parser.parse_args(argv)

    try:
        today = Setting.of(WalkTask().model)
        if today != Setting():
            raise AllianceError(f"the task's model is no longer today's setting of this tool: {today}")
        steps = _steps(args.steps)
        setting_steps = _steps(args.setting_steps)
        ref_setting, ref_steps = parse_plan(args.reference, ())
        if len(ref_steps) != 1:
            raise ValueError(f"--reference needs one step after @, got {args.reference!r}")
        reference = (ref_setting, ref_steps[0])
        plan = [(Setting(), steps)] + [parse_plan(text, setting_steps) for text in args.settings]
        gaits = load_gaits(args.gaits)
        for name, value in (("--tolerance", args.tolerance), ("--jitter-scale", args.jitter_scale)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a number >= 0, got {value}")
        if args.jitter < 0:
            raise ValueError(f"--jitter must be >= 0, got {args.jitter}")
        WalkTask(duration=args.duration)
    except (ValueError, AllianceError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    copies = [jittered(g, j, args.jitter_scale) for g in gaits for j in range(1, args.jitter + 1)]

    runs: dict[tuple, dict[str, Any]] = {}
    if args.resume and args.json and Path(args.json).exists():
        saved = json.loads(Path(args.json).read_text(encoding="utf-8"))
        # an episode is kept only where its gait is still the same gait under the same label
        known = saved.get("gait_list", []) + saved.get("jittered", [])
        same = {g.label for g in gaits + copies if json.loads(json.dumps(dataclasses.asdict(g))) in known}
        runs = {_key(row): rounded(row) for row in saved.get("runs", []) if row["gait"] in same}
    measured = [(ref_setting, (reference[1],), gaits + copies), *((s, st, gaits) for s, st in plan)]
    # the tables end with the reference itself: agreement by definition, and its cost
    shown = [*plan, (ref_setting, (reference[1],))]

    def save() -> None:
        if not args.json:
            return
        done = all(
            (g.label, s.label, step, args.duration) in runs
            for s, steps_, group in measured
            for step in steps_
            for g in group
        )
        out = {
            "tool": "research/physics_convergence.py",
            "machine": machine(),
            "cpu_note": "time.process_time of this process; the machine's 2 cores were shared with other work, "
            "so the ratios to today's setting are the figures to read",
            "problem_version": PROBLEM_VERSION,
            "duration": args.duration,
            "tolerance": args.tolerance,
            "reference": f"{ref_setting.label}@{reference[1]:g}",
            "jitter": {"copies": args.jitter, "scale": args.jitter_scale},
            "gait_list": [dataclasses.asdict(g) for g in gaits],
            "jittered": [dataclasses.asdict(g) for g in copies],
            "determinate": {
                g.label: determinate(runs, g, args.jitter, reference, args.duration, args.tolerance) for g in gaits
            }
            if done
            else None,
            "summary": summarize(runs, gaits, shown, reference, args.duration, args.tolerance, args.jitter)
            if done
            else None,
            "runs": sorted(runs.values(), key=lambda r: (r["setting"], r["step_ms"], r["gait"])),
        }
        Path(args.json).write_text(_dumps(out), encoding="utf-8")

    started = time.process_time()
    for setting, steps_, group in measured:
        for step in steps_:
            for g in group:
                key = (g.label, setting.label, step, args.duration)
                if key not in runs:
                    runs[key] = run_episode(g, setting, step, args.duration)
            print(
                f"measured {setting.label} at {step:g} ms ({time.process_time() - started:.0f} CPU s so far)",
                file=sys.stderr,
            )
        save()

    summary = summarize(runs, gaits, shown, reference, args.duration, args.tolerance, args.jitter)
    jitter = (
        f" A gait is determinate when its {args.jitter} copies, each parameter p made "
        f"p·(1 + {args.jitter_scale:g}·u), all agree with it at the reference; the speed differences are over the "
        "determinate gaits."
        if args.jitter
        else ""
    )
    text = (
        f"Machine: {machine()}; {len(gaits)} gaits, the paper's unperturbed {args.duration:g} s episode; CPU time "
        "of this process (time.process_time), on cores shared with other work: read the ratios.\n\n"
        "Today's setting at each step, and the reference (speed, energy, walk direction relative to heading):\n\n"
        + gait_table(runs, gaits, steps, reference, args.duration, args.tolerance, args.jitter)
        + f"\n\nEach setting against the reference ({ref_setting.label} at {reference[1]:g} ms).{jitter}\n\n"
        + setting_table(summary, args.tolerance)
        + "\n"
    )
    print(text, end="")
    if args.write:
        Path(args.write).write_text(text, encoding="utf-8")
    save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
