"""Choosing the physics step: standing still for 20 s, and gaits rechecked at finer and coarser steps.

For each step (1, 2, 4, 5 ms: at most 5 ms, dividing the 20 ms control period) prints:

- standing still 20 s at the nominal pose (gait with ema = 0: the commands stay 0): drift of the torso on
  the ground, final height, motor energy (a force-limited motor that chatters shows up here), fell;
- the reference gait and the best gaits of a search file (``research/walk_search.py --out``): speed,
  energy and fall on the paper's scenario;
- the wall time of one episode.

Run:  python research/walk_timestep.py [walk_search.json] [--top 5]

Output: the tables on stdout, which the research record quotes for the choice of the physics step
(docs/research/); nothing is written.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from alliance.walk import REFERENCE_GAIT, WalkTask

STEPS = (0.001, 0.002, 0.004, 0.005)
STAND = (0.47, 14.0, 13.5, 9.0, 17.0, 5.0, 17.0, 0.0, 0.0)  # the reference gait with ema 0: stands


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.rsplit("\n\n", 1)[-1])
    parser.add_argument("search", nargs="?", help="JSON written by research/walk_search.py")
    parser.add_argument("--top", type=int, default=5)
    args = parser.parse_args(argv)
    gaits = [("reference", REFERENCE_GAIT)]
    if args.search:
        with open(args.search, encoding="utf-8") as handle:
            top = json.load(handle)["top10"][: args.top]
        gaits += [(f"search #{i + 1}", tuple(r["params"])) for i, r in enumerate(top)]

    print("standing still 20 s at the nominal pose")
    for dt in STEPS:
        o = WalkTask(timestep=dt).run(STAND)
        drift = float(np.hypot(*(o.trajectory[-1, :2] - o.trajectory[0, :2])))
        print(
            f"  step {dt * 1e3:g} ms: drift {drift * 1e3:6.2f} mm, heading change "
            f"{np.degrees(o.trajectory[-1, 2] - o.trajectory[0, 2]):+.4f} deg, energy {o.energy:.3f} J, fell {o.fell}"
        )
    print("gaits on the paper's scenario: speed m/s / energy J / fell, per step")
    print("  " + " " * 12 + "".join(f"{dt * 1e3:>22g} ms" for dt in STEPS))
    for name, params in gaits:
        cells = []
        for dt in STEPS:
            o = WalkTask(timestep=dt).run(params)
            cells.append(f"{o.speed:7.3f} {o.energy:7.0f} {'FELL' if o.fell else '  ok'}")
        print(f"  {name:12s}" + "".join(f"{c:>25s}" for c in cells))
    print("wall time of one reference episode")
    for dt in STEPS:
        task = WalkTask(timestep=dt)
        task.run(REFERENCE_GAIT)
        times = []
        for _ in range(3):
            start = time.perf_counter()
            task.run(REFERENCE_GAIT)
            times.append(time.perf_counter() - start)
        print(f"  step {dt * 1e3:g} ms: {min(times) * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
