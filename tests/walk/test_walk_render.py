"""Plot, video and the errors when no OpenGL backend is available."""

import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from alliance.errors import ConfigError, RenderError
from alliance.walk import REFERENCE_GAIT, WalkTask, render
from alliance.walk.presets import named_gait

ROOT = Path(__file__).resolve().parents[2]


def test_plot_marks_the_field(tmp_path):
    import matplotlib
    import matplotlib.image
    import numpy as np

    task = WalkTask(duration=0.5)
    outcome = task.run(REFERENCE_GAIT)
    path = render.plot_trajectory(task, outcome, tmp_path / "fig1.png")
    assert path.endswith("fig1.png")
    pixels = matplotlib.image.imread(path)[..., :3]
    assert pixels.shape[:2] == (572, 792)  # 7.2 x 5.2 inches at 110 dpi
    colours = {tuple(p) for p in np.round(pixels.reshape(-1, 3) * 255).astype(int)}
    assert (0xE8, 0xF3, 0xE8) in colours and (0xC0, 0x39, 0x2B) in colours  # the field and the torso's path
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # text as text, to read it back
        svg = (
            (tmp_path / "fig1.svg").read_text() if render.plot_trajectory(task, outcome, tmp_path / "fig1.svg") else ""
        )
    title = f"{outcome.speed:.2f} m/s, {outcome.distance:.2f} m left, {outcome.energy:.0f} J"
    for text in ("A", "B", "C", "target", "torso", "heading, every second", title):  # corners, legend, figures
        assert f">{text}<" in svg, text


def test_plot_labels_and_colours_every_path(tmp_path):
    import matplotlib
    import matplotlib.image
    import numpy as np

    task = WalkTask(duration=0.5)
    main, other = task.run(REFERENCE_GAIT), task.run([0.3, 10, 20, 5, 10, 5, 10, 10, 0.5])
    with matplotlib.rc_context({"svg.fonttype": "none"}):
        render.plot_trajectory(
            task,
            main,
            tmp_path / "f.svg",
            label="cma (seed 2)",
            color="#2ca02c",
            others=[("ga (seed 4)", other)],
            other_colors=["#d62728"],
        )
    svg = (tmp_path / "f.svg").read_text()
    assert ">cma (seed 2)<" in svg and ">ga (seed 4)<" in svg and ">torso<" not in svg
    render.plot_trajectory(
        task, main, tmp_path / "f.png", color="#2ca02c", others=[("x", other)], other_colors=["#d62728"]
    )
    colours = {
        tuple(p)
        for p in np.round(matplotlib.image.imread(tmp_path / "f.png")[..., :3].reshape(-1, 3) * 255).astype(int)
    }
    assert (0x2C, 0xA0, 0x2C) in colours and (0xC0, 0x39, 0x2B) not in colours


def _ticks_drawn(monkeypatch, tmp_path, task, params):
    """The heading ticks that plot_trajectory draws for an episode of ``task``, and the episode."""
    drawn = []

    def recording(*args, **kwargs):
        drawn.append(draw(*args, **kwargs))
        return drawn[-1]

    draw = render.draw_heading_ticks
    monkeypatch.setattr(render, "draw_heading_ticks", recording)
    outcome = task.run(params)
    render.plot_trajectory(task, outcome, tmp_path / "ticks.png")
    assert len(drawn) == 1
    return drawn[0], outcome


def _tick_to_path_angles(ticks, trajectory):
    """Per tick after the start: the angle from its direction to the way the torso moved over the half second
    either side of it (25 control steps), degrees, positive to its left."""
    angles = []
    for t, direction in zip(ticks.times[1:], ticks.directions[1:]):
        k = int(round(t / 0.02))
        move = trajectory[min(k + 25, len(trajectory) - 1), :2] - trajectory[max(k - 25, 0), :2]
        cross, dot = direction[0] * move[1] - direction[1] * move[0], direction @ move
        angles.append(np.degrees(np.arctan2(cross, dot)))
    return np.array(angles)


def test_heading_ticks_show_a_sidestep_across_the_path(monkeypatch, tmp_path):
    stepping = named_gait("stepping")  # SIDESTEP_GAIT with its reflexes: walks at ~87 deg to its heading
    ticks, outcome = _ticks_drawn(
        monkeypatch, tmp_path, WalkTask(duration=3.0, reflexes=stepping.gains), stepping.params
    )
    assert ticks.times.tolist() == [0.0, 1.0, 2.0, 3.0] and ticks.length == render.HEADING_TICK_LENGTH
    rows = outcome.trajectory[[0, 50, 100, 150]]
    np.testing.assert_array_equal(ticks.positions, rows[:, :2])
    np.testing.assert_allclose(ticks.directions, np.column_stack([np.cos(rows[:, 2]), np.sin(rows[:, 2])]))
    angles = _tick_to_path_angles(ticks, outcome.trajectory)
    assert np.all(np.abs(angles - 90) < 20), angles  # across the path, walking to its left


