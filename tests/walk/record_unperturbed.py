"""Record the unperturbed episodes of ``unperturbed_episodes.json`` (bit for bit; see test_unperturbed.py).

Run only when a new robot, task or gait version is declared on purpose:

    python tests/walk/record_unperturbed.py

The recorded runs in SQLite resume only while these episodes are unchanged.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from alliance.walk import GAIT_PARAMETERS, PROBLEM_VERSION, REFERENCE_GAIT, WalkTask

# gait #3 of the CMA-ES search in docs/research/walking.md (as in test_walk_fast.py)
FAST_GAIT = (
    0.35520943602036703,
    21.534040721587164,
    19.856730493951314,
    8.553797605274985,
    13.094157404278853,
    3.0611059480961025,
    6.046764188546442,
    2.744912015911778,
    0.036991063110254595,
)
OUT = Path(__file__).with_name("data") / "unperturbed_episodes.json"


def cases() -> list[dict]:
    """The recorded cases: the reference gait on the paper's scenario, short episodes of random gaits."""
    rng = np.random.default_rng(20261215)
    low = np.array([p.low for p in GAIT_PARAMETERS])
    high = np.array([p.high for p in GAIT_PARAMETERS])
    random_gaits = [(low + (high - low) * rng.random(9)).tolist() for _ in range(3)]
    return [
        {"name": "reference-paper-20s", "params": list(REFERENCE_GAIT), "task": {}},
        {"name": "reference-1ms-2s", "params": list(REFERENCE_GAIT), "task": {"duration": 2.0, "timestep": 0.001}},
        {
            "name": "reference-left-3s",
            "params": list(REFERENCE_GAIT),
            "task": {"start": [0.0, 0.0], "heading": 90.0, "target": [0.0, 5.0], "duration": 3.0},
        },
        {"name": "fast-3-4s", "params": list(FAST_GAIT), "task": {"duration": 4.0}},
        *({"name": f"random-{i}-3s", "params": p, "task": {"duration": 3.0}} for i, p in enumerate(random_gaits)),
    ]


def outcome_record(o) -> dict:
    """What an episode gave, exactly: floats as JSON numbers (repr round-trips), the trajectory as a digest."""
    return {
        "distance": o.distance,
        "speed": o.speed,
        "energy": o.energy,
        "joint_energy": list(o.joint_energy),
        "fell": o.fell,
        "fall_time": o.fall_time,
        "sim_time": o.sim_time,
        "initial_distance": o.initial_distance,
        "trajectory_shape": list(o.trajectory.shape),
        "trajectory_last": o.trajectory[-1].tolist(),
        "trajectory_sha256": hashlib.sha256(np.ascontiguousarray(o.trajectory, dtype="<f8").tobytes()).hexdigest(),
    }


def main() -> None:
    records = []
    for case in cases():
        task = WalkTask(**{k: tuple(v) if isinstance(v, list) else v for k, v in case["task"].items()})
        records.append({**case, "outcome": outcome_record(task.run(case["params"]))})
        print(case["name"], records[-1]["outcome"]["distance"], records[-1]["outcome"]["fell"], file=sys.stderr)
    OUT.write_text(json.dumps({"problem_version": PROBLEM_VERSION, "cases": records}, indent=1) + "\n")


if __name__ == "__main__":
    main()
