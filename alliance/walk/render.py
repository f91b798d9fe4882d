"""Seeing an episode: the trajectory on the field (the paper's figure 1), a video, the interactive viewer.

The trajectory plot marks where the torso faces along its path: an arrow of :data:`HEADING_TICK_LENGTH` m at
every :data:`HEADING_TICK_EVERY` s of the episode, along the heading θ at that time (from the trajectory's
``(x, y, θ)`` rows, one per control step), so a gait that sidesteps shows arrows across its path.

Videos render offscreen. MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` once, when ``import mujoco`` runs
(its ``__init__`` imports ``mujoco.rendering.classic.gl_context``, which binds ``GLContext`` then; unset means
GLFW, which needs a display), and :class:`mujoco.Renderer` takes that binding each time one is made. So where
``MUJOCO_GL`` is unset and Linux has no display, :func:`render_video` chooses before its first renderer
(:func:`choose_gl_backend`: EGL, else OSMesa, each tried in a child process), sets ``MUJOCO_GL`` and has MuJoCo
bind it again. A ``MUJOCO_GL`` of the user's own is always kept.

Example:
    >>> import tempfile, os
    >>> task = WalkTask(duration=2.0)
    >>> outcome = task.run(REFERENCE_GAIT)
    >>> path = os.path.join(tempfile.mkdtemp(), "walk.png")
    >>> plot_trajectory(task, outcome, path) == path
    True
"""

from __future__ import annotations

import importlib
import os
import platform
import shutil
import subprocess
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from alliance.errors import ConfigError, RenderError
from alliance.walk.gait import CONTROL_PERIOD, REFERENCE_GAIT
from alliance.walk.task import WalkOutcome, WalkTask

__all__ = [
    "HEADING_TICK_EVERY",
    "HEADING_TICK_LENGTH",
    "OFFSCREEN_BACKENDS",
    "HeadingTicks",
    "choose_gl_backend",
    "draw_field",
    "draw_heading_ticks",
    "heading_ticks",
    "plot_trajectory",
    "render_video",
    "view",
]

#: Time between two heading ticks of a trajectory plot, s.
HEADING_TICK_EVERY = 1.0
#: Length of a heading tick on the field, m (about 16 pixels on the 20 m wide plot).
HEADING_TICK_LENGTH = 0.5
#: The offscreen backends tried, in order, where MUJOCO_GL is unset and there is no display: EGL (a GPU's, or
#: Mesa's software one, in libegl1), then OSMesa (software, libosmesa6).
OFFSCREEN_BACKENDS = ("egl", "osmesa")

_GL_HELP = (
    "set MUJOCO_GL=egl (needs libegl1: a GPU's, or Mesa's in software) or MUJOCO_GL=osmesa (software, needs "
    "libosmesa6: apt-get install libosmesa6) and try again"
)


def draw_field(ax: Any, task: WalkTask) -> None:
    """Draw the 18 m × 12 m field on a matplotlib ``ax``: its lines, the corners A, B and C, the task's target
    (a star, labelled "target") and the straight line from its start to it; x from −10 to 10 m, y from −7 to 7."""
    import matplotlib.pyplot as plt

    ax.add_patch(plt.Rectangle((-9, -6), 18, 12, fill=True, facecolor="#e8f3e8", edgecolor="#2b6a2b", lw=1.5))
    ax.plot([0, 0], [-6, 6], color="#2b6a2b", lw=0.8)
    ax.add_patch(plt.Circle((0, 0), 1.8, fill=False, edgecolor="#2b6a2b", lw=0.8))
    for label, (x, y) in (("A", (-9, -6)), ("B", (9, 6)), ("C", (9, -6))):
        ax.plot(x, y, "ko", ms=5)
        ax.annotate(
            label,
            (x, y),
            textcoords="offset points",
            xytext=(-14 if x < 0 else 6, -14 if y < 0 else 6),
            fontsize=13,
            fontweight="bold",
        )
    ax.plot(*task.target, marker="*", color="#d4a017", ms=14, ls="", label="target")
    ax.plot([task.start[0], task.target[0]], [task.start[1], task.target[1]], ls=":", color="gray", lw=1)
    ax.set_xlim(-10, 10)
    ax.set_ylim(-7, 7)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")


