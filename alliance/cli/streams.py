"""Standard output and error that never end a command with a traceback: any encoding, any failure to write.

**Encodings.** The commands print a few characters outside ASCII (``°``, ``–``, ``±``...) and whatever names a
user gave (a run called ``démo``). A terminal or a pipe whose encoding cannot hold them (``PYTHONIOENCODING=ascii``,
a plain C locale under an old Python) gets ASCII spellings instead: :data:`ASCII_SPELLINGS` for the symbols,
and Python's ``\\xe9`` escapes for anything else, so that a name stays unambiguous. :func:`prepare_streams`
installs this as the streams' error handler (``alliance-ascii``); a stream that can encode everything never
meets it.

**Failures to write.** A closed stream (``2>&-``) is replaced by one that discards what is written. A write that
fails (a full disk, ``/dev/full``, a reader gone) is the caller's to turn into one line:
:func:`alliance.cli.main` catches it, says so on stderr if it can, and exits non-zero (0 for a closed pipe, the
way ``head`` is used).
"""

from __future__ import annotations

import codecs
import io
import os
import sys

__all__ = ["ASCII_SPELLINGS", "ERROR_HANDLER", "one_line", "prepare_streams", "silence_stdout"]

#: How the symbols the commands print are spelt in ASCII.
ASCII_SPELLINGS = {
    "°": " deg",
    "–": "-",
    "—": "--",
    "−": "-",
    "±": "+/-",
    "·": "*",
    "×": "x",
    "≤": "<=",
    "≥": ">=",
    "→": "->",
    "…": "...",
    "²": "^2",
    "³": "^3",
    "∞": "inf",
    "α": "alpha",
    "Σ": "sum",
    "μ": "mu",
    "σ": "sigma",
    "\u0302": "^",  # combining circumflex (x̂)
    "\u0304": "-",  # combining macron (ū)
}

#: The name of the error handler :func:`prepare_streams` registers.
ERROR_HANDLER = "alliance-ascii"


def _spell(error: UnicodeError) -> tuple[str, int]:
    """The ``codecs`` error handler: the ASCII spelling of what the encoding cannot hold."""
    if not isinstance(error, UnicodeEncodeError):
        raise error
    text = error.object[error.start : error.end]
    out = "".join(ASCII_SPELLINGS.get(c) or c.encode("ascii", "backslashreplace").decode("ascii") for c in text)
    return out, error.end


codecs.register_error(ERROR_HANDLER, _spell)


def one_line(text: str) -> str:
    r"""``text`` on one line: the line breaks and other control characters a value brought written as escapes.

    Example:
        >>> one_line("no records file at a\nb")
        'no records file at a\\nb'
        >>> print(one_line("no records file at a\nb"))
        no records file at a\nb
    """
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() or c == "\t" else c.encode("unicode_escape").decode("ascii") for c in text)


def prepare_streams() -> None:
    """Give stdout and stderr the ASCII spellings as their error handler, and a closed one a stand-in.

    Safe to call more than once, and on streams that are not text files (a test's capture): those are left
    as they are.
    """
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is None:  # started with the stream closed (`2>&-`)
            setattr(sys, name, open(os.devnull, "w", encoding="utf-8"))  # noqa: SIM115 (lives as long as the process)
            continue
        if isinstance(stream, io.TextIOWrapper) and stream.errors != ERROR_HANDLER:
            try:
                stream.reconfigure(errors=ERROR_HANDLER)
            except (ValueError, OSError):  # closed, or not reconfigurable
                pass


def silence_stdout() -> None:
    """Point stdout at the null device, so that the flush at exit after a failed write is silent too."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # not a file descriptor (a test's capture)
        pass
    try:
        sys.stdout = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 (lives as long as the process)
    except OSError:
        pass
