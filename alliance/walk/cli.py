"""``alliance walk``: evaluate one gait parameter set on the walking task, and see it.

Examples::

    alliance walk --preset reference
    alliance walk --preset robust --plot robust.png
    alliance walk --preset balanced                  # with the balance reflex, at the preset's gain
    alliance walk --params 0.47 14 13.5 9 17 5 17 0 0.09 --plot walk.png
    alliance walk --params-file best.json --target 9 -6 --duration 10 --json
    MUJOCO_GL=egl alliance walk --preset reference --video walk.mp4
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import stat
import tempfile
from pathlib import Path
from typing import Any

from alliance.errors import ConfigError, OutputError
from alliance.walk.gait import (
    BALANCED_GAIN,
    BALANCED_GAIT,
    GAIT_PARAMETERS,
    PARAMETER_NAMES,
    REFERENCE_GAIT,
    ROBUST_GAIT,
    SIDESTEP_BALANCE,
    SIDESTEP_GAIT,
    SIDESTEP_SIDE_BALANCE,
    STEPPING_BALANCE,
    STEPPING_SIDE_BALANCE,
    STEPPING_SIDE_STEP,
    check_params,
)
from alliance.walk.robot import DEFAULT_TIMESTEP
from alliance.walk.task import PROBLEM_VERSION, REFLEX_GAINS, REFLEXES, WalkTask

__all__ = [
    "PRESETS",
    "PRESET_BALANCE",
    "PRESET_SIDE_BALANCE",
    "PRESET_SIDE_STEP",
    "add_parser",
    "add_reflex_arguments",
    "given_gains",
    "reflex_flag",
    "reflex_words",
    "check_output_file",
    "gait_gains",
    "gait_from",
    "load_params_file",
    "read_gait_file",
    "one_line_errors",
    "run",
    "way_in_words",
]

#: Named parameter sets for ``--preset``: the hand-tuned reference gait, the robust search's gait, the robust gait for
#: the controller with the balance reflex, the gait found for the controller with the balance and sideways reflexes,
#: and that gait with all three reflexes (docs/robustness.md).
PRESETS: dict[str, tuple[float, ...]] = {
    "reference": REFERENCE_GAIT,
    "robust": ROBUST_GAIT,
    "balanced": BALANCED_GAIT,
    "sidestep": SIDESTEP_GAIT,
    "stepping": SIDESTEP_GAIT,
}
#: The balance reflex's gain of the presets that walk with it (the others: 0, none).
PRESET_BALANCE: dict[str, float] = {"balanced": BALANCED_GAIN, "sidestep": SIDESTEP_BALANCE, "stepping": STEPPING_BALANCE}
#: The sideways reflex's gain of the presets that walk with it (the others: 0, none).
PRESET_SIDE_BALANCE: dict[str, float] = {"sidestep": SIDESTEP_SIDE_BALANCE, "stepping": STEPPING_SIDE_BALANCE}
#: The stepping reflex's gain of the presets that walk with it (the others: 0, none).
PRESET_SIDE_STEP: dict[str, float] = {"stepping": STEPPING_SIDE_STEP}
_PRESET_GAINS = {"balance": PRESET_BALANCE, "side_balance": PRESET_SIDE_BALANCE, "side_step": PRESET_SIDE_STEP}
assert tuple(_PRESET_GAINS) == REFLEXES


#: What argparse should read as a negative number, not an option: -1, -0.5, -1e3, -inf, -nan.
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)
#: File types ``--plot`` writes (Matplotlib's), and ``--video``.
PLOT_TYPES = (".png", ".pdf", ".svg", ".svgz", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff", ".webp")
VIDEO_TYPES = (".mp4", ".gif")


def one_line_errors(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Make a subcommand's parser report a bad argument in one line, and take ``-inf`` or ``-1e3`` as values.

    argparse prints its usage block before an error, and reads an argument such as ``-inf`` as an
    option (its own test of a negative number knows only ``-1`` and ``-.5``); both are changed through
    the hooks argparse has for them (``error`` and ``_negative_number_matcher``), and arguments it does not
    know are reported by the subcommand itself, in one line, rather than by the main parser.

    Args:
        parser: The subcommand's parser.

    Returns:
        The same parser.
    """
    parser._negative_number_matcher = _NEGATIVE_NUMBER  # argparse's own hook for negative numbers

    def error(message: str) -> None:
        parser.exit(2, f"{parser.prog}: error: {message} (see {parser.prog} --help)\n")

    parser.error = error  # type: ignore[method-assign]
    known = parser.parse_known_args

    def parse_known_args(args: Any = None, namespace: Any = None) -> Any:
        # The main parser would report what is left with its own usage block; say it here, in one line.
        namespace, extras = known(args, namespace)
        if extras:
            error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace, extras

    parser.parse_known_args = parse_known_args  # type: ignore[method-assign]
    return parser


