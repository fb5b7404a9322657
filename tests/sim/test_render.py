"""Pictures of an episode: the top-down PNG and the animated GIF."""

from __future__ import annotations

import dataclasses
import io
import statistics
import sys
import time

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

from g2nav_safe.errors import G2NavError
from g2nav_safe.sim.render import (
    build_animation,
    build_figure,
    render,
    render_gif,
    render_png,
    scene_view,
    snapshot_state,
)
from g2nav_safe.sim.runner import RunOptions, run_episode
from g2nav_safe.sim.scenarios import build_scenario

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def short_episode():
    return run_episode(build_scenario("crossing", seed=0), options=RunOptions(seed=0, max_time_s=2.5))


@pytest.fixture(scope="module")
def recorded_crossing():
    """The same episode as ``short_episode``, with its frames recorded."""
    return run_episode(build_scenario("crossing", seed=0), options=RunOptions(seed=0, max_time_s=2.5,
                                                                              record_frames=True))


@pytest.fixture(scope="module")
def recorded_episode():
    return run_episode(build_scenario("step-in", seed=0), options=RunOptions(seed=0, max_time_s=1.5,
                                                                             record_frames=True))


@pytest.fixture(scope="module")
def corridor_episode():
    """The 60 m corridor with 50 people, a few cycles, the costmap kept at t = 0.3 s."""
    return run_episode(build_scenario("corridor", seed=0), options=RunOptions(
        seed=0, max_time_s=0.6, snapshot_time_s=0.3, record_frames=True))


@pytest.fixture(scope="module")
def car_park_episode():
    """A world about as tall as it is wide (the legend goes to the right of the map)."""
    return run_episode(build_scenario("car-park", seed=0), options=RunOptions(seed=0, max_time_s=1.0,
                                                                              snapshot_time_s=0.5))


@pytest.fixture(scope="module")
def replay_episode():
    """A replayed ETH/UCY crowd (the data is found as the replay tests find it)."""
    from g2nav_safe.sim.scenarios import replay_scenario

    try:
        sc = replay_scenario("ucy_zara01", seed=0)
    except G2NavError as exc:
        pytest.skip(f"ETH/UCY data not found ({exc}): set G2NAV_DATA to the data root")
    return run_episode(sc, options=RunOptions(seed=0, max_time_s=1.0, snapshot_time_s=0.5))


@pytest.fixture
def figures():
    made = []

    def make(res, **kw):
        ef = build_figure(res, **kw)
        made.append(ef.figure)
        ef.figure.canvas.draw()
        return ef

    yield make
    for fig in made:
        plt.close(fig)


# --------------------------------------------------------------------------- PNG


def test_render_png_writes_a_png(tmp_path, short_episode):
    path = tmp_path / "ep.png"
    assert render_png(short_episode, path) == path
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > 10_000


def test_render_png_takes_a_title_and_an_episode_with_a_costmap(tmp_path, short_episode, figures):
    assert short_episode.snapshot is not None
    path = tmp_path / "titled.png"
    render_png(short_episode, path, title="a title")
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    ef = figures(short_episode, title="a title")
    assert [t.get_text() for t in ef.figure.texts] == ["a title"]


def test_a_long_title_is_wrapped_inside_the_figure(car_park_episode, figures):
    title = "a very long title " * 12
    ef = figures(car_park_episode, title=title)
    texts = ef.figure.texts
    assert len(texts) > 1
    assert " ".join(t.get_text() for t in texts).split() == title.split()
    fig_box = ef.figure.bbox
    for t in texts:
        bb = t.get_window_extent()
        assert fig_box.x0 <= bb.x0 and bb.x1 <= fig_box.x1
        assert bb.y0 > ef.ax.get_window_extent().y1, "the title stays above the map"


def test_the_png_has_the_size_of_its_figure(tmp_path, corridor_episode, figures):
    ef = figures(corridor_episode)
    w_in, h_in = ef.figure.get_size_inches()
    path = tmp_path / "corridor.png"
    render_png(corridor_episode, path, dpi=60)
    with Image.open(path) as im:
        assert im.size == (pytest.approx(w_in * 60, abs=1), pytest.approx(h_in * 60, abs=1))


def test_the_corridor_figure_follows_the_world_aspect(corridor_episode, figures):
    ef = figures(corridor_episode)
    view = ef.view
    x0, _y0, x1, _y1 = corridor_episode.scenario.world.bounds()
    assert view.w >= 0.95 * (x1 - x0 - 4.0)  # the robot's 60 m, not a crop
    assert view.aspect > 8.0
    fig_w, fig_h = ef.figure.get_size_inches()
    assert fig_w / fig_h > 3.0, "a long world gets a wide figure, not a thin strip in a blank one"
    assert 7.0 <= fig_w <= 17.0 and fig_h <= 6.0
    box = ef.ax.get_window_extent()
    assert box.width / box.height == pytest.approx(view.aspect, rel=0.02)
    # the map fills the figure's width (it is not shrunk into the middle)
    assert box.width / ef.figure.bbox.width > 0.85
    # and the colour bars and the legend are below it
    assert ef.legend.get_window_extent().y1 < box.y0
    assert ef.cost_colorbar.ax.get_window_extent().y1 < box.y0


