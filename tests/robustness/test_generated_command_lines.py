"""Command lines generated from the parsers' own tables: each exits 0 or 2, says at most one line on stderr, never
a traceback, and changes no file that was there before.

Hypothesis builds each line from :func:`alliance.cli.build_parser` itself: a subcommand, then options and
arguments from that subcommand's table (option strings, ``nargs``, ``choices``, ``type``, flags, a metavar such
as ``KEY=VALUE`` or ``FILE.png``), so that an option added later is generated with nothing written here. Each
value is valid-looking (a choice, a preset or method name, a small number, a recorded run's name, the reference
gait) or hostile (empty, negative, thousands of digits, ``1e999``, ``nan``, unicode, bytes that are not UTF-8,
a folder, a FIFO, someone's file, ``/proc/x``, JSON with huge numbers or nested 10,000 deep).

Each line runs in this process (:func:`alliance.cli.main`, the code path of the ``alliance`` script) in a
folder holding a records file of each kind (an optimization's and an experiment's, whose runs the lines name),
a file named like one that is not, someone's ``notes.txt``, ``report.md`` and ``best.json``, a parameters file
that is not UTF-8 and one nested too deeply, a folder and a FIFO; the folder is put back as it was after each
line. After it:

- the exit status is 0 or 2 (1 only from ``alliance walk``, whose episode ended at a distance that is not
  finite), and an exit status of 2 comes with its error line;
- stderr holds at most one line besides the progress display (the lines ``--quiet`` turns off, matched by
  :data:`PROGRESS`); a Python warning counts as the lines Python shows it in;
- neither stream holds ``Traceback``, and no exception escapes :func:`~alliance.cli.main`;
- every file that was there is byte for byte as it was, but for the records file an ``optimize`` or
  ``experiment`` records into, and the files a line given ``--force`` names.

Stand-ins keep the default run (a few thousand lines) within its time, where a real episode takes 0.1-0.3 s
and an optimization minutes. Everything that checks, parses, records and prints is the package's own; only
the work behind it is replaced:

- the episode loop (``alliance.walk.task._simulate``) replays one real 0.2 s episode of the reference gait,
  moved to the task's start (and the perturbation's), falling at once for a third of the gaits; the checks of
  the parameters, the model, the perturbation's draw and the outcome's figures are the real ones;
- a process pool evaluates in this process (``ProcessPool._new_pool``), and a Dask address, once parsed, is
  this process too: no worker process starts and no connection opens;
- a figure (``--plot``, the report's) is a few bytes, a ``--video`` is a few bytes beside the real episode,
  and ``--view`` opens no window;
- each line starts from the options of :data:`CAPS` (``--budget 3``, ``--held-out 2``...) where its subcommand
  has them, which the generated options override (a hostile budget is still checked), and a line that
  simulates more than :data:`EPISODES_PER_LINE` episodes is a long run, stopped there: what it printed and
  wrote so far is checked, its exit status is not;
- the parser is built once (:func:`~alliance.cli.main` builds it on every call, 10 ms).

A line that runs longer than :data:`HANG_SECONDS` is a hang, and fails. The lines that meet a bug already found
(:data:`KNOWN_BUGS`) are left out until it is fixed; the shortest line of each runs as an expected failure.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import dataclasses
import functools
import hashlib
import inspect
import io
import json
import math
import os
import re
import shutil
import threading
import time
import warnings
from collections.abc import Iterator
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import alliance.cli
import alliance.cli.validate
import alliance.harness.report
import alliance.walk.render
import alliance.walk.task
from alliance.cli import build_parser, main
from alliance.harness.executors import ProcessPool, SerialExecutor, _factory
from alliance.harness.experiments import EXPERIMENTS
from alliance.harness.storage import SQLiteStorage
from alliance.optim.minimize import METHODS, optimizer_class
from alliance.walk import WalkOutcome, WalkTask
from alliance.walk.gait import REFERENCE_GAIT
from alliance.walk.perturb import KINDS
from alliance.walk.perturb import PRESETS as PERTURBATIONS
from alliance.walk.physics import PHYSICS_PRESETS
from alliance.walk.presets import GAITS
from alliance.walk.problems import PROBLEMS

#: Lines per subcommand in the default run.
EXAMPLES_PER_COMMAND = 300
#: Episodes past which a line is a long run, stopped (a line of the default problem, as it starts, takes 42).
EPISODES_PER_LINE = 1000
#: Seconds past which a line is a hang.
HANG_SECONDS = 60.0
#: The options each line starts from, where its subcommand has them; the generated options override them.
CAPS = {"--budget": "3", "--seeds": "1", "--held-out": "2", "--validate": "2"}
#: The subcommands that record into their ``--db``; the others only read it.
RECORDING = ("optimize", "experiment")
#: The lines of the progress display (``--quiet`` turns them off): the first line of a run or an experiment,
#: the plain progress lines, the start of the check of the best gait.
PROGRESS = re.compile(
    r"run '.*' in .*: problem \S+; .*"
    r"|\d+/\d+ evaluations \| .*"
    r"|validating the best gait on \d+ held-out .*"
    r"|experiment '.*' in .*: \d+ arms x \d+ seeds, .*"
    r"|\d+/\d+ runs \| \d+/\d+ episodes \| .*"
)
#: An error line: what an exit status of 2 says.
ERROR = re.compile(r"alliance( \S+)?: error: .*")


class LongRun(BaseException):
    """Raised by the episode stand-in past :data:`EPISODES_PER_LINE`: the line asked for a long run.

    Not an ``Exception``, so that nothing on the way (a failed evaluation, a worker's error) keeps it.
    """


class Hung(BaseException):
    """Raised into the main thread when a line has run for :data:`HANG_SECONDS`."""


# ------------------------------------------------------------------------------------------------ the tables


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """The subcommands' parsers, by name, from the main parser's table."""
    (action,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


PARSER = build_parser()
COMMANDS = subcommands(PARSER)

#: The words an ``--option KEY=VALUE`` or an ``--arm`` may name: every option of every subcommand (``budget``,
#: ``energy_limit``...: refused there), every argument of the methods, and the keys the help shows (``n_tribes=``).
OPTION_WORDS = sorted(
    {a.dest for p in COMMANDS.values() for a in p._actions if a.dest != "help"}
    | {
        name
        for method in METHODS
        if method != "optuna"  # its module imports Optuna (a second's import), for two names
        for name in inspect.signature(optimizer_class(method)).parameters
    }
    | {key for p in COMMANDS.values() for a in p._actions for key in re.findall(r"\b([a-z][a-z_0-9]*)=", a.help or "")}
)
#: The name of the run recorded in every line's folder, and those of the experiment recorded there.
RECORDED_RUN = "recorded-run"
RECORDED_RUNS = [
    RECORDED_RUN,
    *(f"paper-unconstrained/{arm.name}/s0" for arm in EXPERIMENTS["paper-unconstrained"].arms),
]
#: Names the tables and registries know: presets, methods, experiments, kinds of perturbation.
NAMES = sorted(
    {*GAITS, *PERTURBATIONS, *PHYSICS_PRESETS, *PROBLEMS, *EXPERIMENTS, *METHODS, *KINDS}
    | {"nevergrad:OnePlusOne", "nevergrad:NoSuchOptimizer", "none", "auto", "yes", "no", "local:1"}
    | {"tcp://127.0.0.1:8786", "tls://localhost:8786", *RECORDED_RUNS}
)

#: The files and folders of every line's folder, as the lines name them (and places that are not there).
FOLDER_PATHS = [
    "notes.txt",
    "report.md",
    "best.json",
    "fake.sqlite",
    "alliance-runs.sqlite",
    "alliance-experiments.sqlite",
    "latin1.json",
    "deep.json",
    "a-folder",
    "a-folder/",
    "a-folder/notes.txt",
    "fifo",
    ".",
    "..",
    "no-such-folder/new.json",
    "new.json",
    "new.png",
    "new.svg",
    "new.mp4",
    "new.gif",
    "new.sqlite",
    "new-report",
    "/proc/x",
    "/proc/x.png",
    "/dev/null",
    "file:new.sqlite?mode=memory",
]

_DIGITS = "9" * 4000  # under Python's 4,300 digits of int(); "9" * 5000 is past it
HOSTILE = st.sampled_from(
    [
        "",
        " ",
        "-",
        "--",
        "0",
        "-0",
        "-1",
        "-1e3",
        "1e999",
        "-1e999",
        "inf",
        "-inf",
        "nan",
        "-nan",
        "1e-320",
        "1e300",
        "0x10",
        "1_000",
        "2" * 19,  # 2**63 and more
        _DIGITS,
        "-" + _DIGITS,
        "9" * 5000,
        "1" + "0" * 400 + ".5",
        "é",
        "☃" * 3,
        "ß" * 300,
        "\u202eevil",
        "caf\udce9",  # a byte that is not UTF-8, as Python decodes argv
        "a\nb",
        "\t",
        "\x1b[31mred",
        "$(touch pwned)",
        "%s%n",
        "{}",
        "[]",
        "null",
        "true",
        '"text"',
        '{"push": 1e999}',
        '{"push": -1}',
        '{"mass": "heavy"}',
        '{"friction": true}',
        '{"push": 2.0, "timesteps": [0.002, 1e999]}',
        "[1e999, 14, 13.5, 9, 17, 5, 17, 0, 0.09]",
        "[" * 10_000 + "]" * 10_000,
        '{"a": ' * 5_000 + "1" + "}" * 5_000,
        "=",
        "key=",
        "=value",
        "n_tribes=" + _DIGITS,
        "sigma0=nan",
        "batch=-1",
        "x0=[1e999]",
        "seed=1",
        "local:0",
        "local:99999",
        "tcp://127.0.0.1:0",
        "tcp://[::1]:99999",
        "1-" + _DIGITS,
        "3,-1",
        "5-2",
        *FOLDER_PATHS,
    ]
)
SMALL_INTS = st.integers(-2, 5).map(str)
SMALL_FLOATS = st.one_of(
    st.sampled_from(["0", "0.5", "1", "2", "0.2", "0.8", "20", "30", "180", "700", "9", "-6", "0.002", "0.001"]),
    st.floats(-200, 200, allow_nan=False).map(lambda x: f"{x:g}"),
)
TEXT = st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=12)
#: The reference gait, as ``--params`` takes it: 9 values, one comma-separated list, or JSON.
GAIT_VALUES = st.sampled_from(
    [
        [f"{v:g}" for v in REFERENCE_GAIT],
        [",".join(f"{v:g}" for v in REFERENCE_GAIT)],
        [json.dumps(list(REFERENCE_GAIT))],
        [f"{v:g}" for v in REFERENCE_GAIT[:-1]],
        [f"{v:g}" for v in REFERENCE_GAIT] + ["0"],
    ]
)


def metavar_words(action: argparse.Action) -> list[st.SearchStrategy[str]]:
    """Values shaped as the option's metavar says: ``KEY=VALUE`` items, files of the extension it names."""
    metavar = action.metavar if isinstance(action.metavar, str) else ""
    shaped = []
    if "=" in metavar:
        value = st.one_of(SMALL_INTS, SMALL_FLOATS, st.sampled_from(NAMES), HOSTILE)
        shaped.append(st.builds(lambda k, v: f"{k}={v}", st.sampled_from([*OPTION_WORDS, *NAMES]), value))
        shaped.append(
            st.builds(
                lambda n, m, k, v: f"{n}={m},{k}={v}",
                TEXT,
                st.sampled_from(NAMES),
                st.sampled_from(OPTION_WORDS),
                value,
            )
        )
    suffix = re.fullmatch(r"FILE(\.\w+)", metavar)
    if suffix:
        ext = suffix.group(1)
        shaped.append(st.sampled_from([f"out{ext}", f"a-folder/out{ext}", f"no-such-folder/out{ext}", f"é{ext}", ext]))
    return shaped


def mentioned(action: argparse.Action) -> list[str]:
    """The names its help mentions (``--method``'s methods, the experiments of ``alliance experiment``)."""
    text = action.help or ""
    return [name for name in NAMES if re.search(rf"(?<![\w:/-]){re.escape(name)}(?![\w/-])", text)]


@functools.cache
def valid_value(action: argparse.Action) -> st.SearchStrategy[str]:
    """A valid-looking value of an option or argument, from its table: a choice, a name its help mentions, a
    small number for a number, a word or path for text, a value shaped as its metavar says."""
    valid: list[st.SearchStrategy[str]] = []
    if action.choices:
        valid.append(st.sampled_from([str(c) for c in action.choices]))
    if mentioned(action) and action.type not in (int, float):
        valid.append(st.sampled_from(mentioned(action)))
    if not action.option_strings:  # an argument: runs and experiments are what the subcommands name so
        valid.append(st.sampled_from(RECORDED_RUNS))
    if action.type is int:
        valid.append(SMALL_INTS)
    elif action.type is float:
        valid.append(SMALL_FLOATS)
    else:  # text, or a type of its own (a limit or none, a perturbation): every kind of valid-looking word
        valid += [st.sampled_from([*NAMES, *FOLDER_PATHS]), st.sampled_from(RECORDED_RUNS), SMALL_INTS, SMALL_FLOATS]
        if isinstance(action.default, str):  # its default, and the files of the same kind (records files)
            suffix = os.path.splitext(action.default)[1]
            valid.append(st.sampled_from([action.default, *(p for p in FOLDER_PATHS if suffix and p.endswith(suffix))]))
        valid.append(
            st.builds(lambda k, v: json.dumps({k: v}), st.sampled_from(KINDS), st.sampled_from([0.5, 2.0, True]))
        )
    return st.one_of(*valid, *metavar_words(action))


#: JSON of a kind of perturbation (or a key the help shows) and a hostile value.
HOSTILE_JSON = st.builds(
    lambda key, value: f'{{"{key}": {value}}}',
    st.sampled_from([*KINDS, *OPTION_WORDS]),
    st.sampled_from(
        ["1e300", "1e999", "-1e999", "NaN", "-1", "0", "1e-320", '"x"', "[]", "{}", "true", "null", _DIGITS]
    ),
)
#: A hostile value, whatever the option.
HOSTILE_VALUE = st.one_of(HOSTILE, HOSTILE_JSON, TEXT)


def values(action: argparse.Action, one: st.SearchStrategy[str]) -> st.SearchStrategy[list[str]]:
    """The values that follow an option (or stand for an argument), each drawn from ``one``, as many as its
    ``nargs`` asks for (the reference gait's 9 values too, for a list)."""
    nargs = action.nargs
    if nargs == 0:
        return st.just([])
    if nargs is None:
        return st.lists(one, min_size=1, max_size=1)
    if nargs == "?":
        return st.lists(one, max_size=1)
    if nargs in ("+", "*"):
        some = st.lists(one, min_size=1 if nargs == "+" else 0, max_size=4)
        return st.one_of(GAIT_VALUES, some) if "gait parameters" in (action.help or "") else some
    return st.lists(one, min_size=nargs, max_size=nargs)


@st.composite
def command_lines(draw: Any, name: str) -> list[str]:
    """A command line of subcommand ``name``: some of its options with values, its arguments, maybe ``--help``.

    Half the lines mix valid-looking and hostile values freely; the other half are valid-looking but for at
    most one value, so that a hostile value also reaches what runs after the checks.
    """
    parser = COMMANDS[name]
    options = [a for a in parser._actions if a.option_strings and not isinstance(a, argparse._HelpAction)]
    positionals = [a for a in parser._actions if not a.option_strings]
    chosen = [*draw(st.lists(st.sampled_from(options), max_size=4)), *positionals]
    if draw(st.booleans()):
        kinds = [st.one_of(valid_value(a), valid_value(a), HOSTILE_VALUE) for a in chosen]
    else:
        hostile = draw(st.integers(-1, len(chosen) - 1))  # -1: none
        kinds = [HOSTILE_VALUE if i == hostile else valid_value(a) for i, a in enumerate(chosen)]
    groups = []
    for action, kind in zip(chosen, kinds):
        words = draw(values(action, kind))
        if action.option_strings:
            groups.append([draw(st.sampled_from(action.option_strings)), *words])
        else:
            groups.insert(draw(st.integers(0, len(groups))), words)
    if draw(st.integers(0, 49)) == 17:  # one line in 50 or so (not a bound, which Hypothesis favours)
        groups.append([draw(st.sampled_from(["-h", "--help"]))])
    caps = [
        word for option, value in CAPS.items() if option in parser._option_string_actions for word in (option, value)
    ]
    return [name, *caps, *(word for group in groups for word in group)]


@dataclasses.dataclass(frozen=True)
class KnownBug:
    """A bug of the package that the property found: its shortest line, and which lines meet it."""

    line: list[str]
    meets: Any  # (argv) -> bool


#: The bugs of the package that the property found, by what they are: their lines are left out of the property
#: until the bug is fixed (then remove its entry, and the property checks them again), and the shortest of them
#: is run as an expected failure.
KNOWN_BUGS: dict[str, KnownBug] = {}  # the nine the property found are fixed (issue 32's closing note lists them)


def known_bug(argv: list[str]) -> bool:
    """Whether a line meets one of :data:`KNOWN_BUGS`."""
    return any(bug.meets(argv) for bug in KNOWN_BUGS.values())


LINES = {name: command_lines(name).filter(lambda argv: not known_bug(argv)) for name in COMMANDS}

# ------------------------------------------------------------------------------------------- the stand-ins


@dataclasses.dataclass
class EpisodeCount:
    """The episodes the current line has simulated."""

    episodes: int = 0


COUNT = EpisodeCount()


def quick_simulate(
    episode: WalkOutcome, task: WalkTask, params: np.ndarray, model: Any, data: Any, on_step: Any, sample: Any = None
) -> WalkOutcome:
    """The stand-in of the episode loop (``alliance.walk.task._simulate``): ``episode``'s trajectory from the
    task's start, and a fall at once for a third of the gaits (chosen by their parameters' digest, so that a
    gait always does the same); the outcome is made by the task's own ``_outcome``.

    Raises:
        LongRun: Past :data:`EPISODES_PER_LINE` episodes of one line.
    """
    COUNT.episodes += 1
    if COUNT.episodes > EPISODES_PER_LINE:
        raise LongRun
    x, y, heading = task.start[0], task.start[1], math.radians(task.heading)
    if sample is not None and sample.start_offset is not None:
        x, y = x + sample.start_offset[0], y + sample.start_offset[1]
    if sample is not None and sample.heading_offset is not None:
        heading += math.radians(sample.heading_offset)
    x0, y0, h0 = episode.trajectory[0]
    path = [(x + px - x0, y + py - y0, heading + ph - h0) for px, py, ph in episode.trajectory]
    falls = hashlib.sha256(np.asarray(params, dtype=float).tobytes()).digest()[0] % 3 == 0
    fall_time = None
    if falls:
        ticks = max(1, min(5, task.n_control_steps))
        path, fall_time = path[: ticks + 1], round(ticks * 0.02, 10)
    energy = np.asarray(episode.joint_energy) * (len(path) - 1) / (len(episode.trajectory) - 1)
    return alliance.walk.task._outcome(task, path, energy, fall_time, path[0], sample)


class InlinePool:
    """The stand-in of a process pool's ``ProcessPoolExecutor``: every call runs at ``submit`` time, here."""

    _processes: dict[int, Any] = {}  # noqa: RUF012 (read only, by ProcessPool)
    _broken = False

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Future:
        return SerialExecutor()._submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        pass


def write_stand_in(path: Any) -> None:
    """A figure or a video: a few bytes where the file goes."""
    Path(path).write_bytes(b"a stand-in figure\n")


def stand_in_video(task: WalkTask, params: Any, path: Any, **kwargs: Any) -> WalkOutcome:
    """The stand-in of ``render_video``: the episode, and a few bytes for the video."""
    outcome = task.run(params)
    write_stand_in(path)
    return outcome


@pytest.fixture(scope="module")
def stand_ins() -> Iterator[None]:
    """The stand-ins of the module docstring, for this module's tests only."""
    episode = WalkTask(duration=0.2).run(REFERENCE_GAIT)  # the one real episode
    parser = build_parser()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(alliance.walk.task, "_simulate", functools.partial(quick_simulate, episode))
        patch.setattr(ProcessPool, "_new_pool", lambda self: InlinePool())
        patch.setattr(_factory, "DaskLocalExecutor", lambda n, eval_timeout, dashboard: SerialExecutor(eval_timeout))
        patch.setattr(
            _factory, "DaskRemoteExecutor", lambda address, connect, eval_timeout: SerialExecutor(eval_timeout)
        )
        patch.setattr(alliance.walk.render, "view", lambda task, params=REFERENCE_GAIT: task.run(params))
        patch.setattr(alliance.walk.render, "render_video", stand_in_video)
        patch.setattr(alliance.walk.render, "plot_trajectory", lambda task, outcome, path, **kw: write_stand_in(path))
        patch.setattr(alliance.cli.validate, "plot_validation", lambda report, path, **kw: write_stand_in(path))
        patch.setattr(alliance.harness.report, "_draw_figures", lambda *args: [])
        patch.setattr(alliance.cli, "build_parser", lambda: parser)
        yield


# --------------------------------------------------------------------------------------------- the folder


def snapshot(folder: str) -> dict[str, str]:
    """Every entry under a folder: its kind, and for a file a digest of its bytes (a FIFO is never opened)."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = os.path.join(root, name)
            rel = os.path.relpath(path, folder)
            if os.path.islink(path) or not os.path.isfile(path):
                out[rel] = "dir" if os.path.isdir(path) else "fifo"
            else:
                with open(path, "rb") as handle:
                    out[rel] = hashlib.sha256(handle.read()).hexdigest()
    return out


@dataclasses.dataclass(frozen=True)
class Template:
    """The folder each line's folder is a copy of, and what it holds."""

    folder: Path
    before: dict[str, str] = dataclasses.field(repr=False)


@pytest.fixture(scope="module")
def template(stand_ins: None, tmp_path_factory: pytest.TempPathFactory) -> Template:
    """What every line's folder holds: someone's files, a folder, a FIFO, and two records files made the way the
    lines start (``--budget 3``), so that a line may resume their runs."""
    folder = tmp_path_factory.mktemp("template")
    (folder / "a-folder").mkdir()
    (folder / "a-folder" / "notes.txt").write_text("more notes\n")
    (folder / "notes.txt").write_text("my notes, not alliance's\n")
    (folder / "report.md").write_text("# My own report\n")
    (folder / "best.json").write_text(json.dumps({"mine": True, "params": list(REFERENCE_GAIT)}))
    (folder / "fake.sqlite").write_text("not a records file\n")
    (folder / "latin1.json").write_bytes('{"params": [0.47, "é"]}'.encode("latin-1"))
    (folder / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    os.mkfifo(folder / "fifo")
    quick = ["--workers", "0", "--quiet", "--budget", CAPS["--budget"]]
    run = ["optimize", "--problem", "paper", "--method", "alliance", "--name", RECORDED_RUN, "--output", "x.json"]
    with contextlib.chdir(folder), contextlib.redirect_stdout(io.StringIO()):
        assert main([*run, *quick]) == 0
        assert main(["experiment", "paper-unconstrained", "--seeds", CAPS["--seeds"], *quick]) == 0
    for name in os.listdir(folder):  # the output, the ledger and SQLite's files beside the records
        if name.startswith((".", "x.")) or name.endswith(("-wal", "-shm")):
            os.remove(folder / name)
    for db in ("alliance-runs.sqlite", "alliance-experiments.sqlite"):  # the runs RECORDED_RUNS names are there
        with SQLiteStorage(str(folder / db)) as storage:
            runs = {info.name for info in storage.runs() if not info.name.startswith("experiment:")}
            assert runs <= set(RECORDED_RUNS), runs
    return Template(folder, snapshot(str(folder)))


# ------------------------------------------------------------------------------------------------ one line


@dataclasses.dataclass(frozen=True)
class Outcome:
    """What one line did: its exit status (``None`` for a long run, stopped), what it printed, its warnings."""

    status: int | None
    out: str
    err: str
    warned: tuple[str, ...]


def _raise_in_main(exception: type[BaseException] | None) -> None:
    """Raise ``exception`` in the main thread at its next bytecode (``None``: take back one not yet raised)."""
    main = ctypes.c_ulong(threading.main_thread().ident or 0)
    ctypes.pythonapi.PyThreadState_SetAsyncExc(main, None if exception is None else ctypes.py_object(exception))


class Watchdog:
    """One thread that raises :class:`Hung` into the main thread when a line runs past its time, and opens the
    folder's FIFOs from the other end, so that a line blocked opening one wakes up to meet it."""

    def __init__(self) -> None:
        self.changed = threading.Condition()
        self.deadline: float | None = None
        self.folder = ""
        self.fired = False
        threading.Thread(target=self._watch, daemon=True).start()

    @contextlib.contextmanager
    def watching(self, seconds: float, folder: str) -> Iterator[None]:
        with self.changed:
            self.deadline, self.folder, self.fired = time.monotonic() + seconds, folder, False
            self.changed.notify()
        try:
            yield
        finally:
            with self.changed:
                self.deadline = None
                if self.fired:  # fired as the line ended: take back the exception not yet raised
                    _raise_in_main(None)

    def _watch(self) -> None:
        with self.changed:
            while True:
                left = None if self.deadline is None else self.deadline - time.monotonic()
                if left is None or left > 0:
                    self.changed.wait(left)
                    continue
                self.deadline, self.fired = None, True
                _raise_in_main(Hung)
                for root, _, files in os.walk(self.folder):
                    for name in files:
                        path = os.path.join(root, name)
                        for flags in (os.O_RDONLY | os.O_NONBLOCK, os.O_WRONLY | os.O_NONBLOCK):
                            if not os.path.isfile(path):
                                with contextlib.suppress(OSError):
                                    os.close(os.open(path, flags))


@functools.cache
def watchdog() -> Watchdog:
    """The watchdog of the lines, started on the first."""
    return Watchdog()


def run_line(argv: list[str], folder: str) -> Outcome:
    """Run one command line in ``folder``, as the ``alliance`` script would; an exception other than the
    script's exit escapes."""
    out, err = io.StringIO(), io.StringIO()
    COUNT.episodes = 0
    with (
        contextlib.chdir(folder),
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(record=True) as caught,
        watchdog().watching(HANG_SECONDS, folder),
    ):
        warnings.simplefilter("default")  # as the script shows them: once per place, and not these
        for quiet in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.simplefilter("ignore", quiet)
        try:
            status: int | None = main(argv)
        except SystemExit as exc:  # argparse's own exit: 2 for an error, 0 for --help
            status = 0 if exc.code is None else exc.code
        except LongRun:
            status = None
    said = tuple(warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line) for w in caught)
    return Outcome(status, out.getvalue(), err.getvalue(), said)


def may_change(argv: list[str], template: Template) -> set[str]:
    """The files of the folder a line may change: the records file it records into, and with ``--force`` every
    file it names (and those in a folder it names)."""
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        try:
            args = PARSER.parse_args(argv)
        except SystemExit:
            return set()
    allowed = set()
    if args.command in RECORDING:
        allowed.add(os.path.normpath(args.db))
    if getattr(args, "force", False):
        for word in argv:
            path = os.path.normpath(word) if word else "\0"  # an empty word names no file
            allowed |= {rel for rel in template.before if rel == path or path == "." or rel.startswith(path + os.sep)}
    return allowed & {rel for rel, kind in template.before.items() if kind not in ("dir", "fifo")}


def restore(here: str, template: Template, after: dict[str, str]) -> None:
    """Put the folder back as the template holds it: what the line made removed, what it changed copied again."""
    for rel in sorted(after.keys() - template.before.keys()):
        path = os.path.join(here, rel)
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path, ignore_errors=True)
        elif os.path.lexists(path):
            os.remove(path)
    for rel, kind in sorted(template.before.items()):
        if after.get(rel) == kind:
            continue
        path = os.path.join(here, rel)
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path)
        elif os.path.lexists(path):
            os.remove(path)
        if kind == "dir":
            os.mkdir(path)
        elif kind == "fifo":
            os.mkfifo(path)
        else:
            shutil.copy2(template.folder / rel, path)
    assert snapshot(here) == template.before


