"""``alliance optimize`` and ``alliance runs``: end to end, SIGKILL and resume, Ctrl-C, refusals, bad input.

The command always optimizes the paper's walking task, so these runs use small budgets. Real subprocesses
where the process matters (killing, signals, the JSON file read by ``alliance walk``); the bad-input checks
call :func:`alliance.cli.main` in this process, which is the same code path and saves an interpreter start
each.
"""

from __future__ import annotations

import fcntl
import io
import json
import os
import pty
import re
import select
import shlex
import signal
import sqlite3
import struct
import subprocess
import sys
import termios
import time
import urllib.parse
from pathlib import Path

import pytest

from alliance.cli import main
from alliance.harness import FINISHED, INTERRUPTED, SQLiteStorage

PYTHON = [sys.executable, "-m", "alliance.cli"]
#: The run the kill test interrupts (held still part-way by the ``hold`` fixture until the signal is sent),
#: short enough to finish twice within the test time.
LONG = ["optimize", "--problem", "paper", "--budget", "200", "--seed", "3", "--option", "batch=2", "--workers", "2"]
LONG_NAME = "alliance-b200-s3-free-batch2"
#: For Ctrl-C: AA one point at a time on two workers, so that one worker is idle, waiting for work, when
#: the signal comes (the state in which a worker that does not ignore SIGINT prints a traceback).
SERIAL_AA = ["optimize", "--problem", "paper", "--budget", "200", "--seed", "3"]
SERIAL_AA_NAME = "alliance-b200-s3-free"


