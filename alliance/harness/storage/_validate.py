"""Strict reading of stored rows: a records file is data from outside, so every row is checked as it is read.

A file can pass SQLite's integrity check and still hold what this package never writes (text that is not
UTF-8, JSON that is broken or nested thousands deep, a text objective, a status we do not write, more
resources than the problem has, rows beyond the budget). Each such row raises :class:`Damaged` naming the
field and what was expected; the backend turns it into a :class:`~alliance.errors.StorageError` that
names the file, the run and the row. Nothing read from a damaged row is ever used.
"""

from __future__ import annotations

import json
import math
from typing import Any

from alliance.harness.storage._records import RUN_STATUSES

__all__ = ["Damaged", "check_evaluation_row", "check_run_row", "run_limits"]

#: The statuses an evaluation row may hold (what :class:`~alliance.Evaluation` writes).
EVALUATION_STATUSES = ("ok", "failed")
#: The deepest JSON nesting a stored value may have (settings and info are a few levels deep).
MAX_DEPTH = 64


class Damaged(Exception):
    """A stored value is not what this package writes; the message says which field and what was expected."""


def _json(text: Any, field: str) -> Any:
    if not isinstance(text, str):
        raise Damaged(f"{field} is {_kind(text)}, expected JSON text")
    try:
        value = json.loads(text)
    except RecursionError:
        raise Damaged(f"{field} is JSON nested too deeply (more than {MAX_DEPTH} levels)") from None
    except ValueError as exc:
        raise Damaged(f"{field} is not valid JSON ({exc})") from None
    # Walk the value only where it can matter (str.count is fast): nesting needs that many brackets, and
    # only a tagged float needs decoding, whose key is in the text as written, or escaped (``\u0024float``).
    if text.count("[") + text.count("{") > MAX_DEPTH and _depth(value) > MAX_DEPTH:
        raise Damaged(f"{field} is JSON nested too deeply (more than {MAX_DEPTH} levels)")
    return _decode(value, field) if '"$float"' in text or "\\u" in text else value


def _depth(value: Any) -> int:
    depth, level = 0, [value]
    while level:
        depth += 1
        if depth > MAX_DEPTH:
            return depth
        nxt: list[Any] = []
        for item in level:
            if isinstance(item, dict):
                nxt.extend(item.values())
            elif isinstance(item, list):
                nxt.extend(item)
        level = nxt
    return depth - 1


def _decode(value: Any, field: str) -> Any:
    """Tagged non-finite floats back to floats (like the codec's ``decode``), refusing unknown tags."""
    if isinstance(value, dict):
        if "$float" in value and len(value) == 1:
            tag = value["$float"]
            if tag not in ("inf", "-inf", "nan"):
                raise Damaged(f"{field} holds an unknown float tag {tag!r}, expected inf, -inf or nan")
            return float(tag)
        return {k: _decode(v, field) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v, field) for v in value]
    return value


def _kind(value: Any) -> str:
    if value is None:
        return "NULL"
    if isinstance(value, bytes):
        return "a blob"
    if isinstance(value, str):
        return f"text {value[:30]!r}"
    return f"{type(value).__name__} {value!r}"


def _number(value: Any, field: str, null_ok: bool = False) -> float:
    if value is None and null_ok:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise Damaged(f"{field} is {_kind(value)}, expected a number")
    return float(value)


def _text(value: Any, field: str) -> str:
    if not isinstance(value, str):
        raise Damaged(f"{field} is {_kind(value)}, expected text")
    return value


def _numbers(text: Any, field: str) -> tuple[float, ...]:
    values = _json(text, field)
    if not isinstance(values, list) or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        raise Damaged(f"{field} is {str(text)[:40]!r}, expected a JSON list of numbers")
    return tuple(float(v) for v in values)


def check_run_row(row: tuple) -> tuple[str, dict, str, Any, float, float]:
    """A ``runs`` row ``(name, settings, status, result, created, updated)``, decoded, or :class:`Damaged`."""
    name, settings, status, result, created, updated = row
    name = _text(name, "the name")
    decoded = _json(settings, "the settings")
    if not isinstance(decoded, dict):
        raise Damaged(f"the settings are {str(settings)[:40]!r}, expected a JSON object")
    if status not in RUN_STATUSES:
        raise Damaged(f"the status is {_kind(status)}, expected one of {', '.join(RUN_STATUSES)}")
    return (
        name,
        decoded,
        status,
        None if result is None else _json(result, "the result"),
        _number(created, "the creation time"),
        _number(updated, "the update time"),
    )


def run_limits(settings: dict) -> tuple[int | None, int | None, int | None]:
    """What a run's settings say about its rows: ``(budget, dimension, resources)``, None where unsaid."""
    budget = settings.get("budget")
    budget = budget if isinstance(budget, int) and not isinstance(budget, bool) else None
    problem = settings.get("problem")
    dim = n_resources = None
    if isinstance(problem, dict):
        if isinstance(problem.get("bounds"), list):
            dim = len(problem["bounds"])
        if isinstance(problem.get("resource_limits"), list):
            n_resources = len(problem["resource_limits"])
    return budget, dim, n_resources


def check_evaluation_row(row: tuple, limits: tuple[int | None, int | None, int | None] = (None, None, None)) -> tuple:
    """An ``evaluations`` row (:data:`~alliance.harness.storage._codec.EVALUATION_COLUMNS`), decoded.

    Args:
        row: The row as SQLite returns it.
        limits: The run's ``(budget, dimension, resources)`` (:func:`run_limits`).

    Returns:
        ``(index, point, objective, resources, status, message, info, seconds, worker, written)`` with the
        JSON decoded and every number a float.

    Raises:
        Damaged: If any field is not what this package writes.
    """
    index, point, objective, resources, status, message, info, seconds, worker, written = row
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise Damaged(f"the index is {_kind(index)}, expected an integer >= 0")
    budget, dim, n_resources = limits
    if budget is not None and index >= budget:
        raise Damaged(f"the index {index} is beyond the run's budget of {budget} evaluations")
    values = _numbers(point, "the point")
    if not values or (dim is not None and len(values) != dim):
        raise Damaged(f"the point has {len(values)} values, expected {dim if dim is not None else 'at least 1'}")
    used = _numbers(resources, "the resources")
    if n_resources is not None and len(used) != n_resources:
        raise Damaged(f"the resources have {len(used)} values, expected {n_resources} (one per limit of the problem)")
    if status not in EVALUATION_STATUSES:
        raise Damaged(f"the status is {_kind(status)}, expected one of {', '.join(EVALUATION_STATUSES)}")
    details = _json(info, "the info")
    if not isinstance(details, dict):
        raise Damaged(f"the info is {str(info)[:40]!r}, expected a JSON object")
    return (
        index,
        values,
        _number(objective, "the objective", null_ok=True),
        used,
        status,
        _text(message, "the message"),
        details,
        _number(seconds, "the seconds"),
        _text(worker, "the worker"),
        _number(written, "the write time"),
    )
