"""`alliance experiment`: experiments as data, runs side by side over one executor, resume, bad input."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from alliance.cli import main
from alliance.errors import ConfigError, StorageError
from alliance.harness import InMemoryStorage, SQLiteStorage, make_executor
from alliance.harness.experiments import (
    PAPER_CONSTRAINED,
    PAPER_UNCONSTRAINED,
    Arm,
    EnergyRule,
    experiment_record_name,
    get_experiment,
    parse_arm,
    parse_seeds,
    run_experiment,
)

# Short episodes and tiny budgets: the machinery is under test, not the gaits.
TINY = dict(budget=8, seeds=(0, 1), only=("alliance", "ga"), duration=0.2)


def snapshot(storage) -> dict:
    """Every run's records, without who evaluated them or when."""
    out = {}
    for info in storage.runs():
        recs = storage.evaluations(info.name)
        out[info.name] = (
            info.status,
            json.dumps(info.settings, sort_keys=True),
            [
                (
                    r.index,
                    tuple(r.point_array.tolist()),
                    r.objective,
                    r.resources,
                    r.status,
                    json.dumps(r.info, sort_keys=True),
                )
                for r in recs
            ],
        )
    return out


def test_paper_experiments_are_the_papers():
    for exp in (PAPER_UNCONSTRAINED, PAPER_CONSTRAINED):
        assert exp.budget == 3000 and exp.seeds == tuple(range(10)) and exp.duration == 20.0
        assert [a.name for a in exp.arms] == ["alliance", "ga", "cma", "random", "alliance-adaptive"]
        assert exp.arm("ga").options == {"reevaluate": True}  # all 60 evaluated every generation
        assert exp.arm("alliance").options == {}  # the defaults are the paper's N = 10, 5% shrink
    assert not PAPER_UNCONSTRAINED.constrained and PAPER_CONSTRAINED.constrained
    assert PAPER_CONSTRAINED.energy_from == "paper-unconstrained"
    with pytest.raises(ConfigError, match="unknown experiment 'nope'"):
        get_experiment("nope")


def test_arms_and_seeds_parse():
    assert parse_arm("ga40=ga,population=40,reevaluate=true") == Arm(
        "ga40", "ga", {"population": 40, "reevaluate": True}
    )
    assert parse_seeds("3") == (0, 1, 2) and parse_seeds("2-4") == (2, 3, 4) and parse_seeds("5,1") == (5, 1)
    for bad in ("ga", "=ga", "x=ga,pop"):
        with pytest.raises(ConfigError, match="--arm"):
            parse_arm(bad)
    for bad in ("0", "x", "4-2", "-1"):
        with pytest.raises(ConfigError, match="--seeds"):
            parse_seeds(bad)
    changed = PAPER_UNCONSTRAINED.changed(arms=[parse_arm("ga=ga")], only=["ga", "cma"])
    assert [a.name for a in changed.arms] == ["ga", "cma"] and changed.arm("ga").options == {}


def test_records_are_the_same_whatever_the_workers_and_runs_at_once():
    exp = PAPER_UNCONSTRAINED.changed(**TINY)
    serial = InMemoryStorage()
    out = run_experiment(exp, serial)
    assert (out.runs, out.simulated, out.replayed) == (4, 32, 0)
    pooled = InMemoryStorage()
    with make_executor(workers=2) as executor:
        run_experiment(exp, pooled, executor, concurrent=3)
    assert snapshot(pooled) == snapshot(serial)
    assert sorted(snapshot(serial)) == sorted(
        [experiment_record_name(exp.name)] + [exp.run_name(a, s) for a, s in exp.jobs()]
    )
    again = run_experiment(exp, serial)  # finished: nothing to do
    assert again.simulated == 0


def test_other_settings_under_the_same_name_are_refused():
    exp = PAPER_UNCONSTRAINED.changed(**TINY)
    storage = InMemoryStorage()
    run_experiment(exp, storage)
    before = snapshot(storage)
    with pytest.raises(StorageError, match="other settings"):
        run_experiment(exp.changed(budget=9), storage)
    with pytest.raises(ConfigError, match="unconstrained"):
        run_experiment(exp, storage, energy_limit=100.0)
    assert snapshot(storage) == before


