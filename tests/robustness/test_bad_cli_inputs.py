"""Every bad command line a clear error: exit status 2, exactly one line on stderr, no traceback, nothing written.

One table, each row a command a hostile or careless user might type, the words its error must contain. Each
runs in a folder of its own holding every kind of path the table refers to (a records file, a FIFO, a
folder, someone's notes, parameters files that are not UTF-8, nested too deeply or of booleans); after the
command, every file there is byte for byte as it was and nothing new exists. The commands run in this
process (:func:`alliance.cli.main`, the code path of the ``alliance`` script) to keep the table fast; an
exception escaping it fails the test, as a traceback would.
"""

from __future__ import annotations

import hashlib
import os
import shutil

import pytest

from alliance.cli import main

#: Optimizations that would start if a check were missing are cut to 2 episodes in this process.
OPT = ["optimize", "--problem", "paper", "--budget", "2", "--workers", "0", "--quiet"]
LONG_NAME = "é" * 150  # 300 bytes in UTF-8: a run name of 150 characters, a file name longer than 255 bytes

CASES = [
    # an option named like a main argument, wrong types in the options' JSON
    ("option seed", [*OPT, "--option", "seed=5"], "seed is an argument of alliance optimize itself"),
    ("option budget", [*OPT, "--option", "budget=3"], "give --budget 3"),
    ("option energy-limit", [*OPT, "--option", "energy-limit=700"], "give --energy-limit 700"),
    ("option bool for a number", [*OPT, "--method", "cma", "--option", "sigma0=true"], "sigma0"),
    ("option bool for an integer", [*OPT, "--option", "n_tribes=true"], "n_tribes"),
    ("option string for an integer", [*OPT, "--option", 'batch="4"'], "batch must be an integer"),
    (
        "ga option bool for a probability",
        [*OPT, "--method", "ga", "--option", "crossover=true"],
        "crossover must be a probability",
    ),
    ("ga option bool for sigma", [*OPT, "--method", "ga", "--option", "sigma=true"], "sigma must be a positive"),
    # robust problems and the evaluation time limit
    ("episodes 0", [*OPT, "--episodes", "0"], "episodes must be a whole number in [1, 65536]"),
    ("fall limit over 1", [*OPT, "--fall-limit", "1.5"], "fall_limit must be a number in [0, 1]"),
    ("fall limit -inf", [*OPT, "--fall-limit", "-inf"], "fall_limit must be a number in [0, 1]"),
    (
        "verify without a limit",
        [*OPT, "--episodes", "4", "--verify-episodes", "8"],
        "verify_episodes=8 needs a fall_limit or an energy_limit",
    ),
    (
        "verify negative",
        [*OPT, "--fall-limit", "0.1", "--verify-episodes", "-2"],
        "verify_episodes must be a whole number in [0, 65535]",
    ),
    ("unknown perturbation", [*OPT, "--perturb", "shaky"], "unknown perturbation 'shaky'"),
    ("negative perturbation scale", [*OPT, "--perturb", '{{"mass": -0.1}}'], "mass must be a scale >= 0"),
    (
        "cvar level 0",
        [*OPT, "--episodes", "4", "--objective", "cvar", "--cvar-level", "0"],
        "cvar_level must be in (0, 1]",
    ),
    ("unknown objective", [*OPT, "--objective", "median"], "invalid choice: 'median'"),
    ("eval timeout negative", [*OPT, "--eval-timeout", "-1"], "eval_timeout must be a positive, finite number"),
    # numbers argparse would take for options, numbers that are not
    ("energy limit -inf", [*OPT, "--energy-limit", "-inf"], "--energy-limit must be a positive number of joules"),
    ("energy limit -1e3", [*OPT, "--energy-limit", "-1e3"], "--energy-limit must be a positive number of joules"),
    ("energy limit inf", [*OPT, "--energy-limit", "inf"], "--energy-limit must be a positive number of joules"),
    ("energy limit text", [*OPT, "--energy-limit", "lots"], "invalid float value: 'lots'"),
    ("budget float", ["optimize", "--problem", "paper", "--budget", "1e3"], "invalid int value: '1e3'"),
    ("unknown argument", [*OPT, "--bugdet", "3"], "unrecognized arguments: --bugdet 3"),
    # records files SQLite would misread, or that are not files
    ("db uri", [*OPT, "--db", "file:runs.sqlite?mode=memory"], "would be read by SQLite as a URI"),
    ("db empty", [*OPT, "--db", ""], "the records file path is empty"),
    ("db fifo", [*OPT, "--db", "{fifo}"], "is a FIFO"),
    ("db device", [*OPT, "--db", "/dev/null"], "is a device"),
    ("db folder", [*OPT, "--db", "{folder}"], "is a folder"),
    ("db missing folder", [*OPT, "--db", "{missing}/runs.sqlite"], "does not exist"),
    ("db name too long", [*OPT, "--db", "x" * 300 + ".sqlite"], "too long"),
    ("runs db fifo", ["runs", "--db", "{fifo}"], "is a FIFO"),
    ("report db fifo", ["report", "--db", "{fifo}"], "is a FIFO"),
    # run names
    ("name empty", [*OPT, "--name", ""], "a run name must be a non-empty"),
    ("name spaces", [*OPT, "--name", "   "], "must not be all spaces"),
    ("name with slash", [*OPT, "--name", "a/b"], "with '/' or '..'"),
    ("name with dots", [*OPT, "--name", "..x"], "with '/' or '..'"),
    ("name too long for a file", [*OPT, "--name", LONG_NAME], "longer than"),
    ("experiment name spaces", ["experiment", "paper-unconstrained", "--name", " ", "--db", "e.sqlite"], "all spaces"),
    # outputs that would destroy something, or cannot be written
    ("output is the records file", [*OPT, "--db", "{db}", "--output", "{db}"], "is the records file"),
    ("output is the default records file", [*OPT, "--output", "alliance-runs.sqlite"], "is the records file"),
    ("output is its WAL", [*OPT, "--db", "{db}", "--output", "{db}-wal"], "is the records file"),
    ("output is someone's file", [*OPT, "--output", "{notes}"], "not a parameters file written by alliance optimize"),
    ("output is another records file", [*OPT, "--db", "other.sqlite", "--output", "{db}"], "not a parameters file"),
    ("output is a folder", [*OPT, "--output", "{folder}"], "is a folder"),
    ("output in a missing folder", [*OPT, "--output", "{missing}/best.json"], "does not exist"),
    # parameters files, plots, videos, the scenario
    ("params not UTF-8", ["walk", "--params-file", "{latin1}"], "is not UTF-8 text"),
    ("params nested deeply", ["walk", "--params-file", "{deep}"], "nested too deeply"),
    ("params booleans", ["walk", "--params-file", "{bools}"], "not booleans or strings"),
    ("params strings", ["walk", "--params-file", "{strings}"], "not booleans or strings"),
    ("params fifo", ["walk", "--params-file", "{fifo}"], "is not a regular file"),
    ("plot where nothing can be created", ["walk", "--plot", "/proc/walk.png"], "cannot write there"),
    ("output where nothing can be created", [*OPT, "--output", "/proc/best.json"], "cannot write there"),
    ("plot extension", ["walk", "--plot", "walk.bmp"], "cannot write .bmp"),
    ("plot no extension", ["walk", "--plot", "walk"], "without an extension"),
    ("plot missing folder", ["walk", "--plot", "{missing}/walk.png"], "does not exist"),
    ("plot folder", ["walk", "--plot", "{folder}"], "is a folder"),
    ("plot fifo", ["walk", "--plot", "{pipe}"], "is not a regular file"),
    ("video extension", ["walk", "--video", "walk.avi"], "cannot write .avi"),
    ("start off the field", ["walk", "--start", "1e3", "0"], "start must lie within"),
    ("target off the field", ["walk", "--target", "0", "-1e9"], "target must lie within"),
    ("start nan", ["walk", "--start", "nan", "0"], "start must be finite"),
    ("heading -inf", ["walk", "--heading", "-inf"], "heading must be a finite number"),
    ("duration -inf", ["walk", "--duration", "-inf"], "duration must be a positive number"),
    ("duration nan", ["walk", "--duration", "nan"], "duration must be a positive number"),
]


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    """A folder with every kind of path the table names; each test gets a fresh copy."""
    folder = tmp_path_factory.mktemp("template")
    (folder / "a-folder").mkdir()
    (folder / "notes.txt").write_text("my notes, not alliance's\n")
    (folder / "latin1.json").write_bytes('{"params": [0.47, "é"]}'.encode("latin-1"))
    (folder / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    (folder / "bools.json").write_text("[true, 14, 13.5, 9, 17, 5, 17, 0, 0.09]")
    (folder / "strings.json").write_text('["0.47", 14, 13.5, 9, 17, 5, 17, 0, 0.09]')
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        assert main([*OPT, "--method", "random", "--db", "runs.sqlite", "--output", "seed.json"]) == 0
    finally:
        os.chdir(cwd)
    os.remove(folder / "seed.json")
    return folder


def snapshot(folder) -> dict[str, str]:
    """Every entry under a folder: its kind, and for a file a digest of its bytes (a FIFO is never opened)."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = os.path.join(root, name)
            rel = os.path.relpath(path, folder)
            if os.path.islink(path) or not os.path.isfile(path):
                out[rel] = "fifo" if not os.path.isdir(path) else "dir"
            else:
                with open(path, "rb") as handle:
                    out[rel] = hashlib.sha256(handle.read()).hexdigest()
    return out


@pytest.mark.parametrize("args,message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_command_line_is_one_line_exit_2_and_changes_nothing(
    template, tmp_path, monkeypatch, capsys, args, message
):
    here = tmp_path / "here"
    shutil.copytree(template, here)
    os.mkfifo(here / "fifo")
    os.mkfifo(here / "pipe.png")
    places = {
        "fifo": "fifo",
        "pipe": "pipe.png",
        "folder": "a-folder",
        "missing": "no-such-folder",
        "db": "runs.sqlite",
        "notes": "notes.txt",
        "latin1": "latin1.json",
        "deep": "deep.json",
        "bools": "bools.json",
        "strings": "strings.json",
    }
    argv = [a.format(**places) if "{" in a else a for a in args]
    monkeypatch.chdir(here)
    before = snapshot(here)
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own exit, with our one-line message
        status = exc.code
    out, err = capsys.readouterr()
    assert status == 2, (status, out, err)
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith(f"alliance {argv[0]}: error: "), err
    assert "Traceback" not in err and message in err, err
    assert snapshot(here) == before


@pytest.mark.parametrize(
    "argv,message",
    [(["optimise"], "invalid choice: 'optimise'"), ([], "the following arguments are required: COMMAND")],
    ids=["unknown subcommand", "no subcommand"],
)
def test_an_unknown_or_missing_subcommand_is_one_line_exit_2(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert err.count("\n") == 1 and err.startswith("alliance: error: ") and message in err, err


# --------------------------------------------------------------------------------------------- the library

from alliance import Evaluation, Problem, minimize  # noqa: E402
from alliance.errors import ConfigError, EvaluationShapeError, ProblemError  # noqa: E402
from alliance.optim._checks import check_limit  # noqa: E402

LIBRARY = [
    (
        "objective True",
        lambda: Problem([(-1, 1)] * 2, lambda x: True).evaluate([0, 0]),
        EvaluationShapeError,
        "objective",
    ),
    (
        "objective string",
        lambda: Problem([(-1, 1)] * 2, lambda x: "1.5").evaluate([0, 0]),
        EvaluationShapeError,
        "objective",
    ),
    (
        "resource True",
        lambda: Problem([(-1, 1)] * 2, lambda x: (1.0, [True]), [2.0]).evaluate([0, 0]),
        EvaluationShapeError,
        "resources must be numbers",
    ),
    (
        "limit True",
        lambda: Problem([(-1, 1)] * 2, lambda x: 1.0, resource_limits=[True]),
        ProblemError,
        "resource_limits",
    ),
    ("bounds strings", lambda: Problem([("-1", "1")] * 2, lambda x: 1.0), ProblemError, "bounds"),
    ("check_limit True", lambda: check_limit(True, "energy_limit", "joules"), ConfigError, "a number of joules"),
    ("check_limit string", lambda: check_limit("800", "energy_limit", "joules"), ConfigError, "a number of joules"),
    (
        "cma sigma0 True",
        lambda: minimize(Problem([(-1, 1)] * 2, lambda x: 1.0), method="cma", budget=4, sigma0=True),
        ConfigError,
        "sigma0",
    ),
    (
        "cma in one dimension",
        lambda: minimize(Problem([(-1, 1)], lambda x: 1.0), method="cma", budget=4),
        ConfigError,
        "CMA-ES needs at least 2 variables",
    ),
]


@pytest.mark.parametrize("call,error,message", [c[1:] for c in LIBRARY], ids=[c[0] for c in LIBRARY])
def test_the_library_refuses_booleans_and_strings_where_numbers_belong(call, error, message):
    with pytest.raises(error, match=message):
        call()


def test_numbers_of_numpy_still_pass():
    import numpy as np

    problem = Problem(
        np.array([[-1.0, 1.0]] * 2), lambda x: (np.float64(x @ x), np.array([1])), resource_limits=[np.float32(2.0)]
    )
    assert problem.evaluate([0.5, 0.0]) == Evaluation(0.25, (1.0,))
