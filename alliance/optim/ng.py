"""Any Nevergrad optimizer by name, with the limits passed as Nevergrad's constraint violations.

The parametrization is ``ng.p.Array`` bounded by the problem's box, with its ``random_state`` seeded from
the optimizer's seed. Each evaluation is told as ``tell(candidate, loss, constraint_violation=v)`` with
``v_i = max(0, r_i - L_i)`` (Nevergrad's convention: ``> 0`` is a violation; it turns violations into a
penalty of its own). ``batch`` candidates are asked at once (Nevergrad's ``num_workers``). Failed
evaluations are told as a finite worst value. Nevergrad runs inside a private copy of the global
:mod:`numpy.random` and :mod:`random` states.

Reproducibility: most Nevergrad optimizers (``DE``, ``PSO``, ``OnePlusOne``, ``CMA``, ...) give the same
result for the same seed in any process. ``NGOpt`` (which picks a meta-model optimizer here) repeats itself
within one process but not across processes, even with ``PYTHONHASHSEED`` fixed: seeds 0 of two fresh
processes gave 11.9, 12.9 and 10.9 on the shifted 9-D Rastrigin at budget 2000. A recorded ``NGOpt`` run
therefore cannot be resumed in a new process: the records check refuses it ("run ... is not reproducible")
instead of mixing two runs. Prefer a fixed optimizer (``nevergrad:DE``, ``nevergrad:CMA``) for recorded runs.

Compatibility: Nevergrad 1.0.x's meta-model step (used by ``NGOpt`` and the ``MetaModel`` family) calls
``float()`` on a one-element array, which NumPy 2.4 turned from a deprecation into a ``TypeError``. Nevergrad
already falls back to its base optimizer when the meta-model fails (``MetaModelFailure``); during this
module's own calls into Nevergrad (and only then: importing it changes nothing), that ``TypeError`` counts
as such a failure, so those optimizers behave as they do on older NumPy. Nevergrad is left as it was after
each call; calls from other threads meanwhile see the same tolerance.
"""

from __future__ import annotations

import contextlib
import difflib
import threading
import warnings
from collections.abc import Iterator
from typing import Any

import nevergrad as ng
import numpy as np
from nevergrad.optimization import metamodel as _metamodel
from nevergrad.optimization import optimizerlib as _optimizerlib

from alliance.errors import ConfigError
from alliance.optim._checks import check_batch
from alliance.optim._rng import IsolatedGlobalRNG, Seed, seed_int
from alliance.optim.base import FailureStandIn, Optimizer, excesses
from alliance.optim.problem import Evaluation, Problem

__all__ = ["NevergradOptimizer", "nevergrad_names"]


def _tolerant(learn: Any) -> Any:
    def learn_on_k_best(*args: Any, **kwargs: Any) -> Any:
        try:
            return learn(*args, **kwargs)
        except TypeError as exc:  # float() of a 1-element array, an error since NumPy 2.4
            raise _metamodel.MetaModelFailure(f"meta-model failed: {exc}") from exc

    learn_on_k_best.alliance_tolerant = True  # type: ignore[attr-defined]  # mypy has no attributes set on a function
    return learn_on_k_best


_patch_lock = threading.Lock()
_patch_depth = 0  # our calls into Nevergrad now running, in any thread
_patched_original: Any = None


@contextlib.contextmanager
def _nevergrad_call(random: IsolatedGlobalRNG) -> Iterator[None]:
    """Around each call into Nevergrad: its warnings silenced, the isolated global random states, and the
    meta-model's ``TypeError`` tolerated (the original function is restored once the last of our calls
    running in this process has returned)."""
    global _patch_depth, _patched_original
    with _patch_lock:
        if _patch_depth == 0:
            _patched_original = _optimizerlib.learn_on_k_best
            _optimizerlib.learn_on_k_best = _tolerant(_patched_original)
        _patch_depth += 1
    try:
        with random, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        with _patch_lock:
            _patch_depth -= 1
            if _patch_depth == 0:
                _optimizerlib.learn_on_k_best = _patched_original
                _patched_original = None


def nevergrad_names() -> list[str]:
    """Names of every optimizer in Nevergrad's registry."""
    return sorted(ng.optimizers.registry)


class NevergradOptimizer(Optimizer):
    """A Nevergrad optimizer behind the package's protocol.

    Args:
        problem: The problem.
        budget: Number of evaluations.
        seed: Seed.
        name: Name in ``nevergrad.optimizers.registry`` (e.g. ``"PSO"``, ``"NGOpt"``, ``"DE"``).
        batch: Candidates asked at once (Nevergrad's ``num_workers``).

    Example:
        >>> from alliance import Problem
        >>> p = Problem([(-5, 5)] * 2, lambda x: float(x @ x))
        >>> opt = NevergradOptimizer(p, budget=20, seed=0, name="PSO")
        >>> len(opt.ask())
        1
    """

    method = "nevergrad"

    def __init__(self, problem: Problem, budget: int, seed: Seed = 0, name: str = "NGOpt", batch: int = 1) -> None:
        super().__init__(problem, budget, seed)
        if name not in ng.optimizers.registry:
            close = difflib.get_close_matches(name, nevergrad_names(), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else "; see alliance.optim.ng.nevergrad_names()"
            raise ConfigError(f"unknown Nevergrad optimizer {name!r}{hint}")
        check_batch(batch)
        self._check_size(batch, "batch")
        self.name, self.batch = name, batch
        self.method = f"nevergrad:{name}"
        seed32 = seed_int(self.rng)
        self._random = IsolatedGlobalRNG(seed32)
        param = ng.p.Array(shape=(problem.dim,), lower=problem.lower, upper=problem.upper)
        param.random_state = np.random.RandomState(seed32)
        with _nevergrad_call(self._random):
            self._opt = ng.optimizers.registry[name](parametrization=param, budget=budget, num_workers=batch)
        self._stand_in = FailureStandIn()
        self._candidates: list[Any] = []

    def _ask(self, limit: int) -> list[np.ndarray]:
        with _nevergrad_call(self._random):
            self._candidates = [self._opt.ask() for _ in range(min(limit, self.batch))]
        return [
            np.clip(np.asarray(c.value, dtype=float), self.problem.lower, self.problem.upper) for c in self._candidates
        ]

    def _tell(self, points: list[np.ndarray], evaluations: list[Evaluation]) -> None:
        with _nevergrad_call(self._random):
            for candidate, evaluation in zip(self._candidates, evaluations):
                loss = self._stand_in.objective(evaluation)
                if self.problem.n_resources:
                    violation = [max(0.0, e) for e in excesses(evaluation, self.problem.resource_limits)]
                    self._opt.tell(candidate, loss, constraint_violation=violation)
                else:
                    self._opt.tell(candidate, loss)

    def configuration(self) -> dict[str, Any]:
        return {"name": self.name, "batch": self.batch}

    def _result_extra(self) -> dict[str, Any]:
        return {"extra": {"name": self.name, "batch": self.batch}}
