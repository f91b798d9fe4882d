"""Every size a user can ask for on the command line is checked before anything is allocated or started.

The library's own limits (workers, populations, batches, memory) are tested in test_size_limits.py; this table
is the command line's counts that would otherwise allocate one entry each before any check: held-out episodes,
the check at the end of a search, seeds of an experiment, episodes per candidate.
"""

from __future__ import annotations

import pytest

OPT = ["optimize", "--problem", "paper", "--budget", "2", "--workers", "0", "--quiet"]

SIZES = [
    (
        "held-out episodes",
        ["validate", "--held-out", str(10**12)],
        "--held-out must be a whole number in [1, 1,000,000]",
    ),
    (
        "the check's episodes",
        [*OPT, "--validate", str(10**11)],
        "--validate must be a whole number of held-out episodes",
    ),
    ("seeds, a count", ["experiment", "paper-unconstrained", "--seeds", str(10**9)], "seeds; at most 10,000"),
    ("seeds, a range", ["experiment", "paper-unconstrained", "--seeds", f"0-{10**18}"], "seeds; at most 10,000"),
    (
        "seeds, a list",
        ["experiment", "paper-unconstrained", "--seeds", ",".join(["1"] * 20_000)],
        "seeds; at most 10,000",
    ),
    ("a seed too large", ["experiment", "paper-unconstrained", "--seeds", f"{2**64}"], "seeds in [0, "),
    ("episodes per candidate", [*OPT, "--episodes", str(10**9)], "episodes must be a whole number in [1, 65536]"),
    ("verification episodes", [*OPT, "--fall-limit", "0", "--verify-episodes", str(10**9)], "verify_episodes must"),
    ("workers", [*OPT, "--workers", str(10**9)], "beyond the limit"),
    ("a local Dask cluster", [*OPT[:-3], "--quiet", "--dask", f"local:{10**9}"], "beyond the limit"),
    ("a tribe count", [*OPT, "--option", f"n_tribes={10**9}"], "n_tribes=1000000000 is beyond the limit"),
]


@pytest.mark.parametrize("argv,message", [s[1:] for s in SIZES], ids=[s[0] for s in SIZES])
def test_a_size_beyond_its_limit_is_refused_before_anything_is_allocated(refused, argv, message):
    assert message in refused(argv)


@pytest.mark.parametrize("bounds", [[(-1e308, 1e308)] * 2, [(0.0, 1.0), (-1.7e308, 1.7e308)]])
def test_bounds_whose_range_no_sampler_can_draw_from_are_refused(bounds):
    from alliance import Problem
    from alliance.errors import ProblemError

    with pytest.raises(ProblemError, match="is beyond the largest float"):
        Problem(bounds, lambda x: 0.0)
