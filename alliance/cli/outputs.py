"""Output-path safety: every file or folder a command writes is checked before any work, and written whole.

A command that would run for minutes and then fail to write its figure, its best parameters or its report
fails at once instead (:func:`check_output_file`, :func:`check_writable_folder`); a file is written through a
temporary file renamed over it (:func:`write_output`), so that a full disk leaves the old file, not half of
a new one.
"""

from __future__ import annotations

import os
import signal
import tempfile
from pathlib import Path
from typing import Any

from alliance.errors import ConfigError, OutputError

__all__ = [
    "PLOT_TYPES",
    "VIDEO_TYPES",
    "check_output_file",
    "check_writable_folder",
    "ignore_file_size_signal",
    "write_output",
]

#: File types ``--plot`` writes (Matplotlib's), and ``--video``.
PLOT_TYPES = (".png", ".pdf", ".svg", ".svgz", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")
VIDEO_TYPES = (".mp4", ".gif")


def check_output_file(path: Any, what: str, types: tuple[str, ...] | None = None) -> Path:
    """Check, before any work, that a file can be written at ``path``; touching nothing.

    Args:
        path: Where the file goes.
        what: What it is, for the message (``"--plot"``).
        types: The extensions that can be written (lower case, with the dot); None for any.

    Returns:
        The path.

    Raises:
        ConfigError: If the extension is not one of ``types``, the path is a folder or not a regular file,
            its folder does not exist or is not writable, the name is too long, or the file is read-only.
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
    return out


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


def write_output(path: Path, text: str) -> None:
    """Write a file whole or not at all (a temporary file beside it, then renamed over it).

    Raises:
        OutputError: If it cannot be written; the message says that the run is recorded, so that the same
            command writes it again without simulating anything.
    """
    handle = None
    try:
        fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        handle = temporary
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text)
        os.replace(temporary, path)
        handle = None
    except OSError as exc:
        reason = "file too large for the file-size limit (ulimit -f)" if exc.errno == 27 else exc.strerror or str(exc)
        raise OutputError(
            f"cannot write {path}: {reason}; the run is recorded, so the same command writes it "
            "again without simulating anything"
        ) from exc
    finally:
        if handle is not None:
            try:
                os.unlink(handle)
            except OSError:
                pass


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
