"""This machine and this process: the cores it may use, the worker counts allowed, and the identity an
evaluation is recorded with."""

from __future__ import annotations

import os
import socket

from alliance.errors import ConfigError

__all__ = ["MAX_WORKERS", "MAX_WORKERS_PER_CORE", "available_cores", "max_workers", "worker_id"]

#: The most workers :func:`make_executor` starts per core of this machine, and in all. Beyond them the
#: processes (40-85 MB each) only compete for the cores, and a slip (``--workers 2000``) would fill the memory.
MAX_WORKERS_PER_CORE = 8
MAX_WORKERS = 256


def worker_id() -> str:
    """This process's identity as recorded with an evaluation: ``"host:pid"``."""
    return f"{socket.gethostname()}:{os.getpid()}"


def available_cores() -> int:
    """Number of cores this process may run on (its CPU affinity where the system tells, else all)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def max_workers() -> int:
    """The most workers :func:`make_executor` starts here: :data:`MAX_WORKERS_PER_CORE` per available core,
    at most :data:`MAX_WORKERS`."""
    return min(MAX_WORKERS, MAX_WORKERS_PER_CORE * available_cores())


def _check_worker_limit(n: int, what: str) -> None:
    limit = max_workers()
    if n > limit:
        raise ConfigError(
            f"{n} {what} is beyond the limit of {limit} on this machine ({MAX_WORKERS_PER_CORE} per core for its "
            f"{available_cores()} core(s), at most {MAX_WORKERS}); more only compete for the cores: use at most {limit}"
        )
