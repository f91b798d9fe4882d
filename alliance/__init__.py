"""alliance: the Alliance Algorithm for constrained black-box optimization, and gait optimization for a
simulated NAO-scale biped in MuJoCo.

Three layers, each usable alone:

- :mod:`alliance.optim`: problems, the Alliance Algorithm, the paper's GA and the peers (CMA-ES, Nevergrad,
  Optuna, random search) behind one :func:`minimize`;
- :mod:`alliance.walk`: the walking task (robot model, gait generator, controller, energy);
- :mod:`alliance.harness`: records in SQLite, resume, process-pool and Dask evaluation.
"""

from alliance.errors import (
    AllianceError,
    ConfigError,
    EvaluationShapeError,
    ExecutorError,
    ProblemError,
    RenderError,
    StorageError,
    WorkerLost,
)
from alliance.optim import (
    AdaptiveAllianceAlgorithm,
    AllianceAlgorithm,
    AllianceConfig,
    Result,
    make_optimizer,
    minimize,
)
from alliance.optim.problem import Evaluation, Problem

__version__ = "0.1.0"

__all__ = [
    "AdaptiveAllianceAlgorithm",
    "AllianceAlgorithm",
    "AllianceConfig",
    "AllianceError",
    "ConfigError",
    "Evaluation",
    "EvaluationShapeError",
    "ExecutorError",
    "Problem",
    "ProblemError",
    "RenderError",
    "Result",
    "StorageError",
    "WorkerLost",
    "__version__",
    "make_optimizer",
    "minimize",
]
