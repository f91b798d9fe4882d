"""The Alliance Algorithm as an Optuna sampler: :class:`AllianceSampler`.

Built like Optuna's ``CmaEsSampler``: the float parameters of the search space are sampled jointly by the
AA (Optuna's *relative* sampling); every other parameter (integers, categoricals, floats with a ``step``)
is sampled by an independent sampler (default ``RandomSampler``), with a warning.

**What the AA sees.** Each trial that takes a point of the AA is one evaluation of an AA run on the box of
the float parameters (a ``log=True`` parameter is searched on the log of its range). A complete trial's
value is the objective (negated for ``direction="maximize"``); a failed or pruned trial is a failed
evaluation (infeasible and worst, docs/specification.md §1). With ``constraints_func`` (Optuna's convention: a trial is
feasible when every value is ``<= 0``) the AA has one resource, ``v = sum_i max(0, c_i)``, with the hard
limit 0: feasible exactly when every ``c_i <= 0``, and ranked among infeasible trials by that total, as the
package ranks several resources with limits 0 (:func:`alliance.optim.problem.rank_key`). The constraint
values are stored under the trial's system attribute ``"constraints"``, where Optuna's own samplers and
``study.best_trials`` look for them.

**Order.** The AA's streaming protocol (``schedule="pipeline"``, the default here) lets several trials
hold points at once: ``study.optimize(..., n_jobs=k)`` with ``batch=k`` keeps up to ``k`` requests of the
AA running. Results are taken in by the AA in the order its points were handed out, whatever order the
trials finish in, so the AA's sequence of points depends only on the results; a trial that finds no point
ready waits for an earlier trial of another thread. With ``n_jobs=1`` and the search space given
(``search_space=``), trial *i* is exactly the *i*-th point that :func:`alliance.minimize` evaluates with
the same method, seed and options. Without ``search_space``, the space is taken from the first complete
trial (Optuna's intersection search space), and the trials before it are sampled independently.

**Resume.** Every trial that takes a point of the AA records, as system attributes, the run it belongs to
(method, seed, options and search space), the point's index in the run and the point. A new sampler on a
study loaded from storage (``optuna.load_study(..., storage="sqlite:///...")``) with the same settings
replays the run: its AA is asked again from the start, and each point whose trial finished (complete,
failed or pruned) gets that trial's stored result instead of a new trial, so the run continues exactly as
if it had never stopped. A point whose trial did not finish (left ``RUNNING`` by a process that stopped) is
handed to a new trial and evaluated again (with Optuna's heartbeat, such a trial is marked failed instead, and
is replayed as a failed evaluation). Trials of other runs (another seed, other options, another
sampler) are not told to the AA. One sampler drives one run: trials of the same study asked at the same
time from another process are not coordinated with it.

Example:
    >>> import optuna
    >>> from alliance.integrations.optuna import AllianceSampler
    >>> optuna.logging.set_verbosity(optuna.logging.WARNING)
    >>> def objective(trial):
    ...     x, y = trial.suggest_float("x", -5, 5), trial.suggest_float("y", -5, 5)
    ...     trial.set_user_attr("c", [x + y - 1.0])      # feasible when x + y <= 1
    ...     return (x - 2) ** 2 + (y - 2) ** 2
    >>> sampler = AllianceSampler(seed=0, constraints_func=lambda t: t.user_attrs["c"])
    >>> study = optuna.create_study(sampler=sampler)
    >>> study.optimize(objective, n_trials=300)
    >>> best = min((t for t in study.trials if t.user_attrs["c"][0] <= 0), key=lambda t: t.value)
    >>> best.value < 5.0  # the optimum, at x = y = 0.5, is 4.5
    True
"""

from __future__ import annotations

import math
import threading
import warnings
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeGuard

import numpy as np
import optuna
from optuna.distributions import BaseDistribution, FloatDistribution
from optuna.samplers import BaseSampler, RandomSampler
from optuna.search_space import IntersectionSearchSpace
from optuna.trial import FrozenTrial, TrialState

from alliance.errors import ConfigError
from alliance.optim.base import Optimizer
from alliance.optim.minimize import make_optimizer
from alliance.optim.problem import Evaluation, Problem

__all__ = ["AllianceSampler"]

#: Where Optuna's own samplers store what ``constraints_func`` returned (``optuna.study._constrained_optimization``).
CONSTRAINTS_KEY = "constraints"
RUN_KEY = "alliance:run"
INDEX_KEY = "alliance:index"
POINT_KEY = "alliance:point"
UNBOUNDED = 2**62  # the AA's budget when none is given: Optuna's study decides when to stop
_FINISHED = (TrialState.COMPLETE, TrialState.FAIL, TrialState.PRUNED)


def _never_called(x: np.ndarray) -> float:  # the trials evaluate, never the AA's problem
    raise RuntimeError("AllianceSampler's problem is evaluated by Optuna's trials")


