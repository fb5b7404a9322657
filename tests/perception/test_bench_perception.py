"""``g2nav-safe bench``'s perception figures: produced with the issue's targets, skipped with a reason when a
part is missing. Whether the targets are met is the bench's report, not a test."""

from __future__ import annotations

import sys

import pytest

from g2nav_safe import bench

TARGETS_S = {
    "perception: registration, 10 boxes in 20k points": 10e-3,
    "perception: tracker update, 30 tracks": 1e-3,
    "perception: lidar detector, 20k points": 15e-3,
    "perception: whole stage (sim detector), 20k points": 20e-3,
}


@pytest.fixture(scope="module")
def cases():
    pytest.importorskip("open3d", reason="the registration and lidar figures need open3d (extra 'perception')")
    made, skipped = bench.perception_cases(8)
    return {name: (fn, target, ratio, runs) for name, fn, target, ratio, runs in made}, skipped


def test_every_perception_figure_is_produced_with_its_target(cases):
    made, skipped = cases
    assert skipped == []
    assert {name: spec[1] for name, spec in made.items()} == TARGETS_S
    assert all(runs >= 8 for _, _, _, runs in made.values())


def test_the_tracker_figure_times_updates_of_thirty_live_confirmed_tracks(cases):
    update = cases[0]["perception: tracker update, 30 tracks"][0]
    for _ in range(3):
        tracks = update()
    assert len(tracks) == 30 and all(t.confirmed and t.misses == 0 for t in tracks)
    assert sorted(t.track_id for t in tracks) == list(range(1, 31))  # no track lost and reborn


def test_the_registration_and_whole_stage_figures_time_ten_boxes_on_twenty_thousand_points(cases):
    regs = cases[0]["perception: registration, 10 boxes in 20k points"][0]()
    assert len(regs) == 10 and sum(r.observation is not None for r in regs) == 10
    res = cases[0]["perception: whole stage (sim detector), 20k points"][0]()
    assert res.valid and len(res.cloud) == 20_000


def test_a_figure_whose_dependency_is_missing_is_skipped_with_the_reason(monkeypatch):
    monkeypatch.setitem(sys.modules, "open3d", None)  # import open3d now raises ImportError
    made, skipped = bench.perception_cases(8)
    produced = [name for name, *_ in made]
    assert "perception: tracker update, 30 tracks" in produced  # numpy and scipy only
    for name in ("perception: registration, 10 boxes in 20k points",  # DBSCAN of the crops: open3d
                 "perception: whole stage (sim detector), 20k points"):
        (line,) = [s for s in skipped if s.startswith(name)]
        assert "skipped" in line and "open3d" in line, line
    assert sorted(produced + [s.split(": skipped")[0] for s in skipped]) == sorted(TARGETS_S)
    for _, fn, *_ in made:  # what is produced runs without open3d
        fn()