def test_a_square_world_keeps_its_panel_to_the_right(car_park_episode, figures):
    ef = figures(car_park_episode)
    box = ef.ax.get_window_extent()
    assert box.width / box.height == pytest.approx(ef.view.aspect, rel=0.02)
    assert 0.5 < ef.view.aspect < 1.6
    assert ef.legend.get_window_extent().x0 > box.x1
    assert ef.cost_colorbar.ax.get_window_extent().x0 > box.x1


@pytest.mark.parametrize("which", ["short_episode", "corridor_episode", "car_park_episode", "replay_episode"])
def test_the_legend_never_covers_the_goal_or_the_map(request, figures, which):
    res = request.getfixturevalue(which)
    ef = figures(res)
    goal_px = ef.ax.transData.transform(res.scenario.goal_xy)
    leg = ef.legend.get_window_extent()
    assert not leg.contains(*goal_px)
    box = ef.ax.get_window_extent()
    assert box.contains(*goal_px), "the goal is in the picture"
    assert not leg.overlaps(box), "the legend is outside the map"
    for cb in (ef.cost_colorbar, ef.speed_colorbar):
        assert not cb.ax.get_window_extent().overlaps(box)
    # the map starts at the left margin (it does not sit in the right half of a blank figure)
    assert box.x0 < 1.2 * ef.figure.dpi
    assert box.width > 0.55 * ef.figure.bbox.width
    # everything is inside the figure: nothing is cut off (the title included)
    fig_box = ef.figure.bbox
    for artist in [leg, box, *(t.get_window_extent() for t in ef.figure.texts)]:
        assert fig_box.x0 - 1 <= artist.x0 and artist.x1 <= fig_box.x1 + 1
        assert fig_box.y0 - 1 <= artist.y0 and artist.y1 <= fig_box.y1 + 1


def test_the_legend_names_every_mark(short_episode, figures):
    ef = figures(short_episode)
    labels = [t.get_text() for t in ef.legend.get_texts()]
    snap = ef.snapshot
    for want in ("start", "goal", "robot path", f"robot at {snap.time_s:.1f} s", "robot at the end",
                 f"person at {snap.time_s:.1f} s", "people's paths", "costmap built at", "lethal cells"):
        assert any(want in lab for lab in labels), (want, labels)
    if short_episode.log.interventions:
        assert any("intervened" in lab for lab in labels)


def test_the_cost_colour_bar_is_there_with_its_label(short_episode, figures):
    ef = figures(short_episode)
    cb = ef.cost_colorbar
    assert cb is not None
    assert cb.ax.get_xlabel() == "cost"
    assert cb.ax in ef.figure.axes
    assert cb.mappable in ef.ax.get_images(), "the bar belongs to the costmap drawn on the map"
    grid = short_episode.snapshot[0]
    assert cb.norm.vmin == 0.0 and cb.norm.vmax >= float(grid.cost.max())
    assert ef.speed_colorbar.ax.get_xlabel() == "robot speed [m/s]"


def test_without_a_snapshot_there_is_no_cost_bar(short_episode, figures):
    res = dataclasses.replace(short_episode, snapshot=None)
    ef = figures(res)
    assert ef.cost_colorbar is None and ef.snapshot is None
    assert not ef.ax.get_images()
    assert ef.speed_colorbar is not None
    assert "no costmap snapshot" in " ".join(t.get_text() for t in ef.figure.texts)


def test_the_snapshot_time_is_the_cycle_the_costmap_was_built(recorded_crossing):
    res = run_episode(build_scenario("crossing", seed=0), options=RunOptions(
        seed=0, max_time_s=2.0, snapshot_time_s=1.0, record_frames=True))
    snap = snapshot_state(res)
    # the runner keeps the first cycle at or after 1 s (its clock sums dt, so compare its own times)
    times = [0.0, *res.log.t_s]
    assert snap.time_s == min(t for t in times if t >= 1.0)
    assert snap.exact
    assert res.frames[snap.cycle].time_s == snap.time_s
    assert res.frames[snap.cycle].pose == res.snapshot[1]


