"""Which gait a command runs: a preset, ``--params`` or a parameters file, with its reflex gains.

``alliance walk`` and ``alliance validate`` take the gait the same way (:func:`add_gait_arguments`,
:func:`chosen_gait`); ``alliance optimize --start-from`` names one by a preset or a file (:func:`gait_from`).
A parameters file is JSON: a list of the 9 parameters, or an object whose ``"params"`` is such a list or a
name -> value mapping (what ``alliance optimize`` writes, with the reflex gains beside it); ``--params``
takes the same list or mapping, or 9 numbers.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import stat
from dataclasses import dataclass
from typing import Any

from alliance.cli.reflexes import given_gains, reflex_flag
from alliance.errors import ConfigError
from alliance.optim._json import loads_bounded
from alliance.walk.gait import PARAMETER_NAMES, check_params
from alliance.walk.physics import PHYSICS_PRESETS
from alliance.walk.presets import GAITS, named_gait
from alliance.walk.task import REFLEX_GAINS

__all__ = [
    "ChosenGait",
    "add_gait_arguments",
    "chosen_gait",
    "gait_from",
    "gait_gains",
    "load_params_file",
    "parse_params",
    "preset_help",
    "read_gait_file",
    "way_in_words",
]


def preset_help() -> str:
    """The named gaits of :data:`alliance.walk.presets.GAITS` in words, each with the reflex gains it walks with,
    for ``--help``.

    Example:
        >>> preset_help().split("; ")[:3]
        ['reference', 'robust', 'balanced (--balance 0.2)']
    """
    words = []
    for name, gait in GAITS.items():
        flags = " ".join(f"{reflex_flag(key)} {gain:g}" for key, gain in gait.gains.items())
        words.append(f"{name} ({flags})" if flags else name)
    return "; ".join(words)


def add_gait_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--preset``, ``--params`` and ``--params-file``, of which a command takes one (default: the reference)."""
    source = parser.add_mutually_exclusive_group()
    source.add_argument(
        "--preset",
        choices=sorted(GAITS),
        help=f"a named gait, with the reflex gains it walks with: {preset_help()} (default: reference)",
    )
    source.add_argument(
        "--params",
        nargs="+",
        metavar="V",
        help="the 9 gait parameters, in order: 9 numbers, one comma-separated list, or JSON (a list "
        "or a name -> value object)",
    )
    source.add_argument(
        "--params-file",
        metavar="FILE.json",
        help='JSON: a list of 9 numbers, or an object whose "params" is such a list or a name -> value '
        "mapping (what alliance optimize writes)",
    )


#: The most characters of a parameters file that are read (one of ours is under 2 KiB).
_MAX_FILE_CHARS = 1 << 24


