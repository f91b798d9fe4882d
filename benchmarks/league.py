"""How fast is an episode through the league's server, and how far does a second worker (a second server) help?

Prints, for a league robot's reference gait on the league scenario (20 s after the robot's 1 s settle):

- s per episode through a server this process owns (median of the repeats), its parts: the server's share (the
  agent waiting for a perception) and the agent's own CPU per cycle (parsing the perception, the controller, the
  answer), and the server's own baseline in the same run: an agent that answers every cycle with nothing
  (``(syn)``, no effector), for the same number of cycles;
- s per episode in-process (the same model files on this project's MuJoCo): the ratio server / in-process;
- episodes per second on 1 and 2 workers (each worker its own server, ``--league auto``), and the speed-up, beside
  the machine's ceiling measured in the same run (in-process episodes on 1 and 2 processes).

The targets (issue 35): at most 1.5 s per episode; 2 workers at least 1.6× one.

Run:  python benchmarks/league.py [--robot K1] [--repeats 5] [--episodes 8]   (the league's server installed)
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from alliance.harness import watch_driver
from alliance.walk.league import LeagueTask, league_install, robot_spec
from alliance.walk.league.agent import LeagueController, effector_message, parse_perception
from alliance.walk.league.server import Connection, LeagueServer


def _episode(args) -> bool:
    robot, league, params = args
    return LeagueTask(robot, league=league).run(params).fell


def _throughput(robot: str, league: str, params, workers: int, episodes: int) -> float:
    with ProcessPoolExecutor(workers, initializer=watch_driver) as pool:
        list(pool.map(_episode, [(robot, league, params)] * workers))  # warm up: each worker starts its server
        start = time.perf_counter()
        list(pool.map(_episode, [(robot, league, params)] * episodes))
        return episodes / (time.perf_counter() - start)


def _cycles(server: LeagueServer, robot, params, cycles: int, trivial: bool) -> tuple[float, float, float]:
    """Seconds of ``cycles`` cycles on a fresh agent connection, the seconds spent waiting, and spent in the agent."""
    control = LeagueController(robot, params, (9.0, 6.0))
    sent = np.full(len(robot.joints), np.nan)
    waited = agent = 0.0
    with Connection(server.address, 10.0) as conn:
        conn.send(f"(init {robot.spec.model} Alliance 1)".encode())
        conn.receive()
        started = time.perf_counter()
        message = b"(syn)"
        for _ in range(cycles):
            a = time.perf_counter()
            conn.send(message)
            raw = conn.receive()
            b = time.perf_counter()
            if not trivial:
                p = parse_perception(raw, robot.perception_names)
                control.observe(p)
                message = effector_message(robot, control(p), sent) + b"(syn)"
            agent += time.perf_counter() - b
            waited += b - a
        return time.perf_counter() - started, waited, agent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="K1", choices=("K1", "T1"))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=8, help="episodes per throughput measurement")
    args = parser.parse_args()
    install = league_install()
    spec = robot_spec(args.robot)
    params = list(spec.reference_gait)
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores; rcsssmj {install.version}")

    server_task = LeagueTask(args.robot)
    inprocess_task = LeagueTask(args.robot, league="inprocess")
    robot = server_task.resolved()
    server_task.run(params)  # this process's server started, its model loaded
    inprocess_task.run(params)
    cycles = server_task.n_control_steps + round(spec.settle / 0.02) + 2
    rows = {"server": [], "inprocess": [], "agent": [], "trivial": [], "walking": [], "waited": []}
    server = LeagueServer(install)
    try:
        for _ in range(args.repeats):
            t = time.perf_counter()
            server_task.run(params)
            rows["server"].append(time.perf_counter() - t)
            t = time.perf_counter()
            inprocess_task.run(params)
            rows["inprocess"].append(time.perf_counter() - t)
            walking, waited, agent = _cycles(server, robot, params, cycles, trivial=False)
            trivial, _, _ = _cycles(server, robot, params, cycles, trivial=True)
            rows["walking"].append(walking)
            rows["waited"].append(waited)
            rows["agent"].append(agent / cycles)
            rows["trivial"].append(trivial)
    finally:
        server.stop()
    med = {k: statistics.median(v) for k, v in rows.items()}
    print(f"episode through the server:  {med['server']:.2f} s   (target: at most 1.5 s)")
    print(
        f"  its {cycles} cycles alone:     {med['walking']:.2f} s, of which waiting for the server {med['waited']:.2f} s"
    )
    print(f"  the agent's CPU per cycle:   {1000 * med['agent']:.3f} ms")
    print(
        f"  baseline, an empty agent:    {med['trivial']:.2f} s for the same cycles ({1000 * med['trivial'] / cycles:.2f} ms/cycle)"
    )
    print(
        f"episode in-process:          {med['inprocess']:.2f} s   server / in-process: {med['server'] / med['inprocess']:.1f}x"
    )
    one = _throughput(args.robot, "auto", params, 1, args.episodes)
    two = _throughput(args.robot, "auto", params, 2, args.episodes)
    ceiling_one = _throughput(args.robot, "inprocess", params, 1, args.episodes)
    ceiling_two = _throughput(args.robot, "inprocess", params, 2, args.episodes)
    print(
        f"episodes/s, 1 worker: {one:.3f}   2 workers: {two:.3f}   speed-up {two / one:.2f}x   (target: at least 1.6x)"
    )
    print(f"machine ceiling (in-process episodes, 1 and 2 processes): {ceiling_two / ceiling_one:.2f}x")


if __name__ == "__main__":
    main()
