"""The user guide runs: every command and example in it is executed, so that the guide cannot drift from the code.

Every ``alliance ...`` command in a ```bash block of the guide (``docs/*.md``, not ``docs/research``) and of the
README is run in-process through :func:`alliance.cli.main`, and every ```python block is executed, page by
page in page order, in one temporary folder per page: a command may replay the file that an earlier one wrote,
and a Python block may use the names an earlier one defined. The real budgets take minutes, so the
substitutions of :data:`SMALL` make them small (``--budget N`` becomes ``--budget 6``, ``--held-out N`` becomes
``--held-out 2``, ...), and the file names that carry a budget (``best-alliance-b2000-s0-e800.json``) follow
(:func:`small_name`).

A command that cannot run here says so on its line, or on a comment line heading its group (up to the next
blank line), with ``# not run by the tests: <why>``; exactly those are skipped. Any other line of a bash block
that is not an ``alliance`` command fails the test, so a command the tests leave out is always marked. Setup
chained before an ``alliance`` command (``python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/alliance
optimize``) is the setup this test already has, and only the ``alliance`` part runs.

Also checked: every relative link of the guide and of the research record reaches a file, and every file of
``docs/research/data`` is named by some page.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import itertools
import os
import re
import shlex
import tempfile
import traceback
from dataclasses import dataclass
from pathlib import Path

import pytest

from alliance.cli import build_parser
from alliance.cli.optimize import build_optimize, resolve_problem

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
RESEARCH = DOCS / "research"
#: The guide's pages, in the order a reader meets them (the README first), then any other page of docs/.
GUIDE_ORDER = (
    "README.md",
    "getting-started.md",
    "energy-budget.md",
    "optimizers.md",
    "walking.md",
    "parallel.md",
    "reproduction.md",
    "specification.md",
    "index.md",
)
PAGES = [
    ROOT / "README.md",
    *sorted(
        DOCS.glob("*.md"),
        key=lambda p: (GUIDE_ORDER.index(p.name) if p.name in GUIDE_ORDER else len(GUIDE_ORDER), p.name),
    ),
]
MARKER = "not run by the tests"

#: Per subcommand: option -> the small value it takes in a test, and whether the test adds it when the command
#: does not give it (a default that takes minutes: 2,000 candidates, 100 held-out episodes, 20 s episodes).
SMALL: dict[str, dict[str, tuple[str, bool]]] = {
    "optimize": {"--budget": ("6", True), "--episodes": ("2", False), "--verify-episodes": ("2", False)},
    "validate": {"--held-out": ("2", True), "--duration": ("2", True)},
    "walk": {"--duration": ("2", True)},
    "experiment": {"--budget": ("6", True), "--seeds": ("1", True), "--duration": ("2", True)},
}
#: Subcommands that take ``--workers``: the test runs them in this process (``--workers 0``) unless the command
#: names its workers or a Dask cluster itself, to keep clear of the machine's other work.
TAKES_WORKERS = ("optimize", "validate", "experiment")
#: Python examples: keyword -> small value.
SMALL_PYTHON = {"budget": "30", "n_trials": "20"}
#: The extras a Python block or a command may need, by the module that says whether it is installed.
EXTRAS = {"optuna": "optuna", "nevergrad": "nevergrad", "distributed": "dask"}


@dataclass
class Step:
    """One thing a page asks the reader to run: an ``alliance`` command or a Python block."""

    page: str
    line: int
    kind: str  # "alliance", "python" or "skip"
    text: str  # the command or the code; for "skip", why it is not run
    argv: tuple[str, ...] = ()
    env: tuple[tuple[str, str], ...] = ()


def small_name(token: str) -> str:
    """A run name derived from the settings, or the file named after it, as it is with the test's budgets.

    Example:
        >>> small_name("best-alliance-adaptive-b2000-s0-e800-k8-default-mean-falls0.1.json")
        'best-alliance-adaptive-b6-s0-e800-k2-default-mean-falls0.1.json'
        >>> small_name("alliance-b2000-s0-free"), small_name("--budget")
        ('alliance-b6-s0-free', '--budget')
    """
    if not re.search(r"-b\d+-s\d+(-|\.json|$)", token):
        return token
    token = re.sub(r"-b\d+-", "-b" + SMALL["optimize"]["--budget"][0] + "-", token)
    token = re.sub(r"-k\d+-", "-k" + SMALL["optimize"]["--episodes"][0] + "-", token)
    return re.sub(r"-verify\d+", "-verify" + SMALL["optimize"]["--verify-episodes"][0], token)


def small_argv(argv: list[str]) -> list[str]:
    """An ``alliance`` command line with the budgets of :data:`SMALL` and the file names that follow them.

    Example:
        >>> small_argv(["optimize", "--problem", "paper", "--energy-limit", "800"])
        ['optimize', '--problem', 'paper', '--energy-limit', '800', '--budget', '6', '--workers', '0']
        >>> small_argv(["walk", "--params-file", "best-alliance-b2000-s0-free.json"])
        ['walk', '--params-file', 'best-alliance-b6-s0-free.json', '--duration', '2']
    """
    command = argv[0] if argv else ""
    table = SMALL.get(command, {})
    out: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if token in table and i + 1 < len(argv):
            out += [token, table[token][0]]
            i += 2
            continue
        if token.startswith("local:") and out and out[-1] == "--dask":
            token = f"local:{min(2, int(token.split(':', 1)[1]))}"
        out.append(small_name(token))
        i += 1
    for option, (value, add) in table.items():
        if add and option not in argv:
            out += [option, value]
    if command == "optimize" and "--problem" not in argv and "--help" not in argv and not _names_a_league_robot(argv):
        out += small_default_problem(argv)  # a league robot's search is small with the budget alone
    if command in TAKES_WORKERS and "--workers" not in argv and "--dask" not in argv and "--list" not in argv:
        out += ["--workers", "0"]
    return out


#: What the test adds to a command of the default problem (12 episodes of 20 s per candidate, 16 for each of 8
#: finalists, a check on 140).
SMALL_DEFAULT_PROBLEM = {"--episodes": "1", "--verify-episodes": "1", "--finalist-episodes": "1", "--validate": "2"}


def small_default_problem(argv: list[str]) -> list[str]:
    """The options that make a command of ``alliance optimize``'s default problem small: one episode and one
    more per candidate, one for each finalist, a check on 2 held-out episodes, and the run's name as the page derives it (so that the
    page's file names and a second command that resumes hold), with the test's budget.

    Example:
        >>> small_default_problem(["optimize", "--energy-limit", "800"])
        ['--episodes', '1', '--verify-episodes', '1', '--finalist-episodes', '1', '--validate', '2', '--name', 'default-cma-b6-s0-e800']
    """
    out = [word for option, value in SMALL_DEFAULT_PROBLEM.items() if option not in argv for word in (option, value)]
    if "--name" not in argv:
        with tempfile.TemporaryDirectory() as folder:
            parsed = build_parser().parse_args([*argv, "--db", os.path.join(folder, "r.sqlite")])
            name = build_optimize(resolve_problem(parsed)).name
        out += ["--name", small_name(name)]
    return out


def small_python(source: str) -> str:
    """A Python example with the budgets of :data:`SMALL_PYTHON`.

    Example:
        >>> small_python("minimize(problem, budget=2000, seed=0)")
        'minimize(problem, budget=30, seed=0)'
    """
    for key, value in SMALL_PYTHON.items():
        source = re.sub(rf"\b{key}=\d+", f"{key}={value}", source)
    return source


def _alliance_part(tokens: list[str]) -> tuple[list[str], list[tuple[str, str]]] | None:
    """The ``alliance`` command of a shell line (after setup chained with ``&&``), with its environment."""
    segments: list[list[str]] = [[]]
    for token in tokens:
        if token == "&&":
            segments.append([])
        else:
            segments[-1].append(token)
    found = None
    for segment in segments:
        env = []
        while segment and re.fullmatch(r"[A-Z_][A-Z0-9_]*=\S*", segment[0]):
            key, _, value = segment.pop(0).partition("=")
            env.append((key, value))
        if segment and (segment[0] == "alliance" or segment[0].endswith("/alliance")):
            if found is not None:
                raise ValueError("two alliance commands on one line")
            found = (segment[1:], env)
    return found


def page_steps(path: Path, name: str | None = None) -> list[Step]:
    """What a page asks the reader to run, in page order: its bash commands and its Python blocks.

    Args:
        path: The page.
        name: How failures name it (default: its path in the repository).

    Raises:
        ValueError: On a line of a bash block that is neither an ``alliance`` command nor marked as not run.
    """
    name = name or path.relative_to(ROOT).as_posix()
    lines = path.read_text(encoding="utf-8").splitlines()
    steps: list[Step] = []
    i = 0
    while i < len(lines):
        fence = lines[i].strip()
        if fence not in ("```bash", "```python"):
            i += 1
            continue
        start = i + 1
        i += 1
        block: list[tuple[int, str]] = []
        while i < len(lines) and lines[i].strip() != "```":
            block.append((i + 1, lines[i]))
            i += 1
        i += 1
        if fence == "```python":
            steps.append(Step(name, start, "python", "\n".join(text for _, text in block)))
            continue
        group_reason = ""
        pending = ""
        for number, text in block:
            if pending:
                text = pending + " " + text.strip()
            if text.rstrip().endswith("\\"):
                pending = text.rstrip()[:-1].rstrip()
                continue
            pending = ""
            stripped = text.strip()
            if not stripped:
                group_reason = ""
                continue
            if stripped.startswith("#"):
                group_reason = group_reason or _reason(stripped)
                continue
            reason = _reason(stripped) or group_reason
            if reason:
                steps.append(Step(name, number, "skip", reason))
                continue
            part = _alliance_part(shlex.split(stripped, comments=True))
            if part is None:
                raise ValueError(
                    f"{name}:{number}: {stripped!r} is not an alliance command; run it here or mark it "
                    f"'# {MARKER}: <why>'"
                )
            argv, env = part
            steps.append(Step(name, number, "alliance", stripped, tuple(argv), tuple(env)))
    return steps


def _reason(text: str) -> str:
    """Why a line is not run (the text after the marker), or ``""`` for a line without the marker."""
    if MARKER not in text:
        return ""
    return text.split(MARKER, 1)[1].lstrip(" :") or "(no reason given)"


def _missing_extra(step: Step) -> str | None:
    """The extra a step needs that is not installed, if any (the league's server counts as one)."""
    if step.kind == "python":
        needs = [m for m in EXTRAS if re.search(rf"^\s*(import|from)\s+{m}\b", step.text, re.MULTILINE)]
    else:
        needs = ["distributed"] if "--dask" in step.argv else []
        if _names_a_league_robot(step.argv) and not _league_server():
            return "the league server (the README's install line: .league/)"
    for module in needs:
        if importlib.util.find_spec(module) is None:
            return EXTRAS[module]
    return None


def _names_a_league_robot(argv) -> bool:
    from alliance.walk.league import ROBOTS

    return any(a == "--robot" and b in ROBOTS for a, b in itertools.pairwise(argv))


def _league_server() -> str | None:
    """The league server the guide's commands use: ``$ALLIANCE_LEAGUE_BIN``, else the checkout's ``.league/``."""
    from alliance.walk.league import ENV_BIN

    if os.environ.get(ENV_BIN):
        return os.environ[ENV_BIN]
    local = ROOT / ".league" / "bin" / "rcssservermj"
    return str(local) if local.is_file() else None


def _run(step: Step, namespace: dict) -> str | None:
    """Run one step; returns None when it succeeded, else what went wrong."""
    from alliance.cli import main

    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            if step.kind == "python":
                # the guide's own examples, which are what this test is for
                exec(compile(small_python(step.text), f"{step.page}:{step.line}", "exec"), namespace)
                return None
            argv = small_argv(list(step.argv))
            saved = {key: os.environ.get(key) for key, _ in step.env}
            os.environ.update(dict(step.env))
            try:
                status = main(argv)
            except SystemExit as exc:  # argparse's own exits (a bad option)
                status = exc.code if isinstance(exc.code, int) else 2
            finally:
                for key, value in saved.items():
                    if value is None:
                        os.environ.pop(key, None)
                    else:
                        os.environ[key] = value
    except Exception:
        return f"{traceback.format_exc()}\n{out.getvalue()[-2000:]}"
    if status != 0:
        return f"exit status {status} for alliance {shlex.join(argv)}\n{out.getvalue()[-2000:]}"
    return None


def _steps_or_fail(page: Path) -> list[Step]:
    try:
        return page_steps(page)
    except ValueError as exc:
        pytest.fail(str(exc))


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(ROOT).as_posix() for p in PAGES])
def test_every_command_and_example_of_the_page_runs(page, tmp_path, monkeypatch):
    steps = _steps_or_fail(page)
    if not any(s.kind != "skip" for s in steps):
        pytest.skip(f"{page.name} has no command or example to run")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    if _league_server():  # the pages run in a scratch folder, where .league/ is not
        from alliance.walk.league import ENV_BIN

        monkeypatch.setenv(ENV_BIN, _league_server())
    failures, not_installed = [], []
    namespace: dict = {"__name__": "__docs__"}
    for step in steps:
        if step.kind == "skip":
            continue
        extra = _missing_extra(step)
        if extra is not None:
            not_installed.append(f"{step.page}:{step.line} (extra {extra})")
            continue
        problem = _run(step, namespace)
        if problem is not None:  # the steps after it still run, so that one report names every broken one
            failures.append(f"{step.page}:{step.line}: {step.text}\n{problem}")
    assert not failures, f"{len(failures)} of the page's steps failed:\n\n" + "\n\n".join(failures)
    if not_installed:
        pytest.skip("ran the rest; not installed here: " + ", ".join(not_installed))


