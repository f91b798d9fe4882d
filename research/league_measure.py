"""How far the league's server can be trusted as an episode: reproducibility, agreement with in-process, energy.

For ``--gaits`` gaits drawn around the robot's reference gait (each parameter moved by a normal step of
``--spread`` of its range, clipped; seed ``--seed``), and the reference gait itself:

- **the same gait again**: each gait twice more on the same server (after other episodes ran there), and once on a
  server started for it: is the outcome bit for bit the first one, and if not, by how much does the final distance
  move;
- **in-process against the server**: the same gait in-process (the league's model files on this project's MuJoCo,
  the server's 5 ms step): does it fall the same, and by how much do the distance and the agent's energy differ;
- **energy**: in-process, the agent's energy (the PD law's power at the 50 Hz perceptions, :mod:`alliance.walk.league.agent`)
  against MuJoCo's exact actuator energy over every 5 ms step.

Writes one JSON file (``--out``; docs/research/data/league-measurements.json) with every episode's numbers and a
summary, which docs/research/league.md quotes. Run from the repository root, the league's server installed::

    python research/league_measure.py K1 --gaits 40 --out docs/research/data/league-measurements.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from pathlib import Path

import numpy as np

from alliance.walk.gait import PARAMETER_BOUNDS
from alliance.walk.league import LeagueTask, league_install, robot_spec
from alliance.walk.league.server import LeagueServer


def gaits_around(reference, n: int, spread: float, seed: int) -> list[list[float]]:
    rng = np.random.default_rng(seed)
    low, high = np.array(PARAMETER_BOUNDS).T
    out = [list(map(float, reference))]
    for _ in range(n):
        x = np.clip(np.array(reference) + rng.normal(0.0, spread, 9) * (high - low), low, high)
        out.append(x.tolist())
    return out


def measure(robot: str, n: int, spread: float, seed: int) -> dict:
    install = league_install()
    reference = robot_spec(robot).reference_gait
    gaits = gaits_around(reference, n, spread, seed)
    shared = LeagueServer(install)
    rows = []
    began = time.monotonic()
    try:
        on_shared = LeagueTask(robot, league=str(shared.address))
        inprocess = LeagueTask(robot, league="inprocess")
        for gait in gaits:
            first = on_shared.run(gait)
            rows.append({"gait": gait, "first": first.distance, "fell": first.fell, "energy": first.energy})
        for row in rows:  # again, on the same server, after every other gait ran there
            row["again"] = on_shared.run(row["gait"]).distance
        for row in rows:
            fresh = LeagueServer(install)
            try:
                row["fresh"] = dataclasses.replace(on_shared, league=str(fresh.address)).run(row["gait"]).distance
            finally:
                fresh.stop()
            episode = inprocess.episode(row["gait"])
            row["inprocess"] = episode.outcome.distance
            row["inprocess_fell"] = episode.outcome.fell
            row["inprocess_energy"] = episode.outcome.energy
            row["exact_energy"] = float(sum(episode.exact_energy))
    finally:
        shared.stop()

    def moved(key: str) -> list[float]:
        return [abs(r[key] - r["first"]) for r in rows]

    walked = [r for r in rows if not r["fell"] and not r["inprocess_fell"]]
    ratio = [r["inprocess_energy"] / r["exact_energy"] for r in rows if r["exact_energy"] > 1.0]
    summary = {
        "gaits": len(rows),
        "fell_on_the_server": sum(r["fell"] for r in rows),
        "identical_again": sum(r["again"] == r["first"] for r in rows),
        "identical_fresh": sum(r["fresh"] == r["first"] for r in rows),
        "moved_again_max_m": max(moved("again")),
        "moved_again_median_m": statistics.median(moved("again")),
        "moved_fresh_max_m": max(moved("fresh")),
        "same_fall_inprocess": sum(r["fell"] == r["inprocess_fell"] for r in rows),
        "inprocess_within_1cm": sum(abs(r["inprocess"] - r["first"]) < 0.01 for r in rows),
        "inprocess_moved_median_m": statistics.median(abs(r["inprocess"] - r["first"]) for r in rows),
        "inprocess_moved_max_m": max(abs(r["inprocess"] - r["first"]) for r in rows),
        "walked_both": len(walked),
        "walked_within_1cm": sum(abs(r["inprocess"] - r["first"]) < 0.01 for r in walked),
        "energy_agent_over_exact_median": statistics.median(ratio),
        "energy_agent_over_exact_range": [min(ratio), max(ratio)],
        "reference": rows[0],
        "seconds": round(time.monotonic() - began, 1),
    }
    return {"robot": robot, "spread": spread, "seed": seed, "summary": summary, "rows": rows}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="Output: the summary on stdout; with --out, every episode and the summary in FILE.json by robot "
        "(docs/research/data/league-measurements.json, which docs/research/league.md quotes).",
    )
    parser.add_argument("robot", choices=("K1", "T1"))
    parser.add_argument("--gaits", type=int, default=40)
    parser.add_argument("--spread", type=float, default=0.1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", metavar="FILE.json")
    args = parser.parse_args(argv)
    data = measure(args.robot, args.gaits, args.spread, args.seed)
    print(json.dumps(data["summary"], indent=2))
    if args.out:
        path = Path(args.out)
        existing = json.loads(path.read_text()) if path.exists() else {}
        existing[args.robot] = data
        path.write_text(json.dumps(existing, indent=1) + "\n")


if __name__ == "__main__":
    main()
