"""Where a command's evaluations run: the options ``--workers``, ``--dask`` and ``--eval-timeout``, defined once.

:func:`add_executor_arguments` declares them for ``alliance optimize``, ``experiment`` and ``validate``;
:func:`command_executor` checks them and builds the harness's executor
(:func:`alliance.harness.make_executor`); :func:`episode_map` hands that executor to
:func:`alliance.walk.validate.validate`, which knows nothing of the harness.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from alliance.errors import ConfigError
from alliance.harness import (
    BatchEvaluator,
    ManagedExecutor,
    check_eval_timeout,
    make_executor,
)
from alliance.optim.problem import Evaluation, Problem

__all__ = ["add_executor_arguments", "check_executor_arguments", "command_executor", "episode_map"]


def add_executor_arguments(parser: argparse.ArgumentParser, what: str = "evaluation") -> None:
    """Add ``--workers`` or ``--dask`` (one of them), and ``--eval-timeout``.

    Args:
        parser: The subcommand's parser.
        what: What one evaluation is, for the help of ``--eval-timeout`` (``"episode"``).
    """
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="worker processes (default: one per core; 0: in this process)",
    )
    where.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="local:N to start a local Dask cluster, or tcp://HOST:PORT (tls://HOST:PORT if secured "
        "with TLS) to join a scheduler",
    )
    parser.add_argument(
        "--eval-timeout",
        type=float,
        default=None,
        metavar="S",
        help=f"seconds one {what} may run; a longer one is recorded as failed and the command goes on "
        "(default: no limit)",
    )


def check_executor_arguments(args: argparse.Namespace) -> None:
    """Check the options of :func:`add_executor_arguments` before anything starts.

    Raises:
        ConfigError: On a negative ``--workers`` or a time limit that is not a positive, finite number.
    """
    if args.workers is not None and args.workers < 0:
        raise ConfigError(f"--workers must be an integer >= 0 (0: in this process), got {args.workers}")
    check_eval_timeout(args.eval_timeout)


def command_executor(args: argparse.Namespace) -> ManagedExecutor:
    """The executor of the options of :func:`add_executor_arguments`; use it as a context manager.

    Raises:
        ConfigError: On bad options (:func:`check_executor_arguments`, a malformed Dask address).
        ExecutorError: If a Dask scheduler does not answer or a local cluster cannot start.
    """
    check_executor_arguments(args)
    return make_executor(workers=args.workers, dask=args.dask, eval_timeout=args.eval_timeout)


def episode_map(
    executor: Any,
) -> Callable[[Problem, Sequence[np.ndarray], Callable[[int, np.ndarray, Evaluation], None]], list[Evaluation]]:
    """A ``map_episodes`` for :func:`alliance.walk.validate.validate` that runs the episodes on ``executor``.

    The episodes go through :class:`alliance.harness.BatchEvaluator`: their evaluations come back in the order
    of the points whatever the completion order, an error of the simulator is a failed evaluation, and a
    worker that dies runs its episode once more, alone, before the episode counts as failed.

    Args:
        executor: An executor of the harness (:func:`command_executor`, :func:`alliance.harness.make_executor`)
            or anything with ``submit()``; it is not shut down.

    Returns:
        ``map_episodes(problem, points, on_result) -> evaluations``.
    """

    def map_episodes(
        problem: Problem, points: Sequence[np.ndarray], on_result: Callable[[int, np.ndarray, Evaluation], None]
    ) -> list[Evaluation]:
        return BatchEvaluator(problem, executor, on_result=on_result)(list(points))

    return map_episodes