def test_energy_limit_auto_follows_the_stated_rule_and_is_kept():
    storage = InMemoryStorage()
    free = PAPER_UNCONSTRAINED.changed(**TINY)
    bound = PAPER_CONSTRAINED.changed(**TINY)
    with pytest.raises(ConfigError, match="run `alliance experiment paper-unconstrained` first"):
        run_experiment(bound, storage, energy_limit="auto")
    assert storage.runs() == []  # nothing recorded
    run_experiment(free, storage)
    out = run_experiment(bound, storage, energy_limit="auto")
    choice = out.energy_choice
    assert len(choice["best_energies"]) == 4 and choice["source"] == "paper-unconstrained"
    expected, _ = EnergyRule().apply(choice["best_energies"], choice["reference_energy"])
    assert (
        out.energy_limit
        == expected
        == float(f"{max(0.8 * choice['median_best_energy'], 1.05 * choice['reference_energy']):.2g}")
    )
    assert out.energy_limit >= choice["reference_energy"]  # the reference gait stays feasible
    stored = storage.get_run(experiment_record_name(bound.name))
    assert stored.settings["energy_limit"] == out.energy_limit
    assert stored.result["energy_limit_choice"] == choice
    run = storage.get_run(bound.run_name("alliance", 0))
    assert run.settings["problem"]["resource_limits"] == [out.energy_limit]
    # The same command again takes the stored limit; another limit is refused.
    again = run_experiment(bound, storage)
    assert again.simulated == 0 and again.energy_limit == out.energy_limit and again.energy_choice == choice
    with pytest.raises(StorageError, match="other settings"):
        run_experiment(bound, storage, energy_limit=out.energy_limit * 2)