@dataclass(frozen=True)
class HeadingTicks:
    """Where the torso faced along an episode's path, at regular times: what :func:`draw_heading_ticks` draws.

    Attributes:
        times: The simulated time of each tick, s, shape ``(n,)``.
        positions: The torso's ``(x, y)`` on the ground then, m, shape ``(n, 2)``; each tick starts there.
        directions: The unit vector ``(cos θ, sin θ)`` of its heading θ then, shape ``(n, 2)``; each tick points
            that way.
        length: The length of each tick on the field, m.
    """

    times: np.ndarray
    positions: np.ndarray
    directions: np.ndarray
    length: float


def heading_ticks(
    trajectory: np.ndarray, *, every: float = HEADING_TICK_EVERY, length: float = HEADING_TICK_LENGTH
) -> HeadingTicks:
    """The heading ticks of a trajectory: one at the start and one every ``every`` seconds while it lasts.

    Args:
        trajectory: Torso ``(x, y, heading)`` rows, one at the start of every control step and one at the end
            (:attr:`WalkOutcome.trajectory <alliance.walk.WalkOutcome.trajectory>`), m and rad.
        every: Time between ticks, s (positive; rounded to whole control steps).
        length: The ticks' length on the field, m (positive).

    Returns:
        The ticks.

    Raises:
        ConfigError: If ``every`` or ``length`` is not a positive number, or ``trajectory`` has not 3 columns.

    Example:
        >>> ticks = heading_ticks(WalkTask(duration=2.0).run(REFERENCE_GAIT).trajectory)
        >>> ticks.times.tolist(), ticks.positions[0].tolist(), ticks.directions[0].tolist()
        ([0.0, 1.0, 2.0], [-9.0, -6.0], [1.0, 0.0])
    """
    path = np.asarray(trajectory, dtype=float)
    if path.ndim != 2 or path.shape[1] != 3:
        raise ConfigError(f"a trajectory has rows (x, y, heading), got an array of shape {path.shape}")
    for name, value in (("every", every), ("length", length)):
        if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
            raise ConfigError(f"heading ticks: {name} must be a positive number, got {value!r}")
    stride = max(1, round(every / CONTROL_PERIOD))
    rows = np.arange(0, len(path), stride)
    return HeadingTicks(
        times=np.round(rows * CONTROL_PERIOD, 10),
        positions=path[rows, :2].copy(),
        directions=np.column_stack([np.cos(path[rows, 2]), np.sin(path[rows, 2])]),
        length=float(length),
    )


def draw_heading_ticks(
    ax: Any,
    trajectory: np.ndarray,
    *,
    color: str = "#1a1a1a",
    label: str | None = "heading, every second",
    every: float = HEADING_TICK_EVERY,
    length: float = HEADING_TICK_LENGTH,
) -> HeadingTicks:
    """Draw arrows on a matplotlib ``ax`` where the torso faced along its path (:func:`heading_ticks`).

    Args:
        ax: The axes, in metres (:func:`draw_field`'s).
        trajectory: Torso ``(x, y, heading)`` rows, one per control step and one at the end.
        color: The arrows' colour.
        label: Their legend entry; ``None`` for none.
        every: Time between arrows, s.
        length: Their length on the field, m.

    Returns:
        The ticks drawn.
    """
    ticks = heading_ticks(trajectory, every=every, length=length)
    tips = ticks.directions * ticks.length
    ax.quiver(
        ticks.positions[:, 0],
        ticks.positions[:, 1],
        tips[:, 0],
        tips[:, 1],
        angles="xy",
        scale_units="xy",
        scale=1.0,
        color=color,
        width=0.004,
        headwidth=4.0,
        headlength=4.5,
        headaxislength=4.0,
        zorder=1.9,  # under the path's line: arrows along a forward path would hide it
    )
    if label:
        # a quiver's own legend entry is a filled box; an arrow says what the marks are
        ax.plot([], [], ls="", marker=r"$\rightarrow$", ms=11, color=color, label=label)
    return ticks


