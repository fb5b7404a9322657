"""Replay of recorded ETH/UCY pedestrians: data discovery, loading, interpolation, placement."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from g2nav_safe.errors import G2NavError, InputError
from g2nav_safe.sim.replay import (
    ReplayCrowd,
    ReplayData,
    Trajectories,
    busiest_moment,
    busiest_time,
    default_data_dir,
    find_replay_data,
    list_replay_scenes,
    load_trajectories,
    replay_extent,
)
from tests.conftest import replay_scene

# the real recordings come from the ``replay_data`` fixture (tests/conftest.py): absent data skips, with the reason

# from the data README, section 1.1: rows, pedestrians, distinct frames, first/last frame id, max people
README_COUNTS = {
    "biwi_hotel": (6543, 389, 1168, 0, 18060, 18),
    "ucy_zara01": (5153, 148, 872, 0, 9010, 20),
    "ucy_zara02": (9722, 204, 1052, 10, 10520, 20),
    "ucy_zara03": (5005, 137, 754, 0, 7530, 18),
}


def write(tmp_path: Path, text: str, name: str = "scene.txt") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def two_walkers() -> Trajectories:
    """Pedestrian 7: frames 0..40 along x, 1 m per frame step; pedestrian 3: frames 20, 30, a gap, 60, 70."""
    rows = [(f, 7, f / 10.0, 0.0) for f in range(0, 50, 10)]
    rows += [(20, 3, 0.0, 5.0), (30, 3, 0.0, 6.0), (60, 3, 0.0, 9.0), (70, 3, 0.0, 10.0)]
    rows.sort()
    f, p, x, y = (np.array(c) for c in zip(*rows))
    return Trajectories.from_rows(f, p, np.column_stack([x, y]))


# ------------------------------------------------------------------ discovery
def test_data_dir_comes_from_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("G2NAV_DATA", str(tmp_path))
    assert default_data_dir() == tmp_path.resolve()
    monkeypatch.setenv("G2NAV_DATA", str(tmp_path / "missing"))
    with pytest.raises(G2NavError, match="G2NAV_DATA"):
        default_data_dir()


def test_data_dir_is_found_upward_as_shared_data(tmp_path, monkeypatch):
    monkeypatch.delenv("G2NAV_DATA", raising=False)
    (tmp_path / "shared" / "data").mkdir(parents=True)
    repo = tmp_path / "main" / "g2nav_safe" / "sim"
    repo.mkdir(parents=True)
    assert default_data_dir(search_from=[repo]) == (tmp_path / "shared" / "data").resolve()


def test_missing_data_dir_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.delenv("G2NAV_DATA", raising=False)
    with pytest.raises(G2NavError, match="G2NAV_DATA"):
        default_data_dir(search_from=[tmp_path])


def test_scene_listing_keeps_only_trajectory_files(tmp_path):
    ped = tmp_path / "pedestrians"
    (ped / "alpha" / "original").mkdir(parents=True)
    (ped / "alpha" / "alpha.txt").write_text("0\t1.0\t0.5\t0.5\n")
    (ped / "alpha" / "original" / "obsmat.txt").write_text("1 1 0 0 0 0 0 0\n")  # deeper: ignored
    (ped / "alpha" / "info.txt").write_text("recorded at 25 fps\n")  # not the format: ignored
    (ped / "beta").mkdir()
    (ped / "beta" / "H.txt").write_text("1 0 0\n0 1 0\n0 0 1\n")
    (ped / "matrix_H.txt").write_text("1 0 0\n")  # not in a scene folder
    scenes = list_replay_scenes(tmp_path)
    assert scenes == {"alpha": ped / "alpha" / "alpha.txt"}
    assert list_replay_scenes(ped) == scenes
    with pytest.raises(G2NavError):
        list_replay_scenes(tmp_path / "nothing")


def test_the_four_real_scenes_are_listed(replay_data):
    assert set(replay_data) == set(README_COUNTS)


def test_find_replay_data_gives_the_scenes_or_one_line_on_how_to_point_at_them(tmp_path, monkeypatch):
    monkeypatch.setenv("G2NAV_DATA", str(tmp_path / "missing"))
    data = find_replay_data()
    assert isinstance(data, ReplayData) and data.scenes == {} and data.root is None
    assert "G2NAV_DATA" in data.problem and "pedestrians/" in data.problem and "\n" not in data.problem
    monkeypatch.setenv("G2NAV_DATA", str(tmp_path))
    data = find_replay_data()
    assert data.scenes == {} and data.root == tmp_path.resolve() and str(tmp_path) in data.problem
    (tmp_path / "pedestrians" / "biwi_hotel").mkdir(parents=True)
    (tmp_path / "pedestrians" / "biwi_hotel" / "biwi_hotel.txt").write_text("0\t1\t1.0\t2.0\n")
    data = find_replay_data()
    assert list(data.scenes) == ["biwi_hotel"] and data.problem == ""


def test_a_scene_missing_from_a_partial_copy_skips_with_its_name():
    with pytest.raises(pytest.skip.Exception, match="'ucy_zara01' not in the data found"):
        replay_scene({"biwi_hotel": Path("x")}, "ucy_zara01")


# ------------------------------------------------------------------ loading real data
@pytest.mark.parametrize("scene", sorted(README_COUNTS))
def test_real_file_loads_with_the_readme_counts(scene, replay_data):
    rows, peds, frames, first, last, busiest = README_COUNTS[scene]
    traj = load_trajectories(replay_scene(replay_data, scene))
    assert (traj.n_rows, traj.n_pedestrians) == (rows, peds)
    assert np.unique(traj.frames).size == frames
    assert (traj.frames.min(), traj.frames.max()) == (first, last)
    assert traj.frame_step_s == pytest.approx(0.4) and traj.fps == 25.0
    assert busiest_moment(traj).people == busiest
    # every track steps by exactly 10 frames (README) and starts and ends where its rows do
    for i in range(traj.n_pedestrians):
        times, _ = traj.track(i)
        assert np.allclose(np.diff(times), 0.4)
        assert traj.start_time_s[i] == times[0] and traj.end_time_s[i] == times[-1]
    assert np.all(np.diff(traj.start_time_s) >= 0)  # ordered by first appearance
    xmin, ymin, xmax, ymax = replay_extent(traj)
    assert xmin < xmax and ymin < ymax and np.isfinite([xmin, ymin, xmax, ymax]).all()


def test_replay_positions_at_sample_times_equal_the_file_values(replay_data):
    path = replay_scene(replay_data, "ucy_zara01")
    lines = [ln.split("\t") for ln in path.read_text().splitlines() if ln.strip()]
    by_ped: dict[int, list[tuple[int, float, float]]] = {}
    for f, p, x, y in lines:
        by_ped.setdefault(int(float(p)), []).append((int(float(f)), float(x), float(y)))
    traj = load_trajectories(path)
    t0 = 100.0
    crowd = ReplayCrowd(traj, t0_s=t0)
    ids = crowd.pedestrian_ids.tolist()
    for ped in (ids[0], ids[len(ids) // 2], ids[-1]):
        agent = ids.index(ped)
        for frame, x, y in by_ped[ped][::3]:
            crowd.set_time(frame / 25.0 - t0)
            assert crowd.active[agent]
            assert np.allclose(crowd.positions[agent], (x, y), atol=1e-9)


def test_busiest_moment_has_the_most_people_in_the_replay(replay_data):
    traj = load_trajectories(replay_scene(replay_data, "biwi_hotel"))
    moment = busiest_moment(traj)
    crowd = ReplayCrowd(traj, t0_s=moment.time_s)
    assert crowd.active.sum() == moment.people == 18
    assert np.allclose(crowd.positions[crowd.active].mean(axis=0), moment.centroid_xy)
    assert busiest_time(traj) == moment.time_s


# ------------------------------------------------------------------ malformed files
@pytest.mark.parametrize("bad_line, why", [
    ("20\t1.0\t1.0", "4 TAB-separated columns"),
    ("20\t1.0\t1.0\t2.0\t3.0", "4 TAB-separated columns"),
    ("20\t1.0\tabc\t2.0", "a number for x"),
    ("20\t1.0\t1.0\tnan", "a finite number for y"),
    ("20\t1.0\tinf\t2.0", "a finite number for x"),
    ("5\t2.0\t1.0\t2.0", "non-decreasing"),
    ("10\t1.0\t9.0\t9.0", "once"),
    ("20.5\t1.0\t1.0\t2.0", "whole numbers"),
])
def test_malformed_file_is_rejected_naming_file_and_line(tmp_path, bad_line, why):
    text = "0\t1.0\t0.0\t0.0\n\n10\t1.0\t0.5\t0.0\n" + bad_line + "\n30\t1.0\t1.5\t0.0\n"
    path = write(tmp_path, text, "broken_scene.txt")
    with pytest.raises(InputError) as info:
        load_trajectories(path)
    message = str(info.value)
    assert "broken_scene.txt:4" in message  # the blank line 2 still counts
    assert why in message


def test_empty_or_unreadable_file_is_rejected(tmp_path):
    with pytest.raises(InputError, match="at least one observation"):
        load_trajectories(write(tmp_path, "\n\n"))
    with pytest.raises(G2NavError, match="cannot read"):
        load_trajectories(tmp_path / "absent.txt")


def test_float_written_ids_load_like_integers(tmp_path):
    traj = load_trajectories(write(tmp_path, "0.0\t4.0\t1.0\t2.0\n10.0\t4.0\t2.0\t2.0\n"))
    assert traj.ids.tolist() == [4] and traj.frames.tolist() == [0, 10]
    assert traj.name == "scene" and traj.source == tmp_path / "scene.txt"


def test_duplicate_rows_given_directly_are_rejected():
    with pytest.raises(InputError, match="repeats"):
        Trajectories.from_rows([0, 0], [1, 1], [[0.0, 0.0], [1.0, 1.0]])


# ------------------------------------------------------------------ replay
def test_position_between_samples_is_the_average_of_its_neighbours():
    crowd = ReplayCrowd(two_walkers())
    walker = crowd.pedestrian_ids.tolist().index(7)
    crowd.set_time(0.6)  # between frames 10 (x = 1) and 20 (x = 2)
    assert np.allclose(crowd.positions[walker], [1.5, 0.0])
    assert np.allclose(crowd.velocities[walker], [1.0 / 0.4, 0.0])
    crowd.set_time(0.5)  # a quarter of the way
    assert np.allclose(crowd.positions[walker], [1.25, 0.0])


def test_agent_is_active_only_between_its_first_and_last_sample_and_not_in_a_gap():
    crowd = ReplayCrowd(two_walkers())
    gappy = crowd.pedestrian_ids.tolist().index(3)
    active_at = {}
    for t in (0.0, 0.79, 0.8, 1.0, 1.2, 1.6, 2.0, 2.4, 2.8, 2.81):
        crowd.set_time(t)
        active_at[t] = bool(crowd.active[gappy])
    assert active_at == {0.0: False, 0.79: False, 0.8: True, 1.0: True, 1.2: True, 1.6: False,
                         2.0: False, 2.4: True, 2.8: True, 2.81: False}
    crowd.set_time(1.6)
    assert np.all(crowd.velocities[gappy] == 0.0)
    crowd.set_time(2.8)  # the last sample keeps the velocity of the segment leading to it
    assert np.allclose(crowd.velocities[gappy], [0.0, 1.0 / 0.4])


def test_t0_shifts_the_replay_clock_and_step_moves_to_the_end_of_the_step():
    late = ReplayCrowd(two_walkers(), t0_s=0.4)
    early = ReplayCrowd(two_walkers())
    early.set_time(0.4)
    assert np.array_equal(late.positions, early.positions)
    assert np.array_equal(late.active, early.active)
    late.step(0.2, 0.0, (1.0, 0.0), (0.0, 0.0), 0.35)
    early.set_time(0.6)
    assert late.time_s == pytest.approx(0.2)
    assert np.array_equal(late.positions, early.positions)


def test_the_robot_is_ignored():
    a, b = ReplayCrowd(two_walkers()), ReplayCrowd(two_walkers())
    for k in range(10):
        a.step(0.1, 0.1 * k, None, None, 0.0)
        b.step(0.1, 0.1 * k, a.positions[0], (1.0, 0.0), 0.35)  # robot on top of a person
    assert np.array_equal(a.positions, b.positions)


def test_placement_rotates_then_translates():
    crowd = ReplayCrowd(two_walkers(), offset_xy=(10.0, -2.0), rotation_rad=math.pi / 2)
    walker = crowd.pedestrian_ids.tolist().index(7)
    crowd.set_time(0.8)  # recorded (2, 0) moving +x
    assert np.allclose(crowd.positions[walker], [10.0, 0.0])
    assert np.allclose(crowd.velocities[walker], [0.0, 2.5])


def test_window_and_max_agents_limit_the_crowd():
    traj = two_walkers()
    assert ReplayCrowd(traj, max_agents=1).pedestrian_ids.tolist() == [7]  # first to appear
    crowd = ReplayCrowd(traj, window=(-1.0, -1.0, 2.5, 1.0))  # only the x walker's first metres
    assert crowd.pedestrian_ids.tolist() == [7]
    crowd.set_time(0.8)
    assert crowd.active[0]
    crowd.set_time(1.2)  # at x = 3, outside
    assert not crowd.active[0]
    assert ReplayCrowd(traj, t0_s=2.0).pedestrian_ids.tolist() == [3]  # 7 has left by then


def test_shapes_are_the_active_persons():
    crowd = ReplayCrowd(two_walkers(), radius_m=0.3, height_m=1.6)
    crowd.step(0.4, 0.6, None, None, 0.0)  # t = 1.0 s: both present
    s = crowd.shapes(crowd.time_s)
    assert len(s) == 2 and s.kind == ("person", "person")
    assert np.allclose(s.radius_m, 0.3) and np.allclose(s.z_m, [[0.0, 1.6]] * 2)
    assert sorted(s.owner.tolist()) == [0, 1]
    assert np.allclose(s.xy, crowd.positions[s.owner])
    crowd.set_time(10.0)
    assert len(crowd.shapes(10.0)) == 0


def test_busiest_moment_counts_people_per_frame():
    traj = two_walkers()
    moment = busiest_moment(traj)
    assert moment.time_s == pytest.approx(0.8) and moment.people == 2  # frames 20 and 30 have both
    assert np.allclose(moment.centroid_xy, [1.0, 2.5])
    window = busiest_moment(traj, duration_s=0.8)
    assert window.time_s == pytest.approx(0.4)  # frames 10, 20, 30: 1 + 2 + 2 over 3 slots
    assert window.people == pytest.approx(5 / 3)
    with pytest.raises(InputError):
        busiest_moment(traj, duration_s=-1.0)


def test_bad_replay_arguments_are_rejected():
    traj = two_walkers()
    with pytest.raises(InputError):
        ReplayCrowd(traj, radius_m=0.0)
    with pytest.raises(InputError):
        ReplayCrowd(traj, offset_xy=(0.0, math.nan))
    with pytest.raises(InputError):
        ReplayCrowd(traj, window=(1.0, 0.0, 0.0, 1.0))
    with pytest.raises(InputError):
        ReplayCrowd(traj, max_agents=-1)
    with pytest.raises(InputError):
        ReplayCrowd(traj).step(0.0, 0.0)
