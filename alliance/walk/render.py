"""Seeing an episode: the trajectory on the field (the paper's figure 1), a video, the interactive viewer.

Example:
    >>> import tempfile, os
    >>> task = WalkTask(duration=2.0)
    >>> outcome = task.run(REFERENCE_GAIT)
    >>> path = os.path.join(tempfile.mkdtemp(), "walk.png")
    >>> plot_trajectory(task, outcome, path) == path
    True
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Sequence
from typing import Any

import numpy as np

from alliance.errors import ConfigError, RenderError
from alliance.walk.gait import REFERENCE_GAIT
from alliance.walk.task import WalkOutcome, WalkTask

__all__ = ["draw_field", "plot_trajectory", "render_video", "view"]

_GL_HELP = (
    "set MUJOCO_GL=egl (GPU, needs libegl1) or MUJOCO_GL=osmesa (software, needs libosmesa6: "
    "apt-get install libosmesa6) and try again"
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
    """Draw the torso's path on the 18 m × 12 m field with A, B and C marked, like the paper's figure 1.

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


def _renderer(model, width: int, height: int):
    import mujoco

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

    MP4 frames are piped to the ``ffmpeg`` program (or the one of ``imageio-ffmpeg`` if installed); a path
    ending in ``.gif`` is written with Pillow instead (no ffmpeg needed).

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
        RenderError: Without an OpenGL backend (set ``MUJOCO_GL=egl`` or ``osmesa``) or without ffmpeg.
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
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except ImportError:
        raise RenderError(
            "writing MP4 needs ffmpeg: install it (apt-get install ffmpeg, or pip install imageio-ffmpeg), "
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