def check_output_file(path: Any, what: str, types: tuple[str, ...] | None = None) -> Path:
    """Check, before any work, that a file can be written at ``path``; touching nothing.

    Args:
        path: Where the file goes.
        what: What it is, for the message (``"--plot"``).
        types: The extensions that can be written (lower case, with the dot); None for any.

    Returns:
        The path.

    Raises:
        ConfigError: If the extension is not one of ``types``, the path is a folder or not a regular file,
            its folder does not exist or is not writable, the name is too long, or the file is read-only.
    """
    text = os.fspath(path)
    if not str(text).strip():
        raise ConfigError(f"{what}: the file name is empty")
    out = Path(text)
    folder = out.parent
    try:
        name_max = int(os.pathconf(folder if folder.is_dir() else ".", "PC_NAME_MAX"))
    except (OSError, ValueError):
        name_max = 255
    if len(os.fsencode(out.name)) > name_max:
        raise ConfigError(f"{what} {text[:40]}...: the file name is too long (longer than {name_max} bytes)")
    try:
        if out.is_dir():
            raise ConfigError(f"{what} {text} is a folder; give a file name, e.g. {out / ('out' + (types or ('.json',))[0])}")
        if types is not None and out.suffix.lower() not in types:
            raise ConfigError(f"{what} {text}: cannot write {out.suffix or 'a file without an extension'}; "
                              f"expected one of {', '.join(types)}")
        if not folder.is_dir():
            raise ConfigError(f"{what} {text}: folder {folder} does not exist; create it first")
        if out.exists():
            if not out.is_file():
                raise ConfigError(f"{what} {text} exists and is not a regular file (a FIFO or a device?)")
            if not os.access(out, os.W_OK):
                raise ConfigError(f"{what} {text}: cannot write there (the file exists and is read-only)")
        elif not os.access(folder, os.W_OK | os.X_OK):
            raise ConfigError(f"{what} {text}: cannot write there (folder {folder} is not writable)")
        else:  # try it: permissions do not tell of a read-only mount, or of /proc for root
            fd, probe = tempfile.mkstemp(prefix=".alliance-probe-", dir=folder)
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"{what} {text[:80]}: cannot write there ({exc.strerror or exc})") from exc
    return out


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Declare the ``walk`` subcommand and its options."""
    table = ", ".join(f"{p.name} [{p.low:g}, {p.high:g}]{(' ' + p.unit) if p.unit else ''}" for p in GAIT_PARAMETERS)
    parser = subparsers.add_parser(
        "walk",
        help="evaluate a gait parameter set on the walking task (distance, speed, energy, fall)",
        description=f"Simulate one episode of the walking task ({PROBLEM_VERSION}). Parameters, in order: {table}.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__.split("Examples::", 1)[1],
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--preset", choices=sorted(PRESETS), help="a named parameter set (default: reference; balanced walks with the balance reflex at its gain, 0.2, sidestep with the balance and sideways reflexes at 0.2 and 0.2, and stepping, the same gait, with all three at 0.2, 0.4 and 0.4)")
    source.add_argument("--params", nargs=9, type=float, metavar="V", help="the 9 gait parameters, in order")
    source.add_argument(
        "--params-file",
        metavar="FILE.json",
        help='JSON: a list of 9 numbers, or an object whose "params" is such a list or a name -> value mapping',
    )
    scenario = parser.add_argument_group("scenario (defaults: the paper's)")
    scenario.add_argument("--start", nargs=2, type=float, metavar=("X", "Y"), default=(-9.0, -6.0),
                          help="start position, m (default: A = -9 -6)")
    scenario.add_argument("--heading", type=float, default=0.0, metavar="DEG",
                          help="initial heading, degrees, 0 along +x (default: 0, facing C)")
    scenario.add_argument("--target", nargs=2, type=float, metavar=("X", "Y"), default=(9.0, 6.0),
                          help="target position, m (default: B = 9 6)")
    scenario.add_argument("--duration", type=float, default=20.0, metavar="S", help="episode length, s (default: 20)")
    scenario.add_argument("--timestep", type=float, default=DEFAULT_TIMESTEP, metavar="S",
                          help=f"physics step, s (default: {DEFAULT_TIMESTEP})")
    add_reflex_arguments(scenario)
    out = parser.add_argument_group("output")
    out.add_argument("--json", action="store_true", help="print the outcome as JSON (without the trajectory)")
    out.add_argument("--plot", metavar="FILE.png", help="draw the trajectory on the field (the paper's figure 1)")
    out.add_argument("--video", metavar="FILE.mp4",
                     help="render the episode offscreen to .mp4 (needs ffmpeg) or .gif (needs MUJOCO_GL=egl/osmesa)")
    out.add_argument("--view", action="store_true", help="watch the episode in MuJoCo's interactive viewer")
    parser.set_defaults(handler=run)
    return one_line_errors(parser)


def _read_json(path: str) -> Any:
    """The content of a JSON parameters file."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):  # a FIFO would block the read for ever
            raise ConfigError(f"the parameters file {path} is not a regular file (a FIFO, a device or a folder?)")
        with open(path, encoding="utf-8") as handle:
            content = json.load(handle)
    except OSError as exc:
        raise ConfigError(f"cannot read the parameters file {path}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"the parameters file {path} is not UTF-8 text (byte {exc.start}); expected JSON") from exc
    except RecursionError:
        raise ConfigError(f"the parameters file {path} is JSON nested too deeply; expected a list of 9 numbers") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"the parameters file {path} is not valid JSON: {exc}") from exc
    return content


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


