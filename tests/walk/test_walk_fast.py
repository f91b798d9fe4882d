"""Long checks (pytest -m slow): a fast gait found by research/walk_search.py still walks."""

import pytest

from alliance.walk import WalkTask

# gait #3 of docs/research/walking.md (CMA-ES, seed 1): holds at 1 ms and 2 ms steps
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


@pytest.mark.slow
@pytest.mark.parametrize("timestep", [0.001, 0.002])
def test_fast_gait_walks_over_0_7_metres_per_second(timestep):
    outcome = WalkTask(timestep=timestep).run(FAST_GAIT)
    assert not outcome.fell
    assert outcome.speed > 0.7
