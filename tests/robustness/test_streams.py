"""Every stream: output in an encoding that cannot hold it, and writes that fail, are never a traceback.

Each row runs the installed command line (``python -m alliance.cli``, a subprocess: the encoding of its
streams and their file descriptors are the point) as a user with a plain C locale, a full disk under stdout,
a reader that went away, or no stderr at all would.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

CLI = [sys.executable, "-m", "alliance.cli"]

#: Commands whose output holds characters outside ASCII (degrees, dashes, a run's own name).
PRINTING = [
    ("walk", ["walk", "--duration", "0.5"], "deg"),
    ("validate", ["validate", "--held-out", "2", "--duration", "0.5", "--timesteps", "0.002", "--workers", "0"], "deg"),
    (
        "optimize, a name of its own",
        ["optimize", "--problem", "paper", "--budget", "2", "--workers", "0", "--quiet", "--name", "démo·1"],
        "d\\xe9mo*1",
    ),
    ("experiment --list", ["experiment", "--list"], "paper-unconstrained"),
    ("help", ["optimize", "--help"], "--max-walk-angle"),
]


def ascii_env() -> dict[str, str]:
    return {**os.environ, "PYTHONIOENCODING": "ascii", "LC_ALL": "C", "LANG": "C"}


@pytest.mark.parametrize("argv,expected", [p[1:] for p in PRINTING], ids=[p[0] for p in PRINTING])
def test_a_terminal_that_holds_only_ascii_gets_ascii_spellings(tmp_path, argv, expected):
    done = subprocess.run([*CLI, *argv], cwd=tmp_path, env=ascii_env(), capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr.decode(errors="replace")
    out = done.stdout.decode("ascii")  # raises if anything but ASCII came out
    assert expected in out and b"Traceback" not in done.stderr


def test_runs_lists_a_run_with_a_name_outside_ascii_on_an_ascii_terminal(tmp_path):
    argv = ["optimize", "--problem", "paper", "--budget", "2", "--workers", "0", "--quiet", "--name", "ñandú"]
    assert subprocess.run([*CLI, *argv], cwd=tmp_path, capture_output=True, timeout=120).returncode == 0
    done = subprocess.run([*CLI, "runs"], cwd=tmp_path, env=ascii_env(), capture_output=True, timeout=60)
    assert done.returncode == 0 and "\\xf1and\\xfa" in done.stdout.decode("ascii"), done.stderr


def test_a_full_disk_under_stdout_is_one_line_and_a_nonzero_exit(tmp_path):
    with open("/dev/full", "w") as full:
        done = subprocess.run(
            [*CLI, "walk", "--duration", "0.2"], cwd=tmp_path, stdout=full, stderr=subprocess.PIPE, timeout=60
        )
    lines = done.stderr.decode().splitlines()
    assert done.returncode == 2 and len(lines) == 1, lines
    assert "cannot write the output: No space left on device" in lines[0]


def test_a_reader_that_went_away_is_silence_and_exit_0(tmp_path):
    process = subprocess.Popen(
        [*CLI, "experiment", "--list"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    process.stdout.close()  # before the command has written anything: every write meets a closed pipe
    err = process.stderr.read()
    process.wait(timeout=60)
    assert process.returncode == 0 and err == b"", err


def test_an_error_with_stderr_closed_is_silence_not_a_traceback_on_stdout(tmp_path):
    script = f"exec 2>&-; exec {' '.join(CLI)} walk --duration 0.2 --plot /proc/walk.png"
    done = subprocess.run(["sh", "-c", script], cwd=tmp_path, capture_output=True, timeout=60)
    assert done.returncode == 2 and b"Traceback" not in done.stdout and done.stdout == b""