def _describe(value: Any) -> str:
    if callable(value):
        return f"{getattr(value, '__module__', '')}.{getattr(value, '__qualname__', repr(value))}"
    return repr(value)


def _is_aa_float(distribution: BaseDistribution) -> TypeGuard[FloatDistribution]:
    return isinstance(distribution, FloatDistribution) and distribution.step is None and not distribution.single()


class AllianceSampler(BaseSampler):
    """Optuna sampler that proposes the float parameters with the Alliance Algorithm.

    Args:
        seed: Seed of the AA run (and of the default independent sampler); ``None`` draws one. Resuming a
            study replays its run only with the same seed.
        method: The package's AA method, ``"alliance"`` (the paper's), ``"alliance-adaptive"`` or
            ``"alliance-cma"`` (the covariance-adapted AA).
        search_space: Optional ``{name: FloatDistribution}`` of the parameters the AA searches, in order;
            without it, the intersection search space of the first complete trial is used.
        constraints_func: Optional ``trial -> sequence of floats``, feasible when every value is ``<= 0``
            (Optuna's convention), called after each complete or pruned trial; the values are the AA's
            hard limits (see the module docstring).
        budget: Optional number of trials the AA run may take; after it, every trial is sampled by the
            independent sampler. Default: no limit (the study's ``n_trials`` decides).
        independent_sampler: Sampler of the parameters the AA does not search (default: ``RandomSampler``).
        warn_independent_sampling: Warn when a parameter is sampled independently once the AA's search
            space is known.
        **aa_options: Options of the AA (for example ``n_tribes=10``, ``batch=4`` with ``n_jobs=4``);
            ``schedule`` defaults to ``"pipeline"``.

    Raises:
        ConfigError: On an unknown method or AA option, or a search space the AA cannot take.

    Example:
        >>> import optuna
        >>> optuna.logging.set_verbosity(optuna.logging.WARNING)
        >>> study = optuna.create_study(sampler=AllianceSampler(seed=1, n_tribes=6))
        >>> study.optimize(lambda t: t.suggest_float("x", -1, 1) ** 2 + t.suggest_float("y", -1, 1) ** 2, n_trials=80)
        >>> study.best_value < 0.05
        True
    """

    def __init__(
        self,
        seed: int | None = None,
        method: str = "alliance",
        *,
        search_space: Mapping[str, BaseDistribution] | None = None,
        constraints_func: Callable[[FrozenTrial], Sequence[float]] | None = None,
        budget: int | None = None,
        independent_sampler: BaseSampler | None = None,
        warn_independent_sampling: bool = True,
        **aa_options: Any,
    ) -> None:
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ConfigError(f"seed must be a non-negative integer or None, got {seed!r}")
        if constraints_func is not None and not callable(constraints_func):
            raise ConfigError(
                f"constraints_func must be callable (trial -> sequence of floats), got {constraints_func!r}"
            )
        if budget is not None and (isinstance(budget, bool) or not isinstance(budget, int) or budget < 1):
            raise ConfigError(f"budget must be a positive number of trials or None, got {budget!r}")
        self._seed = int(seed)
        self._method = method
        self._options = {"schedule": "pipeline", **aa_options}
        self._budget = budget if budget is not None else UNBOUNDED
        self._constraints_func = constraints_func
        # fail now, not at the first trial, on an unknown method or option
        make_optimizer(Problem([(0.0, 1.0)], _never_called), method, 1, self._seed, **self._options)
        self._space: dict[str, FloatDistribution] | None = None
        if search_space is not None:
            self._space = self._checked_space(search_space)
        child = np.random.SeedSequence(self._seed).spawn(1)[0]
        self._independent = independent_sampler or RandomSampler(seed=int(child.generate_state(1)[0]))
        self._warn = warn_independent_sampling
        self._intersection = IntersectionSearchSpace()
        self._lock = threading.Condition()
        self._aa: Optimizer | None = None
        self._run_id = ""
        self._ended = False
        self._handed = 0  # points asked from the AA so far (the index of the next one)
        self._told = 0  # points told to the AA so far (the index of its oldest outstanding point)
        self._free: deque[tuple[int, np.ndarray]] = deque()  # asked, not yet in a trial
        self._results: dict[int, Evaluation] = {}  # index -> result not yet told
        self._points: dict[int, np.ndarray] = {}  # index -> point, while outstanding
        self._trial_index: dict[int, int] = {}  # trial id -> index, trials of this process still running
        self._thread_of: dict[int, int] = {}  # index -> thread that took it, while running
        self._replay: dict[int, FrozenTrial] = {}  # index -> finished trial of an earlier session

    # -- the search space ------------------------------------------------------------------------------
    @staticmethod
    def _checked_space(space: Mapping[str, BaseDistribution]) -> dict[str, FloatDistribution]:
        if not isinstance(space, Mapping):
            raise ConfigError(f"search_space must be a dict of name -> FloatDistribution, got {type(space).__name__}")
        floats = {name: d for name, d in space.items() if _is_aa_float(d)}
        bad = {name: d for name, d in space.items() if name not in floats}
        if bad:
            raise ConfigError(
                "search_space must hold float distributions without step (the AA searches boxes); "
                f"got {', '.join(f'{n}={d!r}' for n, d in bad.items())}"
            )
        if not space:
            raise ConfigError("search_space is empty: the AA needs at least one float parameter")
        return floats

    def infer_relative_search_space(self, study: optuna.Study, trial: FrozenTrial) -> dict[str, BaseDistribution]:
        if self._space is not None:
            return dict(self._space)
        everything = self._intersection.calculate(study)
        inferred: dict[str, BaseDistribution] = {n: d for n, d in everything.items() if _is_aa_float(d)}
        if everything and not inferred and not any(d.single() for d in everything.values()):
            raise ConfigError(
                "AllianceSampler searches float parameters, and this study's search space has none: "
                + ", ".join(f"{n}={d!r}" for n, d in everything.items())
                + "; suggest at least one float (suggest_float without step), or use another sampler"
            )
        return inferred

    def _bounds(self) -> np.ndarray:
        assert self._space is not None
        return np.array(
            [(math.log(d.low), math.log(d.high)) if d.log else (d.low, d.high) for d in self._space.values()]
        )

    def _params(self, point: np.ndarray) -> dict[str, float]:
        assert self._space is not None
        params = {}
        for x, (name, d) in zip(point, self._space.items()):
            value = math.exp(x) if d.log else float(x)
            params[name] = min(max(value, d.low), d.high)  # exp(log(high)) may round past high
        return params

    # -- the AA run ------------------------------------------------------------------------------------
    def _start(self, study: optuna.Study, space: Mapping[str, BaseDistribution]) -> None:
        """Create the AA for ``space`` and find the finished trials of the same run in ``study``."""
        if len(study.directions) != 1:
            raise ConfigError(
                f"AllianceSampler optimizes one objective; this study has {len(study.directions)} directions"
            )
        if self._space is None:
            if not space:
                raise ConfigError(
                    "the search space has no float parameter for the AA to search (integers, categoricals and "
                    "floats with a step are sampled independently); give float parameters or use another sampler"
                )
            self._space = self._checked_space(space)  # Optuna hands back what infer_relative_search_space gave: floats
        limits = (0.0,) if self._constraints_func is not None else ()
        problem = Problem(self._bounds(), _never_called, limits, names=list(self._space), name="optuna-study")
        self._aa = make_optimizer(problem, self._method, self._budget, self._seed, **self._options)
        self._run_id = "|".join(
            [
                self._method,
                str(self._seed),
                ",".join(f"{k}={_describe(v)}" for k, v in sorted(self._options.items())),
                "constrained" if limits else "unconstrained",
                ",".join(f"{n}:{d!r}" for n, d in self._space.items()),
            ]
        )
        for t in study.get_trials(deepcopy=False, states=_FINISHED):
            if t.system_attrs.get(RUN_KEY) == self._run_id and INDEX_KEY in t.system_attrs:
                self._replay[int(t.system_attrs[INDEX_KEY])] = t

    def _evaluation(self, study: optuna.Study, state: TrialState, value: float | None, constraints: Any) -> Evaluation:
        n = 1 if self._constraints_func is not None else 0
        if state != TrialState.COMPLETE or value is None or math.isnan(value):
            return Evaluation.failure(f"trial {state.name.lower()}", n)
        objective = -value if study.direction == optuna.study.StudyDirection.MAXIMIZE else value
        if not n:
            return Evaluation(float(objective))
        if constraints is None:
            return Evaluation.failure("no constraint values", n)
        return Evaluation(float(objective), (float(sum(max(0.0, float(c)) for c in constraints)),))

    def _ask_more(self, study: optuna.Study) -> bool:
        """Ask the AA for points; each with a stored result is resolved at once. False if it has none now."""
        assert self._aa is not None
        if not self._aa.streaming and self._aa.outstanding:
            return False
        points = self._aa.ask()
        for point in points:
            index = self._handed
            self._handed += 1
            self._points[index] = point
            old = self._replay.pop(index, None)
            if old is not None:
                stored = np.asarray(old.system_attrs.get(POINT_KEY, []), dtype=float)
                if stored.shape != point.shape or not np.allclose(stored, point, rtol=0, atol=1e-12):
                    raise RuntimeError(
                        f"replaying trial {old.number}: the AA proposed {point.tolist()} where the stored run has "
                        f"{stored.tolist()}; the study's run cannot be resumed with this version of the AA"
                    )
                self._results[index] = self._evaluation(
                    study,
                    old.state,
                    old.value if old.state == TrialState.COMPLETE else None,
                    old.system_attrs.get(CONSTRAINTS_KEY),
                )
            else:
                self._free.append((index, point))
        self._tell_ready()
        return bool(points)

    def _tell_ready(self) -> None:
        """Tell the AA every result it can take: the oldest outstanding points, in order."""
        assert self._aa is not None
        ready = 0
        while self._told + ready in self._results:
            ready += 1
        if not ready or (not self._aa.streaming and ready < self._aa.outstanding):
            return
        indices = range(self._told, self._told + ready)
        self._aa.tell([self._points.pop(i) for i in indices], [self._results.pop(i) for i in indices])
        self._told += ready
        self._lock.notify_all()

    def _take(self, study: optuna.Study) -> tuple[int, np.ndarray] | None:
        """The next point for a trial, waiting for other threads' trials if needed; None: sample independently."""
        assert self._aa is not None
        while True:
            if self._free:
                return self._free.popleft()
            if self._ended:
                return None
            if self._ask_more(study):
                continue
            if not self._aa.outstanding:
                self._ended = True
                warnings.warn(
                    f"the AA run has ended ({self._aa.stop()}); further trials are sampled by "
                    f"{type(self._independent).__name__}",
                    stacklevel=4,
                )
                return None
            me = threading.get_ident()
            if not any(thread != me for thread in self._thread_of.values()):
                warnings.warn(
                    f"the AA waits for the results of {self._aa.outstanding} point(s) whose trials are pending in "
                    "this thread; this trial is sampled independently (tell pending trials before asking more, "
                    "or use n_jobs)",
                    stacklevel=4,
                )
                return None
            self._lock.wait()

    # -- Optuna's sampler protocol ---------------------------------------------------------------------
    def sample_relative(
        self, study: optuna.Study, trial: FrozenTrial, search_space: dict[str, BaseDistribution]
    ) -> dict[str, Any]:
        if not search_space and self._space is None:
            return {}
        with self._lock:
            if self._aa is None:
                self._start(study, search_space)
            taken = self._take(study)
            if taken is None:
                return {}
            index, point = taken
            self._trial_index[trial._trial_id] = index
            self._thread_of[index] = threading.get_ident()
        storage = study._storage
        storage.set_trial_system_attr(trial._trial_id, RUN_KEY, self._run_id)
        storage.set_trial_system_attr(trial._trial_id, INDEX_KEY, index)
        storage.set_trial_system_attr(trial._trial_id, POINT_KEY, [float(v) for v in point])
        return {n: v for n, v in self._params(point).items() if n in search_space}

    def sample_independent(
        self, study: optuna.Study, trial: FrozenTrial, param_name: str, param_distribution: BaseDistribution
    ) -> Any:
        if self._warn and self._space is not None and param_name not in self._space:
            # (an AA parameter sampled here, because the AA had no point for the trial, was warned of then)
            why = (
                "it is not a float without step"
                if not _is_aa_float(param_distribution)
                else "it is not in the AA's search space"
            )
            warnings.warn(
                f"trial {trial.number}: parameter {param_name!r} is sampled by "
                f"{type(self._independent).__name__}, not by AllianceSampler: {why}",
                stacklevel=2,
            )
        return self._independent.sample_independent(study, trial, param_name, param_distribution)

    def before_trial(self, study: optuna.Study, trial: FrozenTrial) -> None:
        self._independent.before_trial(study, trial)

    def after_trial(
        self, study: optuna.Study, trial: FrozenTrial, state: TrialState, values: Sequence[float] | None
    ) -> None:
        constraints = None
        if self._constraints_func is not None and state in (TrialState.COMPLETE, TrialState.PRUNED):
            constraints = tuple(float(c) for c in self._constraints_func(trial))
            if any(math.isnan(c) for c in constraints):
                raise ValueError(f"constraints_func returned NaN for trial {trial.number}: {constraints}")
            study._storage.set_trial_system_attr(trial._trial_id, CONSTRAINTS_KEY, constraints)
        self._independent.after_trial(study, trial, state, values)
        with self._lock:
            index = self._trial_index.pop(trial._trial_id, None)
            if index is None:
                return
            self._thread_of.pop(index, None)
            value = values[0] if values and state == TrialState.COMPLETE else None
            self._results[index] = self._evaluation(study, state, value, constraints)
            self._tell_ready()
            self._lock.notify_all()

    def reseed_rng(self) -> None:
        """Reseed the independent sampler only: the AA's stream is what makes its run the same run."""
        self._independent.reseed_rng()

    @property
    def optimizer(self) -> Optimizer | None:
        """The AA driving the study (``None`` before its first trial), for its ``result`` and ``state``."""
        return self._aa
