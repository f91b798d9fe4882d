"""A short, readable Alliance Algorithm, for reading and understanding (like pycma's ``purecma``).

Sequential only, default policies (uniform token holder, uniform tribe, mean combination). The real
implementation (:mod:`alliance.optim.alliance`, whose decision rule is :class:`~alliance.optim.alliance.Iteration`,
``decide`` in particular) is checked against it: the same seed must give the same sequence of evaluated
points. Its random draws, in order: ``uniform(box, (n_new, d))`` for the tribes,
then per step ``integers(#eligible alliances)`` and ``integers(#unasked tribes)``.
"""

from __future__ import annotations

import numpy as np

from alliance.optim.problem import Evaluation, Problem, rank_key

__all__ = ["reference_alliance"]


# One function on purpose (about 100 lines): it is the specification the fast implementation is checked against,
# read top to bottom as the algorithm is written, with every random draw in its place; helpers would hide that
# order, which the point-for-point check depends on.
def reference_alliance(
    problem: Problem,
    budget: int,
    seed: int,
    n_tribes: int = 10,
    shrink: float = 0.05,
    replace: str = "weakest",
    elitist: bool = True,
    memory: str = "reset",
) -> list[np.ndarray]:
    """Run the Alliance Algorithm and return every evaluated point, in order.

    ``memory="reset"``: an alliance whose membership changed forgets whom it asked; ``"keep"``: the grown
    alliance keeps the holder's memory and what remains of the other keeps the other's.

    Example:
        >>> p = Problem([(-1, 1)] * 2, lambda x: float(x @ x))
        >>> len(reference_alliance(p, budget=50, seed=0))
        50
    """
    rng = np.random.default_rng(seed)
    lower, upper = problem.lower, problem.upper
    evaluated: list[np.ndarray] = []
    # the best evaluation so far: its rank key ((3,) ranks below every evaluation), point and result
    best_key: tuple[float, ...] = (3,)
    best_x: np.ndarray | None = None
    best_ev: Evaluation | None = None

    def evaluate(x):
        nonlocal best_key, best_x, best_ev
        ev = problem.evaluate(x)
        evaluated.append(np.array(x, dtype=float))
        key = rank_key(ev, problem.resource_limits)
        if key < best_key:
            best_key, best_x, best_ev = key, np.array(x, dtype=float), ev
        return ev

    side = upper - lower
    low, high = lower.copy(), upper.copy()
    iteration = 0
    while len(evaluated) < budget:
        points: list[np.ndarray] = []
        values: dict[frozenset[int], tuple[float, bool]] = {}  # tribe ids -> (strength, feasible)
        if iteration > 0:
            if best_x is None or best_ev is None:  # cannot be: the first iteration evaluated its tribes
                raise RuntimeError("no best point after an iteration of the reference Alliance Algorithm")
            side = side * (1 - shrink)
            low = np.clip(best_x - side / 2, lower, upper - side)
            high = low + side
            if elitist:
                points.append(best_x.copy())
                values[frozenset([0])] = (-best_ev.objective, problem.feasible(best_ev))
        points.extend(rng.uniform(low, high, size=(n_tribes - len(points), problem.dim)))
        tribes = np.array(points)

        def value(members, values=values, tribes=tribes):  # bound now: the closure lives one iteration
            """Strength and feasibility of a member set, evaluated at most once."""
            if members not in values:
                if len(evaluated) >= budget:
                    raise StopIteration
                ev = evaluate(tribes[sorted(members)].mean(axis=0))
                values[members] = (-ev.objective, problem.feasible(ev))
            return values[members]

        alliance_of = [frozenset([t]) for t in range(n_tribes)]
        asked: dict[frozenset[int], set[int]] = {a: set() for a in alliance_of}
        try:
            for t in range(n_tribes):
                value(frozenset([t]))
            for _ in range(50 * n_tribes**2):
                alliances = sorted(set(alliance_of), key=min)
                eligible = [a for a in alliances if len(a) + len(asked[a]) < n_tribes]
                if not eligible:
                    break
                a = eligible[rng.integers(len(eligible))]
                options = [t for t in range(n_tribes) if t not in a and t not in asked[a]]
                x = options[rng.integers(len(options))]
                b = alliance_of[x]

                def convenient(candidate, a=a, b=b):
                    s, ok = value(candidate)
                    return ok and s > value(a)[0] and s > value(b)[0]

                new_groups = None
                if convenient(a | {x}):
                    new_groups = [a | {x}]
                elif replace != "none" and len(a) >= 2:
                    sx = value(frozenset([x]))[0]
                    weaker = sorted((value(frozenset([y]))[0], y) for y in a if value(frozenset([y]))[0] < sx)
                    for _, y in weaker[:1] if replace == "weakest" else weaker:
                        if convenient((a | {x}) - {y}):
                            new_groups = [(a | {x}) - {y}, frozenset([y])]
                            break
                if new_groups is None:
                    asked[a].add(x)
                    continue
                rest = b - {x}
                kept = {new_groups[0]: asked.pop(a), rest: asked.pop(b, set())}
                for group in new_groups + ([rest] if rest else []):
                    asked[group] = set(kept.get(group, ())) if memory == "keep" else set()
                    for t in group:
                        alliance_of[t] = group
                if len(rest) >= 2:
                    value(rest)
        except StopIteration:
            break
        iteration += 1
    return evaluated