def test_people_are_drawn_where_they_were_at_the_snapshot(recorded_crossing, figures):
    res = recorded_crossing
    _, pose = res.snapshot
    # independently of the renderer: the recorded frame whose robot pose is the snapshot's
    k = next(i for i, f in enumerate(res.frames) if f.pose == pose)
    shapes = res.frames[k].shapes
    person = shapes.of_kind("person")
    assert person.sum() >= 2
    want = sorted(zip(shapes.xy[person, 0], shapes.xy[person, 1], shapes.radius_m[person], strict=True))
    ef = figures(res)
    discs = [p for p in ef.ax.patches if p.get_gid() == "person"]
    got = sorted((p.center[0], p.center[1], p.radius) for p in discs)
    assert np.array(got) == pytest.approx(np.array(want))
    assert discs == ef.people
    # they stand out: filled, above the costmap and the paths
    assert all(p.get_fill() and p.get_facecolor()[3] == 1.0 for p in discs)
    assert all(p.get_zorder() > max(ln.get_zorder() for ln in ef.ax.lines if ln.get_alpha()) for p in discs)


def test_without_frames_the_people_come_from_the_paths(short_episode, recorded_crossing):
    # the same episode, once with frames: the positions from people_xy are the frame's
    a, b = snapshot_state(short_episode), snapshot_state(recorded_crossing)
    assert not a.exact and b.exact
    assert a.time_s == b.time_s and a.cycle == b.cycle
    order_a, order_b = np.argsort(a.people_owner), np.argsort(b.people_owner)
    assert a.people_owner[order_a].tolist() == b.people_owner[order_b].tolist()
    assert a.people_xy[order_a] == pytest.approx(b.people_xy[order_b])
    assert a.people_radius_m[order_a] == pytest.approx(b.people_radius_m[order_b])


def test_the_view_holds_the_path_the_goal_and_the_people(short_episode):
    snap = snapshot_state(short_episode)
    view = scene_view(short_episode, snap=snap)
    assert view.contains(short_episode.scenario.goal_xy)
    assert all(view.contains(p) for p in short_episode.log.robot_xy)
    assert all(view.contains(p) for p in snap.people_xy)


# --------------------------------------------------------------------------- GIF


def test_render_gif_needs_recorded_frames(tmp_path, short_episode):
    assert short_episode.frames == []
    path = tmp_path / "ep.gif"
    with pytest.raises(G2NavError, match="record_frames"):
        render_gif(short_episode, path)
    assert not path.exists()
    with pytest.raises(G2NavError, match="record_frames"):
        render(short_episode, path)


def test_render_gif_writes_an_animation_of_every_frame(tmp_path, recorded_episode):
    res = recorded_episode
    assert len(res.frames) == len(res.log.t_s) == 15
    path = tmp_path / "ep.gif"
    calls = []
    render_gif(res, path, on_frame=lambda done, total: calls.append((done, total)))
    data = path.read_bytes()
    assert data[:6] == b"GIF89a"
    with Image.open(path) as im:
        assert im.n_frames == 15
        assert im.info["duration"] == 100  # 10 frames a second: real time at the 10 Hz control rate
        size = im.size
        assert 500 <= size[0] <= 1100 and 300 <= size[1] <= 800
        for i in range(im.n_frames):
            im.seek(i)
            assert im.size == size
    assert calls == [(i, 15) for i in range(1, 16)]


@pytest.mark.parametrize(("kw", "frames", "duration"), [({"fps": 5}, 8, 200), ({"max_frames": 4}, 4, 100)])
def test_gif_frames_are_subsampled(tmp_path, recorded_episode, kw, frames, duration):
    path = tmp_path / "sub.gif"
    render_gif(recorded_episode, path, progress=False, **kw)
    with Image.open(path) as im:
        assert im.n_frames == frames
        assert im.info["duration"] == duration


