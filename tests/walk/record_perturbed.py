"""Record the perturbed episodes of ``perturbed_episodes.json`` (bit for bit; see test_perturbed_recorded.py).

Run only when a new robot, task, gait or perturbation version is declared on purpose:

    python tests/walk/record_perturbed.py

The recorded robust runs and validations resume and reproduce only while these episodes are unchanged.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from record_unperturbed import outcome_record

from alliance.walk import PROBLEM_VERSION, REFERENCE_GAIT, WalkTask
from alliance.walk.perturb import DEFAULT, START, Perturbation

#: docs/research/data/robust-gait-81.json
GAIT_81 = (
    0.3571790889530455,
    8.264472202744482,
    3.280030818050506,
    16.761274690626145,
    7.98834502625567,
    0.3494521897128218,
    26.132665098986266,
    2.065041752765457,
    0.08419459691649278,
)
#: alliance validate's perturbation: the default one with its physics steps off (each episode runs at each step)
HELD_OUT = dataclasses.replace(DEFAULT, timesteps=None)
#: #81's held-out episode 60 of validation seed 0: it falls at 20.0 s, and it did not when OpenBLAS's AVX-512
#: kernel summed the feet's extents for the start height (see BipedState.lowest_sole)
SEED_AT_THE_EDGE = 6298147195778389970
OUT = Path(__file__).with_name("data") / "perturbed_episodes.json"


def cases() -> list[dict]:
    """The recorded cases: the reference gait under each preset and step, #81 on a held-out episode."""
    return [
        {
            "name": "reference-default-3s",
            "params": list(REFERENCE_GAIT),
            "perturbation": DEFAULT.to_dict(),
            "seed": 0,
            "task": {"duration": 3.0},
        },
        {
            "name": "reference-default-1ms-2s",
            "params": list(REFERENCE_GAIT),
            "perturbation": HELD_OUT.to_dict(),
            "seed": 5,
            "task": {"duration": 2.0, "timestep": 0.001},
        },
        # the start height of seed 11's sample came out differently with OpenBLAS's SSE3 (Prescott) kernel
        {
            "name": "reference-held-out-11-3s",
            "params": list(REFERENCE_GAIT),
            "perturbation": HELD_OUT.to_dict(),
            "seed": 11,
            "task": {"duration": 3.0},
        },
        {
            "name": "reference-start-3s",
            "params": list(REFERENCE_GAIT),
            "perturbation": START.to_dict(),
            "seed": 2,
            "task": {"duration": 3.0},
        },
        {
            "name": "gait81-held-out-20s",
            "params": list(GAIT_81),
            "perturbation": HELD_OUT.to_dict(),
            "seed": SEED_AT_THE_EDGE,
            "task": {},
        },
    ]


def run_case(case: dict):
    """The case's episode."""
    task = WalkTask(**{k: tuple(v) if isinstance(v, list) else v for k, v in case["task"].items()})
    return task.episode(case["params"], Perturbation.parse(case["perturbation"]), case["seed"])


def main() -> None:
    records = []
    for case in cases():
        records.append({**case, "outcome": outcome_record(run_case(case))})
        print(case["name"], records[-1]["outcome"]["distance"], records[-1]["outcome"]["fell"], file=sys.stderr)
    OUT.write_text(json.dumps({"problem_version": PROBLEM_VERSION, "cases": records}, indent=1) + "\n")


if __name__ == "__main__":
    main()
