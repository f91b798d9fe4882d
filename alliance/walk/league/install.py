"""Where the league's server is installed, and what it ships: its executable, its Python, its model files.

The server, ``rcssservermj`` of the package ``rcsssmj``, pins its own MuJoCo, so it lives in an environment of its
own (the README's install line: ``python3 -m venv .league && .league/bin/pip install rcsssmj==0.2.1``). The
executable is found, first match wins:

1. the path given (``--league-bin``);
2. the environment variable :data:`ENV_BIN` (``ALLIANCE_LEAGUE_BIN``);
3. ``.league/bin/rcssservermj`` under the current folder (where the README's line puts it), or beside this
   environment (``.venv/../.league``, the README's layout, wherever the command runs);
4. ``rcssservermj`` on the ``PATH``.

The server's Python is the interpreter its script names on its first line; asked once per executable, it says
where the package's files are, the package's version and its MuJoCo's. The robots' model files are read from
there, as they ship (never copied or edited): :func:`model_digest` hashes each robot's folder and the world file,
and the digest goes into every run's settings.

Example:
    >>> import pytest
    >>> find_executable("/no/such/rcssservermj")
    Traceback (most recent call last):
    ...
    alliance.errors.LeagueError: the league server /no/such/rcssservermj does not exist: install it with \
'python3 -m venv .league && .league/bin/pip install rcsssmj==0.2.1'
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from alliance.errors import LeagueError

__all__ = [
    "ENV_BIN",
    "INSTALL_LINE",
    "LEAGUE_VERSION",
    "LeagueInstall",
    "find_executable",
    "league_install",
    "model_digest",
]

#: The environment variable that names the server's executable.
ENV_BIN = "ALLIANCE_LEAGUE_BIN"
#: The version of ``rcsssmj`` this project was built and measured against.
LEAGUE_VERSION = "0.2.1"
#: How to install the server in an environment of its own.
INSTALL_LINE = f"python3 -m venv .league && .league/bin/pip install rcsssmj=={LEAGUE_VERSION}"
_LOCAL_BIN = Path(".league") / "bin" / "rcssservermj"

_PROBE = (
    "import importlib.metadata as m, json, os, rcsssmj;"
    "print(json.dumps({'root': os.path.dirname(rcsssmj.__file__), 'version': m.version('rcsssmj'),"
    " 'mujoco': m.version('mujoco')}))"
)


def find_executable(given: str | os.PathLike[str] | None = None) -> Path:
    """The server's executable (module docstring: the order it is looked for in).

    Raises:
        LeagueError: If none is found, or the one named does not exist; the message says how to install it.
    """
    if given is not None and str(given) != "":
        path = Path(given).expanduser()
        if not path.is_file():
            raise LeagueError(f"the league server {given} does not exist: install it with {INSTALL_LINE!r}")
        return path.resolve()
    named = os.environ.get(ENV_BIN)
    if named:
        path = Path(named).expanduser()
        if not path.is_file():
            raise LeagueError(f"{ENV_BIN}={named} does not exist: install the server with {INSTALL_LINE!r}")
        return path.resolve()
    for candidate in (_LOCAL_BIN, Path(sys.prefix).parent / _LOCAL_BIN):
        if candidate.is_file():
            return candidate.resolve()
    found = shutil.which("rcssservermj")
    if found:
        return Path(found).resolve()
    raise LeagueError(
        f"no league server found (not given, no {ENV_BIN}, no {_LOCAL_BIN} here or beside {sys.prefix}, none on "
        f"the PATH): install it with "
        f"{INSTALL_LINE!r}, or name it with --league-bin"
    )


@dataclass(frozen=True)
class LeagueInstall:
    """One installation of the league's server.

    Attributes:
        executable: The ``rcssservermj`` script.
        python: The interpreter of its environment.
        root: The folder of the ``rcsssmj`` package (its ``resources/`` hold the models).
        version: The package's version.
        mujoco: The version of the MuJoCo it simulates with.
    """

    executable: Path
    python: Path
    root: Path
    version: str
    mujoco: str

    def robot_folder(self, model: str) -> Path:
        """The folder of the robot ``model`` (``K1``, ``T1``) as the package ships it.

        Raises:
            LeagueError: If the package has no such robot.
        """
        folder = self.root / "resources" / "robots" / model
        if not (folder / "robot.xml").is_file():
            known = sorted(p.name for p in (self.root / "resources" / "robots").iterdir() if p.is_dir())
            raise LeagueError(f"rcsssmj {self.version} ships no robot {model!r}: it has {', '.join(known)}")
        return folder

    @property
    def world_file(self) -> Path:
        """The soccer world's model file (its options: a 5 ms step, the air's density and viscosity)."""
        return self.root / "resources" / "environments" / "soccer" / "world.xml"


def _interpreter(executable: Path) -> Path:
    with open(executable, "rb") as handle:
        first = handle.readline(4096)
    if not first.startswith(b"#!"):
        raise LeagueError(
            f"{executable} is not the script pip installs (no '#!' line): install it with {INSTALL_LINE!r}"
        )
    words = first[2:].decode("utf-8", "replace").split()
    if not words:
        raise LeagueError(f"{executable}'s first line names no interpreter")
    return Path(words[0])


@functools.lru_cache(maxsize=8)
def _probe(executable: Path) -> LeagueInstall:
    python = _interpreter(executable)
    try:
        done = subprocess.run([str(python), "-c", _PROBE], capture_output=True, text=True, timeout=60, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise LeagueError(f"the league server's Python {python} cannot be run: {exc}") from None
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no message"])[-1]
        raise LeagueError(f"the league server's Python {python} cannot import rcsssmj: {last}")
    found = json.loads(done.stdout)
    return LeagueInstall(executable, python, Path(found["root"]), found["version"], found["mujoco"])


def league_install(given: str | os.PathLike[str] | None = None) -> LeagueInstall:
    """The installation of the server found from ``given`` (:func:`find_executable`), asked once per process.

    Raises:
        LeagueError: If it cannot be found or its Python cannot import the package.
    """
    return _probe(find_executable(given))


@functools.lru_cache(maxsize=16)
def model_digest(folder: Path, world: Path) -> str:
    """SHA-256 of a robot's folder (every file, by its path inside it) and of the world file, hex.

    Example:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = (Path(d) / "robot.xml").write_text("<mujoco/>")
        ...     len(model_digest(Path(d), Path(d) / "robot.xml"))
        64
    """
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        digest.update(path.relative_to(folder).as_posix().encode() + b"\0")
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    digest.update(b"world\0" + hashlib.sha256(world.read_bytes()).digest())
    return digest.hexdigest()
