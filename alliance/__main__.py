"""The ``alliance`` command's entry point, and ``python -m alliance``: a Ctrl-C or SIGTERM at any moment is one line.

The command line imports NumPy, MuJoCo, Matplotlib and the optimizers before it can install its own handling of
Ctrl-C and SIGTERM (:class:`alliance.cli.interrupts.TerminateAsInterrupt`); a signal in that second would end
it with an import's traceback, or silently. :func:`main` is imported with nothing but this module and the
package's light top level, takes SIGTERM as Ctrl-C at once, and turns either, before the command has begun,
into one line and the exit status a shell expects (130, 143).
"""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["main"]


class _Terminated(KeyboardInterrupt):
    """SIGTERM, taken as Ctrl-C until the command installs its own handling."""


#: The signals that came before the command's own handling: ``"int"``, ``"term"`` and when the first came.
_CAME: dict[str, float] = {}


def _on_signal(signum: int, frame: object) -> None:
    import time

    kind = "term" if signum == signal.SIGTERM else "int"
    if kind == "term" and "term" in _CAME:
        from alliance.cli.interrupts import end_at_a_second_sigterm

        end_at_a_second_sigterm(_CAME["term"])
        return
    _CAME.setdefault(kind, time.monotonic())
    raise _Terminated if kind == "term" else KeyboardInterrupt


def _said(terminated: bool) -> int:
    try:
        print(f"alliance: {'terminated' if terminated else 'interrupted'}", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass
    return 143 if terminated else 130


def _name_the_glfw_library() -> None:
    """Name pyGLFW's own library for it (``PYGLFW_LIBRARY``), where the user has not, on Linux.

    ``import mujoco`` imports pyGLFW, which finds its library by starting one Python subprocess per candidate
    file to ask its version: a command stopped in that moment leaves that subprocess to die on a closed pipe
    with a traceback on the terminal (and each of them costs every process, workers included, a few tens of
    milliseconds). The wheel ships the library it would choose, for X11 and for Wayland; named, it is loaded
    directly. The package is found without importing it.
    """
    if os.environ.get("PYGLFW_LIBRARY") or not sys.platform.startswith("linux"):
        return
    import importlib.util

    try:
        spec = importlib.util.find_spec("glfw")
    except (ImportError, ValueError):
        return
    if spec is None or not spec.submodule_search_locations:
        return
    variant = "wayland" if os.environ.get("XDG_SESSION_TYPE") == "wayland" else "x11"
    variant = os.environ.get("PYGLFW_LIBRARY_VARIANT", variant).lower()
    library = os.path.join(next(iter(spec.submodule_search_locations)), variant, "libglfw.so")
    if os.path.isfile(library):
        os.environ["PYGLFW_LIBRARY"] = library


def main() -> int:
    """Run the ``alliance`` command line; returns its exit status."""
    signal.signal(signal.SIGTERM, _on_signal)
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not where the shell has it ignored
        signal.signal(signal.SIGINT, _on_signal)
    try:
        _name_the_glfw_library()
        from alliance.cli import main as run
    except BaseException as exc:  # a signal in an import surfaces as whatever that import makes of it
        if _CAME or _interruption(exc) is not None:
            return _said("term" in _CAME or isinstance(_interruption(exc), _Terminated))
        raise
    if _CAME:  # a library's import caught the signal's exception and went on: it still came
        return _said("term" in _CAME)
    if signal.getsignal(signal.SIGINT) is _on_signal:  # the command takes Ctrl-C as Python's own
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return run()
    except KeyboardInterrupt as exc:  # before the command's own handling began (its parser)
        return _said(isinstance(exc, _Terminated) or "term" in _CAME)


def _interruption(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The Ctrl-C (or SIGTERM) behind ``exc``: itself, or the cause of an extension module's failed import."""
    seen = 0
    while exc is not None and seen < 20:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        exc, seen = exc.__cause__ or exc.__context__, seen + 1
    return None


if __name__ == "__main__":
    sys.exit(main())