def _params_of(content: Any, path: str) -> list[float]:
    params = content.get("params") if isinstance(content, dict) else content
    if isinstance(params, dict):
        missing = [n for n in PARAMETER_NAMES if n not in params]
        extra = sorted(set(params) - set(PARAMETER_NAMES))
        if missing or extra:
            raise ConfigError(
                f"{path}: the parameter mapping must have exactly the names {list(PARAMETER_NAMES)}; "
                f"missing {missing}, unknown {extra}"
            )
        params = [params[n] for n in PARAMETER_NAMES]
    if not isinstance(params, list) or len(params) != len(PARAMETER_NAMES):
        raise ConfigError(
            f"{path}: expected a list of 9 numbers or an object with \"params\" (a list or a name -> value mapping)"
        )
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in params):
        raise ConfigError(f"{path}: the parameters must be numbers (not booleans or strings), got {params!r}")
    return [float(v) for v in params]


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


def reflex_flag(key: str) -> str:
    """The command-line flag of a reflex gain of :data:`~alliance.walk.task.REFLEX_GAINS`.

    Example:
        >>> reflex_flag("side_step")
        '--side-step'
    """
    return "--" + key.replace("_", "-")


def add_reflex_arguments(group: Any, default: float | None = None, default_help: str | None = None) -> None:
    """Add an option per reflex gain of :data:`~alliance.walk.task.REFLEX_GAINS` (``--balance``, ``--side-balance``,
    ``--side-step``).

    Args:
        group: The parser or argument group.
        default: Each option's default; ``None`` (not given) lets :func:`gait_gains` take the gait's own.
        default_help: What the help says of the default, with ``{key}`` for the gain's name in gait files;
            ``None``: the parameters file's or the preset's, else 0.
    """
    if default_help is None:
        default_help = 'default: the parameters file\'s "{key}" or the preset\'s, else 0: none'
    for key, reflex in REFLEX_GAINS.items():
        group.add_argument(reflex_flag(key), type=float, default=default, metavar="K",
                           help=f"gain of the walking controller's {reflex.name}, {reflex.unit}, in [0, "
                                f"{reflex.most:g}] (beyond the paper; {default_help.format(key=key)})")


