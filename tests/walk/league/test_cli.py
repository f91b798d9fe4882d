"""``--robot K1`` on the command line: optimize end to end through the league's server, resume after a SIGKILL,
replay the output file with ``alliance walk``, validate, and the options that are nao_v1's refused by name."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from alliance.cli import main

PYTHON = [sys.executable, "-m", "alliance.cli"]


def cli(*args, cwd, env, timeout=300):
    return subprocess.run([*PYTHON, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def recorded(db) -> int:
    if not db.exists():
        return 0
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
    try:
        return con.execute("SELECT count(*) FROM evaluations").fetchone()[0]
    except sqlite3.OperationalError:
        return 0
    finally:
        con.close()


def test_optimize_on_k1_through_the_server_then_walk_replays_its_gait(tmp_path, league_env):
    done = cli("optimize", "--robot", "K1", "--budget", "4", "--workers", "2", cwd=tmp_path, env=league_env)
    assert done.returncode == 0, done.stderr
    assert "K1 on the league server (a server per worker)" in done.stderr
    name = "K1-server-cma-b4-s0-free"
    record = json.loads((tmp_path / f"best-{name}.json").read_text())
    assert record["robot"] == "K1" and record["engine"].startswith("rcssservermj 0.2.1 (mujoco 3.5.0); K1 sha256:")
    assert record["evaluations"] == 4
    replay = cli("walk", "--params-file", f"best-{name}.json", "--json", cwd=tmp_path, env=league_env)
    assert replay.returncode == 0, replay.stderr
    walked = json.loads(replay.stdout)
    # the league server is not bit for bit deterministic (docs/league.md): the same gait again lands within
    # millimetres on a gait that walks, and nowhere near nao_v1's outcome
    assert walked["robot"] == "K1" and walked["engine"] == record["engine"]
    assert abs(walked["distance"] - record["distance"]) < 0.5


def test_a_killed_league_run_resumes_from_its_records(tmp_path, league_env):
    args = ["optimize", "--robot", "K1", "--budget", "10", "--workers", "1", "--seed", "1", "--quiet"]
    db = tmp_path / "alliance-runs.sqlite"
    proc = subprocess.Popen([*PYTHON, *args], cwd=tmp_path, env=league_env, start_new_session=True)
    deadline = time.monotonic() + 120
    while recorded(db) < 3 and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = recorded(db)
    assert 3 <= before < 10
    done = cli(*args, cwd=tmp_path, env=league_env)
    assert done.returncode == 0, done.stderr
    assert "resumed run 'K1-server-cma-b10-s1-free'" in done.stdout
    assert f"{before} from the records" in done.stdout


def test_validate_on_k1_runs_held_out_starts_and_the_finer_steps(tmp_path, league_env):
    done = cli(
        "validate",
        "--robot",
        "K1",
        "--league",
        "inprocess",
        "--held-out",
        "2",
        "--duration",
        "2",
        "--json",
        cwd=tmp_path,
        env=league_env,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert [(s["path"], s["timestep"], s["episodes"]) for s in report["summaries"]] == [
        ("inprocess", 0.005, 2),
        ("inprocess", 0.0025, 2),
        ("inprocess", 0.001, 2),
    ]


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["optimize", "--robot", "K1", "--perturb", "default"], "--perturb is an option of this project's nao_v1"),
        (["optimize", "--robot", "K1", "--balance", "0.2"], "--balance is an option of this project's nao_v1"),
        (["optimize", "--robot", "K1", "--start-from", "robust"], "--start-from robust is a nao_v1 gait"),
        (["optimize", "--league", "auto"], "--league is for the league's robots"),
        (["optimize", "--robot", "K1", "--league", "localhost"], "expected 'auto' or HOST:PORT"),
        (["walk", "--robot", "T1", "--preset", "balanced"], "--preset balanced is a nao_v1 gait"),
        (["walk", "--robot", "K1", "--physics", "converged"], "--physics is an option of this project's nao_v1"),
        (["validate", "--robot", "K1", "--perturb", "start"], "--perturb is an option of this project's nao_v1"),
        (["walk", "--robot", "K1", "--league-bin", "/no/such/server"], "the league server /no/such/server does not"),
    ],
)
def test_what_a_league_robot_does_not_take_is_refused_by_name(tmp_path, capsys, monkeypatch, argv, says):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and says in err[0], err
    assert list(tmp_path.iterdir()) == []


def _servers_under(pid: int) -> set[int]:
    """The rcssservermj processes among the descendants of ``pid`` (read from /proc)."""
    tree: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                with open(f"/proc/{entry.name}/stat") as f:
                    parent = int(f.read().rsplit(")", 1)[1].split()[1])
            except OSError:
                continue
            tree.setdefault(parent, []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        for child in tree.get(todo.pop(), []):
            todo.append(child)
            try:
                with open(f"/proc/{child}/cmdline", "rb") as f:
                    if b"rcssservermj" in f.read():
                        found.add(child)
            except OSError:
                pass
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


@pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="reads processes from /proc (Linux)")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_or_ctrl_c_leaves_no_league_server(tmp_path, league_env, signum):
    args = ["optimize", "--robot", "K1", "--budget", "40", "--workers", "2", "--quiet"]
    proc = subprocess.Popen(
        [*PYTHON, *args],
        cwd=tmp_path,
        env=league_env,
        start_new_session=True,
        stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    servers: set[int] = set()
    while len(servers) < 2 and time.monotonic() < deadline:
        servers = _servers_under(proc.pid)
        time.sleep(0.2)
    assert len(servers) == 2, "each of the two workers starts a server"
    if signum == signal.SIGINT:
        os.killpg(proc.pid, signum)  # Ctrl-C reaches the terminal's foreground group: the driver and its workers
    else:
        proc.send_signal(signum)  # kill reaches the driver only
    proc.wait(timeout=60)
    gone_by = time.monotonic() + 10
    while any(_alive(p) for p in servers) and time.monotonic() < gone_by:
        time.sleep(0.1)
    left = {p for p in servers if _alive(p)}
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"league servers {left} outlived the command"
    assert proc.returncode in (130, 143, -signum), proc.stderr.read()


def test_a_run_recorded_on_other_model_files_is_refused_on_resume(tmp_path, capsys, monkeypatch, league_on_path):
    from alliance.walk.league import robots, task

    monkeypatch.chdir(tmp_path)
    argv = ["optimize", "--robot", "K1", "--league", "inprocess", "--budget", "2", "--workers", "0", "--quiet"]
    assert main(argv) == 0
    robots._resolve.cache_clear()
    task._robot.cache_clear()
    monkeypatch.setattr(robots, "model_digest", lambda folder, world: "0" * 64)  # K1's files, changed
    try:
        assert main(argv) == 2  # the same command: the same run, which its records say ran on other files
    finally:
        robots._resolve.cache_clear()
        task._robot.cache_clear()
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "K1 sha256:0000" in err[0], err
