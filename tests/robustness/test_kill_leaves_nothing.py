"""A driver killed with SIGKILL leaves no process behind: its pool workers, their resource tracker, a local
Dask cluster's workers all exit within seconds (issue 12, item 2).

Each test starts a real driver in a subprocess, waits until its workers are up and evaluating, kills the
driver with SIGKILL (nothing of ours runs after it) and watches every process the driver had started.
Processes are found through ``/proc`` (no psutil: the test runs under ``.[test]``); a zombie counts as gone.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc (Linux)")

#: Seconds a killed driver's processes may outlive it (the pool workers look at their driver every 0.5 s).
WITHIN = 10.0

POOL_DRIVER = """
import sys, time
from alliance.harness import make_executor

executor = make_executor(workers=2)
busy = executor.submit(time.sleep, 120)                        # one worker mid-evaluation
assert executor.submit(sum, [1, 2]).result(timeout=60) == 3   # the other idle, after an evaluation
print("ready", flush=True)
time.sleep(120)
"""

PLAIN_POOL_DRIVER = """
import concurrent.futures, time
from alliance.harness import watch_driver

# a pool as the benchmarks build theirs: the standard library's, with watch_driver as its initializer
pool = concurrent.futures.ProcessPoolExecutor(2, initializer=watch_driver)
busy = pool.submit(time.sleep, 120)                        # one worker mid-task (a whole recorded run, in a benchmark)
assert pool.submit(sum, [1, 2]).result(timeout=60) == 3   # the other idle
print("ready", flush=True)
time.sleep(120)
"""

DASK_DRIVER = """
import time
from alliance.harness import make_executor

executor = make_executor(dask="local:1")
assert executor.submit(sum, [1, 2]).result(timeout=60) == 3
print("ready", flush=True)
time.sleep(120)
"""


LEAGUE_DRIVER = """
import os, time
from pathlib import Path
from alliance.harness import make_executor
from alliance.walk.league import LeagueTask

executor = make_executor(workers=2)
problem = LeagueTask("K1", duration=120.0).problem()  # two long episodes: each worker starts its own server
running = [executor.submit(problem.function, [0.5] + [0.0] * 8) for _ in range(2)]

def servers():  # this driver's own: the rcssservermj processes among its descendants
    parents = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parents[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except OSError:
                pass
    mine, todo = set(), [os.getpid()]
    while todo:
        pid = todo.pop()
        for child in [c for c, p in parents.items() if p == pid]:
            mine.add(child)
            todo.append(child)
    found = []
    for pid in mine:
        try:
            if b"rcssservermj" in Path(f"/proc/{pid}/cmdline").read_bytes():
                found.append(pid)
        except OSError:
            pass
    return found

deadline = time.monotonic() + 60
while len(servers()) < 2 and time.monotonic() < deadline:
    time.sleep(0.1)
time.sleep(1.0)  # both episodes under way
print("ready", flush=True)
time.sleep(120)
"""


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:  # ended meanwhile
                continue
            tree.setdefault(int(fields[1]), []).append(int(entry.name))
    return tree


def _descendants(pid: int) -> set[int]:
    tree, found, todo = _children(), set(), [pid]
    while todo:
        for child in tree.get(todo.pop(), []):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _kill_and_watch(code: str, expected: int) -> tuple[set[int], float]:
    """Run the driver ``code``; once ready, SIGKILL it; return the processes it had started that are still
    alive after :data:`WITHIN` seconds (empty when all went), and how long the last one took."""
    driver = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert driver.stdout.readline().strip() == "ready", "the driver did not start its workers"
        started = _descendants(driver.pid)
        assert len(started) >= expected, f"expected at least {expected} processes under the driver, found {started}"
        driver.send_signal(signal.SIGKILL)
        driver.wait(timeout=10)
        killed = time.monotonic()
        deadline = killed + WITHIN
        while any(_alive(p) for p in started) and time.monotonic() < deadline:
            time.sleep(0.1)
        return {p for p in started if _alive(p)}, time.monotonic() - killed
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()


def _assert_all_gone(driver: str, expected: int, what: str) -> None:
    """Kill ``driver`` and check that its ``expected`` helper processes end too (killing any that do not)."""
    left, seconds = _kill_and_watch(driver, expected=expected)
    for pid in left:  # do not leave them to the next test either
        os.kill(pid, signal.SIGKILL)
    assert not left, f"processes {sorted(left)} outlived their killed driver by {WITHIN} s"
    print(f"{what} were gone {seconds:.1f} s after the driver was killed")


def test_a_killed_driver_leaves_no_pool_worker_nor_resource_tracker():
    _assert_all_gone(POOL_DRIVER, 3, "the pool's processes")  # two workers and the resource tracker


def test_a_killed_benchmark_driver_leaves_no_worker_of_its_standard_library_pool():
    _assert_all_gone(PLAIN_POOL_DRIVER, 2, "the pool's processes")


def test_a_killed_driver_leaves_no_dask_worker():
    _assert_all_gone(DASK_DRIVER, 1, "the Dask cluster's processes")


def test_a_killed_driver_leaves_no_league_server(league_on_path):
    # the workers end themselves (the watchdog), and the kernel ends each one's server with it (PR_SET_PDEATHSIG)
    _assert_all_gone(LEAGUE_DRIVER, 5, "the pool's processes and their league servers")  # 2 workers, tracker, 2 servers