class _FakeTTY(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_gif_shows_a_progress_bar_on_a_terminal(tmp_path, recorded_episode, monkeypatch):
    tty = _FakeTTY()
    monkeypatch.setattr(sys, "stderr", tty)
    render_gif(recorded_episode, tmp_path / "bar.gif")
    assert "encoding bar.gif" in tty.getvalue() and "frame" in tty.getvalue()
    quiet = io.StringIO()  # not a terminal: no bar
    monkeypatch.setattr(sys, "stderr", quiet)
    render_gif(recorded_episode, tmp_path / "quiet.gif")
    assert quiet.getvalue() == ""
    tty2 = _FakeTTY()
    monkeypatch.setattr(sys, "stderr", tty2)
    render_gif(recorded_episode, tmp_path / "off.gif", progress=False)
    assert tty2.getvalue() == ""


def test_gif_frames_are_drawn_quickly(tmp_path, recorded_crossing):
    # the world is drawn once and only the moving artists per frame (the old code took ~0.17 s a frame)
    stamps: list[float] = []
    render_gif(recorded_crossing, tmp_path / "fast.gif", progress=False,
               on_frame=lambda done, total: stamps.append(time.perf_counter()))
    assert len(stamps) == len(recorded_crossing.frames)
    assert statistics.median(np.diff(stamps)) < 0.08


def _near(im: Image.Image, rgb: tuple[int, int, int], tol: float = 24.0) -> int:
    arr = np.asarray(im.convert("RGB"), dtype=float)
    return int((np.linalg.norm(arr - np.array(rgb, dtype=float), axis=2) < tol).sum())


def test_gif_frames_show_the_costmap(tmp_path, recorded_crossing):
    from matplotlib.colors import to_rgb

    from g2nav_safe.sim.render import _cost_cmap

    # a high cost's colour (inflation around people) over the floor, as drawn
    top = np.array(_cost_cmap()(0.7))
    floor = np.array(to_rgb("#f4f3ef"))
    want = tuple(round(255 * v) for v in top[3] * top[:3] + (1 - top[3]) * floor)
    with_cost, without = tmp_path / "cost.gif", tmp_path / "nocost.gif"
    render_gif(recorded_crossing, with_cost, progress=False, max_frames=3)
    render_gif(dataclasses.replace(recorded_crossing, snapshot=None), without, progress=False, max_frames=3)
    with Image.open(with_cost) as a, Image.open(without) as b:
        assert _near(a, want) > 200
        assert _near(b, want) < 20


def test_gif_frames_have_metre_axes_a_cost_bar_and_the_frame_state(recorded_crossing):
    res = recorded_crossing
    anim = build_animation(res)
    try:
        assert anim.ax.get_xlabel() == "x [m]" and anim.ax.get_ylabel() == "y [m]"
        assert anim.cost_colorbar is not None and anim.cost_colorbar.ax.get_xlabel() == "cost"
        assert len(anim) == len(res.frames)
        for i in (0, len(anim) // 2, len(anim) - 1):
            img = anim.draw(i)
            assert img.size == anim.size_px
            f = res.frames[anim.frame_indices[i]]
            assert anim.robot.center == pytest.approx(f.pose.xy)
            assert anim.bodies.get_offsets() == pytest.approx(f.shapes.xy)
            assert len(anim.points.get_offsets()) == len(f.points_xy)
        labels = [t.get_text() for t in anim.ax.get_xticklabels() if t.get_text()]
        assert len(labels) >= 3
        box = anim.ax.get_window_extent()
        assert not anim.legend.get_window_extent().overlaps(box)
    finally:
        anim.close()


def test_gif_of_a_long_world_is_not_a_thin_strip(tmp_path, corridor_episode):
    path = tmp_path / "corridor.gif"
    render_gif(corridor_episode, path, progress=False)
    with Image.open(path) as im:
        assert im.n_frames == len(corridor_episode.frames)
        w, h = im.size
    assert w <= 1100 and h >= 300 and w / h < 3.0


def test_gif_uses_a_costmap_recorded_in_the_frames(tmp_path, recorded_crossing):
    # when frames carry their own costmap (the runner does not record one yet), the animation shows it
    grid = recorded_crossing.snapshot[0]
    frames = [dataclasses.replace(f) for f in recorded_crossing.frames[:5]]
    for f in frames:
        f.costmap = grid
    res = dataclasses.replace(recorded_crossing, frames=frames, snapshot=None)
    path = tmp_path / "live.gif"
    render_gif(res, path, progress=False)
    plain = tmp_path / "plain.gif"
    render_gif(dataclasses.replace(res, frames=recorded_crossing.frames[:5]), plain, progress=False)
    with Image.open(path) as a, Image.open(plain) as b:
        assert a.n_frames == b.n_frames == 5
        assert a.size != b.size or np.any(np.asarray(a.convert("RGB")) != np.asarray(b.convert("RGB")))


# --------------------------------------------------------------------------- render()


def test_render_picks_the_format_by_suffix(tmp_path, short_episode, recorded_episode):
    path = tmp_path / "ep.PNG"
    assert render(short_episode, path) == path
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    gif = tmp_path / "ep.Gif"
    render(recorded_episode, gif, progress=False)
    assert gif.read_bytes()[:6] == b"GIF89a"


@pytest.mark.parametrize("name", ["ep.jpg", "ep", "ep.png.txt"])
def test_an_unknown_suffix_is_refused(tmp_path, short_episode, name):
    with pytest.raises(G2NavError) as err:
        render(short_episode, tmp_path / name)
    msg = str(err.value)
    assert ".png or .gif" in msg
    assert str(tmp_path / name) in msg
    assert not (tmp_path / name).exists()