def cli(*args, cwd, timeout=120):
    """Run the command line in a subprocess; return the completed process (text output)."""
    return subprocess.run([*PYTHON, *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout)


def _as_a_terminal_job():
    # A job started in the background by a non-interactive shell (as CI may start the tests) inherits
    # SIGINT ignored, and Python then never raises KeyboardInterrupt: give the child the default
    # disposition, as a foreground job in a terminal has.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(*args, cwd, hold=None):
    """Start the command line in its own process group (as a shell job is), output to pipes; with ``hold``
    (the ``hold`` fixture's), held still part-way until the test signals it."""
    return subprocess.Popen(
        hold.command(*args) if hold is not None else [*PYTHON, *map(str, args)],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_as_a_terminal_job,
    )


def recorded(db: Path) -> int:
    """Evaluations in a records file, read without writing anything (0 before the tables exist)."""
    if not db.exists():
        return 0
    uri = "file:" + urllib.parse.quote(str(db.resolve())) + "?mode=ro"
    try:
        con = sqlite3.connect(uri, uri=True, timeout=5)
        try:
            return con.execute("SELECT count(*) FROM evaluations").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def history(db: Path, name: str):
    with SQLiteStorage(db) as storage:
        return [
            (r.index, r.point, r.objective, r.resources, r.status, r.message, dict(r.info))
            for r in storage.evaluations(name)
        ]


def records(db: Path, name: str):
    with SQLiteStorage(db) as storage:
        return storage.evaluations(name)


def run_info(db: Path, name: str):
    with SQLiteStorage(db) as storage:
        return storage.get_run(name)


def counts(stdout: str) -> tuple[int, int]:
    """``(simulated now, from the records)`` from the command's summary line."""
    match = re.search(r"\((\d+) simulated now, (\d+) from the records\)", stdout)
    assert match, stdout
    return int(match.group(1)), int(match.group(2))


# --------------------------------------------------------------------------------------------- end to end


def test_optimize_end_to_end_then_walk_and_runs(tmp_path):
    db = tmp_path / "runs.sqlite"
    done = cli("optimize", "--problem", "paper", "--budget", 24, "--workers", 2, "--db", db, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    name = "alliance-b24-s0-free"
    assert f"finished run {name!r}: 24 evaluations (24 simulated now, 0 from the records)" in done.stdout
    assert "best distance" in done.stdout
    params_line = next(line for line in done.stdout.splitlines() if line.startswith("parameters: "))
    assert params_line.count("=") == 9
    assert "24/24 evaluations" in done.stderr and "eval/s" in done.stderr  # progress, on stderr

    best_file = tmp_path / f"best-{name}.json"  # the default output, in the current folder
    best = json.loads(best_file.read_text())
    assert best["run"] == name and best["evaluations"] == 24 and best["feasible"] is True
    assert len(best["params"]) == 9
    with SQLiteStorage(db) as storage:
        info = storage.get_run(name)
        assert info.status == FINISHED and info.n_evaluations == 24
        assert best["distance"] == info.result["objective"] == min(r.objective for r in storage.evaluations(name))
        assert list(best["params"].values()) == info.result["x"]

    walked = cli("walk", "--params-file", best_file, "--json", cwd=tmp_path)
    assert walked.returncode == 0, walked.stderr
    outcome = json.loads(walked.stdout)
    assert outcome["distance"] == best["distance"]  # the same episode, bit for bit
    assert outcome["energy"] == best["energy"] and outcome["fell"] == best["fell"]

    listed = cli("runs", "--db", db, cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    row = next(line for line in listed.stdout.splitlines() if line.startswith(name))
    assert "alliance" in row and "24/24" in row and "finished" in row and f"{best['distance']:.3f}" in row
    header = listed.stdout.splitlines()[0]
    assert row.index(" alliance ") + 1 == header.index("method"), "columns must line up under their heading"

    shown = cli("runs", name, "--db", db, cwd=tmp_path)
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout.startswith(f"run {name!r}: finished, 24/24 evaluations, 0 failed")
    assert '"method": "alliance"' in shown.stdout and '"seed": 0' in shown.stdout
    assert "best: " in shown.stdout and str(best["distance"]) in shown.stdout


# --------------------------------------------------------------------------------------------- resume


def test_sigkill_part_way_then_resume_gives_the_uninterrupted_history(tmp_path, hold):
    """Issue 4, item 2: a real subprocess killed with SIGKILL, resumed by the same command."""
    cut, whole = tmp_path / "cut.sqlite", tmp_path / "whole.sqlite"
    held = hold(40)
    process = start(*LONG, "--db", cut, "--output", tmp_path / "cut.json", cwd=tmp_path, hold=held)
    try:
        held.wait(process)
        assert recorded(cut) == 40, "the records file holds what the run recorded before it held"
    finally:
        os.killpg(process.pid, signal.SIGKILL)  # the driver and its workers, with no warning
        process.communicate(timeout=60)
    assert process.returncode == -signal.SIGKILL
    killed_at = time.time()
    before = records(cut, LONG_NAME)
    assert len(before) == 40  # held at its 40th record: killed part-way, however fast the run
    assert run_info(cut, LONG_NAME).status == INTERRUPTED  # its process is dead: nobody holds the run

    resumed = cli(*LONG, "--db", cut, "--output", tmp_path / "cut.json", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resumed run {LONG_NAME!r}" in resumed.stdout
    simulated, served = counts(resumed.stdout)
    assert served == len(before) and simulated == 200 - len(before)  # nothing recorded was simulated again

    reference = cli(*LONG, "--db", whole, "--output", tmp_path / "whole.json", cwd=tmp_path)
    assert reference.returncode == 0, reference.stderr
    assert counts(reference.stdout) == (200, 0)

    assert history(cut, LONG_NAME) == history(whole, LONG_NAME)
    after = {r.index: r for r in records(cut, LONG_NAME)}
    assert len(after) == 200
    assert all(after[r.index] == r for r in before)  # kept as written: same worker, same time
    assert sum(r.written > killed_at for r in after.values()) == 200 - len(before)
    assert json.loads((tmp_path / "cut.json").read_text()) == json.loads((tmp_path / "whole.json").read_text())
    assert run_info(cut, LONG_NAME).result == run_info(whole, LONG_NAME).result


#: The default problem (converged physics, perturbed episodes of each candidate's own, reflexes, CMA-ES from the
#: reference gait), its episodes' count and check made small.
DEFAULT_PROBLEM = ["optimize", "--budget", "8", "--episodes", "1", "--verify-episodes", "1", "--validate", "0"]
DEFAULT_PROBLEM += ["--finalist-episodes", "1"]
DEFAULT_PROBLEM += ["--workers", "2"]
DEFAULT_NAME = "default-cma-b8-s0-k1-fixed-step-mean-falls0-verify1-fresh"


def test_the_default_problem_killed_part_way_resumes_to_the_uninterrupted_result(tmp_path, hold):
    """Issue 31, item 6: the main job's problem, killed with SIGKILL, resumed by the same command."""
    cut, whole = tmp_path / "cut.sqlite", tmp_path / "whole.sqlite"
    held = hold(3)
    process = start(*DEFAULT_PROBLEM, "--db", cut, "--output", tmp_path / "cut.json", cwd=tmp_path, hold=held)
    try:
        held.wait(process)
        assert recorded(cut) == 3
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.communicate(timeout=60)
    resumed = cli(*DEFAULT_PROBLEM, "--db", cut, "--output", tmp_path / "cut.json", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resumed run {DEFAULT_NAME!r}" in resumed.stdout and counts(resumed.stdout) == (5, 3)
    reference = cli(*DEFAULT_PROBLEM, "--db", whole, "--output", tmp_path / "whole.json", cwd=tmp_path)
    assert reference.returncode == 0, reference.stderr
    assert history(cut, DEFAULT_NAME) == history(whole, DEFAULT_NAME)
    assert json.loads((tmp_path / "cut.json").read_text()) == json.loads((tmp_path / "whole.json").read_text())


def stop_part_way(where, db, cwd, send, hold):
    """Start the serial AA run, ``send(process)`` once it holds at its 20th record (then let it go on, for
    whatever the signal has not stopped yet); the process and its stderr."""
    held = hold(20)
    process = start(*SERIAL_AA, *where, "--db", db, cwd=cwd, hold=held)
    try:
        held.wait(process)
        assert recorded(db) == 20, "the records file holds what the run recorded before it held"
        send(process)
        held.release()
        _, err = process.communicate(timeout=300)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    return process, err


@pytest.mark.parametrize("where", [["--workers", "2"], ["--dask", "local:2"]], ids=["pool", "dask"])
def test_ctrl_c_stops_cleanly_and_the_same_command_resumes(tmp_path, where, hold):
    db = tmp_path / "runs.sqlite"
    # what Ctrl-C in a terminal does: SIGINT to the whole process group
    process, err = stop_part_way(where, db, tmp_path, lambda p: os.killpg(p.pid, signal.SIGINT), hold)
    assert process.returncode == 130, err
    kept = records(db, SERIAL_AA_NAME)
    assert 20 <= len(kept) < 200
    assert f"interrupted: {len(kept)} evaluations are recorded in {db}" in err
    assert "run the same command again to resume" in err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err  # neither the driver nor its workers
    assert run_info(db, SERIAL_AA_NAME).status == INTERRUPTED

    again = cli(*SERIAL_AA, *where, "--db", db, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    simulated, served = counts(again.stdout)
    assert (simulated, served) == (200 - len(kept), len(kept))
    assert run_info(db, SERIAL_AA_NAME).status == FINISHED
    after = {r.index: r for r in records(db, SERIAL_AA_NAME)}
    assert all(after[r.index] == r for r in kept)


# --------------------------------------------------------------------------------------------- refusals


def test_other_settings_under_the_same_name_are_refused(tmp_path, capsys):
    db = tmp_path / "runs.sqlite"
    assert (
        main(
            [
                "optimize",
                "--problem",
                "paper",
                "--budget",
                "8",
                "--workers",
                "0",
                "--name",
                "mine",
                "--db",
                str(db),
                "--quiet",
                "--output",
                str(tmp_path / "b.json"),
            ]
        )
        == 0
    )
    info, before = run_info(db, "mine"), records(db, "mine")
    capsys.readouterr()
    for change in (
        ["--budget", "9"],
        ["--budget", "8", "--seed", "1"],
        ["--budget", "8", "--method", "random"],
        ["--budget", "8", "--energy-limit", "400"],
        ["--budget", "8", "--option", "batch=2"],
    ):
        assert (
            main(
                [
                    "optimize",
                    "--problem",
                    "paper",
                    *change,
                    "--workers",
                    "0",
                    "--name",
                    "mine",
                    "--db",
                    str(db),
                    "--quiet",
                ]
            )
            == 2
        )
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        assert err.startswith("alliance optimize: error: run 'mine' already exists with other settings")
        assert "nothing was changed" in err and "--name" in err
        assert run_info(db, "mine") == info and records(db, "mine") == before


BAD = [
    (["--method", "nope"], "unknown method 'nope'"),
    (["--option", "no_such=1"], "no_such"),
    (["--option", "batch"], "KEY=VALUE"),
    (["--method", "ga", "--option", "population=0"], "population"),
    (["--budget", "0"], "--budget must be a positive"),
    (["--budget", "-3"], "--budget must be a positive"),
    (["--energy-limit", "-5"], "--energy-limit must be a positive"),
    (["--energy-limit", "0"], "--energy-limit must be a positive"),
    (["--energy-limit", "nan"], "--energy-limit must be a positive"),
    (["--workers", "-1"], "workers must be an integer >= 0"),
    (["--dask", "local:0"], "at least 1 worker"),
    (["--dask", "somewhere"], "local:N"),
    (["--dask", "tcp://127.0.0.1:9"], "no Dask scheduler answered at tcp://127.0.0.1:9"),
    (["--method", "ga", "--start-from", "robust"], "--start-from needs a method that takes a starting point (cma"),
    (
        ["--method", "cma", "--start-from", "fastest"],
        "--start-from fastest: expected a preset (balanced, reference, robust, sidestep, stepping)",
    ),
    (["--method", "cma", "--start-from", "robust", "--option", "x0=[0.5]"], "give the starting point once"),
    (["--method", "cma", "--option", "x0=[0.5]"], "x0 must have one value per variable (9), got 1"),
]


@pytest.mark.parametrize("args,message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_is_one_line_exit_2_and_nothing_recorded(tmp_path, capsys, args, message):
    db = tmp_path / "new.sqlite"
    assert main(["optimize", "--problem", "paper", "--budget", "5", *args, "--db", str(db), "--quiet"]) == 2
    _out, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("alliance optimize: error: "), err
    assert message in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no records file, no JSON file


@pytest.mark.parametrize("args,message", [BAD[0], BAD[4], BAD[12]], ids=["method", "budget", "dask"])
def test_bad_input_leaves_an_existing_records_file_as_it_was(tmp_path, capsys, args, message):
    db = tmp_path / "runs.sqlite"
    assert (
        main(
            [
                "optimize",
                "--problem",
                "paper",
                "--budget",
                "4",
                "--workers",
                "0",
                "--db",
                str(db),
                "--quiet",
                "--output",
                str(tmp_path / "b.json"),
            ]
        )
        == 0
    )
    content = db.read_bytes()
    capsys.readouterr()
    assert main(["optimize", "--problem", "paper", "--budget", "5", *args, "--db", str(db), "--quiet"]) == 2
    assert message in capsys.readouterr().err
    assert db.read_bytes() == content
    with SQLiteStorage(db) as storage:
        assert [r.name for r in storage.runs()] == ["alliance-b4-s0-free"]


def test_unusable_db_paths_are_one_line_errors_and_are_left_untouched(tmp_path, capsys):
    foreign = tmp_path / "notes.txt"
    foreign.write_bytes(b"my notes, not a database\n")
    other_app = tmp_path / "other.sqlite"
    con = sqlite3.connect(other_app)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    other_content = other_app.read_bytes()
    folder = tmp_path / "a-folder"
    folder.mkdir()
    cases = [
        (foreign, "not an alliance records file"),
        (other_app, "another application"),
        (folder, "is a folder"),
        (tmp_path / "missing" / "runs.sqlite", "does not exist"),
    ]
    for path, message in cases:
        assert (
            main(["optimize", "--problem", "paper", "--budget", "5", "--workers", "0", "--db", str(path), "--quiet"])
            == 2
        ), path
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("alliance optimize: error: "), err
        assert message in err, err
    assert foreign.read_bytes() == b"my notes, not a database\n"
    assert other_app.read_bytes() == other_content
    assert list(folder.iterdir()) == [] and not (tmp_path / "missing").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-folder", "notes.txt", "other.sqlite"]


def test_runs_errors_are_one_line(tmp_path, capsys):
    assert main(["runs", "--db", str(tmp_path / "none.sqlite")]) == 2
    assert "no records file" in capsys.readouterr().err
    db = tmp_path / "runs.sqlite"
    assert (
        main(
            [
                "optimize",
                "--problem",
                "paper",
                "--budget",
                "3",
                "--workers",
                "0",
                "--db",
                str(db),
                "--quiet",
                "--name",
                "a",
                "--output",
                str(tmp_path / "a.json"),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert main(["runs", "b", "--db", str(db)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no run named 'b'" in err and "(runs: a)" in err


# --------------------------------------------------------------------------------------------- progress


def _read_all(fd, process, timeout=120.0) -> str:
    chunks, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.2)
        if ready:
            try:
                data = os.read(fd, 65536)
            except OSError:  # the terminal closed: the process is gone
                break
            if not data:
                break
            chunks.append(data)
        elif process.poll() is not None:
            break
    return b"".join(chunks).decode(errors="replace")


def test_optimize_shows_a_live_bar_on_a_terminal(tmp_path):
    primary, secondary = pty.openpty()
    fcntl.ioctl(secondary, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))  # 40 rows, 120 columns
    process = subprocess.Popen(
        [
            *PYTHON,
            "optimize",
            "--problem",
            "paper",
            "--budget",
            "12",
            "--workers",
            "0",
            "--db",
            str(tmp_path / "runs.sqlite"),
        ],
        cwd=tmp_path,
        stdin=secondary,
        stdout=secondary,
        stderr=secondary,
        close_fds=True,
    )
    os.close(secondary)
    try:
        shown = _read_all(primary, process)
        assert process.wait(timeout=60) == 0, shown
    finally:
        os.close(primary)
    frames = [frame for frame in re.split(r"[\r\n]", shown) if "evaluations |" in frame]
    assert frames and frames[-1].startswith("12/12 evaluations |")
    assert re.search(r"\|[#█]+\|", frames[-1]), frames[-1]  # the bar itself, full
    assert "\r" in shown and "eval/s" in frames[-1] and "feasible" in frames[-1]


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _walk_problem():
    from alliance.walk import WalkTask

    return WalkTask(duration=1.0).problem()


def test_a_resumed_run_starts_its_bar_at_the_records_served():
    from alliance import Evaluation
    from alliance.cli.optimize import Progress

    terminal = _Terminal()
    progress = Progress(10, _walk_problem(), served=range(4), stream=terminal)
    for index in range(10):  # the evaluator hands back the served ones first, then those simulated now
        progress(index, None, Evaluation(5.0 - index * 0.1, (), info={"speed": 0.25}))
    progress.close()
    frames = [frame for frame in terminal.getvalue().split("\r") if frame.strip()]
    assert frames[0].startswith("4/10 evaluations")  # not 0/10: four were served from the records
    assert frames[-1].startswith("10/10 evaluations") and "best 4.10 m (0.250 m/s) | 10 feasible" in frames[-1]
    assert not any(frame.startswith(("0/10", "1/10", "2/10", "3/10")) for frame in frames)


def test_progress_off_a_terminal_is_plain_lines():
    from alliance import Evaluation
    from alliance.cli.optimize import Progress

    log = io.StringIO()
    progress = Progress(6, _walk_problem(), served=range(2), stream=log)
    for index in range(6):
        progress(index, None, Evaluation(1.0, (), info={}))
    progress.close()
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue() and "|#" not in log.getvalue()  # no bar, no carriage returns
    assert lines[0].startswith("3/6 evaluations | best 1.00 m | 3 feasible | ")  # the first, at once
    assert lines[-1].startswith("6/6 evaluations | best 1.00 m | 6 feasible | ") and "eval/s" in lines[-1]
    assert len(lines) == 2  # then one every 10 s, and the last


def test_optimize_builds_its_optimizer_once_and_opens_the_records_once(tmp_path, monkeypatch, capsys):
    import alliance.cli.records as cli_module
    import alliance.harness.runner as runner

    built, opened = [], []
    real_make = runner.make_optimizer
    monkeypatch.setattr(runner, "make_optimizer", lambda *a, **k: built.append(a[1]) or real_make(*a, **k))

    class CountingStorage(SQLiteStorage):
        def __init__(self, path):
            opened.append(path)
            super().__init__(path)

    monkeypatch.setattr(cli_module, "SQLiteStorage", CountingStorage)
    db, out = tmp_path / "runs.sqlite", tmp_path / "best.json"
    assert (
        main(
            [
                "optimize",
                "--problem",
                "paper",
                "--budget",
                "4",
                "--workers",
                "0",
                "--db",
                str(db),
                "--quiet",
                "--output",
                str(out),
            ]
        )
        == 0
    )
    assert built == ["alliance"]  # the settings were checked by building the one optimizer that ran
    assert opened == [str(db)]  # the best gait's speed came with the result, not from reading the records again
    best = json.loads(out.read_text())
    assert {"speed", "energy", "fell", "fall_time"} <= set(best)
    assert f"speed {best['speed']:.3f} m/s" in capsys.readouterr().out


def test_optimize_ends_with_the_file_it_wrote_and_the_commands_that_replay_and_validate_it(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    db, out = tmp_path / "runs.sqlite", tmp_path / "my best.json"
    argv = [
        "optimize",
        "--problem",
        "paper",
        "--budget",
        "2",
        "--workers",
        "0",
        "--db",
        str(db),
        "--quiet",
        "--method",
        "random",
    ]
    assert main([*argv, "--output", str(out), "--energy-limit", "700"]) == 0
    lines = capsys.readouterr().out.splitlines()
    quoted = shlex.quote(str(out))
    assert lines[-3:] == [
        f"wrote the best parameters to {out}",
        f"replay them:   alliance walk --params-file {quoted} --plot walk.png",
        f"validate them: alliance validate --params-file {quoted} --energy-limit 700",
    ]
    assert json.loads(out.read_text())["energy_limit"] == 700
    validate = shlex.split(lines[-1].split(": ", 1)[1])[1:]  # the printed command runs as it is
    assert main([*validate, "--held-out", "1", "--timesteps", "0.002", "--duration", "1", "--workers", "0"]) == 0
    assert "energy limit: 700 J per episode" in capsys.readouterr().out
    assert main([*argv, "--seed", "1"]) == 0  # no energy limit, the output name derived from the run's
    end = capsys.readouterr().out.splitlines()[-1]
    assert end == "validate them: alliance validate --params-file best-random-b2-s1-free.json"


# --------------------------------------------------------------------------------------------- alliance runs


def test_runs_lists_experiment_records_apart_and_prints_no_control_characters(tmp_path, capsys):
    """An experiment's own record (``experiment:NAME``: its settings, no evaluations) is not a run: it is
    listed apart, under the runs. Whatever a records file holds is printed without terminal escapes."""
    db = tmp_path / "runs.sqlite"
    with SQLiteStorage(db) as storage:
        storage.open_run(
            "experiment:paper-unconstrained",
            {
                "kind": "experiment",
                "name": "paper-unconstrained",
                "arms": [{"name": "aa"}, {"name": "ga"}],
                "seeds": [0, 1, 2],
            },
        )
        storage.set_status("experiment:paper-unconstrained", FINISHED)
        storage.open_run("paper-unconstrained/aa/s0", {"method": "alliance\x1b[2J", "seed": 0, "budget": 10})
        storage.set_status("paper-unconstrained/aa/s0", FINISHED, result={"objective": 1.5})
    assert main(["runs", "--db", str(db)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "alliance?[2J" in out
    lines = out.splitlines()
    assert lines[0].startswith("name") and lines[1].startswith("paper-unconstrained/aa/s0")
    assert "finished" in lines[1] and "1.500" in lines[1]
    assert not any(line.startswith("experiment:") for line in lines)  # not in the table of runs
    assert "experiments (their runs are listed above):" in out
    assert "  paper-unconstrained: finished, 2 arms x 3 seeds" in lines


def test_runs_reports_a_damaged_file_naming_run_and_row_in_one_line(tmp_path, capsys):
    db = tmp_path / "runs.sqlite"
    assert (
        main(
            [
                "optimize",
                "--problem",
                "paper",
                "--method",
                "random",
                "--budget",
                "3",
                "--workers",
                "0",
                "--db",
                str(db),
                "--quiet",
                "--name",
                "a",
                "--output",
                str(tmp_path / "a.json"),
            ]
        )
        == 0
    )
    con = sqlite3.connect(db)
    con.execute("UPDATE evaluations SET objective = 'far' WHERE idx = 1")
    con.commit()
    con.close()
    capsys.readouterr()
    for argv in (
        ["runs", "--db", str(db)],
        ["runs", "a", "--db", str(db)],
        [
            "optimize",
            "--problem",
            "paper",
            "--method",
            "random",
            "--budget",
            "3",
            "--workers",
            "0",
            "--db",
            str(db),
            "--quiet",
            "--name",
            "a",
            "--output",
            str(tmp_path / "a.json"),
        ],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "is damaged: run 'a', evaluation 1: the objective is text 'far'" in err, err


# --------------------------------------------------------------------------------------------- robust gaits


def test_a_search_started_from_a_gait_evaluates_it_first_and_resumes_by_its_name(tmp_path, capsys):
    from alliance.walk import ROBUST_GAIT

    db = tmp_path / "runs.sqlite"
    argv = [
        "optimize",
        "--problem",
        "paper",
        "--method",
        "alliance-adaptive",
        "--start-from",
        "robust",
        "--option",
        "side0=0.1",
        "--budget",
        "3",
        "--workers",
        "0",
        "--db",
        str(db),
        "--quiet",
    ]
    assert main([*argv, "--output", str(tmp_path / "a.json")]) == 0
    name = "alliance-adaptive-b3-s0-free-fromrobust-side00.1"
    assert f"run {name!r}" in capsys.readouterr().out
    first = records(db, name)[0]
    assert list(first.point) == list(ROBUST_GAIT)
    assert main([*argv, "--output", str(tmp_path / "a.json")]) == 0
    assert counts(capsys.readouterr().out) == (0, 3)
    # a parameters file (what this command writes) works the same; its run is named by the gait's digest
    assert (
        main(
            [
                "optimize",
                "--problem",
                "paper",
                "--method",
                "cma",
                "--start-from",
                str(tmp_path / "a.json"),
                "--budget",
                "2",
                "--workers",
                "0",
                "--db",
                str(db),
                "--output",
                str(tmp_path / "b.json"),
                "--quiet",
            ]
        )
        == 0
    )
    assert re.search(r"run 'cma-b2-s0-free-fromp[0-9a-f]{8}'", capsys.readouterr().out)


def test_a_robust_optimization_scores_each_candidate_on_k_episodes_and_resumes(tmp_path, capsys):
    db, out = tmp_path / "runs.sqlite", tmp_path / "best.json"
    argv = [
        "optimize",
        "--problem",
        "paper",
        "--method",
        "random",
        "--budget",
        "4",
        "--episodes",
        "2",
        "--perturb",
        "start",
        "--fall-limit",
        "0.5",
        "--workers",
        "0",
        "--db",
        str(db),
        "--output",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    first = capsys.readouterr().out
    name = "random-b4-s0-free-k2-start-mean-falls0.5"
    assert f"run {name!r}: 4 evaluations (4 simulated now, 0 from the records)" in first
    assert "episodes" in first and "mean speed" in first
    best = json.loads(out.read_text())
    assert (best["episodes"], best["perturbation"], best["fall_limit"]) == (2, "start", 0.5)
    assert best["fall_share"] in (0.0, 0.5, 1.0)
    record = records(db, name)[0]
    assert len(record.evaluation.info["episodes"]) == 2  # one record per candidate, its episodes in it
    assert record.evaluation.resources == (record.evaluation.info["fall_share"],)
    assert main(argv) == 0
    assert counts(capsys.readouterr().out) == (0, 4)
    # the same command without the robust settings is another run, not a resume of this one
    assert (
        main(
            [
                "optimize",
                "--problem",
                "paper",
                "--method",
                "random",
                "--budget",
                "4",
                "--workers",
                "0",
                "--db",
                str(db),
                "--output",
                str(tmp_path / "plain.json"),
                "--quiet",
            ]
        )
        == 0
    )
    assert "random-b4-s0-free'" in capsys.readouterr().out


def test_verification_episodes_score_a_candidate_within_the_limits_on_more_and_name_the_run(tmp_path, capsys):
    db, out = tmp_path / "runs.sqlite", tmp_path / "best.json"
    argv = [
        "optimize",
        "--problem",
        "paper",
        "--method",
        "random",
        "--budget",
        "3",
        "--episodes",
        "2",
        "--perturb",
        "start",
        "--fall-limit",
        "1",
        "--verify-episodes",
        "3",
        "--workers",
        "0",
        "--db",
        str(db),
        "--output",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    name = "random-b3-s0-free-k2-start-mean-falls1-verify3"
    assert f"run {name!r}" in printed and "of 5 episodes" in printed  # every candidate is within a limit of 1
    best = json.loads(out.read_text())
    assert (best["verify_episodes"], best["scored_on"]) == (3, 5)
    assert all(len(r.evaluation.info["episodes"]) == 5 and r.evaluation.info["verified"] for r in records(db, name))


def test_sigterm_stops_like_ctrl_c_marks_the_run_interrupted_and_the_same_command_resumes(tmp_path, hold):
    db = tmp_path / "runs.sqlite"
    # `kill PID`, or a batch scheduler ending the job: SIGTERM to the driver only
    process, err = stop_part_way(["--workers", "2"], db, tmp_path, lambda p: p.send_signal(signal.SIGTERM), hold)
    assert process.returncode == 143, err
    kept = records(db, SERIAL_AA_NAME)
    assert 20 <= len(kept) < 200
    assert f"interrupted: {len(kept)} evaluations are recorded in {db}" in err and "Traceback" not in err
    assert run_info(db, SERIAL_AA_NAME).status == INTERRUPTED
    again = cli(*SERIAL_AA, "--workers", "2", "--db", db, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert counts(again.stdout) == (200 - len(kept), len(kept))
    assert all({r.index: r for r in records(db, SERIAL_AA_NAME)}[r.index] == r for r in kept)
