"""Output-path safety: every file a command writes is checked before any work, never replaces what it did not
write, and is written whole.

A command that would run for minutes and then fail to write its figure, its best parameters or its report
fails at once instead (:func:`check_output_file`, :func:`check_writable_folder`). A file is written through a
temporary file beside it, renamed over it (:func:`written`, :func:`write_output`), so that a full disk or a
kill leaves the old file, not half of a new one.

**Only our own files are replaced.** Every file a command writes is entered, with the SHA-256 of its bytes, in
the folder's ledger ``.alliance-outputs.json`` (:data:`LEDGER`). An existing file may be replaced only if the
ledger holds it with the bytes it has now: a file the user made, or one of ours they edited since, is refused
before any work unless the command is given ``--force`` (:func:`add_force_argument`). The records file and
SQLite's files beside it are refused always (:func:`check_not_records`). Two commands writing into one folder
at once update the ledger under a lock (``fcntl.flock``); a ledger that cannot be read counts as empty, which
errs on the side of refusing.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from alliance.errors import ConfigError, OutputError

__all__ = [
    "LEDGER",
    "PLOT_TYPES",
    "VIDEO_TYPES",
    "add_force_argument",
    "check_not_records",
    "check_output_file",
    "check_replaceable",
    "check_writable_folder",
    "ignore_file_size_signal",
    "is_ours",
    "record_written",
    "write_output",
    "written",
]

#: The ledger of the files the commands wrote into a folder: ``{"files": {name: {"sha256": hex, "by": command}}}``.
LEDGER = ".alliance-outputs.json"
_SIDE_FILES = ("", "-wal", "-shm", "-journal")

#: File types ``--plot`` writes (Matplotlib's), and ``--video``.
PLOT_TYPES = (".png", ".pdf", ".svg", ".svgz", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")
VIDEO_TYPES = (".mp4", ".gif")


def add_force_argument(parser: Any) -> None:
    """Add ``--force``: replace output files that exist and were not written by alliance (or were edited)."""
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace an output file that exists though alliance did not write it (or it was edited since); "
        "never the records file",
    )


def check_output_file(
    path: Any,
    what: str,
    types: tuple[str, ...] | None = None,
    *,
    force: bool = False,
    records: Any = None,
    ours: bool = False,
) -> Path:
    """Check, before any work, that a file can be written at ``path`` and may be; touching nothing.

    Args:
        path: Where the file goes.
        what: What it is, for the message (``"--plot"``).
        types: The extensions that can be written (lower case, with the dot); None for any.
        force: Replace an existing file that is not ours (:func:`is_ours`).
        records: The command's records file, which ``path`` must not be (nor one of SQLite's files beside it).
        ours: The caller knows the existing file to be its own by its content (a parameters file).

    Returns:
        The path.

    Raises:
        ConfigError: If the extension is not one of ``types``, the path is a folder or not a regular file,
            its folder does not exist or is not writable, the name is too long, the file is read-only, it is
            the records file, or it exists and is not ours (without ``force``).
    """
    text = os.fspath(path)
    if not str(text).strip():
        raise ConfigError(f"{what}: the file name is empty")
    out = Path(text)
    folder = out.parent
    try:
        name_max = int(os.pathconf(folder if folder.is_dir() else ".", "PC_NAME_MAX"))
    except (OSError, ValueError):
        name_max = 255
    if len(os.fsencode(out.name)) > name_max:
        raise ConfigError(f"{what} {text[:40]}...: the file name is too long (longer than {name_max} bytes)")
    try:
        if out.is_dir():
            raise ConfigError(
                f"{what} {text} is a folder; give a file name, e.g. {out / ('out' + (types or ('.json',))[0])}"
            )
        if types is not None and out.suffix.lower() not in types:
            raise ConfigError(
                f"{what} {text}: cannot write {out.suffix or 'a file without an extension'}; "
                f"expected one of {', '.join(types)}"
            )
        if not folder.is_dir():
            raise ConfigError(f"{what} {text}: folder {folder} does not exist; create it first")
        if out.exists():
            if not out.is_file():
                raise ConfigError(f"{what} {text} exists and is not a regular file (a FIFO or a device?)")
            if not os.access(out, os.W_OK):
                raise ConfigError(f"{what} {text}: cannot write there (the file exists and is read-only)")
        elif not os.access(folder, os.W_OK | os.X_OK):
            raise ConfigError(f"{what} {text}: cannot write there (folder {folder} is not writable)")
        else:  # try it: permissions do not tell of a read-only mount, or of /proc for root
            fd, probe = tempfile.mkstemp(prefix=".alliance-probe-", dir=folder)
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"{what} {text[:80]}: cannot write there ({exc.strerror or exc})") from exc
    if records is not None:
        check_not_records(out, records, what)
    if not (ours or force):
        check_replaceable(out, what)
    return out


def check_not_records(path: Any, records: Any, what: str) -> None:
    """Refuse ``path`` if it is the records file ``records`` or one of SQLite's files beside it.

    Raises:
        ConfigError: It is; the message says that writing it would destroy the records.
    """
    db = Path(os.fspath(records)).resolve()
    target = Path(os.fspath(path)).resolve()
    if target in {db.with_name(db.name + side) for side in _SIDE_FILES}:
        raise ConfigError(
            f"{what} {os.fspath(path)} is the records file {os.fspath(records)} (or SQLite's file beside it): "
            "writing it would destroy the records; give another path"
        )


def check_replaceable(path: Path, what: str) -> None:
    """Refuse an existing file that alliance did not write, or that was edited since (unless ``--force``).

    Raises:
        ConfigError: It exists and :func:`is_ours` says no.
    """
    if path.exists() and not is_ours(path):
        raise ConfigError(
            f"{what} {os.fspath(path)} exists and was not written by alliance (or was changed since); it was left "
            "untouched. Remove it yourself, give another path, or add --force to replace it"
        )


def _digest(path: Path) -> str | None:
    """The SHA-256 of a file's bytes, or None if it cannot be read."""
    sha = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                sha.update(block)
    except OSError:
        return None
    return sha.hexdigest()


