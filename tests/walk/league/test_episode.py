"""Episodes through the league's server, end to end: the same as in-process, the same twice, on one server and on a
fresh one; a fall ends one; the agent's energy against MuJoCo's exact actuator energy."""

from __future__ import annotations

import dataclasses

import pytest

from alliance.walk.league import LeagueTask, robot_spec
from alliance.walk.league.server import LeagueServer, local_server

SHORT = 3.0  # s: enough for the reference gait to be walking (the settle second comes first)
#: A gait that walks 2.5 m and is sensitive to its start: on the paper's own diagonal, (-9, -6) to (9, 6), its
#: outcome depended on the state of the ball on the centre spot (docs/research/league.md); on the league scenario
#: it does not.
SENSITIVE = (0.5662, 21.879, 5.9009, 0.0184, 4.5957, 0.1100, 1.2751, 16.8867, 0.0089)
#: A gait that falls at once on K1: long fast steps, no lean.
FALLS = (0.2, 40.0, 70.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


@pytest.fixture(scope="module")
def k1():
    return robot_spec("K1")


def test_an_episode_through_the_server_is_the_in_process_one(league, k1):
    server = LeagueTask("K1", duration=SHORT).episode(k1.reference_gait)
    inprocess = LeagueTask("K1", duration=SHORT, league="inprocess").episode(k1.reference_gait)
    a, b = server.outcome, inprocess.outcome
    assert not a.fell and not b.fell
    assert a.speed > 0.03  # it walks (its commands ramp up over the first seconds)
    assert abs(a.distance - b.distance) < 0.01  # MuJoCo 3.5.0 there, this project's here: the same to 1 cm
    assert abs(a.energy - b.energy) < 0.01 * b.energy
    assert server.exact_energy is None and inprocess.exact_energy is not None
    assert server.server_time[1] - server.server_time[0] >= SHORT + k1.settle


@pytest.mark.parametrize("gait", ["reference", "sensitive"])
def test_the_same_gait_gives_the_same_outcome_on_one_server_and_on_a_fresh_one(league, k1, gait):
    params = k1.reference_gait if gait == "reference" else SENSITIVE
    task = LeagueTask("K1", duration=SHORT if gait == "reference" else 8.0)
    first = task.episode(params).outcome
    task.run(FALLS)  # another gait in between
    again = task.episode(params).outcome  # the same server, a later clock
    fresh = LeagueServer(league)
    try:
        on_fresh = dataclasses.replace(task, league=str(fresh.address)).episode(params).outcome
    finally:
        fresh.stop()
    # on a fresh server 30 of 31 gaits measured repeat (docs/research/league.md): the reference gait does
    for other in (again, on_fresh) if gait == "reference" else (again,):
        assert other.distance == first.distance
        assert other.energy == first.energy
        assert (other.trajectory == first.trajectory).all()


def test_a_fall_ends_the_episode_where_it_fell(league):
    outcome = LeagueTask("K1", duration=SHORT).run(FALLS)
    assert outcome.fell and 0 < outcome.fall_time < SHORT
    assert len(outcome.trajectory) == round(outcome.fall_time / 0.02) + 1


def test_the_agents_energy_is_within_a_quarter_of_mujocos_exact_actuator_energy(league, k1):
    # docs/league.md publishes the difference: the agent sees the state at 50 Hz, the server integrates at 200 Hz
    episode = LeagueTask("K1", duration=SHORT, league="inprocess").episode(k1.reference_gait)
    exact = sum(episode.exact_energy)
    assert exact > 10.0
    assert abs(episode.outcome.energy - exact) < 0.25 * exact


def test_a_finer_physics_step_runs_in_process_only(league, k1):
    task = LeagueTask("K1", duration=1.0, league="inprocess")
    assert task.episode(k1.reference_gait, step=0.001).outcome.sim_time == 1.0
    with pytest.raises(Exception, match="only for --league inprocess"):
        LeagueTask("K1", duration=1.0).episode(k1.reference_gait, step=0.001)


def test_a_dead_server_is_started_again_and_the_episode_runs(league, k1):
    task = LeagueTask("K1", duration=1.0)
    server = local_server(league)
    server.process.kill()
    server.process.wait()
    outcome = task.run(k1.reference_gait)
    assert not outcome.fell
    assert local_server(league).process.pid != server.process.pid