def test_energy_auto_needs_a_finished_unconstrained_experiment():
    storage = InMemoryStorage()
    free = PAPER_UNCONSTRAINED.changed(**TINY)
    storage.open_run(experiment_record_name(free.name), free.settings(None))
    with pytest.raises(ConfigError, match="4 of 4 runs are not finished"):
        run_experiment(PAPER_CONSTRAINED.changed(**TINY), storage, energy_limit="auto")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["experiment", "paper-x"], "unknown experiment 'paper-x'"),
        (["experiment", "paper-unconstrained", "--arms", "nope"], "has no arm 'nope'"),
        (["experiment", "paper-unconstrained", "--arm", "x=nomethod"], "arm 'x': unknown method"),
        (["experiment", "paper-unconstrained", "--arm", "x=ga,popsize=3"], "arm 'x': unknown GA option"),
        (["experiment", "paper-unconstrained", "--energy-limit", "100"], "unconstrained"),
        (["experiment", "paper-constrained", "--energy-limit", "-3"], "--energy-limit"),
        (["experiment", "paper-constrained"], "run `alliance experiment paper-unconstrained"),
        (["experiment", "paper-unconstrained", "--budget", "0"], "--budget"),
        (["experiment", "paper-unconstrained", "--seeds", "x"], "--seeds"),
        (["experiment", "paper-unconstrained", "--duration", "0.01"], "duration"),
        (["experiment"], "name an experiment"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, argv, message):
    db = tmp_path / "x.sqlite"
    assert main([*argv, "--db", str(db), "--workers", "0", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not db.exists()


def test_cli_refuses_other_settings_and_leaves_the_file(tmp_path, capsys):
    db = tmp_path / "e.sqlite"
    args = [
        "experiment",
        "paper-unconstrained",
        "--db",
        str(db),
        "--workers",
        "0",
        "--quiet",
        "--budget",
        "6",
        "--seeds",
        "1",
        "--arms",
        "random",
        "--duration",
        "0.2",
    ]
    assert main(args) == 0
    data = db.read_bytes()
    assert main([*args[:-2], "--duration", "0.4"]) == 2
    assert "other settings" in capsys.readouterr().err
    # auto reads episodes of the same length only
    assert main(["experiment", "paper-constrained", "--db", str(db), "--quiet", "--duration", "0.4"]) == 2
    assert "episodes of 0.2 s" in capsys.readouterr().err
    assert db.read_bytes() == data
    assert main(["experiment", "--list"]) == 0
    assert "arm ga = ga (reevaluate=True)" in capsys.readouterr().out


def test_progress_plain_lines_off_a_terminal(tmp_path, capsys):
    db = tmp_path / "e.sqlite"
    assert (
        main(
            [
                "experiment",
                "paper-unconstrained",
                "--db",
                str(db),
                "--workers",
                "0",
                "--budget",
                "4",
                "--seeds",
                "2",
                "--arms",
                "random",
                "--duration",
                "0.2",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert "2/2 runs | 8/8 episodes | best random" in err and "\r" not in err


def _count(db: Path) -> int:
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as con:
            return con.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
    except sqlite3.Error:
        return 0


def _as_a_terminal_job():
    # Tests started as a background job (as CI may start them) inherit SIGINT ignored, and so would the
    # experiment, which would then never see the Ctrl-C: give it the default disposition a terminal job has.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_killed_experiment_resumes_to_the_uninterrupted_records(tmp_path, sig, hold):
    # A real subprocess, killed while its runs are under way (held still at its 25th record until the signal
    # is sent, then let go on for whatever the signal has not stopped); the same command then finishes it.
    args = [
        "experiment",
        "paper-unconstrained",
        "--budget",
        "30",
        "--seeds",
        "2",
        "--arms",
        "alliance,ga",
        "--duration",
        "0.4",
        "--workers",
        "1",
        "--concurrent",
        "2",
        "--quiet",
    ]
    reference = tmp_path / "reference.sqlite"
    assert main([*args, "--db", str(reference)]) == 0
    db = tmp_path / "killed.sqlite"
    cmd = [sys.executable, "-m", "alliance.cli", *args, "--db", str(db)]
    log = tmp_path / "stderr.txt"
    held = hold(25)
    with open(log, "w") as err:
        # Its own process group, like a shell job: the signal goes to the driver and its workers, as a
        # terminal's Ctrl-C does (SIGKILL of the whole group: the machine going down).
        proc = subprocess.Popen(
            held.command(*args, "--db", db),
            stdout=subprocess.DEVNULL,
            stderr=err,
            start_new_session=True,
            preexec_fn=_as_a_terminal_job,
        )
        try:
            held.wait(proc)
            assert 25 <= _count(db) <= 26, "each of the two runs holds at its first record from the 25th"
        except BaseException:
            os.killpg(proc.pid, signal.SIGKILL)
            raise
        os.killpg(proc.pid, sig)
        held.release()
        proc.wait(timeout=300)
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 130, log.read_text()
        assert "run the same command again to resume" in log.read_text()
    done = _count(db)
    assert 25 <= done < 120
    assert subprocess.run(cmd, capture_output=True, text=True, timeout=300).returncode == 0
    with SQLiteStorage(reference) as ref, SQLiteStorage(db) as got:
        assert snapshot(got) == snapshot(ref)


class _Terminal:
    """A stream that says it is a terminal, so that the progress display is tqdm's bar."""

    def __init__(self) -> None:
        self.parts: list[str] = []

    def isatty(self) -> bool:
        return True

    def write(self, text: str) -> int:
        self.parts.append(text)
        return len(text)

    def flush(self) -> None:
        pass


def test_progress_is_a_tqdm_bar_on_a_terminal():
    from alliance.cli.experiment import ExperimentProgress

    terminal = _Terminal()
    progress = ExperimentProgress(stream=terminal)
    exp = PAPER_UNCONSTRAINED.changed(budget=5, seeds=(0, 1), only=("random",), duration=0.2)
    run_experiment(exp, InMemoryStorage(), progress=progress)
    out = "".join(terminal.parts)
    assert "\r" in out and "2/2 runs" in out and "10/10" in out and "best random" in out
    assert progress.bar is None  # closed at the end
