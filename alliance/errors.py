"""The package's exceptions.

Every error that ``alliance`` raises on purpose derives from :class:`AllianceError`, and each subclass
also inherits the builtin it corresponds to, so ``except ValueError`` keeps working for callers who do
not know this package.
"""

from __future__ import annotations

__all__ = [
    "AllianceError",
    "ConfigError",
    "EvaluationShapeError",
    "ExecutorError",
    "LeagueError",
    "NothingSucceeded",
    "OutputError",
    "ProblemError",
    "RenderError",
    "StorageError",
    "WorkerLost",
]


class AllianceError(Exception):
    """Base class of every error raised by the ``alliance`` package."""


class ConfigError(AllianceError, ValueError):
    """An option, setting or argument has a value outside what is accepted."""


class ProblemError(AllianceError, ValueError):
    """A problem definition or a point handed to it is malformed (bounds, lengths, limits)."""


class EvaluationShapeError(ProblemError):
    """An evaluation function returned something of the wrong shape or type."""


class StorageError(AllianceError, RuntimeError):
    """A records file cannot be used: not ours, a newer schema, corrupted, or settings that conflict."""


class ExecutorError(AllianceError, RuntimeError):
    """An executor cannot be created or reached (for example a Dask scheduler that does not answer)."""


class RenderError(AllianceError, RuntimeError):
    """Offscreen rendering or the interactive viewer is not available on this machine."""


class WorkerLost(ExecutorError):
    """The worker running an evaluation died or became unreachable; the evaluation may be retried."""


class OutputError(AllianceError, OSError):
    """A file the command was asked to write (the best parameters, a plot, a video) cannot be written."""


class NothingSucceeded(AllianceError, RuntimeError):
    """Every evaluation of a run failed (timed out, diverged, raised): there is no best point to hand out."""


class LeagueError(AllianceError, RuntimeError):
    """The RoboCup league's server cannot be found, started or spoken to (:mod:`alliance.walk.league`)."""