def given_gains(args: argparse.Namespace) -> dict[str, float | None]:
    """The reflex gains on the command line (the options of :func:`add_reflex_arguments`), ``None`` where not given."""
    return {key: getattr(args, key) for key in REFLEXES}


def reflex_words(gains: Any) -> list[str]:
    """A phrase per nonzero reflex gain, for a summary line: ``["balance reflex 0.2 rad per m/s", ...]``.

    Args:
        gains: A :class:`~alliance.walk.WalkTask`, or a mapping from the keys of :data:`~alliance.walk.task.REFLEX_GAINS` to
            gains.

    Example:
        >>> reflex_words({"balance": 0.2, "side_balance": 0.0, "side_step": 0.4})
        ['balance reflex 0.2 rad per m/s', 'stepping reflex 0.4 rad per m/s']
    """
    get = gains.get if isinstance(gains, dict) else (lambda key, default=0.0: getattr(gains, key))
    return [f"{reflex.name} {get(key, 0.0):g} rad per m/s" for key, reflex in REFLEX_GAINS.items() if get(key, 0.0)]


def gait_gains(
    given: dict[str, float | None], params_file: str | None, preset: str | None = None, content: Any = None
) -> dict[str, float]:
    """The reflex gains for a gait, per key of :data:`~alliance.walk.task.REFLEXES` (``balance``, ``side_balance``,
    ``side_step``): the one given on the command line (``--balance``, ``--side-balance``, ``--side-step``) if not
    ``None``, else the parameters file's (what ``alliance optimize`` writes, and the gait files of docs/data), else
    the preset's (:data:`PRESET_BALANCE`, :data:`PRESET_SIDE_BALANCE`, :data:`PRESET_SIDE_STEP`), else 0 (no
    reflex). The file is read once, and not at all when its ``content`` is given (:func:`read_gait_file`).

    Args:
        given: The gains given on the command line, ``None`` where not given (a missing key: not given).
        params_file: The gait's parameters file, or ``None``.
        preset: The gait's preset, or ``None``.
        content: The parameters file's content, already read (``None``: read it if a gain is needed from it).

    Returns:
        ``{"balance": k, "side_balance": k_s, "side_step": k_p}``, keyword arguments of :class:`~alliance.walk.WalkTask`.

    Raises:
        ConfigError: If a value in the file is not a number.

    Example:
        >>> gait_gains({}, None)
        {'balance': 0.0, 'side_balance': 0.0, 'side_step': 0.0}
        >>> gait_gains({"balance": 0.3}, None, "sidestep")
        {'balance': 0.3, 'side_balance': 0.2, 'side_step': 0.0}
    """
    if content is None and params_file and any(given.get(key) is None for key in _PRESET_GAINS):
        content = _read_json(params_file)
    gains = {}
    for key, presets in _PRESET_GAINS.items():
        value = given.get(key)
        if value is None:
            if preset is not None and not params_file:
                value = presets.get(preset, 0.0)
            elif isinstance(content, dict) and content.get(key) is not None:
                value = content[key]
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ConfigError(f"{params_file}: \"{key}\" must be a number (rad per m/s), got {value!r}")
            else:
                value = 0.0
        gains[key] = float(value)
    return gains


