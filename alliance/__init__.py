"""alliance: the Alliance Algorithm for constrained black-box optimization, and gait optimization for a
simulated NAO-scale biped in MuJoCo.

Three layers, each usable alone:

- :mod:`alliance.optim`: problems, the Alliance Algorithm, the paper's GA and the peers (CMA-ES, Nevergrad,
  Optuna, random search) behind one :func:`minimize`;
- :mod:`alliance.walk`: the walking task (robot model, gait generator, controller, energy);
- :mod:`alliance.harness`: records in SQLite, resume, process-pool and Dask evaluation.
"""

from typing import TYPE_CHECKING, Any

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

if TYPE_CHECKING:  # imported on first use (below), so that `import alliance` alone costs nothing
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

#: The optimizer library's names the top level offers, and the module each comes from.
_LAZY = {
    "AdaptiveAllianceAlgorithm": "alliance.optim",
    "AllianceAlgorithm": "alliance.optim",
    "AllianceConfig": "alliance.optim",
    "Result": "alliance.optim",
    "make_optimizer": "alliance.optim",
    "minimize": "alliance.optim",
    "Evaluation": "alliance.optim.problem",
    "Problem": "alliance.optim.problem",
}


def __getattr__(name: str) -> Any:
    """The optimizer library's names, imported when first asked for (NumPy and the optimizers take 0.4 s).

    The command line's entry point (:mod:`alliance.__main__`) imports this package first; kept light, a Ctrl-C
    in the first moments of a command meets the entry point's handler rather than an import's traceback.
    """
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'alliance' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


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
