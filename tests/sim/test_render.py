"""Pictures of an episode: the top-down PNG and the animated GIF."""

from __future__ import annotations

import pytest

from g2nav_safe.errors import G2NavError
from g2nav_safe.sim.render import render, render_gif, render_png
from g2nav_safe.sim.runner import RunOptions, run_episode
from g2nav_safe.sim.scenarios import build_scenario

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def short_episode():
    return run_episode(build_scenario("crossing", seed=0), options=RunOptions(seed=0, max_time_s=2.5))


@pytest.fixture(scope="module")
def recorded_episode():
    return run_episode(build_scenario("step-in", seed=0), options=RunOptions(seed=0, max_time_s=1.5,
                                                                             record_frames=True))


def test_render_png_writes_a_png(tmp_path, short_episode):
    path = tmp_path / "ep.png"
    render_png(short_episode, path)
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > 10_000


def test_render_png_takes_a_title_and_an_episode_with_a_costmap(tmp_path, short_episode):
    assert short_episode.snapshot is not None
    path = tmp_path / "titled.png"
    render_png(short_episode, path, title="a title")
    assert path.read_bytes()[:8] == PNG_SIGNATURE


def test_render_gif_needs_recorded_frames(tmp_path, short_episode):
    assert short_episode.frames == []
    path = tmp_path / "ep.gif"
    with pytest.raises(G2NavError, match="record_frames"):
        render_gif(short_episode, path)
    assert not path.exists()
    with pytest.raises(G2NavError, match="record_frames"):
        render(short_episode, path)


def test_render_gif_writes_an_animation_of_every_frame(tmp_path, recorded_episode):
    from PIL import Image

    res = recorded_episode
    assert len(res.frames) == len(res.log.t_s) == 15
    path = tmp_path / "ep.gif"
    render_gif(res, path)
    data = path.read_bytes()
    assert data[:6] == b"GIF89a"
    with Image.open(path) as im:
        assert im.n_frames == 15


def test_render_picks_the_format_by_suffix(tmp_path, short_episode):
    path = tmp_path / "ep.PNG"
    render(short_episode, path)
    assert path.read_bytes()[:8] == PNG_SIGNATURE


@pytest.mark.parametrize("name", ["ep.jpg", "ep", "ep.png.txt"])
def test_an_unknown_suffix_is_refused(tmp_path, short_episode, name):
    with pytest.raises(G2NavError) as err:
        render(short_episode, tmp_path / name)
    assert ".png or .gif" in str(err.value)
    assert not (tmp_path / name).exists()