def plot_trajectory(
    task: WalkTask,
    outcome: WalkOutcome,
    path: str | os.PathLike,
    *,
    title: str | None = None,
    others: Sequence[tuple[str, WalkOutcome]] = (),
    label: str = "torso",
    color: str = "#c0392b",
    other_colors: Sequence[str] | None = None,
) -> str:
    """Draw the torso's path on the 18 m × 12 m field with A, B and C marked, like the paper's figure 1, with an
    arrow every second where the torso faced (:func:`draw_heading_ticks`).

    Args:
        task: The task that produced the outcome (its start and target are drawn).
        outcome: The episode to draw.
        path: Image file to write (any format matplotlib knows: .png, .pdf, .svg).
        title: Optional title; by default the speed, distance, energy and fall.
        others: More ``(label, outcome)`` paths to draw on the same field.
        label: The legend's label of ``outcome``'s path.
        color: Its colour (drawn thick).
        other_colors: The colours of ``others``' paths, in order; by default matplotlib's cycle.

    Returns:
        The path written, as a string.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.2, 5.2))
    draw_field(ax, task)
    for k, (other_label, other) in enumerate(others):
        style: dict[str, Any] = {"color": other_colors[k]} if other_colors is not None else {}
        ax.plot(other.trajectory[:, 0], other.trajectory[:, 1], lw=1.2, alpha=0.8, label=other_label, **style)
    traj = outcome.trajectory
    ax.plot(traj[:, 0], traj[:, 1], color=color, lw=2.0, label=label)
    draw_heading_ticks(ax, traj)
    if outcome.fell:
        ax.plot(traj[-1, 0], traj[-1, 1], "x", color=color, ms=10, mew=2, label=f"fell at {outcome.fall_time:g} s")
    ax.set_ylabel("y (m)")
    if title is None:
        title = f"{outcome.speed:.2f} m/s, {outcome.distance:.2f} m left, {outcome.energy:.0f} J" + (
            f", fell at {outcome.fall_time:g} s" if outcome.fell else ""
        )
    ax.set_title(title)
    ax.legend(loc="center right", fontsize=8)
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=110)
    plt.close(fig)
    return os.fspath(path)


#: What a child process runs to learn whether a backend renders here: one small frame.
_PROBE = (
    "import mujoco\n"
    "renderer = mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), height=16, width=16)\n"
    "renderer.render()\n"
    "renderer.close()\n"
)


def choose_gl_backend(
    environ: Mapping[str, str],
    system: str,
    probe: Callable[[str], str | None],
) -> str | None:
    """The ``MUJOCO_GL`` that offscreen rendering should set here, or ``None`` to leave MuJoCo's own choice.

    ``None`` where the user set ``MUJOCO_GL`` (theirs always wins), off Linux (macOS's CGL and Windows' WGL need
    no display), or where Linux has a display (``DISPLAY`` or ``WAYLAND_DISPLAY``: MuJoCo's GLFW default works);
    otherwise the first of :data:`OFFSCREEN_BACKENDS` (EGL, then OSMesa) that ``probe`` finds working.

    Args:
        environ: The environment (``os.environ``).
        system: The operating system, as :func:`platform.system` names it (``"Linux"``, ...).
        probe: Backend name -> ``None`` where it renders, else one line on why not.

    Returns:
        The backend to set, or ``None``.

    Raises:
        RenderError: Where none of the offscreen backends works (the message says what to install).

    Example:
        >>> choose_gl_backend({"DISPLAY": ":0"}, "Linux", lambda backend: None) is None
        True
        >>> choose_gl_backend({}, "Linux", lambda backend: None if backend == "osmesa" else "no libEGL")
        'osmesa'
    """
    if environ.get("MUJOCO_GL", "").strip() or system != "Linux":
        return None
    if environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"):
        return None
    why = []
    for backend in OFFSCREEN_BACKENDS:
        failure = probe(backend)
        if failure is None:
            return backend
        why.append(f"{backend}: {failure}")
    raise RenderError(
        f"rendering without a display needs EGL or OSMesa, and neither works here ({'; '.join(why)}): "
        "install libegl1 (apt-get install libegl1) or libosmesa6 (apt-get install libosmesa6), "
        "or set MUJOCO_GL to a backend that works"
    )


def _probe(backend: str) -> str | None:
    """Whether MuJoCo renders with ``MUJOCO_GL=backend``, tried in a child process: a backend that fails
    leaves PyOpenGL bound to its platform for good, and a broken driver may crash the process that tries."""
    env = {**os.environ, "MUJOCO_GL": backend}
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120, check=False
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"the test render did not finish ({exc})"
    if done.returncode == 0:
        return None
    lines = [line.strip() for line in done.stderr.splitlines() if line.strip()]
    last = lines[-1] if lines else f"exit status {done.returncode}"
    return last if len(last) <= 160 else last[:157] + "..."


def _use_offscreen_gl() -> None:
    """Choose the offscreen backend where there is no display and the user chose none, and have MuJoCo bind it
    (it read ``MUJOCO_GL`` when it was imported: see the module's docstring)."""
    backend = choose_gl_backend(os.environ, platform.system(), _probe)
    if backend is None:
        return
    import mujoco

    # mujoco.Renderer takes its GLContext from the module it imported gl_context as, when one is made
    gl_context = getattr(sys.modules.get(mujoco.Renderer.__module__), "gl_context", None)
    if gl_context is None:
        raise RenderError(
            f"this MuJoCo ({mujoco.__version__}) has no gl_context module beside its Renderer to bind "
            f"MUJOCO_GL={backend} to; set MUJOCO_GL={backend} before starting Python"
        )
    os.environ["MUJOCO_GL"] = backend
    importlib.reload(gl_context)  # it reads MUJOCO_GL again and binds that backend's GLContext


def _renderer(model, width: int, height: int):
    import mujoco

    _use_offscreen_gl()
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # no OpenGL context of any kind
        backend = os.environ.get("MUJOCO_GL", "(unset: glfw, which needs a display)")
        raise RenderError(f"offscreen rendering is not available (MUJOCO_GL={backend}: {exc}); {_GL_HELP}") from exc


def render_video(
    task: WalkTask,
    params: Any = REFERENCE_GAIT,
    path: str | os.PathLike = "walk.mp4",
    *,
    fps: int = 25,
    width: int = 640,
    height: int = 360,
) -> WalkOutcome:
    """Render an episode offscreen with MuJoCo's renderer, following the robot, into an MP4 or GIF file.

    MP4 frames are piped to the ``ffmpeg`` program on PATH, else to the one ``imageio-ffmpeg`` ships; a path
    ending in ``.gif`` is written with Pillow instead (no ffmpeg needed). Without a display, and without a
    ``MUJOCO_GL`` of the user's, it picks EGL or OSMesa itself (:func:`choose_gl_backend`).

    Args:
        task: The scenario.
        params: The 9 gait parameters.
        path: The .mp4 (or .gif) file to write.
        fps: Frames per second of simulated time (a divisor of 50).
        width: Frame width, pixels.
        height: Frame height, pixels.

    Returns:
        The episode's outcome (the same as :meth:`WalkTask.run` gives).

    Raises:
        RenderError: Without a working OpenGL backend (the message says what to install) or without ffmpeg.
    """
    if fps <= 0 or 50 % fps:
        raise ConfigError(f"fps must divide the 50 Hz control rate (1, 2, 5, 10, 25 or 50), got {fps}")
    if os.fspath(path).lower().endswith(".gif"):
        return _render_gif(task, params, path, fps=min(fps, 10), width=width, height=height)
    ffmpeg = _ffmpeg()
    renderer = _renderer(task.model, width, height)
    every = 50 // fps
    tick = [0]
    proc = subprocess.Popen(
        [
            ffmpeg,
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{width}x{height}",
            "-r",
            str(fps),
            "-i",
            "-",
            "-pix_fmt",
            "yuv420p",
            "-vcodec",
            "libx264",
            os.fspath(path),
        ],
        stdin=subprocess.PIPE,
    )
    frames = proc.stdin
    if frames is None:  # cannot be: the pipe was asked for
        raise RenderError("ffmpeg was started without a pipe to take the frames")

    def frame(model, data):
        if tick[0] % every == 0:
            renderer.update_scene(data, camera="track")
            frames.write(np.ascontiguousarray(renderer.render()).tobytes())
        tick[0] += 1

    try:
        outcome = task.run(params, on_step=frame)
    finally:
        frames.close()
        code = proc.wait()
        renderer.close()
    if code != 0:
        raise RenderError(f"ffmpeg failed with exit status {code} writing {os.fspath(path)}")
    return outcome


def _render_gif(task: WalkTask, params: Any, path, *, fps: int, width: int, height: int) -> WalkOutcome:
    from PIL import Image

    renderer = _renderer(task.model, width, height)
    every = 50 // fps
    frames = []
    tick = [0]

    def frame(model, data):
        if tick[0] % every == 0:
            renderer.update_scene(data, camera="track")
            frames.append(Image.fromarray(renderer.render().copy()).quantize(colors=128))
        tick[0] += 1

    try:
        outcome = task.run(params, on_step=frame)
    finally:
        renderer.close()
    frames[0].save(os.fspath(path), save_all=True, append_images=frames[1:], duration=1000 // fps, loop=0)
    return outcome


def _ffmpeg() -> str:
    """The ffmpeg program: the one on PATH (the user's own build, with whatever codecs they chose), else the
    one imageio-ffmpeg ships (a dependency, so that MP4 works from a plain pip install)."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as exc:  # not installed, or installed without a binary for this machine
        raise RenderError(
            f"writing MP4 needs ffmpeg, and there is none on PATH nor from imageio-ffmpeg ({exc}): "
            "pip install imageio-ffmpeg (a dependency of this package) or apt-get install ffmpeg, "
            "or ask for a .gif file instead"
        ) from None


def view(task: WalkTask, params: Any = REFERENCE_GAIT) -> WalkOutcome:
    """Run an episode in MuJoCo's interactive viewer, in real time (needs a display).

    Args:
        task: The scenario.
        params: The 9 gait parameters.

    Returns:
        The episode's outcome.

    Raises:
        RenderError: Where no display or OpenGL is available.
    """
    import time

    try:
        import mujoco.viewer
    except Exception as exc:
        raise RenderError(f"MuJoCo's viewer cannot be loaded: {exc}") from exc
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and os.name != "nt":
        raise RenderError("the interactive viewer needs a display (DISPLAY is not set); use --video or --plot")
    _check_display()
    try:
        handle = mujoco.viewer.launch_passive(task.model, _viewer_data(task))
    except Exception as exc:
        raise RenderError(f"MuJoCo's viewer could not open a window: {exc}") from exc
    start = time.perf_counter()

    def show(model, data):
        _copy_state(model, data, handle)
        handle.sync()
        wait = data.time - (time.perf_counter() - start)
        if wait > 0:
            time.sleep(wait)

    try:
        return task.run(params, on_step=show)
    finally:
        handle.close()


def _check_display() -> None:
    """Raise :class:`RenderError` unless GLFW can open the display, before MuJoCo's viewer tries.

    MuJoCo's viewer, on a display that does not answer, prints GLFW's warnings, writes ``MUJOCO_LOG.TXT``
    into the current folder and ends the process; GLFW's own ``init`` fails quietly, with a reason.
    """
    try:
        import glfw
    except Exception as exc:
        raise RenderError(f"MuJoCo's viewer needs GLFW, which cannot be loaded: {exc}") from exc
    reasons: list[str] = []

    def heard(code: int, text: Any) -> None:  # GLFW hands its message over as bytes
        reasons.append(text.decode(errors="replace") if isinstance(text, bytes) else str(text or code))

    previous = getattr(glfw, "ERROR_REPORTING", None)
    try:
        glfw.ERROR_REPORTING = "ignore"
        glfw.set_error_callback(heard)
        ok = glfw.init()
    except Exception as exc:
        ok, reasons = False, [str(exc)]
    finally:
        try:
            glfw.set_error_callback(None)  # type: ignore[arg-type]  # None removes the callback
        except Exception:
            pass
        if previous is not None:
            glfw.ERROR_REPORTING = previous
    if not ok:
        where = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or "the display"
        raise RenderError(
            f"the interactive viewer cannot open {where} ({'; '.join(reasons) or 'GLFW did not start'}); "
            "use --video or --plot"
        )


_VIEW: dict[str, Any] = {}  # "data": the viewer's MjData, which each step's state is copied into


def _viewer_data(task: WalkTask):
    import mujoco

    data = mujoco.MjData(task.model)
    task.initial_state(task.model, data)
    _VIEW["data"] = data
    return data


def _copy_state(model, data, handle) -> None:
    import mujoco

    shown = _VIEW["data"]
    with handle.lock():
        shown.qpos[:] = data.qpos
        shown.time = data.time
        mujoco.mj_forward(model, shown)
