"""The optimizer library: problems, the Alliance Algorithm, the paper's GA and the peers.

Every optimizer follows the protocol of :mod:`alliance.optim.base` (``ask``/``tell``/``stop`` and a frozen
:class:`Result`); :func:`minimize` runs any of them by name.
"""

from alliance.optim.adaptive import AdaptiveAllianceAlgorithm, AdaptiveConfig
from alliance.optim.alliance import AllianceAlgorithm, AllianceConfig, AllianceState
from alliance.optim.alliance_cma import CMAAllianceAlgorithm, CMAAllianceConfig
from alliance.optim.base import Optimizer, drive, executor_evaluator, serial_evaluator
from alliance.optim.minimize import METHODS, make_optimizer, minimize, optimizer_class
from alliance.optim.problem import Evaluation, Problem, rank_key
from alliance.optim.random_search import RandomSearch
from alliance.optim.reference_aa import reference_alliance
from alliance.optim.result import Result

__all__ = [
    "CMAES",
    "METHODS",
    "AdaptiveAllianceAlgorithm",
    "AdaptiveConfig",
    "AllianceAlgorithm",
    "AllianceConfig",
    "AllianceState",
    "CMAAllianceAlgorithm",
    "CMAAllianceConfig",
    "Evaluation",
    "GAConfig",
    "GeneticAlgorithm",
    "NevergradOptimizer",
    "Optimizer",
    "OptunaTPE",
    "Problem",
    "RandomSearch",
    "Result",
    "drive",
    "executor_evaluator",
    "make_optimizer",
    "minimize",
    "optimizer_class",
    "rank_key",
    "reference_alliance",
    "serial_evaluator",
]

_LAZY = {"CMAES": "cma", "NevergradOptimizer": "nevergrad:", "OptunaTPE": "optuna", "GeneticAlgorithm": "ga"}


def __getattr__(name: str):  # the GA (DEAP) and the peers' adapters import their libraries only when first used
    if name in _LAZY:
        return optimizer_class(_LAZY[name])
    if name == "GAConfig":
        from alliance.optim.ga import GAConfig

        return GAConfig
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
