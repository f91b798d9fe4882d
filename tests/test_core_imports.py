"""The core install: ``alliance`` works without its optional extras (Optuna, Nevergrad, Dask with cryptography).

Each check runs in a subprocess whose interpreter (and every worker process it spawns) cannot import
``distributed``, ``dask``, ``cryptography``, ``optuna`` or ``nevergrad``: a ``sitecustomize`` module on its
path puts a ``sys.meta_path`` finder first that refuses them, as an interpreter without them installed would
(``ModuleNotFoundError``), and notes each import of them that was tried. Installed or not here, they are
then out of reach.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
OPTIONAL = ("distributed", "dask", "cryptography", "optuna", "nevergrad")

BLOCKER = f"""
import sys

OPTIONAL = {OPTIONAL!r}
REFUSED = []  # every import of them that was tried


class _RefuseOptional:
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in OPTIONAL:
            REFUSED.append(name)
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None


sys.meta_path.insert(0, _RefuseOptional())
"""


def run_without_extras(tmp_path: Path, script: str, *args: str) -> dict:
    """Run ``script`` (with ``args`` as ``sys.argv[1:]``) in a Python without the optional packages; return the
    JSON it prints last."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(BLOCKER, encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(REPO)]))
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script), *args],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_the_blocker_refuses_the_extras_in_the_driver_and_in_its_workers(tmp_path):
    report = run_without_extras(
        tmp_path,
        """
        import importlib, json, sitecustomize
        from alliance.harness import make_executor

        def refused(name):
            try:
                importlib.import_module(name)
            except ModuleNotFoundError:
                return True
            return False

        with make_executor(workers=1) as pool:
            in_worker = [type(pool.submit(importlib.import_module, name).exception()).__name__
                         for name in ("optuna", "distributed")]
        print(json.dumps({"driver": [refused(name) for name in sitecustomize.OPTIONAL], "worker": in_worker}))
    """,
    )
    assert report == {"driver": [True] * len(OPTIONAL), "worker": ["ModuleNotFoundError"] * 2}


def test_the_core_imports_optimizes_and_records_without_the_extras(tmp_path):
    report = run_without_extras(
        tmp_path,
        """
        import json, sitecustomize
        import alliance, alliance.optim, alliance.walk, alliance.harness, alliance.integrations
        from alliance import Problem, minimize
        from alliance.harness import InMemoryStorage, SQLiteStorage, make_executor
        from alliance.harness._testing import shifted_sphere
        from alliance.harness.runner import run_recorded

        problem = Problem([(-1.0, 1.0)] * 3, shifted_sphere, resource_limits=[2.0])
        result = minimize(problem, method="alliance", budget=50, seed=0)
        runs = {}
        with SQLiteStorage("runs.sqlite") as storage:
            for workers in (0, 2):
                with make_executor(workers=workers) as executor:
                    outcome = run_recorded(problem, "alliance", 50, 0, {}, storage, f"w{workers}", executor)
                runs[workers] = [outcome.result == result, outcome.simulated, storage.get_run(f"w{workers}").status]
        print(json.dumps({"evaluations": result.evaluations, "runs": runs, "tried": sitecustomize.REFUSED}))
    """,
    )
    assert report["evaluations"] == 50
    assert report["runs"] == {"0": [True, 50, "finished"], "2": [True, 50, "finished"]}
    assert report["tried"] == []  # the core path does not even look for the extras


def test_a_method_or_executor_of_a_missing_extra_is_a_config_error_naming_it(tmp_path):
    report = run_without_extras(
        tmp_path,
        """
        import json
        from alliance import ConfigError, Problem, minimize
        from alliance.harness import make_executor

        problem = Problem([(-1.0, 1.0)] * 2, lambda x: float(x @ x))
        errors = {}
        for label, ask in {
            "optuna": lambda: minimize(problem, method="optuna", budget=10),
            "nevergrad": lambda: minimize(problem, method="nevergrad:NGOpt", budget=10),
            "dask local": lambda: make_executor(dask="local:1"),
            "dask remote": lambda: make_executor(dask="tcp://127.0.0.1:8786"),
        }.items():
            try:
                ask()
            except ConfigError as exc:
                errors[label] = str(exc)
        print(json.dumps(errors))
    """,
    )
    assert set(report) == {"optuna", "nevergrad", "dask local", "dask remote"}
    extras = {"optuna": "optuna", "nevergrad": "nevergrad", "dask local": "dask", "dask remote": "dask"}
    for label, extra in extras.items():
        assert f'pip install "alliance[{extra}]"' in report[label], report[label]
    assert report["optuna"].startswith("method 'optuna' needs optuna")


@pytest.mark.parametrize("method, extra", [("alliance", None), ("optuna", "optuna")])
def test_alliance_optimize_runs_without_the_extras_and_names_the_extra_a_method_needs(tmp_path, method, extra):
    report = run_without_extras(
        tmp_path,
        """
        import contextlib, io, json, sys
        from alliance.cli import main

        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            code = main(["optimize", "--problem", "paper", "--method", sys.argv[1], "--budget", "3", "--workers", "0", "--db", "runs.sqlite",
                         "--quiet", "--output", "best.json"])
        print(json.dumps({"code": code, "err": err.getvalue()}))
    """,
        method,
    )
    if extra is None:
        assert report["code"] == 0, report["err"]
        assert (tmp_path / "best.json").is_file()
    else:
        assert report["code"] == 2
        assert f'pip install "alliance[{extra}]"' in report["err"], report["err"]