def gait_from(text: str, flag: str = "--start-from") -> tuple[list[float], str]:
    """A gait named on the command line: a preset's name (:data:`PRESETS`) or a JSON parameters file.

    Args:
        text: The preset's name, or the path of a file that :func:`load_params_file` reads.
        flag: How the caller names the argument in the message.

    Returns:
        The 9 parameters, checked against their ranges, and a short word for them: the preset's name, or
        ``p`` and 8 hexadecimal digits of the parameters' digest (for a file, whose name says nothing of
        its content), for run names.

    Raises:
        ConfigError: If ``text`` is neither a preset nor a readable parameters file, or a parameter is
            out of range.
    """
    if text in PRESETS:
        return list(PRESETS[text]), text
    if not os.path.exists(text):
        raise ConfigError(
            f"{flag} {text}: expected a preset ({', '.join(sorted(PRESETS))}) or a JSON parameters file; "
            "no such preset or file"
        )
    params = check_params(load_params_file(text)).tolist()
    digest = hashlib.sha256(json.dumps(params).encode()).hexdigest()[:8]
    return params, f"p{digest}"


def run(args: argparse.Namespace) -> int:
    """Carry out ``alliance walk``; returns the exit status."""
    content = None
    if args.params is not None:
        params, source = list(args.params), "--params"
    elif args.params_file:
        (params, content), source = read_gait_file(args.params_file), args.params_file
    else:
        name = args.preset or "reference"
        params, source = list(PRESETS[name]), f"preset {name}"
    params = check_params(params).tolist()
    if args.plot:
        check_output_file(args.plot, "--plot", PLOT_TYPES)
    if args.video:
        check_output_file(args.video, "--video", VIDEO_TYPES)
    task = WalkTask(
        start=tuple(args.start), heading=args.heading, target=tuple(args.target),
        duration=args.duration, timestep=args.timestep,
        **gait_gains(given_gains(args), None if args.params is not None else args.params_file, args.preset, content),
    )
    if args.video:
        from alliance.walk.render import render_video

        try:
            outcome = render_video(task, params, args.video)
        except OSError as exc:
            raise OutputError(f"cannot write --video {args.video}: {exc.strerror or exc}") from exc
    elif args.view:
        from alliance.walk.render import view

        outcome = view(task, params)
    else:
        outcome = task.run(params)
    if args.json:
        data = outcome.to_dict()
        del data["trajectory"]
        data["params"] = dict(zip(PARAMETER_NAMES, params))
        data["version"] = PROBLEM_VERSION
        data.update((key, getattr(task, key)) for key in REFLEXES)
        data["walk_direction"] = outcome.walk_direction
        print(json.dumps(data, indent=2))
    else:
        values = " ".join(f"{n}={v:g}" for n, v in zip(PARAMETER_NAMES, params))
        fell = f"yes, at {outcome.fall_time:g} s" if outcome.fell else "no"
        print(f"gait ({source}): {values}")
        print(f"scenario: start ({task.start[0]:g}, {task.start[1]:g}) heading {task.heading:g} deg, "
              f"target ({task.target[0]:g}, {task.target[1]:g}), {task.duration:g} s"
              + "".join(f"; {words}" for words in reflex_words(task)))
        print(f"distance to target: {outcome.distance:.3f} m (from {outcome.initial_distance:.3f} m)")
        print(f"speed:              {outcome.speed:.3f} m/s")
        print(f"energy:             {outcome.energy:.1f} J")
        print(f"fell:               {fell}")
        way = outcome.walk_direction
        if way is not None:
            print(f"walked:             {way:+.0f}° to its heading ({way_in_words(way)})")
    if args.plot:
        from alliance.walk.render import plot_trajectory

        try:
            print(f"wrote {plot_trajectory(task, outcome, args.plot)}")
        except OSError as exc:
            raise OutputError(f"cannot write --plot {args.plot}: {exc.strerror or exc}") from exc
    if args.video:
        print(f"wrote {args.video}")
    return 0 if math.isfinite(outcome.distance) else 1
