"""The Alliance Algorithm inside other optimization libraries.

- :mod:`alliance.integrations.optuna`: :class:`~alliance.integrations.optuna.AllianceSampler`, an Optuna
  sampler;
- :mod:`alliance.integrations.nevergrad`: the AA in Nevergrad's optimizer registry
  (``ng.optimizers.registry["AllianceAlgorithm"]``, registered when the module is imported).

The names below are imported on first use, so that ``import alliance`` imports neither Optuna nor
Nevergrad, which are optional extras (``pip install "alliance[optuna]"``, ``"alliance[nevergrad]"``).
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "AdaptiveAllianceAlgorithm",
    "AllianceAlgorithm",
    "AllianceSampler",
    "CMAAllianceAlgorithm",
    "ParametrizedAlliance",
]

_LAZY = {
    "AllianceSampler": "alliance.integrations.optuna",
    "AllianceAlgorithm": "alliance.integrations.nevergrad",
    "AdaptiveAllianceAlgorithm": "alliance.integrations.nevergrad",
    "CMAAllianceAlgorithm": "alliance.integrations.nevergrad",
    "ParametrizedAlliance": "alliance.integrations.nevergrad",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        try:
            module = importlib.import_module(_LAZY[name])
        except ModuleNotFoundError as exc:
            package = (exc.name or "").partition(".")[0]
            if package not in ("optuna", "nevergrad"):
                raise
            raise ModuleNotFoundError(
                f"{name} needs {package}, an optional extra that is not installed; install it: "
                f'pip install "alliance[{package}]"',
                name=exc.name,
            ) from exc
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
