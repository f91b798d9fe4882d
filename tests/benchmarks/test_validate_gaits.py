"""``benchmarks/validate_gaits.py``: the trade-off figure's legend names each search by its method and fall limit."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import validate_gaits  # noqa: E402


def test_each_fall_limit_is_its_own_legend_group():
    run = "alliance-adaptive-b700-s0-k16-default-falls{}-fromp1277b8bb-side0.1-restartlocal"
    assert validate_gaits._group(run.format("0.05") + " (reselected #456)") == "robust adaptive AA, fall limit 0.05, reselected"
    assert validate_gaits._group(run.format("0.1")) == "robust adaptive AA, fall limit 0.1"
    assert validate_gaits._group("cma-b2000-s0-k8-default-free") == "robust CMA-ES, unconstrained"
    assert validate_gaits._group("cma-b1000-s3-free.sqlite") == "deterministic search (CMA-ES, 1 episode)"
    assert validate_gaits._group("reference") == "reference (hand-tuned)"
