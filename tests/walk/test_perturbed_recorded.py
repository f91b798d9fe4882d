"""A perturbed episode is unchanged bit for bit, on any CPU: recorded robust runs resume only while it is.

The values in ``data/perturbed_episodes.json`` were recorded with ``python tests/walk/record_perturbed.py``.
The tolerance is zero. Regenerate them only together with a new robot, task, gait or perturbation version,
never to make this test pass.
"""

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest
from record_perturbed import OUT, run_case
from record_unperturbed import outcome_record

from alliance.walk import PROBLEM_VERSION

RECORDED = json.loads(OUT.read_text())
CASES = {case["name"]: case for case in RECORDED["cases"]}


def test_the_recorded_problem_version_is_the_current_one():
    assert RECORDED["problem_version"] == PROBLEM_VERSION


@pytest.mark.parametrize("name", list(CASES))
def test_perturbed_episode_is_unchanged_bit_for_bit(name):
    assert outcome_record(run_case(CASES[name])) == CASES[name]["outcome"]


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="OpenBLAS's x86-64 kernels")
def test_perturbed_episodes_do_not_depend_on_the_blas_kernel_the_cpu_picks():
    """OpenBLAS picks its kernels for the CPU at run time; with its SSE3 kernel (which every x86-64 CPU runs)
    the episodes are the recorded ones still. (The start height once went through it: seed 11 of
    ``reference-held-out-11-3s`` started higher by a rounding, and ended elsewhere.)"""
    script = (
        "import json, sys; from record_perturbed import OUT, run_case; from record_unperturbed import outcome_record;"
        "cases = json.loads(OUT.read_text())['cases'];"
        "print(json.dumps([outcome_record(run_case(c)) == c['outcome'] for c in cases]))"
    )
    env = {**os.environ, "OPENBLAS_CORETYPE": "Prescott"}
    out = subprocess.run(
        [sys.executable, "-c", script],
        cwd=Path(__file__).parent,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    ).stdout
    assert dict(zip(CASES, json.loads(out))) == {name: True for name in CASES}