def _read_json(path: str) -> Any:
    """The content of a JSON parameters file."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):  # a FIFO would block the read for ever
            raise ConfigError(f"the parameters file {path} is not a regular file (a FIFO, a device or a folder?)")
        with open(path, encoding="utf-8") as handle:
            text = handle.read(_MAX_FILE_CHARS + 1)
        if len(text) > _MAX_FILE_CHARS:
            raise ConfigError(
                f"the parameters file {path} is over {_MAX_FILE_CHARS >> 20} MiB; expected a small JSON file"
            )
        content = loads_bounded(text, f"the parameters file {path}")
    except OSError as exc:
        raise ConfigError(f"cannot read the parameters file {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"the parameters file {path} is not UTF-8 text (byte {exc.start}); expected JSON") from exc
    except RecursionError:
        raise ConfigError(
            f"the parameters file {path} is JSON nested too deeply; expected a list of 9 numbers"
        ) from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"the parameters file {path} is not valid JSON: {exc}") from exc
    return content


def _params_of(content: Any, where: str) -> list[float]:
    """The 9 parameters of a parameters file's content or of ``--params``' JSON: a list, or a name -> value mapping.

    Args:
        content: The JSON value: a list, a mapping, or an object whose ``"params"`` is one.
        where: Where it came from, for the messages (the file, ``--params``).

    Raises:
        ConfigError: If it is not 9 numbers, or a mapping with other names than the 9.
    """
    params = content.get("params") if isinstance(content, dict) else content
    if isinstance(params, dict):
        missing = [n for n in PARAMETER_NAMES if n not in params]
        extra = sorted(set(params) - set(PARAMETER_NAMES))
        if missing or extra:
            raise ConfigError(
                f"{where}: the parameter mapping must have exactly the names {list(PARAMETER_NAMES)}; "
                f"missing {missing}, unknown {extra}"
            )
        params = [params[n] for n in PARAMETER_NAMES]
    if not isinstance(params, list) or len(params) != len(PARAMETER_NAMES):
        raise ConfigError(
            f'{where}: expected a list of 9 numbers or an object with "params" (a list or a name -> value mapping)'
        )
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in params):
        raise ConfigError(f"{where}: the parameters must be numbers (not booleans or strings), got {params!r}")
    return [float(v) for v in params]


def load_params_file(path: str) -> list[float]:
    """Read 9 gait parameters from a JSON file.

    Accepts a list of 9 numbers, or an object with a ``"params"`` key holding such a list or a mapping from
    parameter names to values (what ``alliance optimize`` writes).

    Raises:
        ConfigError: If the file cannot be read or has another shape.
    """
    return read_gait_file(path)[0]


def read_gait_file(path: str) -> tuple[list[float], Any]:
    """A JSON parameters file, read once: its 9 gait parameters (as :func:`load_params_file`) and its content,
    for :func:`gait_gains` to take the reflex gains from.

    Raises:
        ConfigError: If the file cannot be read or has another shape.
    """
    content = _read_json(path)
    return _params_of(content, path), content


def parse_params(tokens: list[str]) -> list[float]:
    """The 9 gait parameters of ``--params``: 9 numbers, one comma-separated list, or JSON (a list or a mapping).

    Raises:
        ConfigError: If they are not 9 numbers (or a mapping of the 9 names).

    Example:
        >>> parse_params(["0.47,14,13.5,9,17,5,17,0,0.09"]) == parse_params("0.47 14 13.5 9 17 5 17 0 0.09".split())
        True
    """
    text = " ".join(tokens).strip()
    if text.startswith(("[", "{")):
        try:
            value = loads_bounded(text, "--params")
        except json.JSONDecodeError as exc:
            raise ConfigError(f"--params is not valid JSON ({exc}): {text!r}") from None
        if isinstance(value, dict):
            return _params_of({"params": value}, "--params")
        items = value if isinstance(value, list) else [value]
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in items):
            raise ConfigError(f"--params: the parameters must be numbers (not booleans or strings), got {text!r}")
    else:
        items = [item for item in text.replace(",", " ").split() if item]
    if len(items) != len(PARAMETER_NAMES):
        raise ConfigError(
            f"--params: expected {len(PARAMETER_NAMES)} values ({', '.join(PARAMETER_NAMES)}), "
            f"got {len(items)}: {text!r}"
        )
    try:
        return [float(v) for v in items]
    except (TypeError, ValueError):
        raise ConfigError(f"--params: the parameters must be numbers, got {text!r}") from None


def gait_gains(
    given: dict[str, float | None], params_file: str | None, preset: str | None = None, content: Any = None
) -> dict[str, float]:
    """The reflex gains for a gait, per reflex of :data:`~alliance.walk.task.REFLEX_GAINS` (``balance``,
    ``side_balance``, ``side_step``, ...): the one given on the command line (``--balance``, ...) if not ``None``,
    else the parameters file's (what ``alliance optimize`` writes, and the gait files of docs/research/data), else the named
    gait's (:data:`alliance.walk.presets.GAITS`), else 0 (no reflex). The file is read once, and not at all when its
    ``content`` is given (:func:`read_gait_file`).

    Args:
        given: The gains given on the command line, ``None`` where not given (a missing key: not given).
        params_file: The gait's parameters file, or ``None``.
        preset: The gait's name in :data:`~alliance.walk.presets.GAITS`, or ``None``.
        content: The parameters file's content, already read (``None``: read it if a gain is needed from it).

    Returns:
        Reflex key -> gain, the ``reflexes`` of :class:`~alliance.walk.WalkTask`.

    Raises:
        ConfigError: If a value in the file is not a number.

    Example:
        >>> gait_gains({}, None)
        {'balance': 0.0, 'side_balance': 0.0, 'side_step': 0.0}
        >>> gait_gains({"balance": 0.3}, None, "sidestep")
        {'balance': 0.3, 'side_balance': 0.2, 'side_step': 0.0}
    """
    if content is None and params_file and any(given.get(key) is None for key in REFLEX_GAINS):
        content = _read_json(params_file)
    gains = {}
    for key in REFLEX_GAINS:
        value = given.get(key)
        if value is None:
            if preset is not None and not params_file:
                value = named_gait(preset).gain(key)
            elif isinstance(content, dict) and content.get(key) is not None:
                value = content[key]
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ConfigError(f'{params_file}: "{key}" must be a number (rad per m/s), got {value!r}')
            else:
                value = 0.0
        gains[key] = float(value)
    return gains


@dataclass(frozen=True)
class ChosenGait:
    """The gait a command line names (:func:`chosen_gait`).

    Attributes:
        params: The 9 parameters, checked against their ranges.
        source: Where they came from, in words (``preset reference``, ``--params``, the file's path).
        gains: The reflex gains it walks with (:func:`gait_gains`), the ``reflexes`` of ``WalkTask``.
        physics: The physics preset it runs under: ``--physics`` if given, else the parameters file's
            ``"physics"`` (a gait found under a physics is replayed under it), else ``default``.
    """

    params: list[float]
    source: str
    gains: dict[str, float]
    physics: str = "default"


def chosen_gait(args: argparse.Namespace, content: Any = None) -> ChosenGait:
    """The gait of the options of :func:`add_gait_arguments` and the reflex options, the file read once
    (``content``: the parameters file's, when the caller has read it already with :func:`read_gait_file`).

    Raises:
        ConfigError: On a file that cannot be read or has another shape, or bad ``--params``.
        ProblemError: On a parameter out of its range.
    """
    if args.params is not None:
        params, source = parse_params(args.params), "--params"
    elif args.params_file:
        if content is None:
            content = read_gait_file(args.params_file)[1]
        params, source = _params_of(content, args.params_file), args.params_file
    else:
        name = args.preset or "reference"
        params, source = list(named_gait(name).params), f"preset {name}"
    params = check_params(params).tolist()
    gains = gait_gains(given_gains(args), args.params_file, args.preset, content)
    return ChosenGait(params, source, gains, _physics_of(getattr(args, "physics", None), args.params_file, content))


def _physics_of(given: str | None, params_file: str | None, content: Any) -> str:
    """The physics preset of a gait: ``given`` (``--physics``), else its parameters file's, else ``default``."""
    if given is not None:
        return given
    name = content.get("physics") if isinstance(content, dict) else None
    if name is None:
        return "default"
    if name not in PHYSICS_PRESETS:
        raise ConfigError(f'{params_file}: "physics" must be one of {", ".join(PHYSICS_PRESETS)}, got {name!r}')
    return str(name)


def gait_from(text: str, flag: str = "--start-from") -> tuple[list[float], str]:
    """A gait named on the command line: a named gait (:data:`alliance.walk.presets.GAITS`) or a JSON parameters
    file.

    Args:
        text: The gait's name, or the path of a file that :func:`load_params_file` reads.
        flag: How the caller names the argument in the message.

    Returns:
        The 9 parameters, checked against their ranges, and a short word for them: the preset's name, or
        ``p`` and 8 hexadecimal digits of the parameters' digest (for a file, whose name says nothing of
        its content), for run names.

    Raises:
        ConfigError: If ``text`` is neither a preset nor a readable parameters file, or a parameter is
            out of range.
    """
    if text in GAITS:
        return list(GAITS[text].params), text
    if not os.path.exists(text):
        raise ConfigError(
            f"{flag} {text}: expected a preset ({', '.join(sorted(GAITS))}) or a JSON parameters file; "
            "no such preset or file"
        )
    params = check_params(load_params_file(text)).tolist()
    digest = hashlib.sha256(json.dumps(params).encode()).hexdigest()[:8]
    return params, f"p{digest}"


def way_in_words(degrees: float) -> str:
    """Which way a gait walks relative to its heading (degrees: 0 forwards, 90 to its left), in words.

    Example:
        >>> way_in_words(3.0), way_in_words(87.0), way_in_words(-50.0)
        ('forwards', 'sideways to its left', 'diagonally to its right')
    """
    a = abs(degrees)
    if a <= 30.0:
        return "forwards"
    if a >= 150.0:
        return "backwards"
    side = "left" if degrees > 0 else "right"
    return f"sideways to its {side}" if 60.0 <= a <= 120.0 else f"diagonally to its {side}"
