"""CLEAR MOT tracking metrics of an episode (:func:`g2nav_safe.sim.metrics.tracking_metrics`), on hand-built frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from g2nav_safe.errors import InputError
from g2nav_safe.sim import metrics as M
from g2nav_safe.sim.metrics import TrackingFrame, tracking_metrics


def frame(gt: dict[int, tuple[float, float]], tracks: dict[int, tuple[float, float]],
          gt_v: dict[int, tuple[float, float]] | None = None, track_v: dict[int, tuple[float, float]] | None = None,
          wrong: int = 0, bad: int = 0) -> TrackingFrame:
    """A frame from ``{id: (x, y)}`` of the truth and of the tracks (velocities 0 unless given)."""
    gt_v, track_v = gt_v or {}, track_v or {}
    return TrackingFrame(np.array(list(gt), dtype=np.int64), np.array([gt[i] for i in gt]).reshape(-1, 2),
                         np.array([gt_v.get(i, (0.0, 0.0)) for i in gt]).reshape(-1, 2),
                         np.array(list(tracks), dtype=np.int64), np.array([tracks[i] for i in tracks]).reshape(-1, 2),
                         np.array([track_v.get(i, (0.0, 0.0)) for i in tracks]).reshape(-1, 2), wrong, bad)


def test_perfect_tracking_has_mota_one_and_no_error():
    frames = [frame({1: (2.0, 0.0), 2: (4.0, 1.0)}, {7: (2.0, 0.0), 8: (4.0, 1.0)}) for _ in range(5)]
    m = tracking_metrics(frames)
    assert m["mota"] == 1.0 and m["id_switches"] == 0
    assert m["track_position_rmse_m"] == 0.0 and m["track_velocity_rmse_mps"] == 0.0


def test_a_track_that_changes_its_id_counts_one_switch():
    frames = [frame({1: (2.0, 0.0)}, {7: (2.0, 0.0)}), frame({1: (2.0, 0.0)}, {7: (2.0, 0.0)}),
              frame({1: (2.0, 0.0)}, {9: (2.0, 0.0)}), frame({1: (2.0, 0.0)}, {9: (2.0, 0.0)})]
    m = tracking_metrics(frames)
    assert m["id_switches"] == 1
    assert m["mota"] == pytest.approx(1.0 - 1 / 4)


def test_two_people_whose_tracks_swap_are_one_switch_each():
    a, b = (2.0, 0.0), (2.0, 1.5)
    frames = [frame({1: a, 2: b}, {7: a, 8: b}), frame({1: a, 2: b}, {7: b, 8: a})]
    m = tracking_metrics(frames)
    assert m["id_switches"] == 2
    assert m["mota"] == pytest.approx(1.0 - 2 / 4)


def test_a_match_is_kept_while_within_the_gate_even_if_another_track_is_nearer():
    # CLEAR MOT: the previous frame's correspondence stands while it is within 1 m
    frames = [frame({1: (2.0, 0.0)}, {7: (2.0, 0.0)}), frame({1: (2.0, 0.0)}, {7: (2.8, 0.0), 8: (2.05, 0.0)})]
    m = tracking_metrics(frames)
    assert m["id_switches"] == 0
    assert m["mota"] == pytest.approx(1.0 - 1 / 2)  # track 8 is a false positive
    assert m["track_position_rmse_m"] == pytest.approx(math.sqrt(0.8 ** 2 / 2))


def test_a_miss_counts_a_false_negative_and_a_ghost_a_false_positive():
    frames = [frame({1: (2.0, 0.0), 2: (5.0, 0.0)}, {7: (2.0, 0.0)}),           # person 2 missed
              frame({1: (2.0, 0.0)}, {7: (2.0, 0.0), 9: (8.0, 3.0)})]            # track 9: nobody there
    m = tracking_metrics(frames)
    assert m["mota"] == pytest.approx(1.0 - (1 + 1) / 3)
    assert m["id_switches"] == 0


def test_pairs_further_apart_than_one_metre_are_never_matched():
    m = tracking_metrics([frame({1: (2.0, 0.0)}, {7: (3.01, 0.0)})])
    assert m["mota"] == pytest.approx(1.0 - 2 / 1)  # one miss and one ghost
    assert m["track_position_rmse_m"] is None and m["track_velocity_rmse_mps"] is None


def test_rmse_by_hand():
    frames = [frame({1: (2.0, 0.0)}, {7: (2.3, 0.4)}, gt_v={1: (1.0, 0.0)}, track_v={7: (1.0, 0.5)}),  # 0.5 m, 0.5 m/s
              frame({1: (2.0, 0.0)}, {7: (2.0, 0.1)}, gt_v={1: (1.0, 0.0)}, track_v={7: (0.0, 0.0)})]  # 0.1 m, 1 m/s
    m = tracking_metrics(frames)
    assert m["track_position_rmse_m"] == pytest.approx(math.sqrt((0.25 + 0.01) / 2))
    assert m["track_velocity_rmse_mps"] == pytest.approx(math.sqrt((0.25 + 1.0) / 2))


def test_no_true_people_leave_mota_undefined_and_wrong_depths_are_summed():
    frames = [frame({}, {}, wrong=2, bad=1), frame({}, {7: (1.0, 1.0)}, wrong=1, bad=1)]
    m = tracking_metrics(frames)
    assert m["mota"] is None and m["id_switches"] == 0
    assert m["wrong_depth_observations"] == 3 and m["wrong_depth_misregistered"] == 2


def test_ground_truth_perception_has_no_tracking_metrics():
    assert tracking_metrics(None) == dict.fromkeys(M.TRACKING_KEYS)


def test_a_malformed_frame_is_refused_naming_the_field():
    with pytest.raises(InputError, match="tracking.track_xy"):
        TrackingFrame(np.array([1]), np.zeros((1, 2)), np.zeros((1, 2)), np.array([7, 8]), np.zeros((1, 2)),
                      np.zeros((2, 2)))
    with pytest.raises(InputError, match="tracking.wrong_depth_misregistered"):
        frame({}, {}, wrong=1, bad=2)
    with pytest.raises(InputError, match=r"tracking\[0\]"):
        tracking_metrics(["not a frame"])  # type: ignore[list-item]


def test_the_tracking_metrics_are_in_the_episode_metrics_and_aggregate():
    from tests.sim.test_metrics import make_log

    log = make_log()
    k = len(log.t_s)
    log.tracking = [frame({1: (2.0, 0.0)}, {7: (2.0, 0.0)} if i % 2 else {}) for i in range(k)]
    m = M.compute_metrics(log)
    assert m["mota"] == pytest.approx(1.0 - (k - k // 2) / k)
    agg = M.aggregate([m, M.compute_metrics(make_log())])
    assert agg["mota"]["n"] == 1 and agg["mota"]["mean"] == pytest.approx(m["mota"])
    assert "mota" in M.format_metrics_table(m)
