"""The league's server for the tests that need one (tests/walk/league/, the kill tests, the research tools): the
one the README's install line puts in ``.league/`` (or named by ``ALLIANCE_LEAGUE_BIN``). Without one those tests
are skipped, saying how to install it; the README's test command and CI install it, so there they run."""

from __future__ import annotations

import os

import pytest

from alliance.errors import LeagueError
from alliance.walk.league import ENV_BIN, league_install


@pytest.fixture(scope="session")
def league():
    """The installation of the league's server."""
    try:
        return league_install()
    except LeagueError as exc:
        pytest.skip(f"no league server: {exc}")


@pytest.fixture
def league_env(league):
    """The environment a command run in another folder finds the server with."""
    return {**os.environ, ENV_BIN: str(league.executable)}


@pytest.fixture
def league_on_path(league, monkeypatch):
    """The server named in this process's environment, for the processes a test starts."""
    monkeypatch.setenv(ENV_BIN, str(league.executable))
    return league
