"""Plot, video and the errors when no OpenGL backend is available."""

import mujoco
import pytest

from alliance.errors import RenderError
from alliance.walk import REFERENCE_GAIT, WalkTask
from alliance.walk import render


def test_plot_marks_the_field(tmp_path):
    task = WalkTask(duration=0.5)
    outcome = task.run(REFERENCE_GAIT)
    path = render.plot_trajectory(task, outcome, tmp_path / "fig1.png")
    assert (tmp_path / "fig1.png").stat().st_size > 5000 and path.endswith("fig1.png")


def test_no_opengl_gives_a_clear_error(monkeypatch, tmp_path):
    def broken(*args, **kwargs):
        raise RuntimeError("no display")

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
