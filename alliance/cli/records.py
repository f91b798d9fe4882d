"""The records file of a command (``--db``): checked before any worker starts, opened once, always closed.

``alliance optimize`` and ``alliance experiment`` write a records file (:class:`Records`): a file that exists
is checked (read-only) before any worker starts, and a new one is created only once the executor is up, so
that a Dask address that does not answer leaves no file behind. ``alliance runs`` and ``alliance report`` read
one that must exist (:func:`existing_records`).
"""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Callable
from typing import Self

from alliance.errors import ConfigError, StorageError
from alliance.harness.storage import (
    RUNNING,
    SQLiteStorage,
    check_new_name,
    check_records_path,
)

__all__ = [
    "Records",
    "add_db_argument",
    "add_name_argument",
    "check_experiment_name",
    "check_new_name",
    "check_not_running",
    "check_run_name",
    "existing_records",
]

#: A run name of this form is an experiment's run (``EXPERIMENT/ARM/sSEED``).
_EXPERIMENT_RUN = re.compile(r"[^/]+/[^/]+/s[0-9]+")
#: The prefix of the records that hold an experiment's settings.
_EXPERIMENT_RECORD = "experiment:"


def add_db_argument(parser: argparse.ArgumentParser, default: str) -> None:
    """Add ``--db``, the SQLite records file (``default``: the command's)."""
    parser.add_argument("--db", default=default, help=f"SQLite records file (default: ./{default})")


def add_name_argument(parser: argparse.ArgumentParser, help: str, dest: str = "name") -> None:
    """Add ``--name``, the name the command's records go under (``help``: what it names, and the default)."""
    parser.add_argument("--name", dest=dest, default=None, help=help)


class Records:
    """The records file a command writes: checked now, opened when first needed, closed at the end.

    Use it as a context manager; :meth:`existing` opens the file if it exists already (to check it before
    any worker starts), :meth:`open` opens or creates it.

    Args:
        path: The records file.

    Raises:
        StorageError: If ``path`` is not a place for a records file (a FIFO, a folder, a file that is not
            SQLite, a path SQLite would read as a URI; :func:`alliance.harness.storage.check_records_path`).
    """

    def __init__(self, path: str) -> None:
        self.path = path
        self.fresh = check_records_path(path)
        self.storage: SQLiteStorage | None = None

    def existing(self) -> SQLiteStorage | None:
        """The records if the file existed when the command began (opened once), else ``None``."""
        if self.storage is None and not self.fresh:
            self.storage = SQLiteStorage(self.path)
        return self.storage

    def open(self) -> SQLiteStorage:
        """The records, the file created if it is new."""
        if self.storage is None:
            self.storage = SQLiteStorage(self.path)
        return self.storage

    def close(self) -> None:
        """Close the file if it was opened."""
        if self.storage is not None:
            self.storage.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def existing_records(
    db: str, first: str, example: str, before_opening: Callable[[], None] | None = None
) -> SQLiteStorage:
    """Open a records file that must exist (for ``alliance runs`` and ``alliance report``).

    Args:
        db: The file.
        first: The command that writes one, for the message (``"alliance optimize"``).
        example: A records file to name in the message for an empty ``db`` (the command's default).
        before_opening: Called once the file is known to be there, before it is opened (the command's other
            checks, so that a command refused leaves the file untouched).

    Raises:
        ConfigError: If ``db`` is empty, there is no file there, or the file is empty (0 bytes).
        StorageError: If it is not a records file (a FIFO, a device, a path SQLite would read as a URI).
    """
    if not str(db).strip():
        raise ConfigError(f"--db is empty; give the records file, e.g. --db {example}")
    if not os.path.lexists(db):
        raise ConfigError(f"no records file at {db} (run `{first}` first, or give --db)")
    check_records_path(db)  # refused, untouched
    if os.path.getsize(db) == 0:  # SQLite would make it a records file: a command that reads never writes
        raise ConfigError(f"{db} is empty (0 bytes), not a records file yet; run `{first}` first, or give --db")
    if before_opening is not None:
        before_opening()
    return SQLiteStorage(db)


def check_run_name(name: str) -> str:
    """The name of an ``alliance optimize`` run: :func:`check_new_name`, and none of the forms experiments use.

    Raises:
        ConfigError: If the name is empty or padded, starts with ``experiment:`` (an experiment's settings
            record) or has the form ``EXPERIMENT/ARM/sSEED`` (an experiment's run).
    """
    check_new_name(name)
    if name.startswith(_EXPERIMENT_RECORD) or _EXPERIMENT_RUN.fullmatch(name):
        raise ConfigError(
            f"--name {name!r}: names that begin with {_EXPERIMENT_RECORD!r} or have the form EXPERIMENT/ARM/sSEED "
            "are the records of alliance experiment; give another name"
        )
    return name


def check_experiment_name(name: str) -> str:
    """The name an experiment is stored under (``--name``): :func:`check_new_name`, without ``/`` or the prefix
    ``experiment:``, which its runs' and settings' names are made with.

    Raises:
        ConfigError: If it is not.
    """
    check_new_name(name)
    if "/" in name or name.startswith(_EXPERIMENT_RECORD):
        raise ConfigError(
            f"--name {name!r}: an experiment's name may not contain '/' or begin with {_EXPERIMENT_RECORD!r} "
            "(its runs are named NAME/ARM/sSEED); give another name"
        )
    return name


def check_not_running(storage: SQLiteStorage, name: str) -> None:
    """Refuse, before any worker starts, a run that another live process is running."""
    info = storage.get_run(name)
    if info is not None and info.status == RUNNING and info.holder:
        raise StorageError(
            f"run {name!r} in {storage.path} is being run by another process ({info.holder}); nothing was changed. "
            "Wait for it to end or stop it, or start a new run under another --name"
        )