def check_line(argv: list[str], template: Template, here: str) -> None:
    """Run a line in ``here`` (which holds what the template does) and check what it did; restore ``here``."""
    try:
        outcome = run_line(argv, here)
    finally:  # also after an exception, which Hypothesis then shrinks in the same folder
        after = snapshot(here)
        if after != template.before:
            restore(here, template, after)
    said = [line for line in outcome.err.split("\n") if line.strip() and not PROGRESS.fullmatch(line)]
    said += [line for text in outcome.warned for line in text.splitlines() if line.strip()]  # as Python shows them
    shown = f"status {outcome.status}\nstderr: {outcome.err[-2000:]!r}\nwarnings: {outcome.warned}"
    allowed = {0, 2, 1} if argv[0] == "walk" else {0, 2}
    assert outcome.status in allowed | {None}, shown
    assert len(said) <= 1, shown
    if outcome.status == 2:
        assert said and ERROR.fullmatch(said[-1]), shown
    assert "Traceback" not in outcome.out and "Traceback" not in outcome.err, shown
    changed = sorted(rel for rel, kind in template.before.items() if after.get(rel) != kind)
    assert set(changed) <= may_change(argv, template), f"changed {changed}\n{shown}"


@pytest.fixture(scope="module")
def here(template: Template, tmp_path_factory: pytest.TempPathFactory) -> str:
    """The folder the lines run in: a copy of the template, put back after each line."""
    folder = tmp_path_factory.mktemp("here")
    shutil.copytree(template.folder, folder, dirs_exist_ok=True, ignore=lambda d, names: ["fifo"])
    os.mkfifo(folder / "fifo")
    return str(folder)


@pytest.mark.parametrize("command", sorted(COMMANDS))
@settings(
    max_examples=EXAMPLES_PER_COMMAND,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(data=st.data())
def test_a_generated_command_line_exits_0_or_2_in_one_line_and_changes_nothing(template, here, command, data):
    check_line(data.draw(LINES[command], label="argv"), template, here)


@pytest.mark.parametrize(
    "bug", [pytest.param(name, marks=pytest.mark.xfail(reason=name, strict=False)) for name in KNOWN_BUGS]
)
def test_a_known_bug_still_breaks_the_property(template, here, bug):
    line = KNOWN_BUGS[bug].line
    assert known_bug(line)  # left out of the generated lines
    check_line(line, template, here)
