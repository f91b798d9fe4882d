"""The optimizer library: problems, the Alliance Algorithm, the paper's GA and the peers.

Every optimizer follows the protocol of :mod:`alliance.optim.base` (``ask``/``tell``/``stop`` and a frozen
:class:`Result`); :func:`minimize` runs any of them by name.
"""

from alliance.optim.alliance import AllianceAlgorithm, AllianceConfig, AllianceState
from alliance.optim.base import Optimizer, drive, executor_evaluator, serial_evaluator
from alliance.optim.cmaes import CMAES
from alliance.optim.ga import GAConfig, GeneticAlgorithm
from alliance.optim.minimize import METHODS, make_optimizer, minimize
from alliance.optim.ng import NevergradOptimizer
from alliance.optim.problem import Evaluation, Problem, rank_key
from alliance.optim.random_search import RandomSearch
from alliance.optim.reference_aa import reference_alliance
from alliance.optim.result import Result
from alliance.optim.tpe import OptunaTPE

__all__ = [
    "AllianceAlgorithm",
    "AllianceConfig",
    "AllianceState",
    "CMAES",
    "Evaluation",
    "GAConfig",
    "GeneticAlgorithm",
    "METHODS",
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
    "rank_key",
    "reference_alliance",
    "serial_evaluator",
]