def _read_ledger(folder: Path) -> dict[str, Any]:
    """The ledger's entries (name to ``{"sha256", "by"}``); empty if it is absent or cannot be read."""
    try:
        with open(folder / LEDGER, encoding="utf-8") as handle:
            content = json.loads(handle.read(1 << 24))
    except (OSError, ValueError, RecursionError):
        return {}
    files = content.get("files") if isinstance(content, dict) else None
    return files if isinstance(files, dict) else {}


def is_ours(path: Path) -> bool:
    """Whether ``path`` is a file an alliance command wrote, unchanged since (the folder's ledger says so)."""
    entry = _read_ledger(path.parent).get(path.name)
    return isinstance(entry, dict) and entry.get("sha256") == _digest(path) is not None


def record_written(path: Path, by: str) -> None:
    """Enter ``path``, as it is now, in its folder's ledger as written by ``by`` (best effort: never raises).

    A ledger that cannot be written leaves the file unrecognized, so that the next command asks for
    ``--force`` rather than replace it.
    """
    digest = _digest(path)
    if digest is None:
        return
    try:
        import fcntl

        fd = os.open(path.parent / LEDGER, os.O_RDWR | os.O_CREAT, 0o644)
    except (OSError, ImportError):
        return
    try:
        with os.fdopen(fd, "r+", encoding="utf-8") as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            try:
                content = json.loads(handle.read(1 << 24) or "{}")
                files = content.get("files", {}) if isinstance(content, dict) else {}
                files = files if isinstance(files, dict) else {}
            except (ValueError, RecursionError):
                files = {}
            files = {n: e for n, e in files.items() if n != path.name and (path.parent / n).exists()}
            files[path.name] = {"sha256": digest, "by": by}
            handle.seek(0)
            handle.truncate()
            handle.write(json.dumps({"files": files}, indent=1, sort_keys=True) + "\n")
    except (OSError, UnicodeDecodeError):
        pass


@contextlib.contextmanager
def written(path: Path, by: str, what: str) -> Iterator[Path]:
    """Write a file whole or not at all: yields a temporary path beside ``path`` (same extension) to write.

    On leaving the block the temporary file is renamed over ``path`` and entered in the ledger; on an error
    it is removed and ``path`` is as it was.

    Args:
        path: The file to write.
        by: The command, for the ledger (``"alliance walk"``).
        what: What it is, for the message (``"--plot"``).

    Raises:
        OutputError: If the file cannot be written (a full disk, the folder gone).
    """
    temporary: str | None = None
    try:
        fd, temporary = tempfile.mkstemp(prefix=f".{path.stem[:100]}.", suffix=path.suffix, dir=path.parent)
        os.close(fd)
        yield Path(temporary)
        os.replace(temporary, path)
        temporary = None
    except OSError as exc:
        reason = "file too large for the file-size limit (ulimit -f)" if exc.errno == 27 else exc.strerror or str(exc)
        raise OutputError(f"cannot write {what} {os.fspath(path)}: {reason}") from exc
    finally:
        if temporary is not None:
            try:
                os.unlink(temporary)
            except OSError:
                pass
    record_written(path, by)


def check_writable_folder(folder: str, what: str) -> None:
    """Raise :class:`OutputError` unless ``folder`` is, or can be made as, a folder this process may write.

    Nothing is created here: the caller makes the folder once it has something to write.

    Args:
        folder: The folder.
        what: What goes there, for the message (``"the report into --out"``).
    """
    path = Path(folder)
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        where = "it is a file" if existing == path else f"{existing} is a file"
        raise OutputError(f"cannot write {what} {folder}: {where}, not a folder; give a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {what} {folder}: {existing} is not writable; give a folder you can write")


def write_output(path: Path, text: str, by: str = "alliance optimize") -> None:
    """Write a text file whole or not at all (a temporary file beside it, then renamed over it), and enter it in
    the folder's ledger.

    Raises:
        OutputError: If it cannot be written; the message says that the run is recorded, so that the same
            command writes it again without simulating anything.
    """
    try:
        with written(path, by, "the output file") as temporary:
            temporary.write_text(text, encoding="utf-8")
    except OutputError as exc:
        raise OutputError(
            f"{exc}; the run is recorded, so the same command writes it again without simulating anything"
        ) from exc.__cause__


def ignore_file_size_signal() -> None:
    """Let a write past the file-size limit (``ulimit -f``) fail with an error instead of killing the process.

    The default action of SIGXFSZ ends the process on the spot; ignored, the write raises ``EFBIG``, which
    the records and the output turn into a message. Only the main thread can set it.
    """
    if hasattr(signal, "SIGXFSZ"):
        try:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        except ValueError:  # not the main thread
            pass
