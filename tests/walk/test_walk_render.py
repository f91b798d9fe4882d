"""Plot, video and the errors when no OpenGL backend is available."""

import mujoco
import pytest

from alliance.errors import RenderError
from alliance.walk import REFERENCE_GAIT, WalkTask, render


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
    for text in ("A", "B", "C", "target", "torso", title):  # the corners, the legend, the outcome's figures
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