def test_the_guide_has_its_commands_and_marks_only_what_cannot_run():
    steps = [s for page in PAGES for s in _steps_or_fail(page)]
    commands = {s.argv[0] for s in steps if s.kind == "alliance" and s.argv}
    assert {"optimize", "validate", "walk", "runs", "experiment", "report"} <= commands
    energy = [s.argv for s in steps if s.page == "docs/energy-budget.md" and s.kind == "alliance"]
    assert ("optimize", "--problem", "paper", "--energy-limit", "800") in energy
    assert any(a[0] == "validate" and "--energy-limit" in a and "--held-out" in a for a in energy)
    skipped = [s for s in steps if s.kind == "skip"]
    assert skipped, "the guide's installs, displays and clusters are marked"
    assert all(s.text != "(no reason given)" for s in skipped), [s for s in skipped if s.text == "(no reason given)"]


def test_the_marker_skips_exactly_the_marked_commands(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("""\
```bash
alliance runs
alliance walk --view   # not run by the tests: needs a display
# not run by the tests: a cluster
dask scheduler
alliance optimize --dask tcp://h:8786

python3 -m venv .venv && .venv/bin/alliance optimize --budget 10
```
```python
x = minimize(p, budget=2000)
```
""")
    steps = [(s.kind, s.argv if s.kind != "skip" else s.text) for s in page_steps(page, "page.md")]
    assert steps == [
        ("alliance", ("runs",)),
        ("skip", "needs a display"),
        ("skip", "a cluster"),
        ("skip", "a cluster"),
        ("alliance", ("optimize", "--budget", "10")),
        ("python", ()),
    ]
    page.write_text("```bash\npip install .\n```\n")
    with pytest.raises(ValueError, match="not an alliance command"):
        page_steps(page, "page.md")


_LINK = re.compile(r"\]\(([^)\s]+)\)")


@pytest.mark.parametrize(
    "page",
    [*PAGES, *sorted(RESEARCH.glob("*.md")), RESEARCH / "data" / "reproduction-report.md"],
    ids=lambda p: p.relative_to(ROOT).as_posix(),
)
def test_every_relative_link_reaches_a_file(page):
    text = page.read_text(encoding="utf-8")
    broken = []
    for target in _LINK.findall(text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = (page.parent / target.split("#", 1)[0]).resolve()
        if not path.exists():
            broken.append(target)
    assert not broken, f"{page.name}: links to nothing: {broken}"


def test_every_research_data_file_is_named_by_a_page():
    pages = "\n".join(p.read_text(encoding="utf-8") for p in [*RESEARCH.glob("*.md"), *DOCS.glob("*.md")])
    unnamed = [p.name for p in sorted((RESEARCH / "data").iterdir()) if p.name not in pages]
    assert not unnamed, f"files of docs/research/data that no page names (say what each is in its README): {unnamed}"


def test_the_readme_is_a_front_page():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 150
    assert max(len(line) for line in lines) <= 120
    text = "\n".join(lines)
    assert "docs/energy-budget.md" in text and "docs/research/README.md" in text
