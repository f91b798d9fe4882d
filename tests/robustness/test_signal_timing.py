"""Stops are prompt and quiet: Ctrl-C or SIGTERM at any moment of a command ends it within 2 s, with one line.

Each row starts the ``alliance`` entry point (a subprocess in a session of its own, so that Ctrl-C can be sent
to its process group, as a terminal does), waits a moment, sends the signal and times the end. The moments
span the command's imports (before it has installed anything), the start of its worker pool and its runs.
A signal in the first tenth of a second or so reaches Python's own start-up, before any of the package runs,
and is left out: there the interpreter itself reports it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

EXPERIMENT = ["experiment", "paper-unconstrained", "--seeds", "2", "--budget", "400", "--arms", "alliance"]
EXPERIMENT += ["--workers", "2", "--quiet", "--db", "e.sqlite"]
OPTIMIZE = ["optimize", "--problem", "paper", "--budget", "400", "--workers", "2", "--quiet", "--db", "o.sqlite"]

#: (name, command, signal, to whom: "group" as a terminal's Ctrl-C, "process" as kill, "both" as timeout(1),
#: seconds after the start).
MOMENTS = [
    ("experiment, Ctrl-C in its imports", EXPERIMENT, signal.SIGINT, "group", 0.5),
    ("experiment, Ctrl-C as its pool starts", EXPERIMENT, signal.SIGINT, "group", 1.5),
    ("experiment, Ctrl-C while it runs", EXPERIMENT, signal.SIGINT, "group", 3.0),
    ("experiment, SIGTERM in its imports", EXPERIMENT, signal.SIGTERM, "process", 0.5),
    ("experiment, SIGTERM as its pool starts", EXPERIMENT, signal.SIGTERM, "process", 1.5),
    ("experiment, SIGTERM to it and its group", EXPERIMENT, signal.SIGTERM, "both", 2.0),
    ("optimize, Ctrl-C as its pool starts", OPTIMIZE, signal.SIGINT, "group", 1.5),
    ("optimize, SIGTERM while it runs", OPTIMIZE, signal.SIGTERM, "process", 3.0),
]


def _as_from_a_terminal() -> None:
    """In the child: Ctrl-C as a terminal's command gets it, whatever this test run inherited (a shell in the
    background, ``nohup``, starts its jobs with SIGINT ignored, and an ignored signal stays ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("argv,signum,whom,after", [m[1:] for m in MOMENTS], ids=[m[0] for m in MOMENTS])
def test_a_signal_at_any_moment_ends_the_command_within_2_s_with_one_line(tmp_path, argv, signum, whom, after):
    process = subprocess.Popen(
        [sys.executable, "-m", "alliance", *argv],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_as_from_a_terminal,
    )
    try:
        time.sleep(after)
        sent = time.monotonic()
        if whom in ("process", "both"):
            process.send_signal(signum)
        if whom in ("group", "both"):
            os.killpg(process.pid, signum)
        out, err = process.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
    lines = [line for line in err.splitlines() if line.strip()]
    assert process.returncode == (130 if signum == signal.SIGINT else 143), (out, err)
    assert len(lines) == 1 and ("interrupted" in lines[0] or "terminated" in lines[0]), lines
    assert took < 2.0, f"ended {took:.1f} s after the signal"
    assert "finished" not in out


#: A command whose clean stop never ends, as a library's can when a signal catches it at the wrong moment (a
#: process pool's manager thread that the interpreter's exit joins without a time limit). ``said`` makes it
#: say its own line first, as a command that reports what is recorded does.
_HANGING = """
import sys, threading, time
from alliance.cli.interrupts import TerminateAsInterrupt, report_interrupted
with TerminateAsInterrupt("alliance hang") as signals:
    try:
        print("ready", flush=True)
        time.sleep(60)
    except KeyboardInterrupt:
        if sys.argv[1] == "said":
            report_interrupted(3, "episodes", "r.sqlite")
        threading.Event().wait()
"""


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "Ctrl-C"])
@pytest.mark.parametrize("said", ["silent", "said"])
def test_a_stop_that_hangs_is_ended_at_its_deadline_with_one_line_and_the_signals_status(signum, said):
    from alliance.cli.interrupts import STOP_WITHIN

    process = subprocess.Popen(
        [sys.executable, "-c", _HANGING, said],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_as_from_a_terminal,
    )
    try:
        assert process.stdout.readline() == "ready\n"
        sent = time.monotonic()
        process.send_signal(signum)
        _, err = process.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    lines = [line for line in err.splitlines() if line.strip()]
    assert process.returncode == (130 if signum == signal.SIGINT else 143), err
    if said == "said":
        assert lines == ["interrupted: 3 episodes are recorded in r.sqlite; run the same command again to resume"]
    else:
        assert lines == [f"alliance hang: {'interrupted' if signum == signal.SIGINT else 'terminated'}"]
    assert STOP_WITHIN <= took < 2.0, f"ended {took:.2f} s after the signal"


def test_a_sigterm_delivered_twice_at_once_is_one_even_inside_its_own_handler():
    """The second of two SIGTERMs sent at once (to a process and to its group) can run its handler between any
    two lines of the first's: it must take it as the same request, not as a second one that kills at once."""
    script = """
import threading
from alliance.cli.interrupts import TerminateAsInterrupt
signals = TerminateAsInterrupt()
setter = signals._event.set
def set_and_take_the_second():
    setter()
    signals._on_sigterm(15, None)  # the second delivery, run where a signal can run: between two lines
signals._event.set = set_and_take_the_second
try:
    signals._on_sigterm(15, None)
except KeyboardInterrupt:
    print("one stop, taken as Ctrl-C")
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stdout) == (0, "one stop, taken as Ctrl-C\n"), done.stderr
