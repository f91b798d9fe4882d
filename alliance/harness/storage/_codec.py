"""The JSON codec of the records: what a point, an evaluation, settings and a result are stored as.

Everything is stored as JSON text, never pickles, so that any program can read a records file:

- Numbers are Python ``int`` and ``float`` (NumPy scalars and arrays are converted); floats are written at
  ``repr`` precision, so they read back exactly.
- **Non-finite floats** (``inf``, ``-inf``, ``NaN``), which JSON cannot hold, are tagged as
  ``{"$float": "inf"}``, ``{"$float": "-inf"}`` and ``{"$float": "nan"}`` and read back as floats. This is
  the one convention of the package for non-finite values, in settings, records and results alike.
- Objects are written with sorted keys and no spaces (a canonical form: two settings are the same when
  their texts are equal).

A fast path gives the same text as the general encoder for what almost every record holds, a list of
finite Python floats (a point, the resources); the encoder itself tests the common types first and
builds the path of a bad value only when there is one (``benchmarks/recording_overhead.py`` measures
what the fast path saves).

A record is stored as one *row* (:data:`EVALUATION_COLUMNS`), the same tuple in both backends, so that
they decode identically.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from alliance.errors import ConfigError
from alliance.harness.storage._records import Record
from alliance.harness.storage._validate import EVALUATION_STATUSES, check_evaluation_row
from alliance.optim.problem import Evaluation

__all__ = [
    "EVALUATION_COLUMNS",
    "decode",
    "dumps",
    "encode",
    "loads",
    "make_row",
    "row_to_record",
]

#: The columns of one evaluation row, in order (``idx`` is the record's index).
EVALUATION_COLUMNS = "idx, point, objective, resources, status, message, info, seconds, worker, written"


def encode(value: Any, where: str) -> Any:
    """``value`` as plain JSON types, with non-finite floats tagged.

    Args:
        value: Numbers (NumPy's included), strings, booleans, None, and lists, tuples, arrays and
            string-keyed mappings of them.
        where: What the value is, for the error message (``"settings"``, ``"info"``, ...).

    Returns:
        A fresh value built from ``dict``, ``list``, ``str``, ``int``, ``float`` (finite), ``bool`` and None.

    Raises:
        ConfigError: If something in ``value`` is not JSON-compatible; the message says where.
    """
    try:
        return _encode(value)
    except _Unencodable as bad:
        place = where + bad.path
        if bad.key is not None:
            raise ConfigError(f"{place} must have string keys (JSON), got key {bad.key!r}") from None
        raise ConfigError(
            f"{place} must be JSON-compatible (numbers, strings, booleans, None, lists, dicts), "
            f"got {type(bad.value).__name__}: {bad.value!r}"
        ) from None


class _Unencodable(Exception):
    """What :func:`_encode` could not encode, and where (the path is built only when this happens)."""

    def __init__(self, value: Any, key: Any = None) -> None:
        self.value, self.key, self.path = value, key, ""


def _encode(value: Any) -> Any:
    kind = type(value)
    if kind is float:  # the common cases first, by exact type
        return value if math.isfinite(value) else _tag(value)
    if kind is str or kind is int or kind is bool or value is None:
        return value
    if kind is dict or isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                bad = _Unencodable(key, key)
                raise bad
            try:
                out[key] = _encode(item)
            except _Unencodable as bad:
                bad.path = f".{key}{bad.path}"
                raise
        return out
    if kind is list or kind is tuple or isinstance(value, list | tuple | np.ndarray):
        items = value.tolist() if isinstance(value, np.ndarray) else value
        out_list = []
        for index, item in enumerate(items):
            try:
                out_list.append(_encode(item))
            except _Unencodable as bad:
                bad.path = f"[{index}]{bad.path}"
                raise
        return out_list
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        number = float(value)
        return number if math.isfinite(number) else _tag(number)
    if isinstance(value, str):
        return str(value)
    raise _Unencodable(value)


def _tag(number: float) -> dict[str, str]:
    return {"$float": "nan" if math.isnan(number) else ("inf" if number > 0 else "-inf")}


def decode(value: Any) -> Any:
    """The inverse of :func:`encode`: tagged non-finite floats become floats again."""
    if isinstance(value, dict):
        if len(value) == 1 and "$float" in value:
            return float(value["$float"])
        return {k: decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [decode(v) for v in value]
    return value


def dumps(value: Any, where: str, *, indent: int | None = None, sort_keys: bool = True) -> str:
    """``value`` as JSON text (see :func:`encode`): canonical unless a file for people asks otherwise.

    Args:
        value: A JSON-compatible value.
        where: What it is, for the error message.
        indent: Indentation, for a file people read; None for the compact form that is stored.
        sort_keys: False keeps the order of the keys (for a file people read).

    Returns:
        The text.

    Raises:
        ConfigError: If ``value`` is not JSON-compatible.
    """
    return _dumps_encoded(encode(value, where), indent, sort_keys)


def loads(text: str | None) -> Any:
    """The value of JSON text written by :func:`dumps`; None for None (an SQL ``NULL``)."""
    return None if text is None else decode(json.loads(text))


def _dumps_encoded(encoded: Any, indent: int | None = None, sort_keys: bool = True) -> str:
    separators = (",", ": ") if indent is not None else (",", ":")
    return json.dumps(encoded, sort_keys=sort_keys, allow_nan=False, separators=separators, indent=indent)


def floats_json(values: tuple[float, ...], where: str) -> str:
    """A tuple of Python floats as JSON; the all-finite case without the general encoder.

    ``float.__repr__`` is what :mod:`json` writes for a finite float, so both paths give the same text.
    """
    if all(math.isfinite(v) for v in values):
        return "[" + ",".join(map(float.__repr__, values)) + "]"
    return dumps(values, where)


def info_json(info: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """An evaluation's info as JSON text, and the dict that reading it back gives.

    The encoded copy is what reading the text back gives, unless a non-finite float was tagged (then it
    is decoded); so the common case pays for one copy and one ``json.dumps``, not for a round trip.

    Raises:
        ConfigError: If the info is not JSON-compatible.
    """
    encoded = encode(dict(info), "info")
    text = _dumps_encoded(encoded)
    return text, (decode(encoded) if '"$float"' in text else encoded)


def point_json(point: Any) -> tuple[str, tuple[float, ...]]:
    """A point as JSON text, and the tuple of floats that reading it back gives.

    Raises:
        ConfigError: If the point is not a one-dimensional sequence of numbers.
    """
    try:
        array = np.asarray(point, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"a point must be a sequence of numbers, got {point!r}") from exc
    if array.ndim != 1:
        raise ConfigError(f"a point must be one-dimensional, got shape {array.shape}")
    values = tuple(array.tolist())
    return floats_json(values, "point"), values


def canonical_settings(settings: Any) -> str:
    """A run's settings as canonical JSON text.

    Raises:
        ConfigError: If the settings are not a mapping of JSON-compatible values.
    """
    if not isinstance(settings, Mapping):
        raise ConfigError(f"run settings must be a mapping (JSON object), got {type(settings).__name__}")
    return dumps(settings, "settings")


def settings_diff(stored: Any, asked: Any, path: str = "") -> list[str]:
    """Dotted keys at which two decoded settings differ (NaN equals NaN)."""
    if isinstance(stored, dict) and isinstance(asked, dict):
        out: list[str] = []
        for key in sorted(set(stored) | set(asked)):
            sub = f"{path}.{key}" if path else key
            if key not in stored or key not in asked:
                out.append(sub)
            else:
                out.extend(settings_diff(stored[key], asked[key], sub))
        return out
    same = stored == asked or (_is_nan(stored) and _is_nan(asked))
    if isinstance(stored, list) and isinstance(asked, list) and len(stored) == len(asked):
        same = all(not settings_diff(a, b) for a, b in zip(stored, asked))
    return [] if same else [path or "(settings)"]


def _is_nan(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)


def full(value: Any) -> str:
    """A value as JSON text, whole, for messages that must show it in full."""
    return json.dumps(encode(value, "value"), sort_keys=True)


def short(value: Any) -> str:
    """A value as JSON text of at most 60 characters, for messages."""
    text = json.dumps(encode(value, "value"), sort_keys=True)
    return text if len(text) <= 60 else text[:57] + "..."


# --------------------------------------------------------------------------------------------- rows

#: One evaluation row: (index, point, objective, resources, status, message, info, seconds, worker,
#: written), the columns of :data:`EVALUATION_COLUMNS`. The objective is a float or None (NaN).
Row = tuple


def make_row(
    run_name: str, index: int, point: Any, evaluation: Evaluation, worker: str, written: float
) -> tuple[Row, Record]:
    """The row to store, and the record that reading it back will give (built without reading it back).

    Raises:
        ConfigError: If the index is not an integer >= 0, the evaluation is not an
            :class:`~alliance.Evaluation`, the point is malformed or the info is not JSON-compatible.
    """
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or index < 0:
        raise ConfigError(f"an evaluation index must be an integer >= 0, got {index!r}")
    if not isinstance(evaluation, Evaluation):
        raise ConfigError(f"expected an alliance.Evaluation, got {type(evaluation).__name__}")
    point_text, values = point_json(point)
    objective = float(evaluation.objective)
    resources = tuple(float(r) for r in evaluation.resources)
    info_text, info = info_json(evaluation.info)
    status, message, seconds = str(evaluation.status), str(evaluation.message), float(evaluation.seconds)
    if status not in EVALUATION_STATUSES:
        raise ConfigError(f"an evaluation's status must be one of {', '.join(EVALUATION_STATUSES)}, got {status!r}")
    row = (
        int(index),
        point_text,
        None if math.isnan(objective) else objective,  # SQLite stores NaN as NULL anyway; say so explicitly
        floats_json(resources, "resources"),
        status,
        message,
        info_text,
        seconds,
        str(worker),
        float(written),
    )
    stored = Evaluation(objective, resources, status, message, info, seconds)
    return row, Record(run_name, row[0], values, stored, row[8], row[9])


def row_to_record(run_name: str, row: Row, limits: tuple = (None, None, None)) -> Record:
    """The :class:`~alliance.harness.Record` of a stored row, checked field by field.

    Args:
        run_name: The run the row belongs to.
        row: The row (:data:`EVALUATION_COLUMNS`).
        limits: The run's ``(budget, dimension, resources)``, to check the row against
            (:func:`~alliance.harness.storage._validate.run_limits`); None where unknown.

    Raises:
        Damaged: If the row holds what this package never writes (the message names the field).
    """
    index, point, objective, resources, status, message, info, seconds, worker, written = check_evaluation_row(
        row, limits
    )
    evaluation = Evaluation(objective, resources, status, message, info, seconds)
    return Record(run_name, index, point, evaluation, worker, written)


def same_point(a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether two points are equal, value for value (NaN equals NaN)."""
    return len(a) == len(b) and bool(np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True))
