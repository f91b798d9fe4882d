"""One entry point for every optimizer: :func:`minimize`, and the registry of method names."""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable
from typing import Any

from alliance.errors import ConfigError
from alliance.optim._rng import Seed
from alliance.optim.base import Evaluator, Optimizer, drive, executor_evaluator, serial_evaluator
from alliance.optim.problem import Problem
from alliance.optim.result import Result

__all__ = ["METHODS", "make_optimizer", "minimize", "optimizer_class"]

#: Method name -> ``module:class`` of its optimizer, imported on first use (the peers' libraries are slow to
#: import, and every worker process would pay for them). ``"nevergrad:<Name>"`` selects any Nevergrad optimizer.
METHODS: dict[str, str] = {
    "alliance": "alliance.optim.alliance:AllianceAlgorithm",
    "alliance-adaptive": "alliance.optim.adaptive:AdaptiveAllianceAlgorithm",
    "alliance-cma": "alliance.optim.alliance_cma:CMAAllianceAlgorithm",
    "ga": "alliance.optim.ga:GeneticAlgorithm",
    "cma": "alliance.optim.cmaes:CMAES",
    "optuna": "alliance.optim.tpe:OptunaTPE",
    "random": "alliance.optim.random_search:RandomSearch",
}
NEVERGRAD = "alliance.optim.ng:NevergradOptimizer"

#: The optional packages behind some methods, each with the extra of ``alliance`` that installs it.
EXTRAS: dict[str, str] = {"optuna": "optuna", "nevergrad": "nevergrad"}


def optimizer_class(method: str) -> Callable[..., Optimizer]:
    """The optimizer class behind a method name (``"nevergrad:<Name>"`` gives the Nevergrad adapter).

    Raises:
        ConfigError: If the method's library is an optional extra that is not installed.
    """
    target = NEVERGRAD if method.startswith("nevergrad:") else METHODS[method]
    module, name = target.split(":")
    try:
        return getattr(importlib.import_module(module), name)
    except ModuleNotFoundError as exc:
        package = (exc.name or "").partition(".")[0]
        if package not in EXTRAS:
            raise
        raise ConfigError(
            f"method {method!r} needs {package}, an optional extra that is not installed ({exc}); "
            f'install it: pip install "alliance[{EXTRAS[package]}]"'
        ) from exc


def make_optimizer(
    problem: Problem, method: str = "alliance", budget: int = 2000, seed: Seed = 0, **options: Any
) -> Optimizer:
    """Create the optimizer ``method`` for ``problem`` (see :func:`minimize`).

    Raises:
        ConfigError: On an unknown method or option, or a method whose optional library is not installed.
    """
    if not isinstance(method, str):
        raise ConfigError(f"method must be a string, got {method!r}")
    if method.startswith("nevergrad:"):
        options = {"name": method.split(":", 1)[1], **options}
    elif method not in METHODS:
        choices = [*METHODS, "nevergrad:<Name>"]
        close = difflib.get_close_matches(method, choices, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(f"unknown method {method!r}{hint}; expected one of: {', '.join(choices)}")
    factory = optimizer_class(method)
    try:
        return factory(problem, budget, seed, **options)
    except TypeError as exc:
        raise ConfigError(f"bad option for method {method!r}: {exc}") from None


def minimize(
    problem: Problem,
    method: str = "alliance",
    budget: int = 2000,
    seed: Seed = 0,
    *,
    executor: Any = None,
    evaluator: Evaluator | None = None,
    **options: Any,
) -> Result:
    """Minimize ``problem`` with ``method`` within ``budget`` evaluations.

    Args:
        problem: The problem.
        method: ``"alliance"`` (the paper's AA), ``"alliance-adaptive"``, ``"alliance-cma"``, ``"ga"``, ``"cma"``, ``"optuna"``,
            ``"random"`` or ``"nevergrad:<Name>"``.
        budget: Number of evaluations; never exceeded.
        seed: Seed; the same seed gives the same result.
        executor: Optional object with ``submit(fn, *args)`` (a process pool, a Dask client) that evaluates
            each batch in parallel; the result does not depend on it.
        evaluator: Optional callable ``(points) -> evaluations`` replacing the default (for records, retries).
        **options: Options of the method (e.g. ``n_tribes=10``, ``batch=4`` for ``"alliance"``).

    Returns:
        The frozen :class:`Result`.

    Raises:
        ConfigError: On an unknown method, an unknown option or a bad budget, or a method whose optional
            library is not installed (``"optuna"``, ``"nevergrad:<Name>"``: ``pip install "alliance[optuna]"``,
            ``"alliance[nevergrad]"``).

    Example:
        >>> import numpy as np
        >>> from alliance import Problem, minimize
        >>> sphere = Problem([(-5, 5)] * 3, lambda x: float(x @ x))
        >>> result = minimize(sphere, method="alliance", budget=500, seed=0)
        >>> result.evaluations, result.objective < 1.0
        (500, True)
    """
    optimizer = make_optimizer(problem, method, budget, seed, **options)
    if evaluator is None:
        evaluator = serial_evaluator(problem) if executor is None else executor_evaluator(problem, executor)
    return drive(optimizer, evaluator)
