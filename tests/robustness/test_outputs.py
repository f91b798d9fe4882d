"""No command replaces a file it did not write: every output checked before any work, our own files replaced.

One table of the commands that write a file a user names (a plot, a video, the best parameters, a report) and
one of the situations a user meets: someone's file already there, the same file with ``--force``, a file the
command wrote before, that file edited since, the records file itself. Each row runs in a fresh folder, in
this process (:func:`alliance.cli.main`), and checks the exit status, the one line on stderr, and the bytes of
every file there. Read-only commands (``runs``, ``report``'s records) write nothing, an empty records file
included.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from alliance.cli import main
from alliance.cli.outputs import LEDGER

#: An optimization cut to 2 episodes, in this process.
OPT = ["optimize", "--problem", "paper", "--budget", "2", "--workers", "0", "--quiet", "--db", "runs.sqlite"]

#: (name, the command with {out} where the file goes, the file's name, the file it writes relative to {out}).
WRITERS = [
    ("walk --plot", ["walk", "--duration", "0.2", "--plot", "{out}"], "walk.png", ""),
    (
        "validate --plot",
        [
            "validate",
            "--held-out",
            "1",
            "--duration",
            "0.2",
            "--timesteps",
            "0.002",
            "--workers",
            "0",
            "--plot",
            "{out}",
        ],
        "validate.png",
        "",
    ),
    ("optimize --output", [*OPT, "--output", "{out}"], "best.json", ""),
    ("report --out", ["report", "--db", "exp.sqlite", "--no-recheck", "--out", "{out}"], "rep", "report.md"),
]


@pytest.fixture(scope="module")
def experiment_records(tmp_path_factory):
    """A records file holding a tiny finished experiment, for ``alliance report``."""
    folder = tmp_path_factory.mktemp("records")
    db = folder / "exp.sqlite"
    argv = ["experiment", "paper-unconstrained", "--seeds", "1", "--budget", "3", "--arms", "alliance"]
    assert main([*argv, "--duration", "0.2", "--workers", "0", "--quiet", "--db", str(db)]) == 0
    return db.read_bytes()


@pytest.fixture
def place(tmp_path, experiment_records, monkeypatch):
    """A fresh folder holding the experiment's records, as the current folder."""
    (tmp_path / "exp.sqlite").write_bytes(experiment_records)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def digests(folder) -> dict[str, str]:
    """Every file under ``folder`` (the ledger aside) and the SHA-256 of its bytes."""
    out = {}
    for root, _, files in os.walk(folder):
        for name in files:
            if name != LEDGER:
                path = Path(root, name)
                out[os.path.relpath(path, folder)] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def run(argv, out, capsys, *extra):
    status = main([a.replace("{out}", out) for a in argv] + list(extra))
    return status, [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def target_of(folder, out, inside):
    return folder / out / inside if inside else folder / out


@pytest.mark.parametrize("argv,out,inside", [w[1:] for w in WRITERS], ids=[w[0] for w in WRITERS])
def test_someone_elses_file_is_refused_before_any_work_and_left_as_it_was(place, capsys, argv, out, inside):
    target = target_of(place, out, inside)
    target.parent.mkdir(exist_ok=True)
    target.write_text("mine, not alliance's\n")
    before = digests(place)
    status, err = run(argv, out, capsys)
    assert status == 2 and len(err) == 1, err
    assert "not written by alliance" in err[0] or "not a parameters file written by alliance" in err[0]
    assert "--force" in err[0]
    assert digests(place) == before
    assert not (place / "runs.sqlite").exists()  # refused before the records were touched


@pytest.mark.parametrize("argv,out,inside", [w[1:] for w in WRITERS], ids=[w[0] for w in WRITERS])
def test_force_replaces_someone_elses_file(place, capsys, argv, out, inside):
    target = target_of(place, out, inside)
    target.parent.mkdir(exist_ok=True)
    target.write_text("mine, not alliance's\n")
    status, err = run(argv, out, capsys, "--force")
    assert status == 0, err
    assert target.read_bytes() != b"mine, not alliance's\n"
    ledger = json.loads((target.parent / LEDGER).read_text())["files"]
    assert ledger[target.name]["sha256"] == hashlib.sha256(target.read_bytes()).hexdigest()


@pytest.mark.parametrize("argv,out,inside", [w[1:] for w in WRITERS], ids=[w[0] for w in WRITERS])
def test_our_own_file_is_replaced_and_an_edited_one_is_not(place, capsys, argv, out, inside):
    assert run(argv, out, capsys)[0] == 0
    target = target_of(place, out, inside)
    assert target.exists() and run(argv, out, capsys)[0] == 0  # the same command again: ours, replaced
    target.write_bytes(target.read_bytes() + b"\n")  # the user edits it
    edited = target.read_bytes()
    status, err = run(argv, out, capsys)
    if argv[0] == "optimize":  # a parameters file is known as ours by its content too: it stays replaceable
        assert status == 0, err
    else:
        assert status == 2 and len(err) == 1 and "or was changed since" in err[0], err
        assert target.read_bytes() == edited


def test_a_video_over_someone_elses_file_is_refused_before_rendering(place, capsys):
    (place / "walk.mp4").write_bytes(b"my holiday")
    status, err = run(["walk", "--duration", "0.2", "--video", "{out}"], "walk.mp4", capsys)
    assert status == 2 and len(err) == 1 and "--video walk.mp4 exists and was not written by alliance" in err[0]
    assert (place / "walk.mp4").read_bytes() == b"my holiday"


@pytest.mark.parametrize("force", [[], ["--force"]], ids=["plain", "force"])
def test_a_report_never_writes_over_its_own_records_file(place, capsys, force):
    (place / "rep").mkdir()
    os.replace(place / "exp.sqlite", place / "rep" / "report.md")  # the records, under the report's name
    before = digests(place)
    status, err = run(["report", "--db", "rep/report.md", "--no-recheck", "--out", "rep"], "", capsys, *force)
    assert status == 2 and len(err) == 1 and "is the records file rep/report.md" in err[0], err
    assert digests(place) == before


def test_a_report_refused_part_way_leaves_the_previous_report_whole(place, capsys):
    assert run(["report", "--db", "exp.sqlite", "--no-recheck", "--out", "rep"], "", capsys)[0] == 0
    before = digests(place)
    (place / "rep" / "gait-periods.svg").write_text("<svg>someone's</svg>")  # a file of the report, not ours now
    status, err = run(["report", "--db", "exp.sqlite", "--no-recheck", "--out", "rep"], "", capsys)
    assert status == 2 and "gait-periods.svg" in err[0]
    after = digests(place)
    assert {k: v for k, v in after.items() if "gait-periods.svg" not in k} == {
        k: v for k, v in before.items() if "gait-periods.svg" not in k
    }
    assert not [p for p in (place / "rep").iterdir() if p.name.startswith(".alliance-report-")]  # no staging left


@pytest.mark.parametrize("command", [["runs"], ["report", "--no-recheck"], ["trace", "some-run"]])
def test_a_command_that_reads_never_writes_an_empty_records_file(place, capsys, command):
    (place / "empty.sqlite").write_bytes(b"")
    status, err = run([*command, "--db", "empty.sqlite"], "", capsys)
    assert status == 2 and len(err) == 1 and "is empty (0 bytes), not a records file yet" in err[0], err
    assert (place / "empty.sqlite").read_bytes() == b""
    assert sorted(p.name for p in place.iterdir()) == ["empty.sqlite", "exp.sqlite"]
