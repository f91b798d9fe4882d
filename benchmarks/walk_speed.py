"""How fast is one episode of the walking task, against MuJoCo stepping the same model on its own?

Prints, for the reference gait on the paper's scenario (20 s):

- ms per episode (median of the repeats) and the real-time factor (simulated s per wall s);
- MuJoCo's own cost of the same number of physics steps, two ways, measured interleaved with the
  episodes in this one process:
  ``nstep``: ``mujoco.mj_step(model, data, nstep=n)`` from the episode's initial state, the controls held
  at the first control step's (the issue's definition);
  ``replay``: the episode's recorded controls, one ``mj_step(..., nstep=substeps)`` per control step (the
  same contacts as the episode, no Python per physics step);
- the ratio episode / MuJoCo for both (the requirement: at most 1.25 against ``nstep``);
- episodes per second with 1 and 2 processes (reference gait; and random parameter sets, most of which
  fall early and are cheap).

Run:  python benchmarks/walk_speed.py [--repeats 15] [--timestep 0.002]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

import mujoco
import numpy as np

from alliance.walk import GAIT_PARAMETERS, REFERENCE_GAIT, WalkTask
from alliance.walk.task import _data_for


def _episode(args) -> bool:
    timestep, params = args
    return WalkTask(timestep=timestep).run(params).fell


def _throughput(timestep: float, params_list, workers: int) -> float:
    with ProcessPoolExecutor(workers) as pool:
        list(pool.map(_episode, [(timestep, params_list[0])] * workers))  # warm up: build the models
        start = time.perf_counter()
        list(pool.map(_episode, [(timestep, p) for p in params_list]))
        return len(params_list) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--timestep", type=float, default=None, help="physics step, s (default: the task's)")
    parser.add_argument("--episodes", type=int, default=16, help="episodes per throughput measurement")
    args = parser.parse_args()

    task = WalkTask() if args.timestep is None else WalkTask(timestep=args.timestep)
    model, data = _data_for(task.timestep)
    n_steps = task.n_control_steps * task.substeps
    controls = []
    outcome = task.run(REFERENCE_GAIT, on_step=lambda m, d: controls.append(d.ctrl.copy()))
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, MuJoCo {mujoco.__version__}"
    )
    print(
        f"model {model.nq} qpos, {model.nv} dof, {model.nu} motors; step {task.timestep * 1e3:g} ms, "
        f"{task.substeps} per 20 ms control step, {n_steps} physics steps per 20 s episode"
    )
    print(f"reference gait: {outcome.speed:.3f} m/s, {outcome.energy:.1f} J, fell: {outcome.fell}")

    episode, nstep, replay = [], [], []
    for _ in range(args.repeats):
        start = time.perf_counter()
        task.run(REFERENCE_GAIT)
        episode.append(time.perf_counter() - start)

        task.initial_state(model, data)
        data.ctrl[:] = controls[0]
        start = time.perf_counter()
        mujoco.mj_step(model, data, nstep=n_steps)
        nstep.append(time.perf_counter() - start)

        task.initial_state(model, data)
        start = time.perf_counter()
        for ctrl in controls:
            data.ctrl[:] = ctrl
            mujoco.mj_step(model, data, nstep=task.substeps)
        replay.append(time.perf_counter() - start)

    t_ep, t_nstep, t_replay = (statistics.median(v) for v in (episode, nstep, replay))
    print(
        f"episode:            {t_ep * 1e3:8.1f} ms  (min {min(episode) * 1e3:.1f}), "
        f"real-time factor {task.duration / t_ep:.0f}x, {t_ep / n_steps * 1e6:.1f} us per physics step"
    )
    print(f"mj_step nstep=n:    {t_nstep * 1e3:8.1f} ms  ratio episode/nstep  = {t_ep / t_nstep:.3f}")
    print(f"mj_step replay:     {t_replay * 1e3:8.1f} ms  ratio episode/replay = {t_ep / t_replay:.3f}")

    rng = np.random.default_rng(0)
    low = np.array([p.low for p in GAIT_PARAMETERS])
    high = np.array([p.high for p in GAIT_PARAMETERS])
    reference = [REFERENCE_GAIT] * args.episodes
    random = [tuple(low + (high - low) * rng.random(9)) for _ in range(4 * args.episodes)]
    for workers in (1, 2):
        ref_rate = _throughput(task.timestep, reference, workers)
        rnd_rate = _throughput(task.timestep, random, workers)
        print(
            f"{workers} process(es): {ref_rate:6.2f} episodes/s (reference gait, 20 s each), "
            f"{rnd_rate:6.1f} episodes/s (uniform random parameters, most fall early)"
        )


if __name__ == "__main__":
    main()
