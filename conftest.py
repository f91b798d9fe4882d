"""Collection rules for the doctests of the package (``--doctest-modules`` over ``alliance/``).

The modules of the optional integrations import their library at the top; on a core install (``pip install .``,
without the ``optuna``, ``nevergrad`` or ``dask`` extras) their doctests cannot be collected, so they are left out
there, and only there. The test extra installs every extra, so CI collects them all.
"""

from __future__ import annotations

import importlib.util

_NEEDS = {
    "optuna": ["alliance/optim/tpe.py", "alliance/integrations/optuna.py"],
    "nevergrad": ["alliance/optim/ng.py", "alliance/integrations/nevergrad.py"],
    "distributed": ["alliance/harness/_dask_plugins.py", "alliance/harness/dask_actors.py"],
}

collect_ignore = [
    path for package, paths in _NEEDS.items() if importlib.util.find_spec(package) is None for path in paths
]