def test_heading_ticks_of_the_reference_gait_run_along_the_path(monkeypatch, tmp_path):
    ticks, outcome = _ticks_drawn(monkeypatch, tmp_path, WalkTask(duration=3.0), REFERENCE_GAIT)
    angles = _tick_to_path_angles(ticks, outcome.trajectory)
    assert len(angles) == 3 and np.all(np.abs(angles) < 20), angles


def test_heading_ticks_stop_where_the_episode_does():
    trajectory = np.column_stack([np.linspace(0, 1, 76), np.zeros(76), np.full(76, np.pi / 2)])  # 1.5 s
    ticks = render.heading_ticks(trajectory, every=0.5, length=0.2)
    assert ticks.times.tolist() == [0.0, 0.5, 1.0, 1.5] and ticks.length == 0.2
    np.testing.assert_allclose(ticks.directions, [[0.0, 1.0]] * 4, atol=1e-12)
    with pytest.raises(ConfigError, match="every must be a positive number"):
        render.heading_ticks(trajectory, every=0.0)
    with pytest.raises(ConfigError, match="rows \\(x, y, heading\\)"):
        render.heading_ticks(trajectory[:, :2])


def test_gl_backend_is_chosen_only_without_a_display_and_a_users_choice():
    asked = []

    def works(backend):
        asked.append(backend)
        return None

    assert render.choose_gl_backend({"PATH": "/usr/bin"}, "Linux", works) == "egl" and asked == ["egl"]
    asked.clear()
    for environ, system in (
        ({"DISPLAY": ":0"}, "Linux"),
        ({"WAYLAND_DISPLAY": "wayland-0"}, "Linux"),
        ({"MUJOCO_GL": "osmesa"}, "Linux"),  # the user's own, kept even without a display
        ({"MUJOCO_GL": "glfw", "DISPLAY": ":0"}, "Linux"),
        ({}, "Darwin"),
    ):
        assert render.choose_gl_backend(environ, system, works) is None, environ
    assert asked == []  # nothing is tried where nothing is chosen


def test_gl_backend_falls_back_to_osmesa_then_says_what_is_missing():
    assert render.choose_gl_backend({}, "Linux", lambda b: None if b == "osmesa" else "no EGL device") == "osmesa"
    with pytest.raises(RenderError, match="egl: no libEGL; osmesa: no libOSMesa.*libegl1.*libosmesa6") as info:
        render.choose_gl_backend({}, "Linux", lambda b: {"egl": "no libEGL", "osmesa": "no libOSMesa"}[b])
    assert "\n" not in str(info.value)


def test_a_users_mujoco_gl_is_left_alone(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr(render, "_probe", lambda backend: pytest.fail("nothing is tried where the user chose"))
    render._use_offscreen_gl()
    assert os.environ["MUJOCO_GL"] == "osmesa"


def test_no_opengl_gives_a_clear_error(monkeypatch, tmp_path):
    def broken(*args, **kwargs):
        raise RuntimeError("no display")

    monkeypatch.setenv("MUJOCO_GL", "egl")  # a backend of the user's that does not work
    monkeypatch.setattr(mujoco, "Renderer", broken)
    with pytest.raises(RenderError, match="MUJOCO_GL=egl.*libegl1.*osmesa.*libosmesa6"):
        render.render_video(WalkTask(duration=0.2), REFERENCE_GAIT, tmp_path / "walk.gif")


def test_gif_video_where_opengl_works(tmp_path):
    task = WalkTask(duration=0.4)
    try:
        outcome = render.render_video(task, REFERENCE_GAIT, tmp_path / "walk.gif", width=160, height=90)
    except RenderError as exc:
        pytest.skip(f"no OpenGL backend here: {exc}")
    assert (tmp_path / "walk.gif").stat().st_size > 1000
    assert outcome == task.run(REFERENCE_GAIT)  # rendering does not change the episode


def test_gif_and_mp4_without_a_display_or_mujoco_gl(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    env.pop("PYOPENGL_PLATFORM", None)
    env["PATH"] = os.path.dirname(sys.executable)  # no system ffmpeg: the MP4 is written with imageio-ffmpeg's
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    if all(_probe_in(env, backend) for backend in render.OFFSCREEN_BACKENDS):
        pytest.skip("this machine renders offscreen with neither EGL nor OSMesa")
    for name, magic in (("walk.gif", b"GIF89a"), ("walk.mp4", b"ftyp")):
        done = subprocess.run(
            [sys.executable, "-m", "alliance.cli", "walk", "--preset", "reference", "--duration", "1", "--video", name],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr
        assert f"wrote {name}" in done.stdout
        assert magic in (tmp_path / name).read_bytes()[:12], name


def _probe_in(env, backend):
    """Why ``backend`` does not render in a child with ``env`` (``None`` where it does)."""
    done = subprocess.run(
        [sys.executable, "-c", render._PROBE], env={**env, "MUJOCO_GL": backend}, capture_output=True, timeout=120
    )
    return None if done.returncode == 0 else done.stderr[-200:]
